"""The Ray backend: each call a Ray task of its own worker process, each actor a Ray actor.

Retries are explicit (``--ray.max_retries``, ``--ray.retry_exceptions``; Ray's own default would
retry a lost task three times without saying so). A task that Ray retried and still lost, a killed
actor and a dead node all end as lost, so the caller applies the same rule as on this machine.
Waiting on Ray wakes every ``ray_session.WAIT_S`` seconds, so Ctrl-C and SIGTERM stop the command at
once (``lerobot_sirius.stopping``).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from lerobot_sirius.executor import Exit, Outcome, Resources
from lerobot_sirius.ray_session import WAIT_S, RayConfig


@dataclass(eq=False)
class RayCall:
    ref: Any
    name: str


@dataclass(eq=False)
class RayActor:
    handle: Any
    name: str


def assigned_gpus() -> list:
    """The GPUs Ray gave the task this process runs (none outside a Ray worker)."""
    ray = sys.modules.get("ray")
    return list(ray.get_gpu_ids()) if ray is not None and ray.is_initialized() else []


class RayExecutor:
    """Calls and actors on the Ray cluster of a ``ray_session``."""

    def __init__(self, ray: ModuleType, cfg: RayConfig):
        self.ray = ray
        self.cfg = cfg
        self.remotes: dict[Any, Any] = {}
        self.lost_errors = (
            ray.exceptions.RayActorError,
            ray.exceptions.WorkerCrashedError,
            ray.exceptions.NodeDiedError,
            ray.exceptions.ObjectLostError,
            ray.exceptions.OwnerDiedError,
        )

    def remote(self, target: Any) -> Any:
        """``target`` as a Ray actor class, or as a remote function whose worker process ends after
        each call (so no stage inherits another's torch or simulator state); made once per executor."""
        if target not in self.remotes:
            options = {} if isinstance(target, type) else {"max_calls": 1}
            self.remotes[target] = self.ray.remote(**options)(target) if options else self.ray.remote(target)
        return self.remotes[target]

    def submit(
        self, fn: Any, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> RayCall:
        resources = resources or Resources()
        task = self.remote(fn).options(
            num_cpus=resources.cpus,
            num_gpus=resources.gpus,
            max_retries=self.cfg.max_retries,
            retry_exceptions=self.cfg.retry_exceptions,
            name=name or fn.__name__,
        )
        return RayCall(task.remote(*args), name or fn.__name__)

    def actor(
        self, cls: type, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> RayActor:
        resources = resources or Resources()
        remote = self.remote(cls).options(num_cpus=resources.cpus, num_gpus=resources.gpus, max_restarts=0)
        return RayActor(remote.remote(*args), name or cls.__name__)

    def call(self, actor: RayActor, method: str, *args: Any) -> RayCall:
        return RayCall(getattr(actor.handle, method).remote(*args), f"{actor.name}.{method}")

    def wait(self, handles: list[RayCall], timeout: float | None = None) -> list[tuple[RayCall, Outcome]]:
        """The calls of ``handles`` that have ended, waiting up to ``timeout`` (None: until one has)."""
        by_ref = {h.ref: h for h in handles}
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = WAIT_S if deadline is None else max(0.0, min(WAIT_S, deadline - time.monotonic()))
            done, _ = self.ray.wait(list(by_ref), num_returns=1, timeout=left)
            if done or (deadline is not None and time.monotonic() >= deadline):
                return [(by_ref[ref], self._outcome(by_ref[ref])) for ref in done]

    def _outcome(self, handle: RayCall) -> Outcome:
        try:
            return Outcome(Exit.FINISHED, value=self.ray.get(handle.ref))
        except self.ray.exceptions.TaskCancelledError:
            return Outcome(Exit.STOPPED, signal="SIGTERM")
        except self.ray.exceptions.RayTaskError as error:
            cause = getattr(error, "cause", None)
            line = str(cause) if cause is not None else str(error).strip().splitlines()[-1]
            return Outcome(Exit.FAILED, error=f"{handle.name}: {line}", exception=cause)
        except self.lost_errors as error:
            return Outcome(
                Exit.LOST, error=f"{handle.name}: {type(error).__name__} ({str(error).splitlines()[0]})"
            )

    def stop(self, items: list) -> None:
        """Cancel calls and kill actors."""
        for item in items:
            if isinstance(item, RayActor):
                self.ray.kill(item.handle)
            else:
                self.ray.cancel(item.ref, force=True)
