"""`lerobot-sirius stats` and `lerobot-sirius memory` through the installed console script."""

import json
import subprocess

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.cli import main
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.testing.datasets import write_dataset

D, R, I, P = (int(c) for c in DataClass)


def run(*args: str) -> subprocess.CompletedProcess:
    """The installed console script in a real subprocess (exit code, stdout, stderr)."""
    return subprocess.run(["lerobot-sirius", *args], capture_output=True, text=True, timeout=120)


def run_inline(capsys, *args: str) -> subprocess.CompletedProcess:
    """The same entry point in this process (saves the import time of a subprocess)."""
    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)


@pytest.fixture(scope="module")
def rounds_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("data") / "rounds"
    episodes = [[D] * 40] * 2 + [[R] * 30 + [I] * 10] * 3 + [[R] * 35 + [I] * 5] * 3
    return write_dataset(root, episodes, rounds=[0, 0, 1, 1, 1, 2, 2, 2], success=[True] * 7 + [False])


def test_stats_json(rounds_dataset, capsys):
    out = run_inline(capsys, "stats", f"--dataset.root={rounds_dataset}", "--sampler.draws=100000", "--json")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["frames"] == 320 and report["episodes"] == 8 and report["scheme"] == "sirius"
    classes = report["classes"]
    assert set(classes) == {"demo", "robot", "intv", "preintv"}
    assert classes["intv"]["frames"] == 45 and classes["demo"]["frames"] == 80
    assert classes["preintv"]["frames"] == 6 * 15
    assert classes["intv"]["target"] == pytest.approx(0.5)
    assert classes["demo"]["target"] == pytest.approx(classes["demo"]["share"])
    for name, share in report["sampled"].items():
        assert share == pytest.approx(classes[name]["target"], abs=0.01)
    work = report["workload"]
    assert work["intervention_ratio"] == pytest.approx(45 / 240)
    assert work["intervention_frequency"] == pytest.approx(1.0)
    assert work["mean_intervention_length"] == pytest.approx(7.5)
    assert work["team_success_rate"] == pytest.approx(5 / 6)
    assert report["rounds"]["2"]["workload"]["intervention_ratio"] == pytest.approx(15 / 120)
    assert report["rounds"]["0"]["workload"]["intervention_ratio"] is None


def test_stats_table_and_schemes(rounds_dataset, capsys):
    out = run_inline(
        capsys,
        "stats",
        f"--dataset.root={rounds_dataset}",
        "--weighting.scheme=iwr",
        "--weighting.preintv_frames=5",
    )
    assert out.returncode == 0, out.stderr
    assert "scheme=iwr" in out.stdout and "per round" in out.stdout
    report = json.loads(
        run_inline(
            capsys, "stats", f"--dataset.root={rounds_dataset}", "--weighting.preintv_frames=5", "--json"
        ).stdout
    )
    assert report["classes"]["preintv"]["frames"] == 6 * 5


def test_stats_as_robot_counts_a_removed_class_as_robot(rounds_dataset, capsys):
    args = ("stats", f"--dataset.root={rounds_dataset}", "--sampler.draws=50000", "--json")
    plain = json.loads(run_inline(capsys, *args).stdout)
    removed = json.loads(run_inline(capsys, *args, "--weighting.as_robot=[intv]").stdout)
    assert removed["classes"]["intv"]["frames"] == 0 and removed["classes"]["intv"]["target"] == 0
    robot = plain["classes"]["robot"]["frames"] + plain["classes"]["intv"]["frames"]
    assert removed["classes"]["robot"]["frames"] == robot
    assert removed["sampled"]["intv"] == 0 and removed["sampled"]["robot"] > plain["sampled"]["robot"]
    assert removed["workload"] == plain["workload"]
    bad = run_inline(capsys, "stats", f"--dataset.root={rounds_dataset}", "--weighting.as_robot=[robot]")
    assert bad.returncode == 1 and "--weighting.as_robot" in bad.stderr


def test_memory_plan_and_materialise(rounds_dataset, tmp_path, capsys):
    out = run_inline(
        capsys,
        "memory",
        f"--dataset.root={rounds_dataset}",
        "--memory.capacity=5",
        "--memory.strategy=lfi",
        "--json",
    )
    assert out.returncode == 0, out.stderr
    plan = json.loads(out.stdout)
    assert plan["strategy"] == "lfi" and plan["capacity"] == 5
    assert plan["evicted"] == [5, 6, 7]
    assert plan["kept"] == [0, 1, 2, 3, 4]
    out = run_inline(
        capsys,
        "memory",
        f"--dataset.root={rounds_dataset}",
        "--memory.capacity=5",
        "--memory.strategy=mfi",
        f"--output.root={tmp_path / 'mem'}",
    )
    assert out.returncode == 0, out.stderr
    assert "evicted" in out.stdout and "wrote 5 episodes" in out.stdout
    assert LeRobotDataset("local/mem", root=tmp_path / "mem").num_episodes == 5


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["stats", "--dataset.root={missing}"], "not a LeRobot dataset"),
        (["memory", "--dataset.root={root}", "--memory.capacity=1"], "below the 2 protected demo episodes"),
        (["stats", "--dataset.root={root}", "--weighting.scheme=bogus"], "--weighting.scheme"),
        (["stats"], "--dataset.root"),
    ],
)
def test_bad_input_one_line_error(rounds_dataset, tmp_path, capsys, args, message):
    args = [a.format(root=rounds_dataset, missing=tmp_path / "nothing") for a in args]
    out = run_inline(capsys, *args)
    assert out.returncode != 0
    assert message in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_out_of_range_codes_are_rejected(tmp_path):
    root = write_dataset(tmp_path / "ds", [[R] * 5])
    path = next((root / "data").glob("*/*.parquet"))
    frame = pd.read_parquet(path)
    frame["class"] = np.array([1, 1, 9, 1, 1], dtype=np.int64)
    frame.to_parquet(path)
    out = run("stats", f"--dataset.root={root}")
    assert out.returncode == 1
    assert "unknown codes [9]" in out.stderr and str(root) in out.stderr


