"""The one error type of lerobot-sirius (bad data, files or flags: a single line) and its checks."""

from __future__ import annotations

from collections.abc import Collection


class SiriusDataError(ValueError):
    """Bad Sirius data or configuration; the message names the file, feature or flag at fault.

    The command line prints it as one ``error:`` line without a traceback (``lerobot_sirius.cli``).
    """


def check_choice(value: str, choices: Collection[str], flag: str) -> str:
    """``value`` if it is one of ``choices`` (e.g. a StrEnum), else a one-line error naming ``flag``."""
    allowed = [str(c) for c in choices]
    if value not in allowed:
        raise SiriusDataError(f"{flag}={value!r} is not one of {allowed}")
    return value
