"""The local backend: each call or actor in a worker process forked from one fork server per command.

A spawned process imports torch, LeRobot and this package afresh: about 8 s of CPU on a 2-core
machine, paid by every stage of a study and every worker of every evaluation. The fork server pays it
once per command and forks each worker from that state. A plain fork of the command itself is not
used: it may hold OpenGL contexts, torch thread pools, rerun or tqdm threads that a child must not
inherit; the fork server holds nothing but the imports. Parent and worker talk over one pipe, so no
semaphore or queue outlives a stopped worker.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import signal
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from multiprocessing.context import BaseContext
from multiprocessing.process import BaseProcess
from typing import Any

from lerobot_sirius.executor import Exit, Outcome, Resources
from lerobot_sirius.executor.worker import FINISHED, WorkerSettings, serve
from lerobot_sirius.stopping import EXIT_CODES

# Imported once by the fork server: the modules workers run (with torch and LeRobot) and the console
# script's own module, which multiprocessing imports again in every new process through the script.
# None of them loads robosuite or prints anything: robosuite's import-time notes must come after a
# worker has set up its console, which drops them. (multiprocessing's "__main__" entry would preload a
# main script, but Python 3.11 to 3.13 never pass it its path, so a user's script still runs again in
# each worker, as it does under spawn.)
PRELOAD = (
    "lerobot_sirius.cli",
    "lerobot_sirius.executor.worker",
    "lerobot_sirius.evaluation",
    "lerobot_sirius.recording.parallel",
    "lerobot_sirius.rounds.pipeline",
    "lerobot_sirius.study.launcher",
)
# Seconds a worker may take to stop after SIGTERM before it is killed.
STOP_GRACE_S = 8.0


def worker_context() -> BaseContext:
    """The multiprocessing context every worker process of this package is started from."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(PRELOAD))
    return context


@dataclass(eq=False)
class Worker:
    """One worker process, the parent's end of its pipe, and the call it is running (if any)."""

    process: BaseProcess
    conn: Connection
    name: str
    pending: LocalCall | None = field(default=None, repr=False)

    @property
    def pid(self) -> int | None:
        return self.process.pid


@dataclass(eq=False)
class LocalCall:
    worker: Worker
    name: str


@dataclass(eq=False)
class LocalActor:
    worker: Worker

    @property
    def name(self) -> str:
        return self.worker.name


def exit_outcome(code: int | None, name: str) -> Outcome:
    """The outcome of a worker that ended without reporting its call, from its exit code."""
    by_code = {value: key for key, value in EXIT_CODES.items()}
    if code in by_code:
        return Outcome(Exit.STOPPED, signal=by_code[code])
    if code is not None and -code in (signal.SIGINT, signal.SIGTERM):
        return Outcome(Exit.STOPPED, signal=signal.Signals(-code).name)
    if code is not None and code < 0:
        return Outcome(Exit.LOST, error=f"{name}: the worker was killed by {signal.Signals(-code).name}")
    return Outcome(Exit.LOST, error=f"{name}: the worker exited with code {code} before it answered")


class LocalExecutor:
    """Calls and actors in worker processes of this machine (``resources`` are not needed here: the
    caller decides how many run at once)."""

    def __init__(self, grace_s: float = STOP_GRACE_S):
        self.context = worker_context()
        self.grace_s = grace_s

    def _start(self, target: Any, args: tuple, task: bool, name: str) -> Worker:
        parent, child = self.context.Pipe()
        process = self.context.Process(
            target=serve, args=(child, target, args, task, WorkerSettings.here()), name=name, daemon=True
        )
        process.start()
        child.close()
        return Worker(process, parent, name)

    def submit(
        self, fn: Any, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> LocalCall:
        worker = self._start(fn, args, True, name or fn.__name__)
        worker.pending = LocalCall(worker, worker.name)
        return worker.pending

    def actor(
        self, cls: type, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> LocalActor:
        return LocalActor(self._start(cls, args, False, name or cls.__name__))

    def call(self, actor: LocalActor, method: str, *args: Any) -> LocalCall:
        worker = actor.worker
        if worker.pending is not None:
            raise RuntimeError(f"{worker.name} is still running {worker.pending.name}")
        with contextlib.suppress(OSError):  # it has died; wait() reports how
            worker.conn.send((method, args))
        worker.pending = LocalCall(worker, f"{worker.name}.{method}")
        return worker.pending

    def wait(self, handles: list[LocalCall], timeout: float | None = None) -> list[tuple[LocalCall, Outcome]]:
        """The calls of ``handles`` that have ended, waiting up to ``timeout`` (None: until one has)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready = set(
                wait([h.worker.conn for h in handles] + [h.worker.process.sentinel for h in handles], left)
            )
            ended = []
            for handle in handles:
                if handle.worker.conn in ready or handle.worker.process.sentinel in ready:
                    outcome = self._outcome(handle)
                    if outcome is not None:
                        handle.worker.pending = None
                        ended.append((handle, outcome))
            if ended or (deadline is not None and time.monotonic() >= deadline):
                return ended

    def _outcome(self, handle: LocalCall) -> Outcome | None:
        worker = handle.worker
        if worker.conn.poll():
            try:
                status, payload = worker.conn.recv()
            except (EOFError, OSError):  # the worker closed its end: it is exiting
                worker.process.join(self.grace_s)
            else:
                if status == FINISHED:
                    return Outcome(Exit.FINISHED, value=payload)
                exception, text = payload
                return Outcome(Exit.FAILED, error=text.rstrip().splitlines()[-1], exception=exception)
        if worker.process.is_alive():
            return None
        worker.process.join()
        return exit_outcome(worker.process.exitcode, handle.name)

    def stop(self, items: list) -> None:
        """Stop the workers behind ``items`` (calls or actors): SIGTERM, then SIGKILL after ``grace_s``."""
        workers = [item.worker for item in items]
        for worker in workers:
            if worker.process.is_alive():
                worker.process.terminate()
        deadline = time.monotonic() + self.grace_s
        for worker in workers:
            worker.process.join(max(0.0, deadline - time.monotonic()))
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.conn.close()
            worker.pending = None
