"""``lerobot-sirius record`` in simulation: demonstrations, gated deployment, resume, refusal, signals.

Everything runs on robosuite Lift with low-dim observations and short horizons, with the simulated
operator; the kill tests run the real command in subprocesses and send real signals.
"""

import contextlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import rrd as rrd_file
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors

from lerobot_sirius.cli import main
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_columns, read_episodes, read_labels
from lerobot_sirius.data.video import decoding_backend
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.envs.robosuite_env import ENV_STATE_DIMS, STATE_NAMES
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.recording import RecordConfig, record
from lerobot_sirius.recording.config import DisplayConfig, RecordDatasetConfig, StopConfig
from lerobot_sirius.recording.live_view import CLASS_ENTITY, HELP_ENTITY, HELP_LOG_ENTITY, INTV_COUNT_ENTITY
from lerobot_sirius.recording.writer import RoundWriter, repair
from lerobot_sirius.references import PolicyRef
from lerobot_sirius.risk.model import RiskModel, RiskModelConfig
from lerobot_sirius.robots import RobosuiteRobotConfig
from lerobot_sirius.teleop.simulated import SimulatedOperatorConfig
from lerobot_sirius.testing.datasets import low_dim_features
from lerobot_sirius.testing.fakes import FakeFollowerConfig, ScriptedOperatorConfig
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train

ROBOT_ARGS = ["--robot.type=robosuite_sim", "--robot.task=Lift"]
KILL_HORIZON = "--robot.horizon=30"  # 1.5 s episodes at 20 fps
PREINTV = 15


def lift_env(horizon: int = 80) -> RobosuiteEnvConfig:
    return RobosuiteEnvConfig(task="Lift", episode_length=horizon, render_mode=None)


def lift_robot(task: str = "Lift", horizon: int = 80) -> RobosuiteRobotConfig:
    return RobosuiteRobotConfig(task=task, horizon=horizon)


def operator(quick: bool = False) -> SimulatedOperatorConfig:
    """The simulated operator; ``quick`` makes it step in soon, so a short episode holds interventions."""
    if quick:
        return SimulatedOperatorConfig(task="Lift", reaction_frames=3, no_progress_frames=8)
    return SimulatedOperatorConfig(task="Lift")


def run(root: Path, env=None, robot=None, teleop=None, policy: Path | None = None, **options) -> dict:
    """``record`` called from Python, as the rounds command does; ``options`` go to RecordConfig."""
    dataset = {k.removeprefix("dataset_"): options.pop(k) for k in list(options) if k.startswith("dataset_")}
    cfg = RecordConfig(
        env=env,
        robot=robot,
        teleop=teleop or operator(),
        policy=PolicyRef(path=policy),
        dataset=RecordDatasetConfig(root=root, **dataset),
        **options,
    )
    return record(cfg)


def classes_of(root: Path) -> dict[int, np.ndarray]:
    labels = read_labels(root)
    return {int(e): labels.data_class[labels.episode_index == e] for e in np.unique(labels.episode_index)}


def episode_columns(root: Path, episodes: list[int]) -> dict[int, np.ndarray]:
    """Actions of the given episodes, read with plain LeRobotDataset."""
    ds = LeRobotDataset("local/check", root=root)
    actions = ds.hf_dataset.with_format("numpy")["action"]
    index = np.asarray(ds.hf_dataset["episode_index"])
    return {e: np.asarray(actions)[index == e] for e in episodes}


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("rec") / "demos"
    summary = run(root, env=lift_env(), dataset_num_episodes=2)
    return root, summary


@pytest.fixture(scope="module")
def weak_policy(tmp_path_factory) -> Path:
    """A randomly initialised small bc_rnn, saved the LeRobot way: deliberately weak."""
    torch.manual_seed(0)
    n_state, n_env = len(STATE_NAMES), ENV_STATE_DIMS["Lift"]
    config = BCRNNConfig(
        device="cpu",
        rnn_hidden_dim=16,
        rnn_num_layers=1,
        input_features={
            "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(n_state,)),
            "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(n_env,)),
        },
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(7,))},
    )
    policy = BCRNNPolicy(config)
    stats = {
        "observation.state": {"mean": torch.zeros(n_state), "std": torch.ones(n_state)},
        "observation.environment_state": {"mean": torch.zeros(n_env), "std": torch.ones(n_env)},
        "action": {"min": -torch.ones(7), "max": torch.ones(7)},
    }
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    path = tmp_path_factory.mktemp("policy")
    for part in (policy, pre, post):
        part.save_pretrained(path)
    return path


