"""What the risk predictor sees at a frame beyond the frame itself: the frames before it and the time
elapsed in the attempt (``--risk.history=K``, ``--risk.elapsed``; docs/risk.md, "What is predicted,
and from what").

A frame's input row is its own observation vector, then those of the K - 1 frames before it, newest
first (at an attempt's start the first frame stands in for the frames it has not seen), then, with
``elapsed``, its frame index in the attempt. Training builds the rows of whole datasets at once
(``context_rows``); a deployment builds them frame by frame (``FrameContext``), and the two agree.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from lerobot_sirius.errors import SiriusDataError


def context_rows(
    inputs: np.ndarray, episode_index: np.ndarray, frame_index: np.ndarray, history: int, elapsed: bool
) -> np.ndarray:
    """The input rows of frames given in episode order (each episode's frames contiguous, from 0)."""
    if history == 1 and not elapsed:
        return inputs
    same = episode_index[1:] == episode_index[:-1]
    if (frame_index[1:][same] != frame_index[:-1][same] + 1).any() or (frame_index[1:][~same] != 0).any():
        raise SiriusDataError("--risk.history: the frames of each episode must be contiguous and start at 0")
    position = np.arange(len(inputs))
    start = position - frame_index
    lags = [inputs[np.maximum(position - lag, start)] for lag in range(history)]
    clock = [frame_index[:, None].astype(np.float32)] if elapsed else []
    return np.concatenate([*lags, *clock], axis=1)


class FrameContext:
    """The input rows of one attempt, one frame at a time; ``reset`` at each attempt's start."""

    def __init__(self, history: int, elapsed: bool):
        self.elapsed = elapsed
        self.frames: deque[np.ndarray] = deque(maxlen=history)

    def reset(self) -> None:
        self.frames.clear()

    def row(self, vector: np.ndarray, frame: int) -> np.ndarray:
        """The row of this frame (``vector`` its observation, ``frame`` its index in the attempt)."""
        if not self.frames:
            self.frames.extend([vector] * self.frames.maxlen)
        else:
            self.frames.append(vector)
        newest_first = list(reversed(self.frames))
        clock = [np.array([frame], dtype=np.float32)] if self.elapsed else []
        return np.concatenate([*newest_first, *clock])
