"""Where each frame goes in an intervention timeline: class colours, episode rows and class runs.

Shared by the rerun timelines and the static figure so that both draw the same picture: one row per
episode, episodes grouped by round (rounds in order, an empty gap between them), each row split into
runs of frames of one class.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.labels import DataClass

CLASS_COLORS: dict[DataClass, tuple[int, int, int]] = {
    DataClass.DEMO: (66, 133, 244),
    DataClass.ROBOT: (170, 170, 170),
    DataClass.INTV: (219, 68, 55),
    DataClass.PREINTV: (244, 180, 0),
}


@dataclass
class TimelineLayout:
    """Geometry of the timelines, in rows (one row per episode) and frames."""

    # Share of a row's height filled by its bar.
    bar_height: float = 0.8
    # Empty rows between the episodes of consecutive rounds.
    round_gap: int = 1
    # Room left of frame 0 for the round names, as a share of the longest episode.
    label_margin: float = 0.25
    # Width over height of the rerun picture. Its 2D view gives a frame and a row the same length on
    # screen, so rows are stretched to this shape; otherwise a run of many episodes is cut off.
    aspect: float = 5.0


@dataclass(frozen=True)
class ClassRuns:
    """Maximal runs of frames of one class inside one episode, in dataset order."""

    episode_index: np.ndarray
    round: np.ndarray
    start: np.ndarray
    length: np.ndarray
    data_class: np.ndarray

    def __len__(self) -> int:
        return int(self.start.size)


def class_runs(labels: FrameLabels) -> ClassRuns:
    """Split every episode of ``labels`` (episode-contiguous, sorted by index) into runs of one class."""
    n = len(labels)
    if n == 0:
        empty = np.zeros(0, dtype=np.int64)
        return ClassRuns(empty, empty, empty, empty, empty)
    change = np.r_[True, (np.diff(labels.data_class) != 0) | (np.diff(labels.episode_index) != 0)]
    starts = np.flatnonzero(change)
    return ClassRuns(
        episode_index=labels.episode_index[starts],
        round=labels.round[starts],
        start=labels.frame_index[starts],
        length=np.diff(np.r_[starts, n]),
        data_class=labels.data_class[starts],
    )


def episode_rows(episodes: EpisodeTable, layout: TimelineLayout) -> dict[int, int]:
    """Row of each episode index: by round, then by episode index, with ``round_gap`` rows between rounds."""
    order = np.lexsort((episodes.episode_index, episodes.round))
    rows: dict[int, int] = {}
    row, previous_round = 0, None
    for i in order:
        if previous_round is not None and episodes.round[i] != previous_round:
            row += layout.round_gap
        rows[int(episodes.episode_index[i])] = row
        previous_round = episodes.round[i]
        row += 1
    return rows


def row_scale(episodes: EpisodeTable, layout: TimelineLayout) -> float:
    """Height of one row in frame units, so that every row fills the height of ``timeline_extent``."""
    _, (bottom, top) = timeline_extent(episodes, layout)
    return (top - bottom) / (max(episode_rows(episodes, layout).values(), default=0) + 1)


def timeline_extent(
    episodes: EpisodeTable, layout: TimelineLayout
) -> tuple[tuple[float, float], tuple[float, float]]:
    """The x and y ranges (frame units) that hold every row of the rerun timelines and the round names."""
    frames = float(episodes.length.max()) if len(episodes) else 1.0
    width = frames * (1.0 + layout.label_margin)
    return (-layout.label_margin * frames, frames), (0.0, width / layout.aspect)
