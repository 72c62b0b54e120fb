"""A LeRobotDataset recorded without Sirius (``lerobot-record``, a hub dataset) as a round-0 dataset.

Every frame of such a dataset is a demonstration: the person drove the robot throughout. Importing
adds the ``class`` column (all DEMO) and the ``round`` column (all 0) with LeRobot's own
``dataset_tools.add_features``, which copies the data, videos and metadata and keeps every recorded
feature as it is; nothing is re-encoded. The result trains, evaluates and enters the memory like a
dataset that ``lerobot-sirius record`` wrote.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.dataset_tools import add_features
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.data.keys import CLASS_FEATURE
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import LABEL_FEATURES, load_info
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import local_repo_id


def is_round_dataset(root: Path) -> bool:
    """Whether the dataset at ``root`` already carries the Sirius labels."""
    return CLASS_FEATURE in load_info(root)["features"]


def import_demonstrations(root: Path, repo_id: str, output: Path, output_repo_id: str | None = None) -> Path:
    """Write the dataset at ``root`` to ``output`` as round-0 demonstrations; returns ``output``."""
    if is_round_dataset(root):
        raise SiriusDataError(f"{root}: already a Sirius round dataset (it has a '{CLASS_FEATURE}' feature)")
    if output.exists():
        raise SiriusDataError(f"--output.root={output} already exists; choose another folder")
    source = LeRobotDataset(repo_id, root=root)
    frames = source.meta.total_frames
    labels = {
        name: (np.full((frames, 1), DataClass.DEMO if name == CLASS_FEATURE else 0, dtype=np.int64), info)
        for name, info in LABEL_FEATURES.items()
    }
    add_features(source, labels, output_dir=output, repo_id=output_repo_id or local_repo_id(output))
    return output
