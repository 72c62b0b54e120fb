"""A LeRobotDataset recorded without Sirius as a round dataset.

Two kinds are imported. A dataset of ``lerobot-record`` (or a hub dataset) is round-0 demonstrations:
the person drove the robot throughout, so every frame is DEMO. A dataset of LeRobot 0.7's
``lerobot-rollout --strategy.type=dagger`` is a deployment round: its ``intervention`` column tells
the person's frames (INTV) from the policy's (ROBOT), PREINTV is derived from those as at recording
time, and the round number is the caller's. Importing adds the ``class`` and ``round`` columns with
LeRobot's own ``dataset_tools.add_features``, which copies the data, videos and metadata and keeps
every recorded feature as it is; nothing is re-encoded. The labels' per-episode stats are then
written into the episodes metadata (:func:`write_feature_stats`). The result trains, evaluates and
enters the memory like a dataset that ``lerobot-sirius record`` wrote.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from lerobot.datasets.compute_stats import compute_episode_stats
from lerobot.datasets.dataset_tools import add_features
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.data.keys import CLASS_FEATURE, HELP_REQUEST_FEATURE, INTERVENTION_FEATURE, ROUND_FEATURE
from lerobot_sirius.data.labels import DataClass, relabel_episodes
from lerobot_sirius.data.round_dataset import (
    DEFAULT_PREINTV_FRAMES,
    HELP_FEATURES,
    LABEL_FEATURES,
    load_info,
    read_columns,
)
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import local_repo_id


def is_round_dataset(root: Path) -> bool:
    """Whether the dataset at ``root`` already carries the Sirius labels."""
    return CLASS_FEATURE in load_info(root)["features"]


def has_help_request(root: Path) -> bool:
    """Whether the dataset at ``root`` stores the robot's help requests."""
    return HELP_REQUEST_FEATURE in load_info(root)["features"]


def is_dagger_dataset(root: Path) -> bool:
    """Whether the dataset at ``root`` has LeRobot 0.7's DAgger ``intervention`` column."""
    return INTERVENTION_FEATURE in load_info(root)["features"]


def dagger_classes(root: Path, preintv_frames: int) -> np.ndarray:
    """Every frame's class from the ``intervention`` column: INTV, ROBOT, and PREINTV derived."""
    columns = read_columns(root, ["episode_index", INTERVENTION_FEATURE])
    intervened = np.asarray(columns[INTERVENTION_FEATURE]).reshape(len(columns["index"]), -1)[:, 0]
    classes = np.where(intervened.astype(bool), DataClass.INTV, DataClass.ROBOT)
    return relabel_episodes(classes, columns["episode_index"], preintv_frames)


def write_labelled(
    root: Path, repo_id: str, output: Path, output_repo_id: str | None, classes: np.ndarray, round_index: int
) -> Path:
    """Copy the dataset at ``root`` to ``output`` with the given ``class`` column and one round number."""
    if output.exists():
        raise SiriusDataError(f"--output.root={output} already exists; choose another folder")
    source = LeRobotDataset(repo_id, root=root)
    columns = {CLASS_FEATURE: classes, ROUND_FEATURE: np.full(classes.size, round_index)}
    labels = {
        name: (columns[name].astype(np.int64).reshape(-1, 1), info) for name, info in LABEL_FEATURES.items()
    }
    add_features(source, labels, output_dir=output, repo_id=output_repo_id or local_repo_id(output))
    write_feature_stats(output, columns, LABEL_FEATURES)
    return output


def add_help_request(root: Path, output: Path) -> Path:
    """Copy the round dataset at ``root`` to ``output`` with ``help_request`` false on every frame.

    A session recorded without a predictor (demonstrations recorded before one was trained) then has
    the features of the sessions of a run with help requests, so the memory can merge them.
    """
    if output.exists():
        raise SiriusDataError(f"{output}: already exists; choose another folder")
    values = np.zeros(load_info(root)["total_frames"], dtype=bool)
    spec = {HELP_REQUEST_FEATURE: (values.reshape(-1, 1), HELP_FEATURES[HELP_REQUEST_FEATURE])}
    add_features(
        LeRobotDataset(local_repo_id(root), root=root), spec, output_dir=output, repo_id=local_repo_id(output)
    )
    write_feature_stats(output, {HELP_REQUEST_FEATURE: values}, HELP_FEATURES)
    return output