def test_console_script_exit_codes(rounds_dataset):
    out = run("--help")
    assert out.returncode == 0 and "stats" in out.stdout and "memory" in out.stdout
    assert run("nonsense").returncode == 2
    out = run("memory", f"--dataset.root={rounds_dataset}", "--memory.capacity=1")
    assert out.returncode == 1
    assert out.stderr.strip().splitlines() == [
        "lerobot-sirius memory: error: --memory.capacity=1 is below the 2 protected demo episodes; "
        "raise the capacity or pass --memory.keep_demos=false"
    ]


def test_stats_warns_when_a_class_is_never_learned(tmp_path, capsys):
    # DEMO share 0.6 > 1 - p_intv: sirius clamps P*(robot) to 0
    root = write_dataset(tmp_path / "demo_heavy", [[D] * 60, [R] * 30 + [I] * 10], rounds=[0, 1])
    out = run_inline(capsys, "stats", f"--dataset.root={root}")
    assert out.returncode == 0, out.stderr
    assert "warning: class robot:" in out.stdout and "never learned" in out.stdout
    report = json.loads(run_inline(capsys, "stats", f"--dataset.root={root}", "--json").stdout)
    assert len(report["warnings"]) == 1
    assert json.loads(run_inline(capsys, "stats", f"--dataset.root={root}", "--weighting.p_intv=0.2",
                                 "--json").stdout)["warnings"] == []  # fmt: skip


def test_import_turns_a_lerobot_record_dataset_into_round_zero_demos(tmp_path, capsys):
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
    }
    recorded = LeRobotDataset.create(
        "user/pick", fps=10, features=features, root=tmp_path / "pick", use_videos=False
    )
    rng = np.random.default_rng(0)
    for length in (4, 6):
        for _ in range(length):
            recorded.add_frame(
                {
                    "observation.state": rng.standard_normal(3).astype(np.float32),
                    "action": rng.standard_normal(2).astype(np.float32),
                    "task": "pick",
                }
            )
        recorded.save_episode()
    recorded.finalize()
    out = tmp_path / "round0"
    assert (
        main(
            [
                "import",
                f"--dataset.root={tmp_path / 'pick'}",
                "--dataset.repo_id=user/pick",
                f"--output.root={out}",
            ]
        )
        == 0
    )
    assert "2 episodes, 10 frames, all DEMO, round 0" in capsys.readouterr().out
    labels = read_labels(out)
    assert labels.data_class.tolist() == [DataClass.DEMO] * 10 and labels.round.tolist() == [0] * 10
    before = LeRobotDataset("user/pick", root=tmp_path / "pick")
    after = LeRobotDataset("local/round0", root=out)
    for key in ("observation.state", "action"):
        np.testing.assert_array_equal(np.stack(before.hf_dataset[key]), np.stack(after.hf_dataset[key]))
    assert main(["import", f"--dataset.root={out}", f"--output.root={tmp_path / 'again'}"]) == 1
    assert "already a Sirius round dataset" in capsys.readouterr().err


# What LeRobot 0.7's ``lerobot-rollout --strategy.type=dagger`` adds to the dataset it records.
DAGGER_FEATURES = {"intervention": {"dtype": "bool", "shape": (1,), "names": None}}


def test_the_dagger_feature_is_the_one_lerobot_rollout_records():
    configs = pytest.importorskip("lerobot.rollout.configs", reason="lerobot-rollout is LeRobot 0.7's")
    assert configs.DAggerStrategyConfig().extra_dataset_features() == DAGGER_FEATURES


def test_import_turns_a_dagger_rollout_dataset_into_a_deployment_round(tmp_path, capsys):
    features = {
        "observation.state": {"dtype": "float32", "shape": (3,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
        **DAGGER_FEATURES,
    }
    recorded = LeRobotDataset.create("user/dagger", fps=10, features=features, root=tmp_path / "dagger",
                                     use_videos=False)  # fmt: skip
    flags = [[False] * 20 + [True] * 5 + [False] * 5, [True] * 3 + [False] * 7]
    rng = np.random.default_rng(0)
    for episode in flags:
        for flag in episode:
            recorded.add_frame({"observation.state": rng.standard_normal(3).astype(np.float32),
                                "action": rng.standard_normal(2).astype(np.float32), "task": "pick",
                                "intervention": np.array([flag])})  # fmt: skip
        recorded.save_episode()
    recorded.finalize()
    source = f"--dataset.root={tmp_path / 'dagger'}"
    assert main(["import", source, "--dataset.repo_id=user/dagger", f"--output.root={tmp_path / 'x'}"]) == 1
    assert "give --round=N" in capsys.readouterr().err
    out = tmp_path / "round2"
    assert main(["import", source, "--dataset.repo_id=user/dagger", f"--output.root={out}", "--round=2",
                 "--preintv_frames=4"]) == 0  # fmt: skip
    assert "2 episodes, 40 frames, 8 INTV, round 2" in capsys.readouterr().out
    labels = read_labels(out)
    first = [R] * 16 + [P] * 4 + [I] * 5 + [R] * 5
    assert labels.data_class.tolist() == first + [I] * 3 + [R] * 7  # no PREINTV before frame 0
    assert labels.round.tolist() == [2] * 40
    kept = LeRobotDataset("local/round2", root=out).hf_dataset["intervention"]
    assert [bool(np.asarray(v).reshape(-1)[0]) for v in kept] == flags[0] + flags[1]