def test_demonstrations_are_demo_round_zero_and_load(demos):
    root, summary = demos
    assert summary["mode"] == "demonstration" and summary["episodes_saved"] == 2
    assert summary["class_counts"]["demo"] == summary["frames"] > 0
    assert summary["successes"] == 2  # the expert solves Lift
    labels = read_labels(root)
    assert (labels.data_class == DataClass.DEMO).all() and (labels.round == 0).all()
    ds = LeRobotDataset("local/demos", root=root)
    assert ds.num_episodes == 2 and len(ds) == summary["frames"]
    last = ds[len(ds) - 1]
    assert bool(last["next.success"]) and bool(last["next.done"])


def expected_preintv(raw: np.ndarray, window: int) -> set[int]:
    """The PREINTV rule of docs/architecture.md, written out: up to ``window`` ROBOT frames before each
    intervention start."""
    marked = set()
    for i in range(1, raw.size):
        if raw[i] == DataClass.INTV and raw[i - 1] != DataClass.INTV:
            j = i - 1
            while j >= 0 and i - j <= window and raw[j] != DataClass.INTV:
                if raw[j] == DataClass.ROBOT:
                    marked.add(j)
                j -= 1
    return marked


def test_deployment_labels_robot_intv_and_preintv(tmp_path, weak_policy):
    root, rrd = tmp_path / "round1", tmp_path / "live.rrd"
    summary = run(
        root, env=lift_env(horizon=200), teleop=operator(quick=True), policy=weak_policy, dataset_round=1,
        dataset_num_episodes=3, stop=StopConfig(intv_frames=1), display=DisplayConfig(save=rrd),
    )  # fmt: skip
    assert summary["mode"] == "deployment" and summary["stopped_by"] == "stop.intv_frames"
    assert summary["episodes_saved"] == 1 and summary["round_intv_frames"] >= 1
    classes = classes_of(root)[0]
    # the quick operator steps in within a few frames; those robot frames become PREINTV
    assert {DataClass.INTV, DataClass.PREINTV} <= set(classes.tolist())
    assert DataClass.DEMO not in classes
    raw = np.where(classes == DataClass.PREINTV, DataClass.ROBOT, classes)
    assert set(np.flatnonzero(classes == DataClass.PREINTV).tolist()) == expected_preintv(raw, PREINTV)
    labels = read_labels(root)
    assert (labels.round == 1).all() and labels.success is not None
    ds = LeRobotDataset("local/round1", root=root)
    assert len(ds) == classes.size and int(ds[0]["class"]) == classes[0]
    frames, _ = rrd_file.indexed(rrd, f"/{INTV_COUNT_ENTITY}", "Scalars:scalars", "frame")
    assert frames.size == classes.size
    logged, _ = rrd_file.indexed(rrd, f"/{CLASS_ENTITY}", "Scalars:scalars", "frame")
    assert logged.size == classes.size


def test_the_recurrent_state_steps_once_a_frame_through_takeovers_and_hand_backs(
    tmp_path, weak_policy, monkeypatch
):
    """bc_rnn's LSTM follows the episode one step per frame, the operator's and the hand-back's
    included, so its reset every seq_length steps stays on the frames training saw."""
    steps = []  # the policy's step counter after each time it is asked
    select_action = BCRNNPolicy.select_action

    def counted(self, batch, *args, **kwargs):
        action = select_action(self, batch, *args, **kwargs)
        steps.append(self._steps)
        return action

    monkeypatch.setattr(BCRNNPolicy, "select_action", counted)
    takeover = ScriptedOperatorConfig(takeovers=[(3, 6), (9, 12)], action=(0.0,) * 6 + (-1.0,))
    summary = run(tmp_path / "round1", robot=lift_robot(horizon=20), teleop=takeover, policy=weak_policy,
                  dataset_round=1, dataset_num_episodes=1, dataset_keep_failed=True)  # fmt: skip
    assert summary["episodes_saved"] == 1
    classes = classes_of(tmp_path / "round1")[0]
    assert (classes == DataClass.INTV).sum() == 6 and len(classes) == 20
    assert steps == list(range(1, 21))


