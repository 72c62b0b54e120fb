"""``record --workers=N``: attempts run in worker processes, saved in seed order as one worker saves them."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from test_record import (  # noqa: F401  (weak_policy is a fixture)
    check_clean_stop,
    lift_env,
    lift_robot,
    operator,
    run,
    sealed_episodes,
    weak_policy,
)

from lerobot_sirius.data.round_dataset import read_episodes
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.recording.config import DisplayConfig, StopConfig

COLUMNS = ("observation.state", "observation.environment_state", "action", "class", "next.success")


def deployment(root, policy, workers: int) -> dict:
    """A round of a weak policy with the operator: robot, pre-intervention and intervention frames, and
    an INTV target met after the second attempt, part-way through a batch of four."""
    return run(
        root, env=lift_env(horizon=200), teleop=operator(), policy=policy, dataset_round=1,
        dataset_num_episodes=6, dataset_keep_failed=False, stop=StopConfig(intv_frames=100), seed=3,
        outcomes_log=root.parent / f"{root.name}.jsonl", workers=workers,
    )  # fmt: skip


def contents(root) -> dict[str, np.ndarray]:
    """Every frame's columns, read back with plain LeRobotDataset."""
    data = LeRobotDataset("local/check", root=root).hf_dataset.with_format("numpy")
    return {name: np.asarray(data[name]) for name in (*COLUMNS, "episode_index", "frame_index")}


def outcome_lines(root) -> list[dict]:
    lines = [json.loads(line) for line in (root.parent / f"{root.name}.jsonl").read_text().splitlines()]
    return [{k: v for k, v in line.items() if k != "policy"} for line in lines]


def test_one_two_and_four_workers_record_the_same_round(tmp_path, weak_policy):  # noqa: F811
    runs = {n: deployment(tmp_path / f"workers{n}", weak_policy, n) for n in (1, 2, 4)}
    serial = runs[1]
    assert serial["stopped_by"] == "stop.intv_frames" and serial["episodes_saved"] < 4, serial
    assert all(serial["class_counts"][name] > 0 for name in ("robot", "intv", "preintv")), serial
    reference, log = contents(tmp_path / "workers1"), outcome_lines(tmp_path / "workers1")
    assert [line["seed"] for line in log] == list(range(3, 3 + len(log)))
    for n in (2, 4):
        summary = runs[n]
        for key in ("episodes_saved", "class_counts", "stopped_by", "dropped_failed", "round_intv_frames",
                    "successes", "attempts"):  # fmt: skip
            assert summary[key] == serial[key], (n, key, summary[key], serial[key])
        assert outcome_lines(tmp_path / f"workers{n}") == log, n
        got = contents(tmp_path / f"workers{n}")
        for name, column in reference.items():
            np.testing.assert_array_equal(got[name], column, err_msg=f"{n} workers: {name}")
        assert read_episodes(tmp_path / f"workers{n}").intv_frames.tolist() == (
            read_episodes(tmp_path / "workers1").intv_frames.tolist()
        )


def test_more_workers_resume_a_round_one_worker_began(tmp_path, weak_policy):  # noqa: F811
    """A round stopped after its first episodes and resumed with workers continues the seeds."""
    root = tmp_path / "round"
    first = run(
        root, env=lift_env(horizon=45), teleop=operator(quick=True), policy=weak_policy, dataset_round=1,
        dataset_num_episodes=2, dataset_keep_failed=False, seed=3, outcomes_log=tmp_path / "round.jsonl",
    )  # fmt: skip
    assert first["episodes_saved"] == 2
    resumed = run(
        root, env=lift_env(horizon=45), teleop=operator(quick=True), policy=weak_policy, dataset_round=1,
        dataset_num_episodes=2, dataset_keep_failed=False, seed=3, outcomes_log=tmp_path / "round.jsonl",
        resume=True, workers=2,
    )  # fmt: skip
    assert resumed["episodes_saved"] == 2
    seeds = [line["seed"] for line in outcome_lines(root)]
    assert seeds == list(range(3, 3 + len(seeds)))
    assert len(read_episodes(root)) == 4


@pytest.mark.parametrize(
    "options, message",
    [
        ({"robot": lift_robot(), "workers": 2}, "--workers > 1 needs --env.type"),
        ({"env": lift_env(), "workers": 2, "display": DisplayConfig(save="view.rrd")}, "use --workers=1"),
        ({"env": lift_env(), "workers": 0}, "--workers=0 must be at least 1"),
    ],
)
def test_workers_are_refused_where_they_cannot_work(tmp_path, options, message):
    with pytest.raises(SiriusDataError, match=re.escape(message)):
        run(tmp_path / "never", **options)


def test_ctrl_c_to_the_process_group_stops_workers_and_keeps_saved_episodes(tmp_path):
    """Ctrl-C in a terminal reaches the parent and its workers: the parent stops as one worker would
    (exit 130, every saved episode kept) and no worker outlives it."""
    root = tmp_path / "demos"
    args = ["--env.type=robosuite", "--env.task=Lift", "--env.episode_length=30", "--teleop.type=simulated",
            f"--dataset.root={root}", "--dataset.num_episodes=50", "--workers=2"]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "lerobot_sirius", "record", *args], stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL, text=True, env=env, start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 240
    while sealed_episodes(root) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None and sealed_episodes(root) >= 1, "no episode saved in time"
    sealed = sealed_episodes(root)
    os.killpg(proc.pid, signal.SIGINT)
    stdout = proc.communicate(timeout=60)[0]
    check_clean_stop(root, proc, stdout, sealed, "SIGINT")
    assert group_members(proc.pid, wait_s=10) == [], "processes of the recording left behind"


def group_members(group: int, wait_s: float) -> list[str]:
    """Command lines of the processes still in a process group, once it is empty or after ``wait_s``."""
    deadline = time.monotonic() + wait_s
    while True:
        ps = subprocess.run(["ps", "-o", "pid=,args=", "-g", str(group)], capture_output=True, text=True)
        left = [line.strip() for line in ps.stdout.splitlines() if line.strip()]
        if not left or time.monotonic() > deadline:
            return left
        time.sleep(0.2)
