"""Which frames say "an intervention starts within the next H frames", and which say it does not.

A frame is positive when it is the first INTV frame of an intervention or a robot frame (ROBOT or
PREINTV) at most ``horizon`` frames before one; negative when it is a robot frame with no intervention
start within ``horizon`` frames ahead. The other INTV frames (the person is already driving) are left
out, and so are DEMO frames unless ``demos_negative`` (a demonstration never needs help). A failure
nobody stepped into (an episode without success and without INTV, such as an attempt dropped as failed
while no operator watched) needed help all the same: with ``unseen_failures``, its last ``horizon``
robot frames are positive. The targets come from the ROBOT/INTV structure itself, not from the stored
PREINTV labels, so any horizon works whatever PREINTV window the dataset was recorded with.
"""

from __future__ import annotations

import numpy as np

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import DataClass

ROBOT_CLASSES = (DataClass.ROBOT, DataClass.PREINTV)


def frames_to_next_start(classes: np.ndarray) -> np.ndarray:
    """Per frame of one episode: frames until the next intervention start at or after it (-1: none)."""
    is_intv = np.asarray(classes) == DataClass.INTV
    starts = np.flatnonzero(is_intv & ~np.r_[False, is_intv[:-1]])
    out = np.full(is_intv.size, -1, dtype=np.int64)
    if starts.size == 0:
        return out
    frames = np.arange(is_intv.size)
    nxt = np.searchsorted(starts, frames)
    has = nxt < starts.size
    out[has] = starts[nxt[has]] - frames[has]
    return out


def unseen_failure_ends(labels: FrameLabels, horizon: int) -> np.ndarray:
    """The last ``horizon`` frames of each episode that has no success frame and no INTV frame."""
    out = np.zeros(len(labels), dtype=bool)
    if labels.success is None:
        return out
    bounds = np.flatnonzero(np.diff(labels.episode_index)) + 1
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, len(labels)], strict=True):
        if not labels.success[lo:hi].any() and not (labels.data_class[lo:hi] == DataClass.INTV).any():
            out[max(lo, hi - horizon) : hi] = True
    return out


def risk_targets(
    labels: FrameLabels, horizon: int, demos_negative: bool = False, unseen_failures: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """``(used, positive)`` masks over the frames of ``labels`` at ``horizon`` frames."""
    classes = labels.data_class
    distance = np.empty(classes.size, dtype=np.int64)
    bounds = np.flatnonzero(np.diff(labels.episode_index)) + 1
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, classes.size], strict=True):
        distance[lo:hi] = frames_to_next_start(classes[lo:hi])
    robot = np.isin(classes, ROBOT_CLASSES)
    start = (classes == DataClass.INTV) & (distance == 0)
    soon = (distance >= 0) & (distance <= horizon)
    if unseen_failures:
        soon |= unseen_failure_ends(labels, horizon)
    positive = start | (robot & soon)
    negative = (robot & ~soon) | (demos_negative & (classes == DataClass.DEMO))
    used = (positive | negative) & labels.trainable()
    return used, positive & used