def test_a_deployment_depends_on_its_seed_only(tmp_path, weak_policy):
    """The policy's sampling is seeded per episode: whatever ran before, the same seed records the same
    actions (methods deploying the same policy then record the same round)."""
    actions = []
    for name in ("first", "second"):
        torch.rand(1000)  # some other work moved the global RNG in between
        run(tmp_path / name, env=lift_env(horizon=160), teleop=operator(), policy=weak_policy,
            dataset_round=1, dataset_num_episodes=1, dataset_keep_failed=True, seed=7)  # fmt: skip
        actions.append(np.asarray(episode_columns(tmp_path / name, [0])[0]))
    np.testing.assert_array_equal(actions[0], actions[1])


def test_failed_episodes_are_dropped_counted_and_logged_and_seeds_continue(tmp_path):
    root, log = tmp_path / "demos", tmp_path / "outcomes.jsonl"
    # 10 steps are too few for the expert to lift the cube: every attempt fails and is dropped
    short = run(root, env=lift_env(horizon=10), dataset_num_episodes=2, dataset_keep_failed=False,
                outcomes_log=log)  # fmt: skip
    assert short["stopped_by"] == "too_many_failures" and short["dropped_failed"] == 3
    assert short["episodes_saved"] == 0 and not root.exists()  # an empty dataset is not left behind
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [(e["seed"], e["saved"], e["success"]) for e in lines] == [
        (0, False, False),
        (1, False, False),
        (2, False, False),
    ]
    done = run(root, env=lift_env(horizon=80), dataset_num_episodes=2, dataset_keep_failed=False,
               outcomes_log=log)  # fmt: skip
    assert done["episodes_saved"] == 2 and done["dropped_failed"] == 0
    lines = [json.loads(line) for line in log.read_text().splitlines()]
    assert [e["seed"] for e in lines] == [0, 1, 2, 3, 4] and all(e["saved"] for e in lines[3:])
    assert read_episodes(root).success.all()


def test_robot_type_runs_the_same_loop_as_the_gym_path(tmp_path, demos):
    root, _ = demos
    other = tmp_path / "robot_path"
    run(other, robot=lift_robot(), dataset_num_episodes=1)
    np.testing.assert_array_equal(episode_columns(other, [0])[0], episode_columns(root, [0])[0])


def test_existing_dataset_is_refused_without_resume(demos):
    root, _ = demos
    with pytest.raises(SiriusDataError, match="--resume"):
        run(root, robot=lift_robot())


def test_resume_appends_and_keeps_saved_episodes(tmp_path, demos):
    source, _ = demos
    root = tmp_path / "resumed"
    shutil.copytree(source, root)
    before = episode_columns(root, [0, 1])
    summary = run(root, robot=lift_robot(), resume=True, dataset_num_episodes=1)
    assert summary["episode_indices"] == [2]
    after = episode_columns(root, [0, 1, 2])
    for e in (0, 1):
        np.testing.assert_array_equal(after[e], before[e])
    assert LeRobotDataset("local/resumed", root=root).num_episodes == 3


def test_repair_restores_an_info_json_emptied_by_a_kill(tmp_path, demos):
    source, summary = demos
    root = tmp_path / "emptied"
    shutil.copytree(source, root)
    (root / "meta" / "info.json").write_text("")  # LeRobot was rewriting it in place when the kill came
    assert repair(root) == []  # reading info.json put the sealed copy back; nothing else to fix
    ds = LeRobotDataset("local/emptied", root=root)
    assert ds.num_episodes == 2 and len(ds) == summary["frames"]
    (root / "meta" / "info.json").write_text("")
    assert run(root, env=lift_env(), resume=True, dataset_num_episodes=1)["episodes_saved"] == 1


def test_a_kill_in_the_first_save_leaves_a_dataset_that_starts_afresh(tmp_path):
    root = tmp_path / "first_save"
    cfg = RecordDatasetConfig(repo_id="local/first_save", root=root, round=0, video=False)
    RoundWriter.open(cfg, low_dim_features(), "synthetic", resume=False)  # killed before its first save ended
    data = root / "data" / "chunk-000"
    data.mkdir(parents=True)
    (data / "file-000.parquet").write_bytes(b"PAR1")  # LeRobot had begun the episode's data file
    (root / "meta" / "info.json").write_text("")  # and was rewriting info.json in place
    writer = RoundWriter.open(cfg, low_dim_features(), "synthetic", resume=True)
    for _ in range(5):
        frame = {"observation.state": np.zeros(9, np.float32), "action": np.zeros(7, np.float32),
                 "next.success": np.array([False]), "task": "t"}  # fmt: skip
        writer.add(frame, DataClass.DEMO)
    assert writer.save() == 0
    writer.close()
    ds = LeRobotDataset("local/first_save", root=root)
    assert ds.num_episodes == 1 and len(ds) == 5


