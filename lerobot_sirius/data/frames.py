"""Frame labels of a whole dataset and the per-episode summary derived from them.

These are plain numpy columns (no frames, no videos), so that weights, memory plans, sampler tables
and workload metrics over millions of frames cost milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from lerobot_sirius.data.labels import DataClass, relabel_episodes


@dataclass(frozen=True)
class FrameLabels:
    """Per-frame columns, sorted by ``index`` (absolute frame index in the dataset).

    ``handover`` marks the frames of a leader-arm handover ramp (None where the dataset has no such
    column): commands that neither the policy nor the person chose, which training gives weight 0.
    """

    index: np.ndarray
    episode_index: np.ndarray
    frame_index: np.ndarray
    data_class: np.ndarray
    round: np.ndarray
    success: np.ndarray | None = None
    handover: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.index.size)

    def with_preintv(self, window: int) -> FrameLabels:
        """A copy with PREINTV re-derived from the ROBOT/INTV labels with another window length."""
        return replace(self, data_class=relabel_episodes(self.data_class, self.episode_index, window))

    def as_robot(self, classes: list[DataClass]) -> FrameLabels:
        """A copy in which the frames of ``classes`` are labelled ROBOT."""
        merged = np.where(np.isin(self.data_class, classes), DataClass.ROBOT, self.data_class)
        return replace(self, data_class=merged.astype(self.data_class.dtype))

    def select(self, mask: np.ndarray) -> FrameLabels:
        """Rows where ``mask`` is true."""
        return FrameLabels(
            index=self.index[mask],
            episode_index=self.episode_index[mask],
            frame_index=self.frame_index[mask],
            data_class=self.data_class[mask],
            round=self.round[mask],
            success=None if self.success is None else self.success[mask],
            handover=None if self.handover is None else self.handover[mask],
        )

    def trainable(self) -> np.ndarray:
        """Frames training may learn from: all but handover-ramp frames."""
        return np.ones(len(self), dtype=bool) if self.handover is None else ~self.handover

    def trained_classes(self) -> np.ndarray:
        """The class of every frame training learns from: what P(c) counts (sampler, stats, reports)."""
        return self.data_class[self.trainable()]

    def in_episodes(self, episodes: np.ndarray | list[int]) -> FrameLabels:
        """Only the frames of the given episode indices."""
        return self.select(np.isin(self.episode_index, np.asarray(episodes)))


def concat_labels(parts: list[FrameLabels]) -> FrameLabels:
    """The frames of several datasets as one, in order, their episodes and frames renumbered after the
    ones before (each dataset numbers its own from 0). Optional columns are kept only where every part
    has them."""

    def joined(name: str, shift: list[int] | None = None) -> np.ndarray | None:
        columns = [getattr(p, name) for p in parts]
        if any(c is None for c in columns):
            return None
        if shift is not None:
            columns = [c + k for c, k in zip(columns, shift, strict=True)]
        return np.concatenate(columns)

    episodes = np.cumsum([0] + [int(p.episode_index.max()) + 1 if len(p) else 0 for p in parts[:-1]])
    frames = np.cumsum([0] + [int(p.index.max()) + 1 if len(p) else 0 for p in parts[:-1]])
    return FrameLabels(
        index=joined("index", frames.tolist()),
        episode_index=joined("episode_index", episodes.tolist()),
        frame_index=joined("frame_index"),
        data_class=joined("data_class"),
        round=joined("round"),
        success=joined("success"),
        handover=joined("handover"),
    )


@dataclass(frozen=True)
class EpisodeTable:
    """One row per episode, in order of first appearance in the frame labels."""

    episode_index: np.ndarray
    start: np.ndarray
    length: np.ndarray
    round: np.ndarray
    intv_frames: np.ndarray
    intv_segments: np.ndarray
    is_demo: np.ndarray
    success: np.ndarray | None

    def __len__(self) -> int:
        return int(self.episode_index.size)

    @classmethod
    def from_labels(cls, labels: FrameLabels) -> EpisodeTable:
        ep = labels.episode_index
        if ep.size == 0:
            empty = np.zeros(0, dtype=np.int64)
            return cls(empty, empty, empty, empty, empty, empty, np.zeros(0, dtype=bool), None)
        starts = np.r_[0, np.flatnonzero(np.diff(ep)) + 1]
        lengths = np.diff(np.r_[starts, ep.size])
        is_intv = labels.data_class == DataClass.INTV
        seg_start = is_intv & ~np.r_[False, is_intv[:-1]]
        seg_start[starts] = is_intv[starts]
        not_demo = (labels.data_class != DataClass.DEMO).astype(np.int64)
        success = None
        if labels.success is not None:
            success = np.maximum.reduceat(labels.success.astype(np.int64), starts).astype(bool)
        return cls(
            episode_index=ep[starts].astype(np.int64),
            start=starts.astype(np.int64),
            length=lengths.astype(np.int64),
            round=labels.round[starts].astype(np.int64),
            intv_frames=np.add.reduceat(is_intv.astype(np.int64), starts),
            intv_segments=np.add.reduceat(seg_start.astype(np.int64), starts),
            is_demo=np.add.reduceat(not_demo, starts) == 0,
            success=success,
        )