# A numeric column every dataset has: its stats columns give each stat's stored type in this file.
TYPED_LIKE = "index"


def write_feature_stats(root: Path, columns: dict[str, np.ndarray], specs: dict[str, dict]) -> None:
    """Each episode's stats of the added ``columns`` (one value per frame, described by ``specs``) in
    the episodes metadata.

    ``add_features`` leaves them out: LeRobot 0.7 copies the episodes metadata without stats for the
    features it adds (0.4.4 kept whatever stale columns the source had), and 0.7's
    ``delete_episodes``, which evicts from the memory, then refuses the imported episodes. The stats
    come from LeRobot's ``compute_episode_stats`` and are stored with the types the file already uses
    for its stats columns, which differ between the two versions (docs/architecture.md, "Two LeRobot
    versions").
    """
    frames = read_columns(root, ["episode_index"])["episode_index"]
    features = {name: specs[name] for name in columns}
    for path in sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet")):
        table = pq.read_table(path)
        rows = []
        for episode in table.column("episode_index").to_pylist():
            values = {name: column[frames == episode].reshape(-1, 1) for name, column in columns.items()}
            rows.append(compute_episode_stats(values, features))
        for name in columns:
            for stat in rows[0][name]:
                table = set_stats_column(table, f"stats/{name}/{stat}", [row[name][stat] for row in rows])
        pq.write_table(table, path)


def set_stats_column(table: pa.Table, key: str, values: list[np.ndarray]) -> pa.Table:
    """``table`` with column ``key`` (one stat, one row per episode) set or added, typed like the
    same stat of :data:`TYPED_LIKE` (or as bools, for a bool feature's min and max)."""
    stat = key.rsplit("/", 1)[1]
    like = table.schema.field(f"stats/{TYPED_LIKE}/{stat}").type
    if np.asarray(values[0]).dtype == bool:  # LeRobot keeps a bool feature's min and max as bools
        like = pa.list_(pa.bool_())
    column = pa.array([np.asarray(value).reshape(-1).tolist() for value in values], type=like)
    if key in table.column_names:
        return table.set_column(table.column_names.index(key), key, column)
    return table.append_column(key, column)


def check_not_labelled(root: Path) -> None:
    if is_round_dataset(root):
        raise SiriusDataError(f"{root}: already a Sirius round dataset (it has a '{CLASS_FEATURE}' feature)")


def import_demonstrations(root: Path, repo_id: str, output: Path, output_repo_id: str | None = None) -> Path:
    """Write the dataset at ``root`` to ``output`` as round-0 demonstrations; returns ``output``."""
    check_not_labelled(root)
    frames = load_info(root)["total_frames"]
    return write_labelled(root, repo_id, output, output_repo_id, np.full(frames, DataClass.DEMO), 0)


def import_dagger_round(
    root: Path,
    repo_id: str,
    output: Path,
    round_index: int,
    output_repo_id: str | None = None,
    preintv_frames: int = DEFAULT_PREINTV_FRAMES,
) -> Path:
    """Write a DAgger dataset (LeRobot 0.7's ``lerobot-rollout``) to ``output`` as round ``round_index``."""
    check_not_labelled(root)
    if not is_dagger_dataset(root):
        raise SiriusDataError(f"{root}: no '{INTERVENTION_FEATURE}' feature, so not a DAgger dataset")
    if round_index < 1:
        raise SiriusDataError(
            f"--round={round_index}: a DAgger dataset is a deployment round; give --round=1 or later"
        )
    classes = dagger_classes(root, preintv_frames)
    return write_labelled(root, repo_id, output, output_repo_id, classes, round_index)
