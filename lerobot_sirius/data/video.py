"""Which video decoder reads camera frames: torchcodec where it loads, else PyAV.

LeRobot 0.4.4 picks torchcodec whenever the package is installed, but torchcodec needs FFmpeg's
shared libraries from the system (``libavutil.so.*`` ...), which a fresh machine lacks; reading a
video then fails deep inside the data loader. PyAV's wheels bundle FFmpeg, so it always works.
``scripts/install.sh`` installs FFmpeg where it can; this check covers the machines where it can't.
"""

from __future__ import annotations

import functools
import logging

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
