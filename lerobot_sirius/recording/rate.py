"""Control-rate keeping for the record loop: pace steps at the dataset fps and time each phase.

Pacing uses LeRobot's ``precise_sleep``. Each step is split into named phases (robot, policy,
operator, record) so that the summary, and the benchmark, can tell the recording overhead apart from
the simulator and the policy.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager

from lerobot.utils.robot_utils import precise_sleep

# Log an overrun warning for the first overrun and then every this many.
WARN_EVERY = 50


class RateKeeper:
    """Paces steps at ``fps`` (when ``realtime``), counts overruns and accumulates phase times."""

    def __init__(self, fps: int, realtime: bool):
        self.fps = fps
        self.period = 1.0 / fps
        self.realtime = realtime
        self.steps = 0
        self.overruns = 0
        self.busy_s = 0.0
        self.elapsed_s = 0.0
        self.phase_s: dict[str, float] = defaultdict(float)
        self._step_start = 0.0

    def start_step(self) -> None:
        self._step_start = time.perf_counter()

    @contextmanager
    def phase(self, name: str) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.phase_s[name] += time.perf_counter() - start

    def end_step(self) -> None:
        busy = time.perf_counter() - self._step_start
        self.steps += 1
        self.busy_s += busy
        if self.realtime and busy > self.period:
            self.overruns += 1
            if self.overruns % WARN_EVERY == 1:
                logging.warning(
                    "step took %.1f ms, over the %.1f ms budget of %d Hz (%d overruns so far)",
                    busy * 1e3, self.period * 1e3, self.fps, self.overruns,
                )  # fmt: skip
        if self.realtime:
            precise_sleep(self.period - busy)
        self.elapsed_s += time.perf_counter() - self._step_start

    def achieved_hz(self) -> float:
        return self.steps / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def summary(self) -> dict:
        """Achieved rate, overruns and mean milliseconds per step of each phase."""
        steps = max(self.steps, 1)
        return {
            "target_hz": self.fps,
            "achieved_hz": self.achieved_hz(),
            "realtime": self.realtime,
            "steps": self.steps,
            "overruns": self.overruns,
            "step_ms": {name: 1e3 * total / steps for name, total in sorted(self.phase_s.items())}
            | {"total": 1e3 * self.busy_s / steps},
        }
