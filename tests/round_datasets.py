"""A small multi-round Sirius dataset with one video camera, built through lerobot_sirius.dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_sirius.dataset import SUCCESS_FEATURE, create_round_dataset, label_frame, save_episode
from lerobot_sirius.labels import DataClass

D, R, I = DataClass.DEMO, DataClass.ROBOT, DataClass.INTV
CAMERA = "observation.images.agentview"
# SVT-AV1 (LeRobot's default video codec) dies with SIGFPE on 16x16 frames; 32x32 encodes fine.
IMAGE_SIZE = 32
FPS = 10
PREINTV_FRAMES = 3
# (round, recorded classes, success) per episode: demos in round 0, fewer interventions later.
EPISODES: list[tuple[int, list[DataClass], bool]] = [
    (0, [D] * 12, True),
    (0, [D] * 10, True),
    (1, [R] * 4 + [I] * 4 + [R] * 2 + [I] * 3 + [R] * 3, True),
    (1, [R] * 10 + [I] * 5, False),
    (2, [R] * 14, True),
    (2, [R] * 8 + [I] * 2 + [R] * 4, True),
]


def features() -> dict[str, dict]:
    return {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": ["x", "y", "z"]},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        CAMERA: {
            "dtype": "video",
            "shape": (IMAGE_SIZE, IMAGE_SIZE, 3),
            "names": ["height", "width", "channels"],
        },
        SUCCESS_FEATURE: {"dtype": "bool", "shape": (1,), "names": None},
    }


def write_camera_rounds(root: Path, repo_id: str = "local/camera_rounds") -> Path:
    """Write :data:`EPISODES` with a camera whose brightness encodes the frame index."""
    rng = np.random.default_rng(0)
    dataset = create_round_dataset(repo_id, root, FPS, features())
    for round_index, classes, ok in EPISODES:
        for t, c in enumerate(classes):
            frame = {
                "observation.state": rng.standard_normal(3).astype(np.float32),
                "action": rng.uniform(-1, 1, 2).astype(np.float32),
                CAMERA: np.full((IMAGE_SIZE, IMAGE_SIZE, 3), 10 * t, dtype=np.uint8),
                SUCCESS_FEATURE: np.array([ok and t == len(classes) - 1]),
                "task": "square",
            }
            dataset.add_frame(label_frame(frame, c, round_index))
        save_episode(dataset, PREINTV_FRAMES)
    dataset.finalize()
    return root


def write_image_episode(root: Path, frames: int = 5) -> Path:
    """One deployment episode with an image-dtype camera (stored in parquet, not as video)."""
    feats = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        "observation.images.wrist": {
            "dtype": "image",
            "shape": (8, 8, 3),
            "names": ["height", "width", "channels"],
        },
    }
    dataset = create_round_dataset("local/image_episode", root, FPS, feats, use_videos=False)
    for t in range(frames):
        frame = {
            "observation.state": np.zeros(3, dtype=np.float32),
            "action": np.zeros(2, dtype=np.float32),
            "observation.images.wrist": np.full((8, 8, 3), 40 * t, dtype=np.uint8),
            "task": "square",
        }
        dataset.add_frame(label_frame(frame, R if t < frames - 2 else I, 1))
    save_episode(dataset, PREINTV_FRAMES)
    dataset.finalize()
    return root
