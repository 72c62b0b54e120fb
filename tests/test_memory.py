"""Episode memory strategies on hand-built episodes (docs/architecture.md, "Memory"), and memory datasets."""

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.importing import add_help_request
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.memory import MemoryConfig, plan_memory
from lerobot_sirius.data.memory_store import materialize, merge_rounds
from lerobot_sirius.data.round_dataset import read_columns, read_episodes, read_labels
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.testing.datasets import write_dataset

D, R, I, P = (int(c) for c in DataClass)


def table(episodes: list[list[int]], rounds: list[int]) -> EpisodeTable:
    cls = np.concatenate([np.array(e) for e in episodes])
    ep = np.concatenate([np.full(len(e), i) for i, e in enumerate(episodes)])
    rnd = np.concatenate([np.full(len(e), r) for e, r in zip(episodes, rounds, strict=True)])
    return EpisodeTable.from_labels(FrameLabels(np.arange(cls.size), ep, np.zeros_like(ep), cls, rnd))


# episode: 0 demo, 1 demo, 2 (intv 0.1, 1 seg), 3 (intv 0.5, 1 seg), 4 (none), 5 (intv 0.3, 3 segs)
EPISODES = [
    [D] * 10,
    [D] * 10,
    [R] * 9 + [I],
    [R] * 5 + [I] * 5,
    [R] * 10,
    [I, R, I, R, I, R, R, R, R, R],
]
ROUNDS = [0, 0, 1, 1, 2, 2]


def plan(capacity, strategy, **kw):
    return plan_memory(table(EPISODES, ROUNDS), MemoryConfig(capacity=capacity, strategy=strategy, **kw))


def test_lfi_evicts_least_intervened_first():
    assert plan(4, "lfi").evicted == [2, 4]


def test_mfi_evicts_most_intervened_first():
    assert plan(4, "mfi").evicted == [3, 5]


def test_count_score_counts_segments():
    # counts: ep2 1, ep3 1, ep4 0, ep5 3 -> mfi evicts ep5 first, then one of the tied ep2/ep3
    p = plan(4, "mfi", score="count")
    assert 5 in p.evicted and len(set(p.evicted) & {2, 3}) == 1
    assert p.scores[5] == 3.0


def test_fifo_and_filo():
    assert plan(3, "fifo").evicted == [2, 3, 4]
    assert plan(3, "filo").evicted == [3, 4, 5]


def test_uniform_is_seeded():
    a = plan(3, "uniform", seed=1).evicted
    assert a == plan(3, "uniform", seed=1).evicted
    assert len(a) == 3 and not {0, 1} & set(a)
    seen = {tuple(plan(3, "uniform", seed=s).evicted) for s in range(20)}
    assert len(seen) > 1


def test_none_keeps_everything():
    p = plan(2, "none")
    assert p.evicted == [] and p.kept == list(range(6))


def test_ties_break_by_seed():
    # ep2 and ep3 tie on count; different seeds pick different ones at least once
    picks = {tuple(plan(5, "lfi", score="count", seed=s).evicted) for s in range(20)}
    assert picks == {(4,)}
    picks = {tuple(plan(4, "lfi", score="count", seed=s).evicted) for s in range(20)}
    assert picks == {(2, 4), (3, 4)}


def test_demos_are_protected_but_counted():
    p = plan(2, "lfi")
    assert p.kept == [0, 1]
    with pytest.raises(SiriusDataError, match="below the 2 protected demo episodes"):
        plan(1, "lfi")
    p = plan(3, "lfi", keep_demos=False)
    assert p.evicted == [0, 1, 4]


def test_under_capacity_evicts_nothing():
    assert plan(10, "lfi").evicted == []


def test_bad_strategy_names_flag():
    with pytest.raises(SiriusDataError, match=r"--memory\.strategy"):
        MemoryConfig(strategy="lru")


