"""The one builder of small labelled datasets, for the tests, the benchmarks and examples.

An episode is given by its recorded class codes (DEMO, ROBOT, INTV), and optionally its round, its
outcome and its state and action arrays. Frames get the given arrays or seeded random ones; a camera
feature gets images whose brightness encodes the frame index (``10 * t``), so a test can tell
frames apart after a video round trip. PREINTV is derived at save time exactly as during recording,
through the same :func:`~lerobot_sirius.data.round_dataset.save_episode`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_sirius.action_space import ACTION_DIM
from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.keys import SUCCESS_FEATURE
from lerobot_sirius.data.round_dataset import (
    DEFAULT_PREINTV_FRAMES,
    create_round_dataset,
    label_frame,
    save_episode,
)

STATE_DIM = 9
TASK = "synthetic"
CAMERA_DTYPES = ("video", "image")
BRIGHTNESS_STEP = 10


@dataclass
class Episode:
    """One episode to write: its recorded classes, round, outcome and (optionally) its data."""

    classes: Sequence[int]
    round: int = 0
    success: bool = False
    states: np.ndarray | None = None
    actions: np.ndarray | None = None


def low_dim_features(
    state_dim: int = STATE_DIM, action_dim: int = ACTION_DIM, success: bool = True
) -> dict[str, dict]:
    """LeRobot features of a low-dimensional robosuite-like dataset (with a success flag by default)."""
    features = {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (action_dim,), "names": None},
    }
    if success:
        features[SUCCESS_FEATURE] = {"dtype": "bool", "shape": (1,), "names": None}
    return features


def camera_feature(size: int, dtype: str = "video") -> dict:
    """A square RGB camera feature (``video`` encodes to mp4, ``image`` stays in parquet)."""
    return {"dtype": dtype, "shape": (size, size, 3), "names": ["height", "width", "channels"]}


def _as_episode(spec: Episode | Sequence[int], round_index: int, success: bool) -> Episode:
    return spec if isinstance(spec, Episode) else Episode(list(spec), round_index, success)


def _frame(features: dict[str, dict], episode: Episode, t: int, rng: np.random.Generator) -> dict:
    """Frame ``t`` of ``episode``: given or random numbers, brightness-coded images, success flag."""
    frame: dict = {"task": TASK}
    for key, ft in features.items():
        if key == SUCCESS_FEATURE:
            frame[key] = np.array([episode.success and t == len(episode.classes) - 1])
        elif ft["dtype"] in CAMERA_DTYPES:
            frame[key] = np.full(ft["shape"], (BRIGHTNESS_STEP * t) % 256, dtype=np.uint8)
        elif key == "action" and episode.actions is not None:
            frame[key] = np.asarray(episode.actions[t], dtype=np.float32)
        elif key == "observation.state" and episode.states is not None:
            frame[key] = np.asarray(episode.states[t], dtype=np.float32)
        else:
            frame[key] = rng.uniform(-1, 1, ft["shape"]).astype(np.float32)
    return frame


def write_dataset(
    root: str | Path,
    episodes: Sequence[Episode | Sequence[int]],
    rounds: Sequence[int] | None = None,
    success: Sequence[bool] | None = None,
    *,
    features: dict[str, dict] | None = None,
    preintv_frames: int = DEFAULT_PREINTV_FRAMES,
    fps: int = 20,
    seed: int = 0,
    repo_id: str = "local/synthetic",
) -> Path:
    """Write one episode per entry (an :class:`Episode`, or a class sequence with ``rounds``/``success``)."""
    features = low_dim_features() if features is None else features
    use_videos = any(ft["dtype"] == "video" for ft in features.values())
    rng = np.random.default_rng(seed)
    dataset = create_round_dataset(repo_id, root, fps, features, use_videos=use_videos)
    for i, spec in enumerate(episodes):
        episode = _as_episode(
            spec, rounds[i] if rounds is not None else 0, bool(success[i]) if success is not None else False
        )
        for t, c in enumerate(episode.classes):
            dataset.add_frame(label_frame(_frame(features, episode, t, rng), c, episode.round))
        save_episode(dataset, preintv_frames)
    dataset.finalize()
    return Path(root)


def frame_labels(episodes: Sequence[Sequence[int]], rounds: Sequence[int] | None = None) -> FrameLabels:
    """In-memory labels of episodes given as class sequences (no files), for sampler-sized tests."""
    lengths = [len(e) for e in episodes]
    episode_index = np.repeat(np.arange(len(episodes)), lengths)
    classes = np.concatenate([np.asarray(e, dtype=np.int64) for e in episodes])
    round_of = np.zeros(len(episodes), dtype=np.int64) if rounds is None else np.asarray(rounds)
    return FrameLabels(
        index=np.arange(classes.size),
        episode_index=episode_index,
        frame_index=np.concatenate([np.arange(n) for n in lengths]),
        data_class=classes,
        round=round_of[episode_index],
    )
