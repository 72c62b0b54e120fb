"""How long runs stop: one rule for Ctrl-C and SIGTERM in ``rounds``, ``train`` and their workers.

A signal raises :class:`Interrupted` in the main thread at once (the record loop instead finishes
its step and drops the episode in progress, see ``recording/interrupts.py``). A library may turn that
exception into one of its own: a pybind11 extension (MuJoCo's) that is being imported when the signal
lands reports "ImportError: initialization failed". The signal is therefore also remembered, and
:func:`as_interruption` recovers the interruption behind such an error. Work is never marked
finished by an interruption: a stage writes its marker only after its outputs are complete, so the
same command run again resumes where the signal struck. The command prints one line saying what was
interrupted and exits 130 (SIGINT) or 143 (SIGTERM).

Worker processes (``lerobot_sirius.executor``) leave SIGINT to the parent, which stops them itself,
so a Ctrl-C in a terminal prints one line rather than a traceback per process, and raise on SIGTERM
(:func:`worker_signals`), which is how the parent stops them.

Some work must not be cut short: importing robosuite imports the glfw package, which runs a child
Python to check its library's version, and an interruption raised inside that import leaves the
child behind, outliving the run. Inside :func:`signals_deferred` a signal is remembered and raised
when the block ends.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

EXIT_CODES: dict[str, int] = {"SIGINT": 130, "SIGTERM": 143}
HANDLED_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class Interrupted(Exception):
    """The run was stopped by a signal; ``exit_code`` is the shell's convention for it."""

    def __init__(self, signal_name: str, during: str | None = None):
        self.signal_name = signal_name
        self.during = during
        super().__init__(f"stopped by {signal_name}" + (f" during {during}" if during else ""))

    @property
    def exit_code(self) -> int:
        return EXIT_CODES.get(self.signal_name, 1)


# Signals received while ``stop_on_signals`` is active, oldest first.
_received: list[str] = []
# Signals held back by ``signals_deferred`` (one entry per nesting level is enough: any raises).
_deferral = {"depth": 0, "pending": None}


def _raise(signum: int, frame: FrameType | None) -> None:
    name = signal.Signals(signum).name
    _received.append(name)
    if _deferral["depth"]:
        _deferral["pending"] = _deferral["pending"] or name
        return
    raise Interrupted(name)


@contextlib.contextmanager
def signals_deferred() -> Iterator[None]:
    """A signal that arrives inside the block raises :class:`Interrupted` when the block ends."""
    _deferral["depth"] += 1
    try:
        yield
    finally:
        _deferral["depth"] -= 1
    pending = _deferral["pending"]
    if pending and not _deferral["depth"]:
        _deferral["pending"] = None
        raise Interrupted(pending)


def as_interruption(error: BaseException) -> Interrupted | None:
    """The interruption behind ``error``: itself, one in its cause or context, or, when a signal was
    received, a new one for that signal (a library turned ours into its own error); else None."""
    seen: BaseException | None = error
    while seen is not None:
        if isinstance(seen, Interrupted):
            return seen
        seen = seen.__cause__ or seen.__context__
    return Interrupted(_received[0]) if _received else None


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """While active (main thread only), SIGINT and SIGTERM raise :class:`Interrupted`."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = {sig: signal.signal(sig, _raise) for sig in HANDLED_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def worker_signals() -> None:
    """In a worker process: ignore SIGINT (the parent stops the workers) and raise on SIGTERM."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _raise)


def resume_hint(command: str, error: Interrupted) -> str:
    """The one line a command prints when it was interrupted."""
    return f"lerobot-sirius {command}: {error}; run the same command again to resume"
