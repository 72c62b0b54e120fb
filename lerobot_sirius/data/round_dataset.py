"""Sirius round datasets on top of LeRobotDataset v3: the ``class`` and ``round`` features.

Writing goes through LeRobotDataset itself (``create``, ``add_frame``, ``save_episode``); the only
addition is that PREINTV is derived from the episode's ROBOT/INTV labels just before the episode is
saved. Reading the labels of a whole dataset goes straight to the parquet files and reads only the
label columns, so it never decodes frames or videos.
"""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.compat import episode_buffer
from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.keys import (
    CLASS_FEATURE,
    HANDOVER_FEATURE,
    HELP_REQUEST_FEATURE,
    ROUND_FEATURE,
    SUCCESS_FEATURE,
)
from lerobot_sirius.data.labels import DataClass, relabel_preintv, validate_codes
from lerobot_sirius.data.video import keep_scheduling
from lerobot_sirius.errors import SiriusDataError

LABEL_FEATURES: dict[str, dict] = {
    CLASS_FEATURE: {"dtype": "int64", "shape": (1,), "names": None},
    ROUND_FEATURE: {"dtype": "int64", "shape": (1,), "names": None},
}
# Stored by every session of a run with help requests, false where no predictor asked (risk/help.py).
HELP_FEATURES: dict[str, dict] = {HELP_REQUEST_FEATURE: {"dtype": "bool", "shape": (1,), "names": None}}
DEFAULT_PREINTV_FRAMES = 15
# An atomic copy of meta/info.json as of the last sealed episode (written by the recording writer).
SEALED_INFO = "info.sealed.json"


def sirius_features(features: dict[str, dict]) -> dict[str, dict]:
    """The given observation/action features plus ``class`` and ``round``."""
    clash = set(features) & set(LABEL_FEATURES)
    if clash:
        raise SiriusDataError(f"features {sorted(clash)} are reserved for Sirius labels")
    return {**features, **LABEL_FEATURES}


def create_round_dataset(
    repo_id: str,
    root: str | Path,
    fps: int,
    features: dict[str, dict],
    *,
    robot_type: str | None = None,
    use_videos: bool = True,
    image_writer_threads: int = 0,
) -> LeRobotDataset:
    """Create an empty LeRobotDataset with the Sirius label features; refuses an existing ``root``."""
    root = Path(root)
    if root.exists():
        raise SiriusDataError(f"{root}: a dataset already exists there; pass --resume to append to it")
    return LeRobotDataset.create(
        repo_id=repo_id,
        fps=fps,
        features=sirius_features(features),
        root=root,
        robot_type=robot_type,
        use_videos=use_videos,
        image_writer_threads=image_writer_threads,
    )


def label_frame(frame: dict, data_class: DataClass | int, round_index: int) -> dict:
    """``frame`` with its ``class`` and ``round`` entries set, ready for ``LeRobotDataset.add_frame``."""
    frame[CLASS_FEATURE] = np.array([int(data_class)], dtype=np.int64)
    frame[ROUND_FEATURE] = np.array([int(round_index)], dtype=np.int64)
    return frame


def save_episode(
    dataset: LeRobotDataset, preintv_frames: int = DEFAULT_PREINTV_FRAMES, parallel_encoding: bool = True
) -> None:
    """Relabel PREINTV in the buffered episode, then save it with LeRobot.

    The PREINTV rule is in docs/architecture.md, "Data schema and classes".

    ``parallel_encoding`` is LeRobot's: encode each camera's video in its own worker process.
    """
    buffer = episode_buffer(dataset)
    if buffer is None or buffer["size"] == 0:
        raise SiriusDataError(f"{dataset.root}: no frames buffered, nothing to save")
    classes = np.array([int(np.asarray(c).reshape(-1)[0]) for c in buffer[CLASS_FEATURE]], dtype=np.int64)
    relabelled = relabel_preintv(classes, preintv_frames)
    buffer[CLASS_FEATURE] = [np.array([c], dtype=np.int64) for c in relabelled]
    with keep_scheduling():
        dataset.save_episode(parallel_encoding=parallel_encoding)


def load_info(root: str | Path) -> dict:
    """``meta/info.json`` of a dataset root, with a clear error when ``root`` is not a dataset.

    LeRobot rewrites ``info.json`` in place at every saved episode, so a kill at that moment leaves it
    empty; the recording writer keeps an atomic copy of it as of the last saved episode
    (``SEALED_INFO``), which is put back here when the file itself cannot be read.
    """
    path = Path(root) / "meta" / "info.json"
    sealed = path.with_name(SEALED_INFO)
    if not path.is_file() and not sealed.is_file():
        raise SiriusDataError(f"{root}: not a LeRobot dataset (no meta/info.json)")
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        if sealed.is_file():
            logging.warning(
                "%s: unreadable (a kill cut its rewrite short); restored from %s", path, sealed.name
            )
            shutil.copyfile(sealed, path)
            return json.loads(path.read_text())
        reason = err.msg if isinstance(err, json.JSONDecodeError) else str(err)
        raise SiriusDataError(
            f"{path}: damaged ({reason}); restore it from a copy, or delete {root} to record it again"
        ) from err


