"""Small labelled datasets built from class sequences, for tests, benchmarks and examples.

Each episode is given as its sequence of recorded class codes (DEMO, ROBOT, INTV); frames get random
low-dimensional state and action, and PREINTV is derived at save time exactly as during recording.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lerobot_sirius.dataset import (
    DEFAULT_PREINTV_FRAMES,
    SUCCESS_FEATURE,
    create_round_dataset,
    label_frame,
    save_episode,
)

STATE_DIM = 9
ACTION_DIM = 7


def low_dim_features(state_dim: int = STATE_DIM, action_dim: int = ACTION_DIM) -> dict[str, dict]:
    """LeRobot features of a low-dimensional robosuite-like dataset with a success flag."""
    return {
        "observation.state": {"dtype": "float32", "shape": (state_dim,), "names": None},
        "action": {"dtype": "float32", "shape": (action_dim,), "names": None},
        SUCCESS_FEATURE: {"dtype": "bool", "shape": (1,), "names": None},
    }


def write_dataset(
    root: str | Path,
    episodes: Sequence[Sequence[int]],
    rounds: Sequence[int] | None = None,
    success: Sequence[bool] | None = None,
    *,
    preintv_frames: int = DEFAULT_PREINTV_FRAMES,
    fps: int = 20,
    seed: int = 0,
    repo_id: str = "local/synthetic",
) -> Path:
    """Write one episode per class sequence; ``rounds``/``success`` give each episode's round and outcome."""
    rng = np.random.default_rng(seed)
    dataset = create_round_dataset(repo_id, root, fps, low_dim_features(), use_videos=False)
    for i, classes in enumerate(episodes):
        round_index = rounds[i] if rounds is not None else 0
        ok = bool(success[i]) if success is not None else False
        for t, c in enumerate(classes):
            frame = {
                "observation.state": rng.standard_normal(STATE_DIM).astype(np.float32),
                "action": rng.uniform(-1, 1, ACTION_DIM).astype(np.float32),
                SUCCESS_FEATURE: np.array([ok and t == len(classes) - 1]),
                "task": "synthetic",
            }
            dataset.add_frame(label_frame(frame, c, round_index))
        save_episode(dataset, preintv_frames)
    dataset.finalize()
    return Path(root)