def test_repair_drops_a_half_saved_episode(tmp_path, demos):
    source, summary = demos
    root = tmp_path / "half_saved"
    shutil.copytree(source, root)
    # What a kill in the middle of saving episode 2 leaves: its data file, a truncated metadata file,
    # temporary images, and info.json already counting it.
    data = sorted(root.glob("data/*/*.parquet"))
    shutil.copy(data[-1], data[-1].with_name("file-009.parquet"))
    meta = sorted(root.glob("meta/episodes/*/*.parquet"))
    meta[-1].with_name("file-009.parquet").write_bytes(meta[-1].read_bytes()[:100])
    images = root / "images" / "observation.images.agentview" / "episode-000002"
    images.mkdir(parents=True)
    (images / "frame-000000.png").write_bytes(b"")
    (root / "tmpab12cd").mkdir()  # LeRobot encodes each video in a temporary folder under the root
    info = json.loads((root / "meta" / "info.json").read_text())
    info["total_episodes"] += 1
    (root / "meta" / "info.json").write_text(json.dumps(info))
    fixed = repair(root)
    assert len(fixed) == 5, fixed
    ds = LeRobotDataset("local/half_saved", root=root)
    assert ds.num_episodes == 2 and len(ds) == summary["frames"]
    assert repair(root) == []


def test_cameras_are_recorded_as_videos(tmp_path):
    root = tmp_path / "cams"
    env = RobosuiteEnvConfig(task="Lift", episode_length=6, cameras=["agentview"], render_mode=None)
    summary = run(root, env=env, dataset_num_episodes=1)
    assert summary["frames"] == 6
    ds = LeRobotDataset("local/cams", root=root, video_backend=decoding_backend())
    frame = ds[5]["observation.images.agentview"]
    assert tuple(frame.shape) == (3, 84, 84) and float(frame.max()) > 0
    assert len(list(root.glob("videos/observation.images.agentview/*/*.mp4"))) == 1


def test_feature_mismatches_are_named_before_the_first_step(demos, weak_policy, tmp_path):
    root, _ = demos
    square = lift_robot(task="NutAssemblySquare")
    with pytest.raises(SiriusDataError, match=re.escape("'observation.environment_state' is float32 (10,)")):
        run(root, robot=square, resume=True)
    policy_says = "'observation.environment_state' is (10,) for the policy but (14,) for the robot"
    with pytest.raises(SiriusDataError, match=re.escape(policy_says)):
        run(tmp_path / "never", robot=square, policy=weak_policy, dataset_round=1)
    assert not (tmp_path / "never").exists()


def start_recording(root: Path) -> subprocess.Popen:
    args = [*ROBOT_ARGS, KILL_HORIZON, "--teleop.type=simulated", f"--dataset.root={root}",
            "--dataset.num_episodes=50", "--realtime=true"]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
    return subprocess.Popen(
        [sys.executable, "-m", "lerobot_sirius", "record", *args],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
    )  # fmt: skip


def sealed_episodes(root: Path) -> int:
    """Episodes whose metadata file is complete (each episode has its own; a readable footer = sealed)."""
    count = 0
    for path in root.glob("meta/episodes/*/*.parquet"):
        with contextlib.suppress(OSError, pa.ArrowInvalid):
            count += pq.read_metadata(path).num_rows
    return count


# (dataset root, process, its stdout, episodes sealed on disk just before the signal was sent)
Recording = tuple[Path, subprocess.Popen, str, int]


def signal_recordings(base: Path, signals: list[signal.Signals]) -> dict[str, Recording]:
    """Real recordings run side by side; each gets its signal mid-episode, after one saved episode."""
    procs = {sig: (base / sig.name, start_recording(base / sig.name)) for sig in signals}
    sealed_at_signal: dict[signal.Signals, int] = {}
    pending, deadline = set(signals), time.monotonic() + 180
    while pending and time.monotonic() < deadline:
        for sig in list(pending):
            root, proc = procs[sig]
            assert proc.poll() is None, f"recording for {sig.name} exited early"
            if sealed_episodes(root) >= 1:
                time.sleep(0.5)  # well inside the next 1.5 s episode
                sealed_at_signal[sig] = sealed_episodes(root)
                proc.send_signal(sig)
                pending.discard(sig)
        time.sleep(0.05)
    assert not pending, "recordings did not save an episode in time"
    return {
        sig.name: (root, proc, proc.communicate(timeout=60)[0], sealed_at_signal[sig])
        for sig, (root, proc) in procs.items()
    }


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> dict[str, Recording]:
    return signal_recordings(tmp_path_factory.mktemp("kill"), [signal.SIGTERM, signal.SIGKILL])


