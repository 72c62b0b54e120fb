"""Fixed-size episode memory: which episodes stay at a capacity (docs/architecture.md, "Memory").

Capacity counts episodes. Warm-start demonstrations are protected by default (kept, but counted).
Strategies are named for what they evict first:

- ``lfi``: least frequently intervened first. This follows the paper, which keeps the
  most-intervened trajectories; the released reference code sorts the other way round.
- ``mfi``: most frequently intervened first.
- ``fifo``: oldest first (lowest round, then lowest episode index); ``filo``: newest first.
- ``uniform``: uniformly at random; ``none``: nothing (keep everything, the paper's "Base").

The intervention score is the share of INTV frames (``ratio``) or the number of intervention segments
(``count``). Ties break by a seeded shuffle, so a plan is reproducible from ``seed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

from lerobot_sirius.data.frames import EpisodeTable
from lerobot_sirius.errors import SiriusDataError, check_choice


class Strategy(StrEnum):
    LFI = "lfi"
    MFI = "mfi"
    FIFO = "fifo"
    FILO = "filo"
    UNIFORM = "uniform"
    NONE = "none"


class Score(StrEnum):
    RATIO = "ratio"
    COUNT = "count"


@dataclass
class MemoryConfig:
    """``--memory.*`` flags."""

    # Maximum number of episodes kept; None keeps everything.
    capacity: int | None = None
    strategy: str = Strategy.LFI.value
    # Warm-start demonstrations are never evicted (they still count towards the capacity).
    keep_demos: bool = True
    score: str = Score.RATIO.value
    seed: int = 0

    def __post_init__(self) -> None:
        check_choice(self.strategy, list(Strategy), "--memory.strategy")
        check_choice(self.score, list(Score), "--memory.score")
        if self.capacity is not None and self.capacity < 1:
            raise SiriusDataError(f"--memory.capacity={self.capacity} must be at least 1 episode")


@dataclass
class MemoryPlan:
    """Outcome of applying a :class:`MemoryConfig` to an episode table."""

    strategy: str
    capacity: int | None
    kept: list[int]
    evicted: list[int]
    scores: dict[int, float] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "strategy": self.strategy,
            "capacity": self.capacity,
            "kept": self.kept,
            "evicted": self.evicted,
        }


def intervention_scores(episodes: EpisodeTable, score: str) -> np.ndarray:
    """Per-episode intervention score: INTV share of frames, or number of intervention segments."""
    if Score(score) is Score.RATIO:
        return episodes.intv_frames / np.maximum(episodes.length, 1)
    return episodes.intv_segments.astype(np.float64)


def eviction_order(episodes: EpisodeTable, candidates: np.ndarray, cfg: MemoryConfig) -> np.ndarray:
    """Rows of ``episodes`` among ``candidates`` (row positions) in the order they are evicted."""
    rng = np.random.default_rng(cfg.seed)
    shuffled = rng.permutation(candidates)
    strategy = Strategy(cfg.strategy)
    if strategy is Strategy.UNIFORM:
        return shuffled
    if strategy in (Strategy.FIFO, Strategy.FILO):
        keys = (episodes.episode_index[shuffled], episodes.round[shuffled])
        order = np.lexsort(keys)
        return shuffled[order if strategy is Strategy.FIFO else order[::-1]]
    score = intervention_scores(episodes, cfg.score)[shuffled]
    key = score if strategy is Strategy.LFI else -score
    return shuffled[np.argsort(key, kind="stable")]


def plan_memory(episodes: EpisodeTable, cfg: MemoryConfig) -> MemoryPlan:
    """Decide which episodes stay in memory; raises if the protected demos alone exceed the capacity."""
    scores = intervention_scores(episodes, cfg.score)
    all_rows = np.arange(len(episodes))
    over = 0 if cfg.capacity is None else len(episodes) - cfg.capacity
    evict_rows = np.array([], dtype=np.int64)
    if Strategy(cfg.strategy) is not Strategy.NONE and over > 0:
        protected = episodes.is_demo if cfg.keep_demos else np.zeros(len(episodes), dtype=bool)
        if protected.sum() > cfg.capacity:
            raise SiriusDataError(
                f"--memory.capacity={cfg.capacity} is below the {int(protected.sum())} protected demo "
                "episodes; raise the capacity or pass --memory.keep_demos=false"
            )
        evict_rows = eviction_order(episodes, all_rows[~protected], cfg)[:over]
    keep_mask = np.ones(len(episodes), dtype=bool)
    keep_mask[evict_rows] = False
    index = episodes.episode_index
    return MemoryPlan(
        strategy=cfg.strategy,
        capacity=cfg.capacity,
        kept=sorted(int(i) for i in index[keep_mask]),
        evicted=sorted(int(i) for i in index[evict_rows]),
        scores={int(i): float(s) for i, s in zip(index, scores, strict=True)},
    )