def test_materialised_memory_loads_and_keeps_classes(tmp_path):
    root = write_dataset(tmp_path / "ds", EPISODES, rounds=ROUNDS)
    p = plan_memory(read_episodes(root), MemoryConfig(capacity=4, strategy="lfi"))
    out = materialize(root, p, tmp_path / "memory")
    dataset = LeRobotDataset("local/memory", root=out)
    assert dataset.num_episodes == 4
    before = read_labels(root)
    after = read_labels(out)
    kept_classes = before.data_class[np.isin(before.episode_index, p.kept)]
    assert after.data_class.tolist() == kept_classes.tolist()
    assert int(dataset[len(dataset) - 1]["class"]) == int(kept_classes[-1])
    with pytest.raises(SiriusDataError, match="already exists"):
        materialize(root, p, out)


def test_merge_rounds_with_lerobot_aggregation(tmp_path):
    r0 = write_dataset(tmp_path / "r0", EPISODES[:2], rounds=[0, 0])
    r1 = write_dataset(tmp_path / "r1", EPISODES[2:], rounds=[1, 1, 2, 2], seed=1)
    merged = merge_rounds([r0, r1], tmp_path / "merged")
    labels = read_labels(merged)
    assert (
        labels.data_class.tolist()
        == read_labels(r0).data_class.tolist() + read_labels(r1).data_class.tolist()
    )
    assert read_episodes(merged).round.tolist() == ROUNDS
    assert LeRobotDataset("local/merged", root=merged).num_episodes == 6


def sealed_dataset(root, episodes: list[list[int]], round_index: int):
    """A dataset written the recorder's way: every saved episode sealed into files of its own."""
    from lerobot_sirius.recording.config import RecordDatasetConfig
    from lerobot_sirius.recording.writer import RoundWriter
    from lerobot_sirius.testing.datasets import low_dim_features

    cfg = RecordDatasetConfig(repo_id="local/sealed", root=root, round=round_index, video=False)
    writer = RoundWriter.open(cfg, low_dim_features(), "synthetic", resume=False)
    for classes in episodes:
        for c in classes:
            frame = {
                "observation.state": np.zeros(9, np.float32),
                "action": np.zeros(7, np.float32),
                "next.success": np.array([False]),
                "task": "t",
            }
            writer.add(frame, c)
        writer.save()
    writer.close()
    return root


def test_merge_of_multi_file_rounds_can_be_evicted(tmp_path):
    """LeRobot's aggregation mislabels where episode metadata lives when a source spans several files."""
    r0 = sealed_dataset(tmp_path / "r0", [[D] * 5, [D] * 5], 0)
    r1 = sealed_dataset(tmp_path / "r1", [[R] * 4 + [I] * 2, [R] * 6, [R, I, I, R]], 1)
    assert len(list((r1 / "meta" / "episodes").rglob("*.parquet"))) == 3
    merged = merge_rounds([r0, r1], tmp_path / "merged")
    p = plan_memory(read_episodes(merged), MemoryConfig(capacity=4, strategy="lfi"))
    assert p.evicted == [3]
    out = materialize(merged, p, tmp_path / "memory")
    assert read_episodes(out).length.tolist() == [5, 5, 6, 4]
    assert LeRobotDataset("local/memory", root=out).num_episodes == 4


def test_a_merge_names_both_datasets_and_the_features_that_differ(tmp_path):
    r0 = write_dataset(tmp_path / "r0", EPISODES[:2], rounds=[0, 0])
    r1 = add_help_request(
        write_dataset(tmp_path / "r1", EPISODES[2:], rounds=[1, 1, 2, 2], seed=1), tmp_path / "r1h"
    )
    with pytest.raises(SiriusDataError) as refused:
        merge_rounds([r0, r1], tmp_path / "merged")
    assert str(refused.value) == (
        f"cannot merge {r0} and {r1}: their features differ (only in {r1}: ['help_request'])"
    )
    assert not (tmp_path / "merged").exists()
    merged = merge_rounds([add_help_request(r0, tmp_path / "r0h"), r1], tmp_path / "merged")
    assert read_columns(merged, ["help_request"])["help_request"].sum() == 0
    assert (
        read_labels(merged).data_class.tolist()
        == read_labels(r0).data_class.tolist() + read_labels(r1).data_class.tolist()
    )
    evicted = materialize(
        merged, plan_memory(read_episodes(merged), MemoryConfig(capacity=4)), tmp_path / "m"
    )
    assert LeRobotDataset("local/m", root=evicted).num_episodes == 4