def check_clean_stop(root: Path, proc: subprocess.Popen, stdout: str, sealed: int, name: str) -> None:
    assert proc.returncode == {"SIGINT": 130, "SIGTERM": 143}[name]
    summary = json.loads(stdout[stdout.index("{") :])
    assert summary["stopped_by"] == name and summary["episodes_saved"] >= 1
    assert summary["discarded"] <= 1 and summary["episodes_saved"] >= sealed
    ds = LeRobotDataset("local/killed", root=root)
    assert ds.num_episodes == summary["episodes_saved"]
    assert len(ds) == summary["frames"]
    assert repair(root) == []


def test_sigterm_stops_cleanly_keeping_saved_episodes(killed):
    check_clean_stop(*killed["SIGTERM"], "SIGTERM")


@pytest.mark.slow
def test_sigint_stops_cleanly_keeping_saved_episodes(tmp_path):
    check_clean_stop(*signal_recordings(tmp_path, [signal.SIGINT])["SIGINT"], "SIGINT")


def test_hard_kill_loses_no_saved_episode_and_resume_appends(killed):
    root, proc, _, sealed = killed["SIGKILL"]
    assert proc.returncode == -signal.SIGKILL
    ds = LeRobotDataset("local/killed", root=root)  # loads as left by the kill, before any repair
    saved = ds.num_episodes
    # Every episode sealed when the kill came survives: at most the one in progress is lost.
    assert sealed >= 1 and saved >= sealed
    before = episode_columns(root, list(range(saved)))
    summary = run(root, robot=lift_robot(horizon=30), resume=True, dataset_num_episodes=1)
    assert summary["episode_indices"] == [saved]
    after = episode_columns(root, list(range(saved + 1)))
    for e in range(saved):
        np.testing.assert_array_equal(after[e], before[e])


def test_real_robot_branch_times_episodes_waits_for_resets_and_labels_takeovers(tmp_path, capsys):
    """A follower without a simulator: episodes last episode_time_s, resets are waited for, and a
    deployment labels exactly the operator's frames INTV (the scripted operator takes frames 3-5)."""
    robot = FakeFollowerConfig(calibration_dir=tmp_path / "calibration")
    timing = {"dataset_fps": 20, "dataset_episode_time_s": 0.5, "dataset_reset_time_s": 0.4}
    common = {"dataset_single_task": "push right", "dataset_video": False, **timing}
    start = time.monotonic()
    demos = run(tmp_path / "demos", robot=robot, teleop=ScriptedOperatorConfig(), dataset_num_episodes=2,
                **common)  # fmt: skip
    elapsed = time.monotonic() - start
    assert demos["episodes_saved"] == 2 and demos["stopped_by"] == "num_episodes"
    labels = read_labels(tmp_path / "demos")
    assert np.bincount(labels.episode_index).tolist() == [10, 10]  # 0.5 s at 20 fps
    assert set(labels.data_class.tolist()) == {DataClass.DEMO}
    assert capsys.readouterr().out.count("Reset the scene") == 1  # between the two episodes
    assert elapsed >= 2 * 0.5 + 0.4  # paced in real time, plus the reset wait
    policy = train(TrainConfig(
        dataset=TrainDatasetConfig(root=tmp_path / "demos"),
        policy=BCRNNConfig(device="cpu", push_to_hub=False, rnn_hidden_dim=8, rnn_num_layers=1),
        output_dir=tmp_path / "pi", steps=2, batch_size=4, save_freq=2,
    ))  # fmt: skip
    takeover = ScriptedOperatorConfig(takeovers=[(3, 6)], action=(0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0))
    deployed = run(tmp_path / "round1", robot=robot, teleop=takeover, policy=policy, dataset_round=1,
                   dataset_num_episodes=1, dataset_preintv_frames=2, **common)  # fmt: skip
    assert deployed["mode"] == "deployment"
    classes = read_labels(tmp_path / "round1").data_class
    R, P, I = DataClass.ROBOT, DataClass.PREINTV, DataClass.INTV
    assert classes.tolist() == [R, P, P, I, I, I, R, R, R, R]
    np.testing.assert_allclose(episode_columns(tmp_path / "round1", [0])[0][3:6], [takeover.action] * 3)


