"""Building and connecting real devices: a missing package, port or device becomes one line with the fix.

LeRobot's robots and leader arms import their motor SDK when they are built and open their serial
port when they connect; without the SDK, or without the hardware, the user gets a traceback. Here
both become a :class:`SiriusDataError` that names the flag, the package or port, and what to do. The
install extras are named after what the user owns (docs/hardware.md, "Install").
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from lerobot_sirius.errors import SiriusDataError

# Python module -> the lerobot-sirius extra that installs it (extras are named after devices; the
# SO-100 and SO-101 share the Feetech SDK, Koch and OMX the Dynamixel one).
MODULE_EXTRAS: dict[str, str] = {
    "scservo_sdk": "so101",
    # LeRobot 0.7 drives Feetech and Dynamixel buses through rustypot (its serial-motors extra).
    "rustypot": "so101",
    "dynamixel_sdk": "koch",
    "placo": "kinematics",
    "hid": "spacemouse",
    "pyspacemouse": "spacemouse",
}
SHARED_BY: dict[str, str] = {"so101": "SO-100 and SO-101", "koch": "Koch and OMX"}


def install_hint(module: str) -> str:
    """The pip command that brings ``module``."""
    extra = MODULE_EXTRAS.get(module)
    if extra is None:
        return f"pip install {module}"
    shared = f" (the same for the {SHARED_BY[extra]})" if extra in SHARED_BY else ""
    return f"pip install 'lerobot-sirius[{extra}]'{shared}"


def one_line(error: BaseException) -> str:
    """The error's message with its line breaks folded into spaces."""
    return re.sub(r"\s+", " ", str(error)).strip() or type(error).__name__


def device_label(flag: str, config: Any) -> str:
    """How the user named the device: its port where it has one (LeRobot registers one config class
    under several type names, so the type flag cannot be told back exactly), else its type."""
    port = getattr(config, "port", None)
    return f"{flag}.port={port}" if port else f"{flag}.type={config.type}"


def missing_module(error: ImportError) -> str | None:
    """The package an import error says is missing: a failed import (LeRobot 0.4.4, which re-raises
    some), or LeRobot 0.7's "'<package>' is required but not installed"."""
    missing = error if isinstance(error, ModuleNotFoundError) else error.__cause__
    if isinstance(missing, ModuleNotFoundError):
        return (missing.name or "").split(".")[0]
    required = re.match(r"'([\w.-]+)' is required but not installed", str(error))
    return required.group(1) if required else None


@contextmanager
def device_errors(device: str) -> Iterator[None]:
    """Turn a missing SDK or an unreachable device inside the block into one line naming ``device``
    (the flag the user set, e.g. ``device_label("--robot", cfg.robot)``)."""
    try:
        yield
    except ImportError as e:
        module = missing_module(e)
        if module is None:
            raise
        hint = install_hint(module)
        raise SiriusDataError(f"{device} needs the Python package '{module}': {hint}") from None
    except (ConnectionError, OSError) as e:
        raise SiriusDataError(f"{device}: {one_line(e)}") from None
