"""What runs inside a local worker process: the worker's settings, its signal rule, and the loop that
answers its parent's calls (one call for a task; calls until the parent hangs up for an actor)."""

from __future__ import annotations

import pickle
import sys
import traceback
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import torch

from lerobot_sirius.console import console_mode, inherit_console
from lerobot_sirius.stopping import Interrupted, worker_signals

FINISHED, FAILED = "finished", "failed"


@dataclass(frozen=True)
class WorkerSettings:
    """What a worker takes from the command that starts it, as it is at that moment. A fork server
    keeps the environment it started with, so these travel as arguments (docs/architecture.md,
    "Worker processes"): the console mode, and torch's thread count, which also keeps a policy's
    arithmetic (hence its actions) the same as in the command's own process."""

    console: str
    torch_threads: int

    @classmethod
    def here(cls) -> WorkerSettings:
        return cls(console_mode(), torch.get_num_threads())

    def apply(self) -> None:
        inherit_console(self.console)
        worker_signals()
        torch.set_num_threads(self.torch_threads)


def carried(error: BaseException) -> BaseException | None:
    """``error`` if it survives pickling (so the parent can raise it), else None."""
    try:
        return pickle.loads(pickle.dumps(error))
    except Exception:
        return None


def answer(fn: Any, args: tuple) -> tuple[str, Any]:
    """The message that reports one call: its value, or the exception it raised with its traceback."""
    try:
        return FINISHED, fn(*args)
    except Interrupted:
        raise
    except Exception as error:
        return FAILED, (carried(error), "".join(traceback.format_exception(error)))


def serve(conn: Connection, target: Any, args: tuple, task: bool, settings: WorkerSettings) -> None:
    """A worker's life: run the task and report it, or build the actor and answer its calls."""
    settings.apply()
    try:
        if task:
            conn.send(answer(target, args))
            return
        status, actor = answer(target, args)
        if status == FAILED:
            conn.send((status, actor))
            return
        while True:
            try:
                method, call_args = conn.recv()
            except EOFError:  # the parent has gone
                return
            conn.send(answer(getattr(actor, method), call_args))
    except Interrupted as stop:
        sys.exit(stop.exit_code)
