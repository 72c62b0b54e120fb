"""Turn SIGINT and SIGTERM into a stop request that the record loop honours between steps.

Without this, Ctrl-C raises ``KeyboardInterrupt`` wherever the process happens to be, possibly in the
middle of writing an episode's parquet or video files. With it, the loop finishes its current step,
drops the episode in progress, and closes the dataset; episodes saved before stay intact.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType, TracebackType

HANDLED_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


class InterruptGuard:
    """Context manager: while active, the handled signals only set ``signal_name``."""

    def __init__(self) -> None:
        self.signal_name: str | None = None
        self._previous: dict[signal.Signals, object] = {}

    @property
    def requested(self) -> bool:
        return self.signal_name is not None

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal_name is None:
            self.signal_name = signal.Signals(signum).name
            print(f"\n{self.signal_name}: stopping after this step; the episode in progress is discarded.")

    def __enter__(self) -> InterruptGuard:
        if threading.current_thread() is threading.main_thread():
            for sig in HANDLED_SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
