"""One way to run work in other processes: on this machine (a fork server) or on a Ray cluster.

Every place that runs work elsewhere (a study's stages, ``rounds --protocol=parallel``, evaluation
episodes, parallel recording attempts) goes through an :class:`Executor`, so each rule is written once
(docs/architecture.md, "Worker processes"):

- ``submit(fn, args)`` runs one call in a process of its own; ``actor(cls, args)`` starts a process
  holding ``cls(*args)`` and ``call(actor, method, *args)`` runs a method there, one call at a time.
- ``wait(handles)`` returns the calls that have ended, each with an :class:`Outcome` whose
  :class:`Exit` is one of four: finished (with its value), failed (the call raised), lost (the
  process died without a word: SIGKILL, out of memory, a node gone) or stopped (a signal stopped it).
- ``stop(handles)`` stops calls and actors: SIGTERM, then SIGKILL after ``grace_s``.
- In a worker, SIGINT is ignored (the command that started it stops it) and SIGTERM raises
  ``stopping.Interrupted`` at once, so a stage stops at its next safe point; the worker then exits
  with the signal's code and its call ends as stopped.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

from lerobot_sirius.stopping import EXIT_CODES

# Exit code given to a call whose process was lost or whose call raised, where a code is needed.
FAILED_EXIT_CODE = 1


class Exit(StrEnum):
    FINISHED = "finished"
    FAILED = "failed"
    LOST = "lost"
    STOPPED = "stopped"


@dataclass
class Outcome:
    """How one call ended. ``value``: what a finished call returned; ``error``: one line saying why a
    call failed or was lost; ``exception``: a failed call's exception, where it could be carried
    back; ``signal``: the signal (``SIGINT``/``SIGTERM``) that stopped it."""

    exit: Exit
    value: Any = None
    error: str | None = None
    exception: BaseException | None = None
    signal: str | None = None

    def exit_code(self) -> int:
        """The shell's exit code for this outcome (a finished call's value when it is one)."""
        if self.exit is Exit.FINISHED:
            return self.value if isinstance(self.value, int) else 0
        if self.exit is Exit.STOPPED:
            return EXIT_CODES.get(self.signal or "", FAILED_EXIT_CODE)
        return FAILED_EXIT_CODE


@dataclass(frozen=True)
class Resources:
    """What one call or actor needs of a node (the local backend runs one process per call anyway)."""

    cpus: float = 1.0
    gpus: float = 0.0


class Handle(Protocol):
    """One call in flight; ``name`` names it in messages."""

    name: str


class Executor(Protocol):
    def submit(
        self, fn: Any, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> Handle: ...

    def actor(
        self, cls: type, args: tuple = (), resources: Resources | None = None, name: str = ""
    ) -> Any: ...

    def call(self, actor: Any, method: str, *args: Any) -> Handle: ...

    def wait(self, handles: list[Handle], timeout: float | None = None) -> list[tuple[Handle, Outcome]]: ...

    def stop(self, items: list) -> None: ...