def check_label_features(info: dict, source: str | Path) -> None:
    """Raise a one-line error when ``class`` (or ``round``) is missing or has the wrong dtype/shape."""
    features = info.get("features", {})
    for name, spec in LABEL_FEATURES.items():
        if name not in features:
            if name == ROUND_FEATURE:
                continue
            raise SiriusDataError(f"{source}: feature '{name}' is missing; Sirius datasets label every frame")
        got = features[name]
        if got.get("dtype") != spec["dtype"] or tuple(got.get("shape", ())) != spec["shape"]:
            raise SiriusDataError(
                f"{source}: feature '{name}' must be {spec['dtype']} with shape {spec['shape']}, "
                f"got {got.get('dtype')} with shape {tuple(got.get('shape', ()))}"
            )


def _column_values(column: pa.ChunkedArray) -> np.ndarray | list:
    """A scalar column as 1-D, a list column as 2-D (frames x width), an image column as PNG bytes."""
    array = column.combine_chunks()
    if pa.types.is_struct(array.type):
        return array.field("bytes").to_pylist()
    if pa.types.is_fixed_size_list(array.type) or pa.types.is_list(array.type):
        return array.flatten().to_numpy(zero_copy_only=False).reshape(len(array), -1)
    return array.to_numpy(zero_copy_only=False)


def read_columns(
    root: str | Path, columns: list[str], episodes: list[int] | None = None
) -> dict[str, np.ndarray | list]:
    """The given columns of every frame (or of ``episodes``' frames), sorted by ``index``.

    The one reader of a dataset's parquet files: it reads only the named columns, never frames or
    videos, so labels and low-dim windows of millions of frames load in a fraction of a second.
    """
    root = Path(root)
    paths = sorted((root / "data").glob("*/*.parquet"))
    if not paths:
        raise SiriusDataError(f"{root}: dataset has no data files (was it finalized?)")
    wanted = list(dict.fromkeys(["index", *columns]))
    filters = None if episodes is None else [("episode_index", "in", list(episodes))]
    try:
        table = pq.ParquetDataset(paths, filters=filters).read(columns=wanted).sort_by("index")
    except (pa.ArrowInvalid, OSError) as err:
        raise SiriusDataError(
            f"{root}: a parquet file under data/ is damaged ({err}); restore it, or delete {root} to "
            "record it again"
        ) from err
    return {name: _column_values(table.column(name)) for name in wanted}


def check_episode_files(root: str | Path) -> None:
    """Every data and video file that the episode metadata names exists; else a one-line error.

    LeRobot would otherwise try to download a missing file from the hub and fail far from the cause.
    """
    root = Path(root)
    info = load_info(root)
    paths = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not paths:
        raise SiriusDataError(f"{root}: no episode metadata under meta/episodes (was it finalized?)")
    video_keys = [k for k, ft in info["features"].items() if ft["dtype"] == "video"]
    prefixes = [("data", None)] + [(f"videos/{key}", key) for key in video_keys]
    columns = [f"{p}/{part}_index" for p, _ in prefixes for part in ("chunk", "file")]
    table = pq.ParquetDataset(paths).read(columns=columns)
    for prefix, key in prefixes:
        template = info["data_path"] if key is None else info["video_path"]
        chunks, files = (table.column(f"{prefix}/{p}_index").to_pylist() for p in ("chunk", "file"))
        for chunk, file in sorted(set(zip(chunks, files, strict=True))):
            path = root / template.format(chunk_index=chunk, file_index=file, video_key=key)
            if not path.is_file():
                raise SiriusDataError(
                    f"{path}: missing, but the episode metadata of {root} needs it; restore it, or "
                    f"delete {root} to record it again"
                )


def read_labels(root: str | Path) -> FrameLabels:
    """Label columns of every frame of the dataset at ``root``, read from its parquet files only."""
    root = Path(root)
    info = load_info(root)
    check_label_features(info, root)
    wanted = ["index", "episode_index", "frame_index", CLASS_FEATURE]
    optional = [c for c in (ROUND_FEATURE, SUCCESS_FEATURE, HANDOVER_FEATURE) if c in info["features"]]
    cols = read_columns(root, wanted + optional)
    cols = {name: np.asarray(values).reshape(len(values), -1)[:, 0] for name, values in cols.items()}
    n = cols["index"].size
    return FrameLabels(
        index=cols["index"].astype(np.int64),
        episode_index=cols["episode_index"].astype(np.int64),
        frame_index=cols["frame_index"].astype(np.int64),
        data_class=validate_codes(cols[CLASS_FEATURE], str(root)),
        round=cols[ROUND_FEATURE].astype(np.int64) if ROUND_FEATURE in cols else np.zeros(n, dtype=np.int64),
        success=cols[SUCCESS_FEATURE].astype(bool) if SUCCESS_FEATURE in cols else None,
        handover=cols[HANDOVER_FEATURE].astype(bool) if HANDOVER_FEATURE in cols else None,
    )


def read_episodes(root: str | Path) -> EpisodeTable:
    """Per-episode summary (round, length, interventions, demo flag, success) of the dataset at ``root``."""
    return EpisodeTable.from_labels(read_labels(root))
