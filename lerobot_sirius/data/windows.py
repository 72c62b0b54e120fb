"""Low-dimensional training windows sliced from columns held in memory.

``LeRobotDataset.__getitem__`` with 10-frame ``delta_timestamps`` serves about 570 windows/s on one
core here, while a batch-64 step of a 2x400 LSTM consumes about 900 (docs/architecture.md, "Measured
speeds"), so for policies without cameras the data path would dominate training. This dataset reads
the needed columns from the parquet files once and slices windows from them, yielding the same keys,
shapes and ``*_is_pad`` masks as LeRobotDataset with ``delta_timestamps``: each key has the frame
offsets a policy asks for (its ``observation_delta_indices`` / ``action_delta_indices``, e.g. ``0..9``
for ``bc_rnn``, ``0..99`` of the action for ACT, ``-1..14`` for Diffusion), and a key without offsets
is the current frame alone, without a time axis. Offsets outside the episode repeat its first or last
frame and are flagged as padding. Positions are absolute ``index`` values, so samplers need no index
mapping.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset

from lerobot_sirius.data.round_dataset import load_info, read_columns
from lerobot_sirius.errors import SiriusDataError

FRAME_COLUMNS = ("index", "episode_index", "frame_index", "timestamp", "task_index")


class WindowDataset(Dataset):
    """Windows of frames of each key (``deltas``: key -> frame offsets, or None for the current frame)."""

    def __init__(self, root: str | Path, deltas: dict[str, Sequence[int] | None]):
        root = Path(root)
        features = load_info(root)["features"]
        missing = [k for k in deltas if k not in features]
        if missing:
            raise SiriusDataError(f"{root}: features {missing} are missing from the dataset")
        cols = read_columns(root, [*FRAME_COLUMNS, *deltas])
        if not np.array_equal(cols["index"], np.arange(cols["index"].size)):
            raise SiriusDataError(
                f"{root}: frame 'index' is not 0..N-1; rewrite the dataset with LeRobot's tools"
            )
        self.offsets = {k: None if d is None else torch.as_tensor(list(d)) for k, d in deltas.items()}
        self.data = {k: torch.from_numpy(np.array(cols[k], dtype=np.float32)) for k in deltas}
        self.frame = {k: torch.from_numpy(np.array(cols[k])) for k in FRAME_COLUMNS}
        episode = cols["episode_index"]
        starts = np.r_[0, np.flatnonzero(np.diff(episode)) + 1]
        ends = np.r_[starts[1:], episode.size]
        self.first = torch.from_numpy(np.repeat(starts, ends - starts))
        self.last = torch.from_numpy(np.repeat(ends - 1, ends - starts))

    def __len__(self) -> int:
        return int(self.last.numel())

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        first, last = self.first[index], self.last[index]
        item = {}
        for key, offsets in self.offsets.items():
            if offsets is None:
                item[key] = self.data[key][index]
                continue
            frames = index + offsets
            item[key] = self.data[key][frames.clamp(first, last)]
            item[f"{key}_is_pad"] = (frames < first) | (frames > last)
        item.update({k: v[index] for k, v in self.frame.items()})
        return item
