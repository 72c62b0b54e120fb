"""Video in LeRobot datasets: which decoder reads camera frames, and the encoder's side effect.

Decoding: torchcodec where it loads, else PyAV.

LeRobot 0.4.4 picks torchcodec whenever the package is installed, but torchcodec needs FFmpeg's
shared libraries from the system (``libavutil.so.*`` ...), which a fresh machine lacks; reading a
video then fails deep inside the data loader. PyAV's wheels bundle FFmpeg, so it always works.
``scripts/install.sh`` installs FFmpeg where it can; this check covers the machines where it can't.

Encoding: SVT-AV1 (``libsvtav1``, LeRobot's default codec, bundled in PyAV's wheels) moves the thread
that opens an encoder onto the real-time policy SCHED_FIFO at priority 99 whenever the process runs
as root (a container, a robot's onboard computer), and leaves it there. Every process that thread
starts afterwards inherits it: a recording run then trains at real-time priority and starves the
rest of the machine. :func:`keep_scheduling` puts the thread back as it was after LeRobot has written
videos; docs/architecture.md, "Video encoding as root", has the details.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
from collections.abc import Iterator

TORCHCODEC = "torchcodec"
PYAV = "pyav"


@functools.cache
def decoding_backend() -> str:
    """``torchcodec`` if its decoder loads on this machine, else ``pyav`` (logged once)."""
    try:
        from torchcodec.decoders import VideoDecoder  # noqa: F401  (loads FFmpeg's libraries)
    except Exception as err:  # torchcodec raises RuntimeError or OSError when FFmpeg is missing
        logging.info("torchcodec cannot load FFmpeg (%s); decoding videos with PyAV", type(err).__name__)
        return PYAV
    return TORCHCODEC


@contextlib.contextmanager
def keep_scheduling() -> Iterator[None]:
    """Run a LeRobot call that may encode videos, then restore the calling thread's scheduling policy
    and priority if the encoder changed them (a no-op where the OS has no ``sched_*`` calls)."""
    if not hasattr(os, "sched_getscheduler"):
        yield
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        yield
    finally:
        if (os.sched_getscheduler(0), os.sched_getparam(0)) != (policy, param):
            os.sched_setscheduler(0, policy, param)
