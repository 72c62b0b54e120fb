"""Ray, the optional engine that runs study stages and evaluation episodes beyond this machine.

Ray is an extra (``pip install 'lerobot-sirius[ray]'``): without it, asking for it is one line of error.
A session joins the cluster at ``--ray.address`` (``auto``, or ``ray://host:10001`` through Ray's
client), or starts a Ray instance on this machine and shuts it down at the end, so nothing is left
running. Work runs there through ``executor.ray_engine.RayExecutor``.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from dataclasses import dataclass
from types import ModuleType
from typing import Any

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.stopping import HANDLED_SIGNALS

INSTALL_HINT = "pip install 'lerobot-sirius[ray]'"
# How often a wait on Ray returns to Python, where a signal handler can run.
WAIT_S = 0.5


@dataclass
class RayConfig:
    """Where Ray runs: ``--ray.address=auto`` joins a running cluster; none starts one here."""

    address: str | None = None
    # CPUs of the instance started on this machine (None: every core); a joined cluster has its own.
    num_cpus: int | None = None
    # Times a task whose worker or node was lost is run again (Ray's own default, 3, is silent).
    max_retries: int = 1
    # Also run a task again when it raised (a Python error is rarely cured by a second try).
    retry_exceptions: bool = False

    def __post_init__(self) -> None:
        if self.max_retries < 0:
            raise SiriusDataError(f"--ray.max_retries={self.max_retries} must be >= 0")
        if self.address is not None and self.num_cpus is not None:
            raise SiriusDataError(
                "--ray.num_cpus sizes a Ray instance started here: leave it out with --ray.address"
            )
        if self.num_cpus is not None and self.num_cpus < 1:
            raise SiriusDataError(f"--ray.num_cpus={self.num_cpus} must be at least 1")


def retry_text(cfg: RayConfig) -> str:
    """The retry rule in words, for a command's banner."""
    failed = ", also after an error" if cfg.retry_exceptions else ", not after an error"
    return f"a task lost with its worker or node is run again up to {cfg.max_retries} time(s){failed}"


def import_ray(flag: str) -> ModuleType:
    """The ``ray`` module, or the one-line error naming the extra that ``flag`` needs."""
    try:
        import ray
    except ImportError:
        raise SiriusDataError(f"{flag} needs Ray: {INSTALL_HINT}") from None
    return ray


@contextlib.contextmanager
def ray_session(cfg: RayConfig, flag: str) -> Iterator[ModuleType]:
    """Ray connected for the block, and disconnected (a local instance stopped) when it ends.

    Starting a local instance replaces the process's SIGTERM handler with Ray's (which exits); the
    handlers in force before are put back, so a signal still stops the command as everywhere else.
    """
    ray = import_ray(flag)
    handlers = {sig: signal.getsignal(sig) for sig in HANDLED_SIGNALS}
    options: dict[str, Any] = {"log_to_driver": False, "logging_level": "ERROR"}
    if cfg.address is None:
        options |= {"num_cpus": cfg.num_cpus, "include_dashboard": False}
    try:
        ray.init(address=cfg.address, **options)
    except ConnectionError as err:
        raise SiriusDataError(f"--ray.address={cfg.address}: {err}") from None
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    try:
        yield ray
    finally:
        ray.shutdown()
