"""The study's statistics (docs/study.md, "Statistics"): t intervals over seeds, paired per-state
differences, and the smallest difference a design can detect.

A success rate lies in [0, 1], a difference of two in [-1, 1], a count or length is >= 0; an
interval is clipped to that range (a t interval on three seeds can otherwise reach below 0).
"""

from __future__ import annotations

import math
from collections.abc import Hashable
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

RATE = (0.0, 1.0)
DIFFERENCE = (-1.0, 1.0)
NON_NEGATIVE = (0.0, math.inf)
LEVEL = 0.95


@dataclass(frozen=True)
class Estimate:
    """A mean with its 95 % interval (None where it cannot be computed: fewer than two values)."""

    mean: float | None
    low: float | None
    high: float | None
    n: int

    def as_dict(self) -> dict:
        return asdict(self)

    def text(self, digits: int = 2) -> str:
        if self.mean is None:
            return "-"
        if self.low is None:
            return f"{self.mean:.{digits}f}"
        return f"{self.mean:.{digits}f} [{self.low:.{digits}f}, {self.high:.{digits}f}]"


def t_interval(values: list[float], bounds: tuple[float, float] = RATE) -> Estimate:
    """Mean and 95 % t interval of ``values`` (e.g. one success rate per seed), clipped to ``bounds``."""
    x = np.asarray([v for v in values if v is not None], dtype=np.float64)
    if x.size == 0:
        return Estimate(None, None, None, 0)
    mean = float(x.mean())
    if x.size < 2:
        return Estimate(mean, None, None, 1)
    half = float(stats.t.ppf(0.5 + LEVEL / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return Estimate(mean, max(bounds[0], mean - half), min(bounds[1], mean + half), int(x.size))


def mean_per_state(outcomes: list[dict[Hashable, bool]]) -> dict[Hashable, float]:
    """Each state's mean outcome over several evaluations on the same states (those all of them have)."""
    states = sorted(set.intersection(*(set(o) for o in outcomes)))
    return {s: sum(float(o[s]) for o in outcomes) / len(outcomes) for s in states}


def paired_difference(a: dict[Hashable, bool], b: dict[Hashable, bool]) -> Estimate:
    """Mean per-state difference a - b over the states (trial seeds, or (seed, trial seed)) both have."""
    states = sorted(set(a) & set(b))
    return t_interval([float(a[s]) - float(b[s]) for s in states], DIFFERENCE)


def detectable_pooled(success: float, trials: int, power: float) -> float:
    """Smallest true difference a two-sided 95 % test on ``trials`` paired states finds with ``power``,
    taking the two outcomes of a state as independent (pairing can only lower the variance)."""
    sd = math.sqrt(2 * success * (1 - success))
    return (stats.norm.ppf(0.5 + LEVEL / 2) + stats.norm.ppf(power)) * sd / math.sqrt(trials)


def detectable_over_seeds(seed_sd: float, seeds: int, power: float) -> float | None:
    """The same over per-seed differences (t test, ``seeds - 1`` degrees of freedom); None below 2 seeds."""
    if seeds < 2:
        return None
    df = seeds - 1
    quantiles = stats.t.ppf(0.5 + LEVEL / 2, df) + stats.t.ppf(power, df)
    return float(quantiles * math.sqrt(2) * seed_sd / math.sqrt(seeds))
