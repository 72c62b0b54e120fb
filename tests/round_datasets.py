"""The multi-round scenario that the viz and hub tests share, written with the one fixture builder."""

from __future__ import annotations

from pathlib import Path

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.testing.datasets import Episode, camera_feature, low_dim_features, write_dataset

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


def write_camera_rounds(root: Path, repo_id: str = "local/camera_rounds") -> Path:
    """Write :data:`EPISODES` with a video camera whose brightness encodes the frame index."""
    features = {**low_dim_features(state_dim=3, action_dim=2), CAMERA: camera_feature(IMAGE_SIZE)}
    episodes = [Episode(classes, r, ok) for r, classes, ok in EPISODES]
    return write_dataset(
        root, episodes, features=features, preintv_frames=PREINTV_FRAMES, fps=FPS, repo_id=repo_id
    )


def write_image_episode(root: Path, frames: int = 5) -> Path:
    """One deployment episode with an image-dtype camera (stored in parquet, not as video)."""
    features = {
        **low_dim_features(state_dim=3, action_dim=2, success=False),
        "observation.images.wrist": camera_feature(8, dtype="image"),
    }
    classes = [R] * (frames - 2) + [I] * 2
    return write_dataset(
        root, [Episode(classes, round=1)], features=features, preintv_frames=PREINTV_FRAMES, fps=FPS
    )
