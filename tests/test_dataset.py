"""Sirius round datasets: written with the helpers, read back by plain LeRobotDataset and from parquet."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from round_datasets import CAMERA, EPISODES, write_camera_rounds
from rrd import entity_paths

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.memory import MemoryConfig, plan_memory
from lerobot_sirius.data.memory_store import materialize
from lerobot_sirius.data.round_dataset import (
    create_round_dataset,
    label_frame,
    read_episodes,
    read_labels,
    save_episode,
)
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.testing.datasets import low_dim_features, write_dataset

D, R, I, P = (int(c) for c in DataClass)


def test_round_trip_keeps_classes_and_derives_preintv(tmp_path):
    episodes = [[D] * 8, [R] * 6 + [I] * 3 + [R] * 2]
    root = write_dataset(tmp_path / "ds", episodes, rounds=[0, 2], success=[True, False], preintv_frames=4)
    dataset = LeRobotDataset("local/ds", root=root)
    classes = [int(dataset[i]["class"]) for i in range(len(dataset))]
    expected = [D] * 8 + [R, R, P, P, P, P, I, I, I, R, R]
    assert classes == expected
    assert [int(dataset[i]["round"]) for i in (0, 8)] == [0, 2]
    labels = read_labels(root)
    assert labels.data_class.tolist() == expected
    assert labels.episode_index.tolist() == [0] * 8 + [1] * 11
    episodes_table = read_episodes(root)
    assert episodes_table.is_demo.tolist() == [True, False]
    assert episodes_table.success.tolist() == [True, False]
    assert episodes_table.intv_frames.tolist() == [0, 3]


def test_read_labels_reads_only_label_columns(tmp_path, monkeypatch):
    root = write_dataset(tmp_path / "ds", [[R] * 5 + [I] * 5])
    import pyarrow.parquet as pq

    read_columns = []
    original = pq.ParquetDataset.read

    def spy(self, columns=None, **kw):
        read_columns.append(columns)
        return original(self, columns=columns, **kw)

    monkeypatch.setattr(pq.ParquetDataset, "read", spy)
    read_labels(root)
    assert read_columns and "observation.state" not in read_columns[0] and "action" not in read_columns[0]


def test_existing_root_is_refused(tmp_path):
    root = write_dataset(tmp_path / "ds", [[D] * 3])
    with pytest.raises(SiriusDataError, match=r"already exists.*--resume"):
        create_round_dataset("local/x", root, 20, low_dim_features())


def test_reserved_feature_names(tmp_path):
    with pytest.raises(SiriusDataError, match="reserved"):
        create_round_dataset(
            "local/x", tmp_path / "x", 20, {"class": {"dtype": "int64", "shape": (1,), "names": None}}
        )


def test_missing_class_feature_is_a_clear_error(tmp_path):
    plain = LeRobotDataset.create(
        "local/plain", 20, low_dim_features(), root=tmp_path / "plain", use_videos=False
    )
    plain.add_frame(
        {
            "observation.state": np.zeros(9, np.float32),
            "action": np.zeros(7, np.float32),
            "next.success": np.array([False]),
            "task": "t",
        }
    )
    plain.save_episode()
    plain.finalize()
    with pytest.raises(SiriusDataError, match=r"plain: feature 'class' is missing"):
        read_labels(tmp_path / "plain")


def test_wrong_class_dtype_is_a_clear_error(tmp_path):
    root = write_dataset(tmp_path / "ds", [[D] * 3])
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["features"]["class"]["dtype"] = "float32"
    info_path.write_text(json.dumps(info))
    with pytest.raises(SiriusDataError, match="feature 'class' must be int64"):
        read_labels(root)


def test_not_a_dataset(tmp_path):
    with pytest.raises(SiriusDataError, match="not a LeRobot dataset"):
        read_labels(tmp_path)


def test_save_episode_without_frames(tmp_path):
    dataset = create_round_dataset("local/x", tmp_path / "x", 20, low_dim_features(), use_videos=False)
    with pytest.raises(SiriusDataError, match="no frames buffered"):
        save_episode(dataset)


def test_label_frame_sets_both_labels():
    frame = label_frame({}, DataClass.INTV, 3)
    assert frame["class"].tolist() == [I] and frame["round"].tolist() == [3]


@pytest.mark.skipif(os.geteuid() != 0, reason="SVT-AV1 raises the priority of a root process only")
def test_writing_and_evicting_videos_as_root_keeps_ordinary_scheduling(tmp_path):
    root = write_camera_rounds(tmp_path / "rounds")  # one camera: LeRobot encodes in this thread
    assert os.sched_getscheduler(0) == os.SCHED_OTHER, "save_episode left this thread real-time"
    plan = plan_memory(read_episodes(root), MemoryConfig(capacity=len(EPISODES) - 1, strategy="fifo"))
    assert plan.evicted
    materialize(root, plan, tmp_path / "memory")  # delete_episodes re-encodes the kept frames
    assert os.sched_getscheduler(0) == os.SCHED_OTHER, "delete_episodes left this thread real-time"


def test_lerobots_own_dataset_viewer_opens_a_round_dataset(tmp_path):
    """``lerobot-dataset-viz`` (either LeRobot) reads a Sirius round dataset with its video camera."""
    root = write_camera_rounds(tmp_path / "rounds", repo_id="local/viewed")
    viewer = Path(sys.executable).with_name("lerobot-dataset-viz")
    command = [str(viewer), "--repo-id=local/viewed", f"--root={root}", "--episode-index=2", "--save=1",
               f"--output-dir={tmp_path / 'out'}", "--num-workers=0"]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)  # offline: conftest
    assert done.returncode == 0, done.stderr[-2000:]
    (recording,) = (tmp_path / "out").glob("*.rrd")
    paths = entity_paths(recording)  # 0.4.4 logs one entity per dimension (/state/0), 0.7 one per feature
    assert f"/{CAMERA}" in paths, paths
    assert all(any(p.split("/")[1] == name for p in paths) for name in ("action", "state")), paths
