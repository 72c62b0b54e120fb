"""`lerobot-sirius rounds` end to end on the tiny Lift config, and resuming after a kill."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from PIL import Image

from lerobot_sirius.commands.rounds import banner, parse_args
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_columns, read_episodes, read_labels
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.plateau import plateau_text
from lerobot_sirius.rounds.report import RESULT_FIELDS
from lerobot_sirius.rounds.stages import ensure_demos, record_stage

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "lift_tiny.yaml"


def rounds_command(out: Path, *flags: str, config: Path = CONFIG) -> list[str]:
    return [
        sys.executable,
        "-m",
        "lerobot_sirius",
        "rounds",
        f"--config_path={config}",
        f"--output_dir={out}",
        *flags,
    ]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> tuple[Path, subprocess.CompletedProcess]:
    out = tmp_path_factory.mktemp("rounds") / "run"
    done = subprocess.run(rounds_command(out), capture_output=True, text=True, timeout=600)
    return out, done


def test_tiny_run_writes_every_output(finished_run):
    out, done = finished_run
    assert done.returncode == 0, done.stderr[-3000:]
    assert "policy_003" in done.stdout and "team success" in done.stdout
    demos = read_labels(out / "rounds" / "round_000")
    assert set(demos.data_class.tolist()) == {DataClass.DEMO}
    for r in (1, 2):
        labels = read_labels(out / "rounds" / f"round_{r:03d}")
        assert DataClass.DEMO not in labels.data_class
        # on the tiny config's 120-step horizon the operator finds time short and acts from the start
        assert DataClass.INTV in labels.data_class
        assert set(labels.round.tolist()) == {r}
        assert LeRobotDataset(f"local/r{r}", root=out / "rounds" / f"round_{r:03d}").num_episodes == 2
    for r in (0, 1, 2):
        memory = read_episodes(out / "memory" / f"round_{r:03d}")
        assert len(memory) <= 4
        assert memory.is_demo.sum() == 3  # demos are protected
    results = json.loads((out / "results.json").read_text())
    assert results["method"] == "sirius" and results["num_rounds"] == 2
    # the experiments' protocol: round r is collected by pi_r
    assert results["protocol"] == "rounds"
    assert [row["deployed_policy"] for row in results["rounds"]] == [None, "policy_001", "policy_002"]
    for r in (1, 2):
        row, episodes = results["rounds"][r], read_episodes(out / "rounds" / f"round_{r:03d}")
        assert episodes.success.all()  # failed team episodes never enter the data...
        assert row["attempts"] == len(episodes) + row["dropped_failed"]  # ...but are counted
        assert row["team_success_rate"] == pytest.approx(len(episodes) / row["attempts"])
    assert [row["round"] for row in results["rounds"]] == [0, 1, 2]
    for row in results["rounds"]:
        assert set(RESULT_FIELDS) <= set(row)
        assert 0.0 <= row["success_ci"][0] <= row["success_rate"] <= row["success_ci"][1] <= 1.0
    assert results["rounds"][0]["intervention_ratio"] is None
    assert results["rounds"][2]["intervention_ratio"] > 0
    assert results["rounds"][2]["memory_episodes"] == 4
    for name in (
        "success",
        "intervention_ratio",
        "intervention_frequency_length",
        "timelines_round_001",
        "timelines_round_002",
        "overview",
    ):
        image = Image.open(out / "plots" / f"{name}.png")
        assert image.width > 100 and image.height > 100
    assert (out / "rounds.rrd").stat().st_size > 1000
    trained = [json.loads((out / "stages" / f"train_policy_{k:03d}.json").read_text()) for k in (1, 2, 3)]
    assert [t["steps"] for t in trained] == [30, 30, 30]  # every policy from a fresh initialisation
    for k in (1, 2, 3):
        policy = BCRNNPolicy.from_pretrained(
            out / "policies" / f"policy_{k:03d}" / "checkpoints" / "last" / "pretrained_model"
        )
        # the sizes of configs/lift_tiny.yaml, and the inputs of the recorded low-dim dataset
        assert (policy.config.rnn_hidden_dim, policy.config.rnn_num_layers) == (64, 1)
        assert set(policy.config.input_features) == {"observation.state", "observation.environment_state"}


def test_rounds_run_lerobots_act_end_to_end(tmp_path):
    out = tmp_path / "act"
    done = subprocess.run(rounds_command(out, config=CONFIG.with_name("lift_tiny_act.yaml")),
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((out / "results.json").read_text())
    assert [r["round"] for r in results["rounds"]] == [0, 1, 2]
    for name in ("policy_001", "policy_002", "policy_003"):
        saved = json.loads((out / "policies" / name / "checkpoints" / "last" / "pretrained_model"
                            / "config.json").read_text())  # fmt: skip
        assert saved["type"] == "act" and saved["chunk_size"] == 8
    assert DataClass.INTV in read_labels(out / "rounds" / "round_001").data_class


def plain_lerobot_copy(sirius_root: Path, out: Path) -> Path:
    """The dataset as ``lerobot-record`` would have written it: no ``class`` or ``round`` column, and
    no stats of them in the episodes metadata (LeRobot 0.4.4's ``modify_features`` keeps those)."""
    from lerobot.datasets.dataset_tools import modify_features

    dataset = LeRobotDataset("local/source", root=sirius_root)
    modify_features(dataset, remove_features=["class", "round"], output_dir=out, repo_id="local/plain")
    for path in (out / "meta" / "episodes").glob("*/*.parquet"):
        table = pq.read_table(path)
        stale = [name for name in table.column_names if name.startswith(("stats/class/", "stats/round/"))]
        pq.write_table(table.drop(stale), path)
    return out


def test_rounds_start_from_a_lerobot_record_dataset_and_the_users_trained_policy(finished_run, tmp_path):
    source, _ = finished_run
    demos = plain_lerobot_copy(source / "rounds" / "round_000", tmp_path / "plain")
    given = source / "policies" / "policy_001" / "checkpoints" / "last" / "pretrained_model"
    out = tmp_path / "given"
    flags = [f"--warm_start.dataset={demos}", f"--warm_start.policy={given}", "--rounds=1", "--rerun=false"]
    done = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    round0 = read_labels(out / "rounds" / "round_000")
    assert set(round0.data_class.tolist()) == {DataClass.DEMO} and set(round0.round.tolist()) == {0}
    pi_1 = out / "policies" / "policy_001" / "checkpoints" / "last" / "pretrained_model"
    assert (pi_1 / "model.safetensors").read_bytes() == (given / "model.safetensors").read_bytes()
    assert json.loads((out / "stages" / "train_policy_001.json").read_text())["given"] == str(given)
    deployed = json.loads((out / "stages" / "record_round_001.json").read_text())
    assert deployed["deployed_policy"] == "policy_001" and (out / "policies" / "policy_002").is_dir()


def test_rounds_recorded_on_two_workers_hold_the_same_episodes(finished_run, tmp_path):
    """--deployment.workers=2: the demos and pi_1's round are the one-worker run's, frame for frame."""
    source, _ = finished_run
    out = tmp_path / "two_workers"
    command = rounds_command(out, "--rounds=1", "--deployment.workers=2", "--rerun=false")
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    columns = ["observation.state", "action", "class", "episode_index", "frame_index"]
    for r in (0, 1):
        name = f"round_{r:03d}"
        got, want = (read_columns(run / "rounds" / name, columns) for run in (out, source))
        for column in columns:
            np.testing.assert_array_equal(np.asarray(got[column]), np.asarray(want[column]), err_msg=name)
        logs = [(run / "rounds" / f"{name}.outcomes.jsonl").read_text().splitlines() for run in (out, source)]
        attempts = [[{k: v for k, v in json.loads(x).items() if k != "policy"} for x in log] for log in logs]
        assert attempts[0] == attempts[1], name


def test_iql_is_a_method_trained_on_another_runs_rounds(finished_run, tmp_path):
    source, _ = finished_run
    text = CONFIG.read_text()
    policy = text[text.index("policy:") : text.index("warm_start:")]
    config = tmp_path / "iql.yaml"
    config.write_text(text.replace(policy, "policy:\n  type: iql\n  device: cpu\n  hidden_dims: [32, 32]\n"))
    out = tmp_path / "iql"
    flags = [f"--data.from={source}", "--method=iql", "--rounds=1", "--rerun=false"]
    command = rounds_command(out, *flags, config=config)
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads((out / "results.json").read_text())["method"] == "iql"
    for k in (1, 2):
        pretrained = out / "policies" / f"policy_{k:03d}" / "checkpoints" / "last" / "pretrained_model"
        assert json.loads((pretrained / "config.json").read_text())["type"] == "iql"
        saved = json.loads((pretrained / "sirius_train_config.json").read_text())
        assert saved["weighting"]["scheme"] == "uniform"
    bad = rounds_command(tmp_path / "bad", "--method=iql")
    mismatch = subprocess.run(bad, capture_output=True, text=True, timeout=120)
    assert mismatch.returncode != 0 and "the iql method and the iql policy go together" in mismatch.stderr


def test_data_from_trains_iwr_fine_tuned_on_another_runs_rounds(finished_run, tmp_path):
    source, _ = finished_run
    out = tmp_path / "iwr"
    flags = [f"--data.from={source}", "--method=iwr", "--train.init_from_previous=true",
             "--train.finetune_steps=20", "--rerun=false", "--train.save_freq=10",
             "--eval.checkpoints=all", "--eval.selection_episodes=2", "--eval.top_k=2"]  # fmt: skip
    done = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert not (out / "rounds").exists()  # nothing recorded: the source's rounds are reused
    results = json.loads((out / "results.json").read_text())
    assert results["method"] == "iwr" and results["data_from"] == str(source)
    for r in (0, 1, 2):
        assert len(read_episodes(out / "memory" / f"round_{r:03d}")) == len(
            read_episodes(source / "memory" / f"round_{r:03d}")
        )
    trained = [json.loads((out / "stages" / f"train_policy_{k:03d}.json").read_text()) for k in (1, 2, 3)]
    assert [t["steps"] for t in trained] == [30, 20, 20]  # pi_2, pi_3 fine-tune their predecessor
    for k in (1, 2, 3):
        pretrained = out / "policies" / f"policy_{k:03d}" / "checkpoints" / "last" / "pretrained_model"
        saved = json.loads((pretrained / "sirius_train_config.json").read_text())
        assert saved["weighting"]["scheme"] == "iwr"
        started_from = saved["policy"]["pretrained_path"]
        assert (started_from is None) == (k == 1)
        if k > 1:
            assert f"policy_{k - 1:03d}" in started_from
    # every checkpoint tried on selection seeds, the best two reported on other seeds, the best deployed
    for k in (1, 2, 3):
        evaluation = json.loads((out / "eval" / f"policy_{k:03d}.json").read_text())
        assert len(evaluation["selection"]) == (3 if k == 1 else 2)
        selection_seeds = {e["seed"] for s in evaluation["selection"] for e in s["episodes"]}
        report_seeds = {e["seed"] for r in evaluation["report"] for e in r["episodes"]}
        assert selection_seeds and report_seeds and not selection_seeds & report_seeds
        best = max(enumerate(evaluation["selection"]), key=lambda i: (i[1]["success_rate"], i[0]))[1]
        marker = json.loads((out / "stages" / f"eval_policy_{k:03d}.json").read_text())
        assert marker["deployed"] == best["checkpoint"] == evaluation["report"][0]["checkpoint"]


@pytest.mark.parametrize(("method", "scheme"), [("sirius", "sirius"), ("iwr", "iwr"), ("bc", "uniform")])
def test_method_picks_the_weighting_scheme(method, scheme):
    assert parse_args([f"--config_path={CONFIG}", f"--method={method}"]).weighting.scheme == scheme


def test_the_run_time_estimate_counts_training_windows_not_steps():
    def minutes(*flags: str) -> float:
        return parse_args([f"--config_path={CONFIG}", *flags]).estimated_minutes()

    # a batch 4 times as large trains 4 times the windows per step, so its training takes 4 times as long
    base, wider = minutes("--train.batch_size=8"), minutes("--train.batch_size=32")
    cfg = parse_args([f"--config_path={CONFIG}", "--train.batch_size=8"])
    training = (cfg.rounds + 1) * cfg.train.steps * 8 / cfg.pace.train_samples_per_s / 60
    assert training > 0 and wider - base == pytest.approx(3 * training)
    assert f"expected run time: about {base:.0f} min" in banner(cfg)


def test_the_quickstart_banner_estimate_is_within_a_quarter_of_the_time_the_readme_states():
    readme = (CONFIG.parents[1] / "README.md").read_text()
    stated = float(re.search(r"\(measured ([\d.]+) min on a 2-core CPU", readme).group(1))
    cfg = parse_args([f"--config_path={CONFIG.parent / 'quickstart.yaml'}"])
    estimate = cfg.estimated_minutes()
    assert abs(estimate - stated) <= 0.25 * stated, (estimate, stated)
    assert f"expected run time: about {estimate:.0f} min on a 2-core CPU" in banner(cfg)


def test_the_banner_says_whether_pi_1_trains_to_its_measured_plateau(tmp_path):
    """On, off and beyond the grid of a measured setting, by steps and by passes over the memory."""
    quick = parse_args([f"--config_path={CONFIG.parent / 'quickstart.yaml'}"])
    measured = {
        "task": "NutAssemblySquare", "num_demos": 30, "demo_frames": 4000, "rnn_num_layers": 2,
        "rnn_hidden_dim": quick.policy.rnn_hidden_dim, "optimizer_lr": quick.policy.optimizer_lr,
        "batch_size": 64, "plateau_samples": 512_000, "training_seeds": 2, "largest_samples": 1_024_000,
    }  # fmt: skip
    path = tmp_path / "plateaus.json"

    def text(*flags: str, **changes) -> str:
        path.write_text(json.dumps({"settings": [measured | changes]}))
        cfg = parse_args([f"--config_path={CONFIG.parent / 'quickstart.yaml'}", *flags])
        return plateau_text(cfg, path)

    assert "pi_1 trains 256k windows, OFF the plateau" in text() and "a smoke run" in text()
    assert "on the plateau" in text("--train.steps=8000") and "(from 512k, 2 training seeds)" in text()
    assert "512k windows, on the plateau" in text("--train.epochs=128", "--train.max_steps=9000")
    assert "OFF the plateau" in text("--train.epochs=128", "--train.max_steps=4000")
    assert "not plateaued within the 1024k" in text("--train.steps=16000", plateau_samples=None)
    assert "none measured" in text("--train.batch_size=16")
    assert "none measured" in text("--policy.rnn_hidden_dim=64")
    assert "none measured" in text("--warm_start.num_demos=10")
    assert plateau_text(quick, tmp_path / "absent.json").startswith("  learning curve: none measured")


def test_evaluation_files_name_checkpoints_relative_to_the_run(finished_run):
    out, _ = finished_run
    for k in (1, 2, 3):
        report = json.loads((out / "eval" / f"policy_{k:03d}.json").read_text())["report"][0]
        named = f"policies/policy_{k:03d}/checkpoints/last/pretrained_model"
        assert report["checkpoint"] == report["policy"] == named
        assert RunLayout(out).deployed_policy(k) == out / named
    marker = json.loads((out / "stages" / "record_round_001.json").read_text())
    assert marker["deployed_checkpoint"] == "policies/policy_001/checkpoints/last/pretrained_model"


def test_the_console_is_banner_bars_a_line_per_stage_and_the_table(tmp_path):
    """Evaluation workers print robosuite's import notes and LeRobot logs at INFO; without --verbose
    none of it reaches the console, with it everything does."""
    flags = ["--rounds=1", "--train.steps=20", "--eval.n_episodes=2", "--eval.n_workers=2", "--rerun=false"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
    quiet = subprocess.run(rounds_command(tmp_path / "quiet", *flags), capture_output=True, text=True,
                           timeout=600, env=env)  # fmt: skip
    assert quiet.returncode == 0, quiet.stderr[-3000:]
    console = quiet.stdout + quiet.stderr.replace("\r", "\n")
    noise = ("robosuite", "macro file", "Loading weights", "INFO ", "WARNING", "Controls:")
    assert not [line for line in console.splitlines() if any(n in line for n in noise)]
    stages = ["record_round_000", "memory_round_000", "train_policy_001", "eval_policy_001",
              "record_round_001", "memory_round_001", "train_policy_002", "eval_policy_002"]  # fmt: skip
    said = [line.split(":")[0] for line in quiet.stdout.splitlines() if ": " in line and line[0] != " "]
    assert said[1:9] == stages, quiet.stdout
    drawn = quiet.stderr.replace("\r", "\n").splitlines()
    bars = {line.split(":")[0].strip() for line in drawn if line.strip()}
    assert bars <= {"round 0", "round 1", "train", "eval episodes", "rollout"}, bars
    # The warm start's policy alone (demos, pi_1 trained and evaluated on 2 workers) shows the same notes.
    loud = ["--rounds=0", *flags[1:], "--verbose"]
    verbose = subprocess.run(rounds_command(tmp_path / "verbose", *loud), capture_output=True, text=True,
                             timeout=600, env=env)  # fmt: skip
    assert verbose.returncode == 0, verbose.stderr[-3000:]
    shown = verbose.stdout + verbose.stderr
    assert "No private macro file found" in shown and "Loading weights" in shown, shown[-3000:]


def test_a_budget_in_passes_over_the_memory_and_the_last_checkpoints_evaluated_on_the_same_trials(tmp_path):
    """Each policy trains its passes over the memory; its last checkpoints are evaluated on the same
    trials, and a stopped evaluation resumes from the checkpoints it had finished (of the same weights)."""
    out = tmp_path / "run"
    flags = ["--rounds=1", "--train.epochs=2", "--train.max_steps=40", "--train.save_freq=6", "--rerun=false",
             "--eval.checkpoints=last_k", "--eval.last_k=3", "--eval.n_episodes=4"]  # fmt: skip
    done = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "2 passes over the memory (batch 8, at most 40 steps) per policy" in done.stdout
    layout = RunLayout(out)
    for k in (1, 2):
        frames = layout.info(f"memory_round_{k - 1:03d}")["frames"]
        assert layout.info(f"train_policy_{k:03d}")["steps"] == min(40, -(-2 * frames // 8))
        evaluation = json.loads(layout.eval_result(k).read_text())
        steps = [int(Path(r["checkpoint"]).parent.name) for r in evaluation["report"]]
        assert len(steps) == 3 and steps == sorted(steps, reverse=True)  # the last first: deployed
        marker = layout.info(f"eval_policy_{k:03d}")
        assert layout.deployed_policy(k) == out / evaluation["report"][0]["checkpoint"]
        outcomes = [[e["success"] for e in r["episodes"]] for r in evaluation["report"][::-1]]
        assert marker["checkpoint_success"] == [sum(o) / 4 for o in outcomes]
        assert marker["success_rate"] == pytest.approx(sum(map(sum, outcomes)) / 12)
        gain = sum(outcomes[-1]) / 4 - sum(outcomes[0]) / 4
        assert marker["learning_gain"]["mean"] == pytest.approx(gain)
        # The flag's rule is tested on constructed curves (test_learning_rules.py); here it is set.
        assert isinstance(marker["still_learning"], bool)
    rows = json.loads(layout.results.read_text())["rounds"]
    assert [row["still_learning"] for row in rows] == [layout.info(f"eval_policy_{k:03d}")["still_learning"]
                                                        for k in (1, 2)]  # fmt: skip
    # An evaluation stopped after two of its checkpoints redoes only the third: each checkpoint's
    # trials are kept as soon as they end, and read back.
    cached = sorted((out / "eval" / "policy_002").glob("*.json"))
    assert len(cached) == 3
    before = layout.info("eval_policy_002")
    for path in (layout.marker("eval_policy_002"), layout.eval_result(2), cached[0]):
        path.unlink()
    stamps = {p: p.stat().st_mtime_ns for p in cached[1:]}
    again = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in cached[1:]} == stamps and cached[0].is_file()
    assert layout.info("eval_policy_002") == before
    # A cached evaluation of other weights than the checkpoint holds now (a policy trained again) is
    # not read back: that checkpoint is evaluated again.
    stale = {**json.loads(cached[1].read_text()), "weights_sha256": "0" * 64}
    cached[1].write_text(json.dumps(stale))
    for path in (layout.marker("eval_policy_002"), layout.eval_result(2)):
        path.unlink()
    kept = cached[2].stat().st_mtime_ns
    again = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert json.loads(cached[1].read_text())["weights_sha256"] != "0" * 64
    assert cached[2].stat().st_mtime_ns == kept and layout.info("eval_policy_002") == before


def test_rerun_of_a_finished_run_redoes_nothing(finished_run):
    out, _ = finished_run
    stamps = {p: p.stat().st_mtime_ns for p in (out / "stages").iterdir()}
    again = subprocess.run(rounds_command(out, "--rerun=false"), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in (out / "stages").iterdir()} == stamps


def test_kill_after_first_round_then_resume(tmp_path):
    out = tmp_path / "run"
    marker = out / "stages" / "memory_round_001.json"
    proc = subprocess.Popen(
        rounds_command(out, "--protocol=parallel"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 400
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    assert marker.exists(), "round 1 never finished"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    round1 = out / "rounds" / "round_001"
    files = {p: p.stat().st_mtime_ns for p in round1.rglob("*") if p.is_file()}
    command = rounds_command(out, "--protocol=parallel", "--rerun=false")
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert {p: p.stat().st_mtime_ns for p in round1.rglob("*") if p.is_file()} == files
    results = json.loads((out / "results.json").read_text())
    assert [row["round"] for row in results["rounds"]] == [0, 1, 2]
    assert (out / "stages" / "eval_policy_003.json").exists()
    # Algorithm 1: round 2 is collected by pi_1 while pi_2 trains
    assert results["protocol"] == "parallel"
    assert [row["deployed_policy"] for row in results["rounds"]] == [None, "policy_001", "policy_001"]


def test_a_kill_while_the_demo_dataset_was_created_records_it_afresh(tmp_path):
    out = tmp_path / "run"
    cfg = parse_args([f"--config_path={CONFIG}", f"--output_dir={out}", "--warm_start.num_demos=1"])
    layout = RunLayout(cfg.output_dir)
    root = layout.round_dataset(0)
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("")  # LeRobot was writing it when the kill came; nothing sealed
    ensure_demos(cfg, layout)
    assert len(read_episodes(root)) == 1 and layout.done(record_stage(0))


@pytest.mark.slow
def test_the_risk_predictor_is_refitted_each_round_and_its_requests_are_stored_and_reported(tmp_path):
    """``--risk.retrain``: round 2 deploys a predictor fitted on memory 1; its requests are in the
    round dataset (``help_request``) and the outcomes log, and the help table reports them (about 3
    minutes on 2 cores)."""
    out = tmp_path / "run"
    flags = ["--rounds=2", "--env.episode_length=300", "--memory.capacity=20", "--deployment.num_episodes=2",
             "--risk.retrain=true", "--risk.train.steps=100", "--eval.n_episodes=1",
             "--rerun=false"]  # fmt: skip
    done = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-3000:]
    layout = RunLayout(out)
    assert not layout.marker("risk_001").exists() and layout.done("risk_002")
    assert (layout.risk_run(2) / "pretrained_model" / "model.safetensors").is_file()
    columns = ["episode_index", "help_request"]
    flags_of = {r: read_columns(layout.round_dataset(r), columns) for r in (0, 1, 2)}
    assert not flags_of[0]["help_request"].any() and not flags_of[1]["help_request"].any()
    saved = [json.loads(line) for line in layout.outcomes(2).read_text().splitlines()]
    saved = [e for e in saved if e["saved"]]
    requested = flags_of[2]["help_request"].reshape(-1).astype(int)
    episode = flags_of[2]["episode_index"].reshape(-1)
    onsets = [int((np.diff(np.r_[0, requested[episode == e]]) == 1).sum()) for e in np.unique(episode)]
    assert onsets == [e["help_requests"] for e in saved] and sum(onsets) > 0
    rows = json.loads(layout.results.read_text())["rounds"]
    assert rows[1]["risk_auroc"] is None and rows[2]["risk_auroc"] == layout.info("risk_002")["auroc"]
    assert rows[2]["attention"] == 1.0 and rows[2]["help_requests_per_attempt"] > 0
    assert "help requests (docs/risk.md)" in done.stdout and "risk AUROC" in done.stdout
