"""Low-dimensional training windows sliced from columns held in memory.

``LeRobotDataset.__getitem__`` with 10-frame ``delta_timestamps`` serves about 570 windows/s on one
core here, while a batch-64 step of a 2x400 LSTM consumes about 900 (docs/architecture.md, "Measured
speeds"), so for policies without cameras the data path would dominate training. This dataset reads
the needed columns from the parquet files once and slices windows from them, yielding the same keys,
shapes and ``*_is_pad`` masks as LeRobotDataset with ``delta_timestamps`` of ``0..T-1`` frames (steps
past the episode end repeat its last frame and are flagged as padding). Positions are absolute
``index`` values, so samplers need no index mapping.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from lerobot_sirius.data.round_dataset import load_info, read_columns
from lerobot_sirius.errors import SiriusDataError

FRAME_COLUMNS = ("index", "episode_index", "frame_index", "timestamp", "task_index")


class WindowDataset(Dataset):
    """Windows of ``seq_length`` frames of ``keys`` (e.g. observation.state, action) from memory."""

    def __init__(self, root: str | Path, keys: list[str], seq_length: int):
        root = Path(root)
        features = load_info(root)["features"]
        missing = [k for k in keys if k not in features]
        if missing:
            raise SiriusDataError(f"{root}: features {missing} are missing from the dataset")
        cols = read_columns(root, [*FRAME_COLUMNS, *keys])
        if not np.array_equal(cols["index"], np.arange(cols["index"].size)):
            raise SiriusDataError(
                f"{root}: frame 'index' is not 0..N-1; rewrite the dataset with LeRobot's tools"
            )
        self.keys = list(keys)
        self.seq_length = seq_length
        self.data = {k: torch.from_numpy(np.array(cols[k], dtype=np.float32)) for k in keys}
        self.frame = {k: torch.from_numpy(np.array(cols[k])) for k in FRAME_COLUMNS}
        episode = cols["episode_index"]
        starts = np.r_[0, np.flatnonzero(np.diff(episode)) + 1]
        ends = np.r_[starts[1:], episode.size]
        self.last = torch.from_numpy(np.repeat(ends - 1, ends - starts))
        self.steps = torch.arange(seq_length)

    def __len__(self) -> int:
        return int(self.last.numel())

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        frames = index + self.steps
        last = self.last[index]
        is_pad = frames > last
        frames = torch.minimum(frames, last)
        item = {k: self.data[k][frames] for k in self.keys}
        item.update({f"{k}_is_pad": is_pad for k in self.keys})
        item.update({k: v[index] for k, v in self.frame.items()})
        return item
