"""One run per output folder: a lock file holding the owner's pid, taken over when its owner is gone.

Two ``rounds`` processes writing the same folder would append to the same round datasets and
checkpoints. The first one creates ``<output_dir>/.lock`` atomically (``O_EXCL``); a second one is
refused with the first one's pid. A lock left behind by a killed process names a pid that no longer
runs, and is taken over.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from pathlib import Path

from lerobot_sirius.errors import SiriusDataError

LOCK_NAME = ".lock"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _owner(path: Path) -> int | None:
    with contextlib.suppress(OSError, ValueError):
        return int(path.read_text().strip() or "0") or None
    return None


def locked_by(output_dir: str | Path) -> int | None:
    """The pid of the live process that holds ``<output_dir>/.lock``, or None."""
    owner = _owner(Path(output_dir) / LOCK_NAME)
    return owner if owner is not None and owner != os.getpid() and _alive(owner) else None


@contextlib.contextmanager
def run_lock(output_dir: str | Path) -> Iterator[Path]:
    """Hold ``<output_dir>/.lock`` while the block runs; a one-line error if another run holds it."""
    path = Path(output_dir) / LOCK_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            owner = locked_by(output_dir)
            if owner is not None:
                raise SiriusDataError(
                    f"--output_dir={output_dir}: another run (pid {owner}) is using it; wait for it or "
                    "choose another folder"
                ) from None
            logging.info("%s: taking over the lock of pid %s, which is no longer running", path, _owner(path))
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    try:
        yield path
    finally:
        if _owner(path) == os.getpid():
            path.unlink(missing_ok=True)
