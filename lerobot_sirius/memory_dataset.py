"""The memory as a LeRobotDataset on disk: merge round datasets, and materialise a memory plan.

Both are thin wrappers over ``lerobot.datasets.dataset_tools`` (``merge_datasets`` is LeRobot's
aggregation; ``delete_episodes`` rewrites data, videos and episode metadata with new indices). They
add what Sirius needs on top: a clear error for a path that is not a dataset, the label check, and
copying (rather than failing) when a plan evicts nothing.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from lerobot.datasets import dataset_tools
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.dataset import check_label_features, load_info
from lerobot_sirius.labels import SiriusDataError
from lerobot_sirius.memory import MemoryPlan


def open_dataset(root: str | Path, repo_id: str | None = None) -> LeRobotDataset:
    """Load a labelled dataset from disk (never from the hub), checking its ``class`` feature."""
    root = Path(root)
    check_label_features(load_info(root), root)
    return LeRobotDataset(repo_id or f"local/{root.name}", root=root)


def merge_rounds(roots: list[str | Path], output_root: str | Path, repo_id: str | None = None) -> Path:
    """Merge several round datasets (same features and fps) into one new dataset at ``output_root``."""
    output_root = Path(output_root)
    if not roots:
        raise SiriusDataError("no round datasets to merge")
    if output_root.exists():
        raise SiriusDataError(f"{output_root}: output already exists; choose another --output.root")
    datasets = [open_dataset(root) for root in roots]
    if len(datasets) == 1:
        shutil.copytree(datasets[0].root, output_root)
    else:
        dataset_tools.merge_datasets(datasets, repo_id or f"local/{output_root.name}", output_dir=output_root)
    return output_root


def materialize(
    root: str | Path, plan: MemoryPlan, output_root: str | Path, repo_id: str | None = None
) -> Path:
    """Write the episodes kept by ``plan`` as a new dataset at ``output_root`` (episodes re-indexed)."""
    output_root = Path(output_root)
    if output_root.exists():
        raise SiriusDataError(f"{output_root}: output already exists; choose another --output.root")
    dataset = open_dataset(root)
    if not plan.evicted:
        shutil.copytree(dataset.root, output_root)
    else:
        dataset_tools.delete_episodes(
            dataset, plan.evicted, output_dir=output_root, repo_id=repo_id or f"local/{output_root.name}"
        )
    return output_root
