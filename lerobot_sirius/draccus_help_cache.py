"""Faster draccus parsing: draccus reads every config field's help text from its class's source code,
calling ``inspect.getsource`` once per field (about 3000 times for a study config with LeRobot's policy
choices: 25 s). Caching the source per class gives the same help texts in about a second."""

from __future__ import annotations

import functools
import inspect
from typing import Any

from draccus.wrappers import docstring


class _SourceCachingInspect:
    """The ``inspect`` module as draccus's docstring reader sees it, with ``getsource`` cached."""

    def __init__(self) -> None:
        self.getsource = functools.lru_cache(maxsize=None)(inspect.getsource)

    def __getattr__(self, name: str) -> Any:
        return getattr(inspect, name)


def cache_help_sources() -> None:
    """Install the cache once per process (idempotent)."""
    if not isinstance(docstring.inspect, _SourceCachingInspect):
        docstring.inspect = _SourceCachingInspect()
