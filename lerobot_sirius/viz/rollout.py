"""Rollout playback in rerun: cameras, state, action, class and intervention flag on shared timelines.

Frames are placed on the ``index`` timeline (absolute frame index, episodes one after another) and on
``frame_index``, and logged a whole episode at a time as columns. The frame columns come straight from
the dataset's parquet files and the layout (features, fps, video files) from LeRobot's
``LeRobotDatasetMetadata``: building a ``LeRobotDataset`` on an episode subset walks every row through
torch (about 0.1 ms per frame), and LeRobot's viewer helpers (``log_rerun_data``,
``lerobot_dataset_viz``) decode and log one image at a time. Nothing is decoded here: each mp4 file is
logged once as a rerun video asset and every frame refers to its timestamp in it; image-dtype cameras
are logged as the PNG bytes stored in the parquet files.
"""

from __future__ import annotations

import itertools

import numpy as np
import rerun as rr
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from tqdm import tqdm

from lerobot_sirius.compat import DEFAULT_FEATURES
from lerobot_sirius.data.keys import CLASS_FEATURE, ROUND_FEATURE
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_columns

ROLLOUT_ENTITY = "rollout"
VIDEOS_ENTITY = "videos"
INDEX_TIMELINE = "index"
FRAME_TIMELINE = "frame_index"
CLASS_ENTITY = f"{ROLLOUT_ENTITY}/{CLASS_FEATURE}"
INTERVENTION_ENTITY = f"{ROLLOUT_ENTITY}/intervention"
EPISODE_ENTITY = f"{ROLLOUT_ENTITY}/episode_index"
NANOS_PER_SECOND = 1_000_000_000
IMAGE_MEDIA_TYPE = "image/png"


def rollout_entity(feature: str) -> str:
    """Entity path of one dataset feature's stream."""
    return f"{ROLLOUT_ENTITY}/{feature}"


def video_asset_entity(relative_path: str) -> str:
    """Entity path of one of the dataset's video files (``videos/<key>/chunk-XXX/file-YYY``)."""
    return relative_path.removesuffix(".mp4")


def series_features(meta: LeRobotDatasetMetadata) -> list[str]:
    """Numeric per-frame features shown as series: everything but cameras, bookkeeping and labels."""
    skip = set(DEFAULT_FEATURES) | set(meta.camera_keys) | {CLASS_FEATURE, ROUND_FEATURE}
    return [k for k, ft in meta.features.items() if k not in skip and ft["dtype"] != "string"]


def image_features(meta: LeRobotDatasetMetadata) -> list[str]:
    """Cameras stored as images in the parquet files (not as videos)."""
    return [k for k in meta.camera_keys if k not in meta.video_keys]


def _log_series_styles(rec: rr.RecordingStream, meta: LeRobotDatasetMetadata, keys: list[str]) -> None:
    for key in keys:
        feature = meta.features[key]
        names = feature.get("names")
        width = int(np.prod(feature["shape"]))
        if not (isinstance(names, list) and len(names) == width and all(isinstance(n, str) for n in names)):
            names = [f"{key}[{i}]" for i in range(width)]
        rec.log(rollout_entity(key), rr.SeriesLines(names=names), static=True)
    rec.log(CLASS_ENTITY, rr.SeriesPoints(names=CLASS_FEATURE), static=True)
    rec.log(INTERVENTION_ENTITY, rr.SeriesLines(names="intervention"), static=True)


def _log_video_assets(rec: rr.RecordingStream, meta: LeRobotDatasetMetadata, episodes: list[int]) -> None:
    """Log each video file that holds one of ``episodes`` once, as a static asset."""
    files = {str(meta.get_video_file_path(ep, key)) for ep in episodes for key in meta.video_keys}
    for relative in sorted(files):
        rec.log(video_asset_entity(relative), rr.AssetVideo(path=meta.root / relative), static=True)


def _log_video_frames(
    rec: rr.RecordingStream, meta: LeRobotDatasetMetadata, episode: int, frame_index: np.ndarray, times: list
) -> None:
    """Per frame of one episode, a reference to its timestamp in the episode's video file."""
    for key in meta.video_keys:
        asset = video_asset_entity(str(meta.get_video_file_path(episode, key)))
        start = float(meta.episodes[episode][f"videos/{key}/from_timestamp"])
        nanos = np.round((start + frame_index / meta.fps) * NANOS_PER_SECOND).astype(np.int64)
        rec.send_columns(
            rollout_entity(key),
            indexes=times,
            columns=rr.VideoFrameReference.columns(timestamp=nanos, video_reference=[asset] * nanos.size),
        )


def log_rollout(rec: rr.RecordingStream, meta: LeRobotDatasetMetadata, episodes: list[int]) -> int:
    """Log every frame of the given episodes of the dataset described by ``meta``; returns the frame count."""
    keys, images = series_features(meta), image_features(meta)
    cols = read_columns(
        meta.root, ["index", "episode_index", FRAME_TIMELINE, CLASS_FEATURE, *keys, *images], episodes
    )
    episode_of = cols["episode_index"]
    bounds = np.r_[0, np.flatnonzero(np.diff(episode_of)) + 1, episode_of.size]
    _log_series_styles(rec, meta, keys)
    _log_video_assets(rec, meta, episodes)
    for lo, hi in tqdm(list(itertools.pairwise(bounds)), desc="rollout", unit="episode"):
        times = [
            rr.TimeColumn(INDEX_TIMELINE, sequence=cols["index"][lo:hi]),
            rr.TimeColumn(FRAME_TIMELINE, sequence=cols[FRAME_TIMELINE][lo:hi]),
        ]
        classes = cols[CLASS_FEATURE][lo:hi]
        streams = {
            CLASS_ENTITY: classes,
            INTERVENTION_ENTITY: (classes == DataClass.INTV).astype(np.float64),
            EPISODE_ENTITY: episode_of[lo:hi],
            **{rollout_entity(k): cols[k][lo:hi].astype(np.float64) for k in keys},
        }
        for entity, values in streams.items():
            rec.send_columns(entity, indexes=times, columns=rr.Scalars.columns(scalars=values))
        for key in images:
            blobs = cols[key][lo:hi]
            columns = rr.EncodedImage.columns(blob=blobs, media_type=[IMAGE_MEDIA_TYPE] * len(blobs))
            rec.send_columns(rollout_entity(key), indexes=times, columns=columns)
        _log_video_frames(rec, meta, int(episode_of[lo]), cols[FRAME_TIMELINE][lo:hi], times)
    return int(episode_of.size)
