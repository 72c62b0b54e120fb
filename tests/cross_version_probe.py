"""Writes or reads a round dataset and a ``pretrained_model`` folder, under whichever LeRobot runs it.

``test_cross_version.py`` runs it under this environment's LeRobot and, as a subprocess, under the
other one (``python cross_version_probe.py write|read FOLDER`` prints JSON), so that what one version
writes is read by the other.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

import lerobot_sirius
from lerobot_sirius.compat import LEROBOT_VERSION
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.policy_loading import LoadedPolicy
from lerobot_sirius.recording.config import RecordDatasetConfig
from lerobot_sirius.recording.writer import RoundWriter

CAMERA = "observation.images.front"
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
    "action": {"dtype": "float32", "shape": (2,), "names": None},
    CAMERA: {"dtype": "video", "shape": (64, 64, 3), "names": ["height", "width", "channels"]},
}
EPISODES = [[DataClass.ROBOT] * 6 + [DataClass.INTV] * 4, [DataClass.ROBOT] * 8]


def write(folder: Path) -> dict:
    """A two-episode round-1 dataset (as the recorder writes it) and a tiny bc_rnn policy."""
    cfg = RecordDatasetConfig(
        root=folder / "round", round=1, fps=10, preintv_frames=3, image_writer_threads=1
    )
    writer = RoundWriter.open(cfg, FEATURES, robot_type="probe", resume=False)
    rng = np.random.default_rng(0)
    for classes in EPISODES:
        for data_class in classes:
            frame = {
                "observation.state": rng.standard_normal(3).astype(np.float32),
                "action": rng.standard_normal(2).astype(np.float32),
                CAMERA: rng.integers(0, 255, (64, 64, 3), dtype=np.uint8),
                "task": "probe",
            }
            writer.add(frame, data_class)
        writer.save()
    writer.close()
    config = BCRNNConfig(
        device="cpu", rnn_hidden_dim=8, rnn_num_layers=1, push_to_hub=False,
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(3,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))},
    )  # fmt: skip
    torch.manual_seed(0)
    policy = BCRNNPolicy(config)
    stats = {
        "observation.state": {"mean": np.zeros(3), "std": np.ones(3)},
        "action": {"min": -np.ones(2), "max": np.ones(2)},
    }
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    for part in (policy, pre, post):
        part.save_pretrained(folder / "policy")
    return {"lerobot": str(LEROBOT_VERSION)}


def read(folder: Path) -> dict:
    """What the reader sees: labels, frames, a decoded camera frame, and the policy's first action."""
    lerobot_sirius.plugins.register_all()
    labels = read_labels(folder / "round")
    dataset = LeRobotDataset("local/round", root=folder / "round")
    image = dataset[len(dataset) - 1][CAMERA]
    policy = LoadedPolicy(folder / "policy")
    policy.reset(seed=0)
    action = policy.propose({"observation.state": np.ones(3, dtype=np.float32)}, task="probe")
    return {
        "lerobot": str(LEROBOT_VERSION),
        "classes": labels.data_class.tolist(),
        "rounds": sorted(set(labels.round.tolist())),
        "frames": len(dataset),
        "actions": np.stack([np.asarray(a) for a in dataset.hf_dataset["action"]]).round(5).tolist(),
        "image_shape": list(image.shape),
        "policy_type": policy.config.type,
        "action": np.round(action, 4).tolist(),
    }


if __name__ == "__main__":
    command, target = sys.argv[1], Path(sys.argv[2])
    print(json.dumps(write(target) if command == "write" else read(target)))
