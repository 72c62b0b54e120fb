"""One run per output folder: a lock file holding a lease that its owner keeps renewing.

Two ``rounds`` or ``study`` drivers writing the same folder would append to the same round datasets
and checkpoints, and on a cluster they may run on different hosts. The first one creates
``<output_dir>/.lock`` atomically (``O_EXCL``) with its host, pid and a heartbeat time, and renews the
heartbeat every ``HEARTBEAT_S`` seconds from a thread; a second driver is refused with the first
one's host and pid. A lock whose owner is gone is taken over: at once when the owner ran on this host
and its pid no longer runs, and after the lease (``LEASE_S`` without a heartbeat) when it ran on
another host, whose processes this one cannot see. Hosts are compared by name and heartbeats by
wall-clock time, so the hosts' clocks must agree to well within the lease (NTP does).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from lerobot_sirius.errors import SiriusDataError

LOCK_NAME = ".lock"
# Seconds without a heartbeat after which another host's lock counts as abandoned.
LEASE_S = 60.0
# Seconds between two heartbeats of the owner (a few per lease, so one late write does not lose it).
HEARTBEAT_S = 15.0


@dataclass(frozen=True)
class Lease:
    """Who holds a lock, and when it last said it still does."""

    host: str
    pid: int
    heartbeat: float
    lease_s: float = LEASE_S

    def describe(self) -> str:
        return f"pid {self.pid} on {self.host}" if self.host != socket.gethostname() else f"pid {self.pid}"

    def is_mine(self) -> bool:
        return self.host == socket.gethostname() and self.pid == os.getpid()

    def is_held(self) -> bool:
        """Whether its owner may still be running: alive here, or heard from within the lease."""
        if self.host == socket.gethostname():
            return _alive(self.pid)
        return time.time() - self.heartbeat < self.lease_s


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def read_lease(path: Path) -> Lease | None:
    """The lease in a lock file (a lock written before leases holds only a pid of this host)."""
    with contextlib.suppress(OSError, ValueError, TypeError, KeyError):
        text = path.read_text().strip()
        if text.isdigit():
            return Lease(socket.gethostname(), int(text), 0.0)
        return Lease(**json.loads(text))
    return None


def write_lease(path: Path, lease: Lease) -> None:
    """Replace the lock's content atomically, so a reader never sees half a lease."""
    aside = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    aside.write_text(json.dumps(asdict(lease)))
    os.replace(aside, path)


def locked_by(output_dir: str | Path) -> str | None:
    """Who holds ``<output_dir>/.lock`` (``pid N`` or ``pid N on HOST``) if another run does, else None."""
    lease = read_lease(Path(output_dir) / LOCK_NAME)
    return lease.describe() if lease is not None and not lease.is_mine() and lease.is_held() else None


def take_over(path: Path, stale: Lease | None) -> None:
    """Remove the abandoned lock ``stale``; if another driver replaced it meanwhile, leave theirs."""
    aside = path.with_name(f"{path.name}.taken.{os.getpid()}")
    try:
        os.rename(path, aside)
    except FileNotFoundError:  # another driver took it over first
        return
    if read_lease(aside) != stale:  # it was already someone's new lock: put it back
        with contextlib.suppress(FileExistsError):
            os.link(aside, path)
    aside.unlink(missing_ok=True)


def acquire(path: Path, output_dir: str | Path, lease_s: float) -> Lease:
    while True:
        lease = Lease(socket.gethostname(), os.getpid(), time.time(), lease_s)
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            held = read_lease(path)
            if held is not None and held.is_held() and not held.is_mine():
                raise SiriusDataError(
                    f"--output_dir={output_dir}: another run ({held.describe()}) is using it; wait for it "
                    "or choose another folder"
                ) from None
            logging.info("%s: taking over the lock of %s, no longer running", path, held and held.describe())
            take_over(path, held)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(asdict(lease)))
        return lease


@contextlib.contextmanager
def run_lock(output_dir: str | Path, lease_s: float = LEASE_S) -> Iterator[Path]:
    """Hold ``<output_dir>/.lock`` while the block runs, renewing its lease; a one-line error if
    another run holds it."""
    path = Path(output_dir) / LOCK_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    lease = acquire(path, output_dir, lease_s)
    done = threading.Event()

    def renew() -> None:
        nonlocal lease
        while not done.wait(min(HEARTBEAT_S, lease_s / 4)):
            held = read_lease(path)
            if held is not None and held.is_mine():
                lease = Lease(lease.host, lease.pid, time.time(), lease_s)
                write_lease(path, lease)

    heart = threading.Thread(target=renew, name="run-lock heartbeat", daemon=True)
    heart.start()
    try:
        yield path
    finally:
        done.set()
        heart.join()
        held = read_lease(path)
        if held is not None and held.is_mine():
            path.unlink(missing_ok=True)
