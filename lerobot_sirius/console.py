"""What the commands print: LeRobot's log format, without the third-party noise known to be harmless.

A first screen full of warnings and tracebacks reads as "it crashed". These messages are printed on
every run of a working install and need no action, so the commands drop them; ``--verbose`` brings
them back (and LeRobot's debug logs) for debugging:

- robosuite's import-time notes (no private macro file, no ``robosuite_models``, no mink IK), which it
  prints twice: through its own handler and again through Python logging;
- LeRobot's "No accelerated backend detected" and "Device 'None' is not available" on a CPU machine,
  and its "Using video codec" note; PyOpenGL's "No OpenGL_accelerate module loaded";
- numpy and ``datasets`` conversion warnings raised inside LeRobot's writer and statistics;
- robosuite logging our own stop (``stopped by SIGTERM``) when a signal lands while it builds an
  observable: it logs the exception before raising its own, and the command prints the one stop line.

Messages that are not on these lists are never dropped.

A command that prints its own progress (``rounds``: banner, progress bars, one line per stage, the
final table) runs ``quiet``: the console shows warnings and errors only, and what LeRobot prints or
draws while loading weights or rewriting datasets (``third_party_output``) goes to the debug log.
Processes a command starts (evaluation workers, parallel stages) take the same settings: the command
passes ``console_mode()`` to each, which calls ``inherit_console`` with it. ``--verbose`` shows
everything.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass

from lerobot.utils.utils import init_logging
from tqdm.contrib.logging import logging_redirect_tqdm

VERBOSE_FLAG = "--verbose"
# How this process's console is set up (``is_quiet``, ``console_mode``).
CONSOLE_ENV = "LEROBOT_SIRIUS_CONSOLE"
VERBOSE, QUIET, NORMAL = "verbose", "quiet", "normal"


@dataclass(frozen=True)
class KnownNoise:
    """A harmless message: the logger it comes through and the start of its text."""

    logger: str
    prefix: str


KNOWN_LOG_NOISE: tuple[KnownNoise, ...] = (
    KnownNoise("robosuite_logs", "No private macro file found"),
    KnownNoise("robosuite_logs", "It is recommended to use a private macro file"),
    KnownNoise("robosuite_logs", "To setup, run:"),
    KnownNoise("robosuite_logs", "Could not import robosuite_models"),
    KnownNoise("robosuite_logs", "Could not load the mink-based whole-body IK"),
    KnownNoise("robosuite_logs", "stopped by SIGINT"),
    KnownNoise("robosuite_logs", "stopped by SIGTERM"),
    KnownNoise("", "No accelerated backend detected"),
    KnownNoise("lerobot.configs.policies", "Device 'None' is not available"),
    KnownNoise("OpenGL.acceleratesupport", "No OpenGL_accelerate module loaded"),
    KnownNoise("", "Using video codec:"),
)
# (category, start of the message) of Python warnings raised inside third-party code on every run.
KNOWN_WARNINGS: tuple[tuple[type[Warning], str], ...] = (
    (DeprecationWarning, "Conversion of an array with ndim > 0 to a scalar"),
    (RuntimeWarning, "Converting input from bool to"),
)


class DropKnownNoise(logging.Filter):
    """Drops the records of one logger whose message starts with one of the given prefixes."""

    def __init__(self, prefixes: tuple[str, ...]):
        super().__init__()
        self.prefixes = prefixes

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith(self.prefixes)


def split_verbose(argv: list[str]) -> tuple[list[str], bool]:
    """``argv`` without ``--verbose`` (or ``--verbose=true``), and whether it was given."""
    verbose = any(a in (VERBOSE_FLAG, f"{VERBOSE_FLAG}=true") for a in argv)
    return [a for a in argv if not a.startswith(VERBOSE_FLAG)], verbose


def setup_console(verbose: bool = False, quiet: bool = False) -> None:
    """LeRobot's console logging (INFO; WARNING when ``quiet``; DEBUG with ``verbose``), minus the known
    noise unless verbose. Spawned processes find the settings in ``CONSOLE_ENV``."""
    os.environ[CONSOLE_ENV] = VERBOSE if verbose else QUIET if quiet else NORMAL
    init_logging(console_level="DEBUG" if verbose else "WARNING" if quiet else "INFO")
    if verbose:
        return
    by_logger: dict[str, list[str]] = {}
    for noise in KNOWN_LOG_NOISE:
        by_logger.setdefault(noise.logger, []).append(noise.prefix)
    for name, prefixes in by_logger.items():
        logger = logging.getLogger(name or None)
        if not any(isinstance(f, DropKnownNoise) for f in logger.filters):
            logger.addFilter(DropKnownNoise(tuple(prefixes)))
    for category, message in KNOWN_WARNINGS:
        warnings.filterwarnings("ignore", message=message, category=category)


def is_quiet() -> bool:
    """Whether this process's command prints its own progress (see ``setup_console``)."""
    return os.environ.get(CONSOLE_ENV) == QUIET


def console_mode() -> str:
    """How this process's console is set up, for the workers it starts (``inherit_console``)."""
    return os.environ.get(CONSOLE_ENV, NORMAL)


def inherit_console(mode: str) -> None:
    """A worker: the console ``mode`` of the command that started it (``console_mode()`` there)."""
    setup_console(verbose=mode == VERBOSE, quiet=mode == QUIET)


@contextlib.contextmanager
def logs_above_progress_bars() -> Iterator[None]:
    """Console logs printed above tqdm's bars instead of through them (tqdm's own redirect), at the
    console's level: tqdm's replacement handlers start at level 0, which would let INFO reach a quiet
    console."""
    root = logging.getLogger()
    before = set(root.handlers)
    console = [h.level for h in before if isinstance(h, logging.StreamHandler)]
    with logging_redirect_tqdm():
        for handler in set(root.handlers) - before:
            handler.setLevel(min(console, default=logging.NOTSET))
        yield


@contextlib.contextmanager
def third_party_output(source: str) -> Iterator[None]:
    """What a library prints or draws (notes, progress bars) inside the block: to the console with
    ``--verbose``, else to the debug log of ``source``, line by line."""
    if os.environ.get(CONSOLE_ENV) == VERBOSE:
        yield
        return
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            yield
    finally:
        logger = logging.getLogger(source)
        for text in (out.getvalue(), err.getvalue()):
            for line in text.replace("\r", "\n").splitlines():
                if line.strip():
                    logger.debug(line.rstrip())
