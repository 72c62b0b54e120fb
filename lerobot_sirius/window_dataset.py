"""Low-dimensional training windows sliced from columns held in memory.

``LeRobotDataset.__getitem__`` with 10-frame ``delta_timestamps`` serves about 570 windows/s on one
core here, while a batch-64 step of a 2x400 LSTM consumes about 900 (design.md section 8), so for
policies without cameras the data path would dominate training. This dataset reads the needed
columns from the parquet files once and slices windows from them, yielding the same keys, shapes and
``*_is_pad`` masks as LeRobotDataset with ``delta_timestamps`` of ``0..T-1`` frames (steps past the
episode end repeat its last frame and are flagged as padding). Positions are absolute ``index``
values, so samplers need no index mapping.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch
from torch.utils.data import Dataset

from lerobot_sirius.dataset import load_info
from lerobot_sirius.labels import SiriusDataError

FRAME_COLUMNS = ("index", "episode_index", "frame_index", "timestamp", "task_index")


def read_columns(root: Path, columns: list[str]) -> dict[str, np.ndarray]:
    """The given columns of every frame of the dataset at ``root``, sorted by ``index``."""
    paths = sorted((root / "data").glob("*/*.parquet"))
    if not paths:
        raise SiriusDataError(f"{root}: dataset has no data files (was it finalized?)")
    table = pq.ParquetDataset(paths).read(columns=columns)
    out = {}
    for name in columns:
        column = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(column.type) or pa.types.is_list(column.type):
            out[name] = column.flatten().to_numpy().reshape(len(column), -1)
        else:
            out[name] = column.to_numpy()
    order = np.argsort(out["index"], kind="stable")
    return {name: values[order] for name, values in out.items()}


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
        self.data = {k: torch.from_numpy(np.ascontiguousarray(cols[k], dtype=np.float32)) for k in keys}
        self.frame = {k: torch.from_numpy(cols[k]) for k in FRAME_COLUMNS}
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
