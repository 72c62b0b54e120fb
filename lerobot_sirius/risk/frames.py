"""The frames a risk predictor learns from: observations and labels of several round datasets.

Only parquet columns are read (the project's ``read_columns``/``read_labels``), never videos, so the
rounds of a whole run load in well under a second. Episodes of different datasets get distinct
``episode_index`` values, so that splits and targets never join two of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.round_dataset import load_info, read_columns, read_labels
from lerobot_sirius.errors import SiriusDataError

OBSERVATION_PREFIX = "observation."
LOW_DIM_DTYPES = ("float32", "float64")


@dataclass(frozen=True)
class RiskFrames:
    """Observation vectors (frames x features) and the labels of the same frames."""

    inputs: np.ndarray
    labels: FrameLabels
    features: list[str]
    dims: list[int]


def low_dim_observations(features: dict[str, dict]) -> list[str]:
    """The dataset's 1-D float observation features (``observation.state``, ...), cameras left out."""
    return [
        name
        for name, ft in features.items()
        if name.startswith(OBSERVATION_PREFIX) and ft["dtype"] in LOW_DIM_DTYPES and len(ft["shape"]) == 1
    ]


def check_inputs(features: dict[str, dict], wanted: Sequence[str], root: Path) -> list[int]:
    """Width of each wanted feature; a one-line error for one that is missing or not a low-dim vector."""
    dims = []
    for name in wanted:
        ft = features.get(name)
        if ft is None or ft["dtype"] not in LOW_DIM_DTYPES or len(ft["shape"]) != 1:
            raise SiriusDataError(
                f"--risk.inputs: {root} has no low-dim feature {name!r}; "
                f"it has {low_dim_observations(features)}"
            )
        dims.append(int(ft["shape"][0]))
    return dims


def load_frames(roots: Sequence[Path], inputs: Sequence[str] | None = None) -> RiskFrames:
    """Every frame of ``roots`` with its ``inputs`` (default: the first dataset's low-dim observations)."""
    if not roots:
        raise SiriusDataError("give --dataset.roots=[DIR,...] (round datasets to learn from)")
    chunks, labels, dims = [], [], None
    offset = 0
    wanted = list(inputs) if inputs else None
    for root in map(Path, roots):
        features = load_info(root)["features"]
        wanted = wanted or low_dim_observations(features)
        if not wanted:
            raise SiriusDataError(f"{root}: no low-dim observation features to predict from")
        dims = check_inputs(features, wanted, root)
        cols = read_columns(root, wanted)
        chunks.append(np.concatenate([np.asarray(cols[k], dtype=np.float32) for k in wanted], axis=1))
        frame_labels = read_labels(root)
        labels.append(replace(frame_labels, episode_index=frame_labels.episode_index + offset))
        offset += int(frame_labels.episode_index.max()) + 1
    return RiskFrames(np.concatenate(chunks), concat_labels(labels), wanted, dims)


def concat_labels(parts: Sequence[FrameLabels]) -> FrameLabels:
    """One ``FrameLabels`` of several, in order (optional columns kept only where all have them)."""

    def optional(name: str) -> np.ndarray | None:
        values = [getattr(p, name) for p in parts]
        return None if any(v is None for v in values) else np.concatenate(values)

    return FrameLabels(
        index=np.arange(sum(len(p) for p in parts)),
        episode_index=np.concatenate([p.episode_index for p in parts]),
        frame_index=np.concatenate([p.frame_index for p in parts]),
        data_class=np.concatenate([p.data_class for p in parts]),
        round=np.concatenate([p.round for p in parts]),
        success=optional("success"),
        handover=optional("handover"),
    )