def constant_risk(path: Path, risk_logit: float) -> Path:
    """A risk predictor that gives every frame the same risk (sigmoid of ``risk_logit``), threshold 0.5."""
    config = RiskModelConfig(
        ["observation.state"], [len(STATE_NAMES)], horizon=20, hidden_dims=[], threshold=0.5
    )
    model = RiskModel(config)
    with torch.no_grad():
        model.net[-1].weight.zero_()
        model.net[-1].bias.fill_(risk_logit)
    return model.save_pretrained(path)


def help_gated(capsys, root: Path, policy: Path, risk: Path, attention: str, *extra: str) -> dict:
    """``lerobot-sirius record`` with help requests, one kept episode of Lift; its summary."""
    code = main([
        "record", "--env.type=robosuite", "--env.task=Lift", "--env.episode_length=160",
        "--teleop.type=simulated", "--teleop.reaction_frames=3", "--teleop.no_progress_frames=8",
        f"--teleop.attention={attention}", f"--policy.path={policy}", f"--risk.path={risk}",
        f"--dataset.root={root}", "--dataset.num_episodes=1", "--dataset.keep_failed=true", "--seed=3",
        *extra,
    ])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return {"summary": json.loads(captured.out[captured.out.index("{") :]), "err": captured.err}


def test_help_requests_gate_the_operators_attention(tmp_path, weak_policy, capsys):
    """A predictor that always fires leaves the on_request operator exactly where the always-watching
    one is; one that never fires leaves the robot alone, and its failure is a missed one."""
    fires, silent = constant_risk(tmp_path / "fires", 10.0), constant_risk(tmp_path / "silent", -10.0)
    rrd = tmp_path / "help.rrd"
    always = help_gated(capsys, tmp_path / "always", weak_policy, silent, "always")
    called = help_gated(
        capsys, tmp_path / "called", weak_policy, fires, "on_request", f"--display.save={rrd}"
    )
    alone = help_gated(capsys, tmp_path / "alone", weak_policy, silent, "on_request")
    watched = classes_of(tmp_path / "always")[0]
    assert (watched == DataClass.INTV).any()
    np.testing.assert_array_equal(classes_of(tmp_path / "called")[0], watched)
    assert not (classes_of(tmp_path / "alone")[0] == DataClass.INTV).any()
    flags = {
        name: np.asarray(read_columns(tmp_path / name, ["help_request"])["help_request"]).reshape(-1)
        for name in ("always", "called", "alone")
    }
    assert flags["called"].all() and not flags["always"].any() and not flags["alone"].any()
    attempts = {name: run["summary"]["attempts"] for name, run in (("always", always), ("called", called),
                                                                    ("alone", alone))}  # fmt: skip
    assert attempts["always"]["attended_frames"] == attempts["always"]["attempted_frames"] == watched.size
    assert attempts["called"]["attended_frames"] == watched.size and attempts["called"]["help_requests"] == 1
    assert attempts["alone"]["attended_frames"] == 0 and attempts["alone"]["help_requests"] == 0
    assert alone["summary"]["successes"] == 0 and attempts["alone"]["missed_failures"] == 1
    assert "\ahelp requested: attempt 0 frame 0" in called["err"] and "help requested" not in alone["err"]
    frames, _ = rrd_file.indexed(rrd, f"/{HELP_ENTITY}", "Scalars:scalars", "frame")
    assert frames.size == watched.size
    assert f"/{HELP_LOG_ENTITY}" in rrd_file.entity_paths(rrd)


def test_help_flags_are_refused_where_they_cannot_work(tmp_path, weak_policy, capsys):
    silent = constant_risk(tmp_path / "silent", -10.0)
    base = ["record", "--env.type=robosuite", "--env.task=Lift", "--teleop.type=simulated",
            f"--dataset.root={tmp_path / 'x'}"]  # fmt: skip
    cases = {
        "--risk.path needs a deployment": [f"--risk.path={silent}"],
        "--teleop.attention=on_request needs --risk.path": [f"--policy.path={weak_policy}",
                                                            "--teleop.attention=on_request"],
        "is not 'sirius_risk'": [f"--policy.path={weak_policy}", f"--risk.path={weak_policy}"],
        "--teleop.attention='sometimes' is not one of": [
            f"--policy.path={weak_policy}", f"--risk.path={silent}", "--teleop.attention=sometimes"],
    }  # fmt: skip
    for message, flags in cases.items():
        assert main([*base, *flags]) == 1
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
