"""Calls that behave in known ways in a worker process, for the executor's tests on both backends.

They live in the package, not in the tests, because a Ray worker imports a task's function by its
module name and does not see the test folder.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from lerobot_sirius.stopping import Interrupted


def double(x: int) -> int:
    return 2 * x


def fail(message: str) -> None:
    raise ValueError(message)


def sleep_then_note(seconds: float, note: str) -> str:
    """Sleep; a SIGTERM raises ``Interrupted`` here, and the call writes ``note`` before it stops."""
    try:
        time.sleep(seconds)
    except Interrupted:
        Path(note).write_text("stopped cleanly")
        raise
    return "slept"


def nap(seconds: float) -> None:
    time.sleep(seconds)


def deaf_sleep(seconds: float) -> None:
    """A call that ignores SIGTERM (as code stuck in a C extension does)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(seconds)


def die_once(marker: str) -> str:
    """Killed by SIGKILL the first time it runs (its worker is lost), finished the second time."""
    if not Path(marker).exists():
        Path(marker).write_text(str(os.getpid()))
        os.kill(os.getpid(), signal.SIGKILL)
    return "second try"


class Tally:
    """An actor with state: a running total."""

    def __init__(self, start: int = 0):
        self.total = start

    def add(self, k: int) -> int:
        self.total += k
        return self.total

    def pid(self) -> int:
        return os.getpid()

    def nap(self, seconds: float) -> None:
        time.sleep(seconds)

    def fail(self, message: str) -> None:
        fail(message)
