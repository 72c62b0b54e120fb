"""Leader-arm takeover on a joint-space arm, with LeRobot-interface fakes instead of hardware.

The follower (``fake_joint_follower``) reaches each commanded joint position within the frame, so its
recorded observation at frame t+1 is the command of frame t; the leader (``fake_leader``) is moved by a
script; the person's keys or pedal (``fake_keys``) are pressed at scripted frames. Everything runs
through ``record``, as on a real arm.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.cli import main
from lerobot_sirius.compat import NEW_LEROBOT
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.recording import RecordConfig, record
from lerobot_sirius.recording.config import RecordDatasetConfig
from lerobot_sirius.references import PolicyRef
from lerobot_sirius.testing.fakes import (
    SO101_JOINTS,
    FakeJointFollower,
    FakeJointFollowerConfig,
    FakeKeysConfig,
    GatedFakeLeaderConfig,
)
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train

FPS, SECONDS = 20, 1.5  # 30 frames per episode
FRAMES = round(FPS * SECONDS)
RAMP = 4.0
FAR = [40.0, -20.0, 30.0, 10.0, -10.0, 20.0]  # the leader's pose, far from the follower's zeros


def hide_package(monkeypatch, name: str) -> str:
    """Make ``name`` look uninstalled: LeRobot 0.4.4 imports it (so a None module fails), LeRobot 0.7
    asks its cached availability check first."""
    if NEW_LEROBOT:
        from lerobot.utils import import_utils

        monkeypatch.setitem(import_utils._require_package_cache, name, False)
    monkeypatch.setitem(sys.modules, name, None)
    return name


def leader(script=None, presses=None, **takeover) -> GatedFakeLeaderConfig:
    return GatedFakeLeaderConfig(
        script=script if script is not None else [(0, FAR)],
        switch=FakeKeysConfig(presses=presses or {}),
        ramp_step=RAMP,
        **takeover,
    )


def run(root: Path, teleop, policy: Path | None = None, episodes: int = 1, **robot) -> dict:
    cfg = RecordConfig(
        robot=FakeJointFollowerConfig(**robot),
        teleop=teleop,
        policy=PolicyRef(path=policy),
        dataset=RecordDatasetConfig(
            root=root,
            single_task="move the arm",
            video=False,
            fps=FPS,
            episode_time_s=SECONDS,
            reset_time_s=0.0,
            num_episodes=episodes,
            preintv_frames=3,
        ),
        realtime=False,
    )
    return record(cfg)


def columns(root: Path) -> dict[str, np.ndarray]:
    ds = LeRobotDataset("local/check", root=root).hf_dataset.with_format("numpy")
    return {k: np.asarray(ds[k]) for k in ("observation.state", "action", "handover", "class")}


@pytest.fixture(scope="module")
def demos(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("leader") / "demos"
    run(root, leader(), episodes=2)
    return root


@pytest.fixture(scope="module")
def policy(demos, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("leader_policy") / "pi"
    return train(TrainConfig(
        dataset=TrainDatasetConfig(root=demos),
        policy=BCRNNConfig(device="cpu", push_to_hub=False, rnn_hidden_dim=8, rnn_num_layers=1),
        output_dir=out, steps=2, batch_size=4, save_freq=2,
    ))  # fmt: skip


def ramp_frames(distance: float) -> int:
    """Frames the ramp needs to close ``distance`` at RAMP per frame (the last step lands on the pose)."""
    return int(np.ceil(distance / RAMP)) - 1


def test_a_demonstration_starts_with_a_bounded_ramp_to_the_leader(demos):
    cols = columns(demos)
    state, action, handover = cols["observation.state"], cols["action"], cols["handover"].reshape(-1)
    assert state.shape == (2 * FRAMES, len(SO101_JOINTS))
    first = slice(0, FRAMES)
    steps = np.abs(np.diff(state[first], axis=0))
    assert steps.max() <= RAMP + 1e-5  # the follower never jumps
    n = ramp_frames(max(abs(x) for x in FAR))
    assert handover[first].tolist() == [True] * n + [False] * (FRAMES - n)
    np.testing.assert_allclose(action[n:FRAMES], np.tile(FAR, (FRAMES - n, 1)), atol=1e-5)
    # the recorded action is the command the follower received: it holds it at the next frame
    np.testing.assert_allclose(state[1:FRAMES], action[: FRAMES - 1], atol=1e-5)
    assert set(cols["class"].reshape(-1).tolist()) == {DataClass.DEMO}


def test_ramp_frames_get_no_training_weight(demos, capsys):
    labels = read_labels(demos)
    assert labels.handover is not None and labels.handover.any()
    sampler = SiriusSampler(labels, WeightingConfig(scheme="uniform"), seq_length=1)
    weights = sampler.timestep_weights(torch.as_tensor(labels.index)).numpy().reshape(-1)
    assert (weights[labels.handover] == 0).all() and (weights[~labels.handover] > 0).all()
    assert sampler.draw_probabilities()[labels.handover].sum() == 0
    assert sampler.weights.counts.sum() == (~labels.handover).sum()
    assert main(["stats", f"--dataset.root={demos}"]) == 0  # stats shows the weights training uses
    out = capsys.readouterr().out
    assert f"handover frames (weight 0, not in P(c)): {labels.handover.sum()}" in out
    demo_row = next(line for line in out.splitlines() if line.startswith("demo"))
    assert demo_row.split()[1] == str((~labels.handover).sum())


def test_key_takeover_and_hand_back_label_exactly_the_persons_frames(tmp_path, policy):
    take, back = 6, 18
    root = tmp_path / "round1"
    run(root, leader(presses={take: "t", back: "t"}), policy=policy)
    cols = columns(root)
    classes, handover = cols["class"].reshape(-1), cols["handover"].reshape(-1)
    person = np.flatnonzero(classes == DataClass.INTV)
    assert person.tolist() == list(range(take, back))
    assert not handover[classes != DataClass.INTV].any()
    assert handover[take]  # the follower is far from the leader at the takeover
    assert (classes[take - 3 : take] == DataClass.PREINTV).all()
    state, action = cols["observation.state"], cols["action"]
    ramp = np.flatnonzero(handover)
    assert np.abs(action[ramp] - state[ramp]).max() <= RAMP + 1e-5
    np.testing.assert_allclose(state[1:], action[:-1], atol=1e-5)  # recorded action == command sent


def test_moving_the_leader_takes_over_and_the_key_hands_back(tmp_path, policy):
    # the leader rests at 0 until frame 8, then the person moves it: 1 degree per frame on joint 0
    script = [(0, [0.0] * 6), (8, [0.0] * 6), (28, [20.0, 0, 0, 0, 0, 0])]
    root = tmp_path / "moved"
    run(root, leader(script=script, presses={24: "t"}, motion_threshold=5.0), policy=policy)
    classes = columns(root)["class"].reshape(-1)
    # moved by more than 5 at frame 14 (6 degrees), handed back with the key at frame 24
    assert np.flatnonzero(classes == DataClass.INTV).tolist() == list(range(14, 24))


def test_emergency_stop_cuts_torque_drops_the_episode_and_keeps_saved_ones(tmp_path, policy):
    root = tmp_path / "estop"
    summary = run(root, leader(presses={FRAMES + 5: "x"}), policy=policy, episodes=3)
    assert summary["stopped_by"] == "estop" and summary["episodes_saved"] == 1
    assert len(read_labels(root).index) == FRAMES
    robot = FakeJointFollower.instances[-1]
    assert not robot.bus.torque_enabled and not robot.is_connected


def test_a_failure_mid_episode_disconnects_and_keeps_saved_episodes(tmp_path, policy):
    root = tmp_path / "crash"
    with pytest.raises(RuntimeError, match="servo overload"):
        run(root, leader(), policy=policy, episodes=3, fail_at_frame=FRAMES + 10)
    assert not FakeJointFollower.instances[-1].is_connected
    assert len(read_labels(root).index) == FRAMES
    assert len(LeRobotDataset("local/check", root=root)) == FRAMES


def one_line_error(capsys, argv: list[str]) -> str:
    """The command fails with exactly one ``error:`` line, its last, and no traceback (LeRobot's own
    INFO logs may come before it)."""
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    errors = [line for line in err if "error:" in line]
    assert len(errors) == 1 and errors[0] == err[-1], err
    return errors[0]


def record_args(tmp_path: Path, *device: str) -> list[str]:
    return ["record", *device, f"--dataset.root={tmp_path / 'ds'}", "--dataset.single_task=pick",
            "--dataset.num_episodes=1"]  # fmt: skip


def test_no_serial_port_is_one_line_naming_the_port(tmp_path, capsys):
    line = one_line_error(capsys, record_args(
        tmp_path, "--robot.type=so101_follower", "--robot.port=/dev/ttyNOPE0", "--robot.id=f",
        "--teleop.type=so101_leader", "--teleop.port=/dev/ttyNOPE1", "--teleop.id=l",
    ))  # fmt: skip
    assert "--robot.port=/dev/ttyNOPE0" in line and "lerobot-find-port" in line
    line = one_line_error(capsys, record_args(
        tmp_path, "--robot.type=fake_joint_follower", "--teleop.type=so101_leader",
        "--teleop.port=/dev/ttyNOPE1", "--teleop.id=l",
    ))  # fmt: skip
    assert "--teleop.port=/dev/ttyNOPE1" in line and "Could not connect" in line


def test_a_missing_motor_sdk_is_one_line_with_the_extra_to_install(tmp_path, capsys, monkeypatch):
    sdk = hide_package(monkeypatch, "rustypot" if NEW_LEROBOT else "scservo_sdk")
    line = one_line_error(capsys, record_args(
        tmp_path, "--robot.type=so101_follower", "--robot.port=/dev/ttyACM0", "--teleop.type=so101_leader",
        "--teleop.port=/dev/ttyACM1",
    ))  # fmt: skip
    assert f"'{sdk}'" in line and "pip install 'lerobot-sirius[so101]'" in line


def test_keys_without_a_display_need_the_motion_rule(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    line = one_line_error(capsys, record_args(
        tmp_path, "--robot.type=fake_joint_follower", "--teleop.type=fake_leader",
    ))  # fmt: skip
    assert "--teleop.switch.type=keyboard" in line and "--teleop.motion_threshold" in line


def test_a_follower_without_the_leaders_joints_is_refused(tmp_path):
    with pytest.raises(SiriusDataError, match=r"observation.state lacks \['gripper.pos'\]"):
        run(tmp_path / "x", leader(), joints=list(SO101_JOINTS[:-1]))


ROBOT_RUN = """
output_dir: {out}
rounds: 1
robot:
  type: fake_joint_follower
dataset:
  single_task: move the arm
  fps: 20
  episode_time_s: 1.0
  reset_time_s: 0.0
  video: false
teleop:
  type: fake_leader
  script: [[0, [40.0, -20.0, 30.0, 10.0, -10.0, 20.0]]]
  ramp_step: 4.0
  switch:
    type: fake_keys
    presses: {{5: t, 19: y, 39: n, 59: y}}
policy:
  type: bc_rnn
  device: cpu
  rnn_hidden_dim: 8
  rnn_num_layers: 1
warm_start:
  num_demos: 2
deployment:
  intv_fraction: null
  num_episodes: 1
train:
  steps: 4
  batch_size: 4
  save_freq: 4
  log_freq: 2
eval:
  n_episodes: 2
  n_workers: 1
rerun: false
"""


def test_rounds_on_a_robot_with_a_person_who_marks_outcomes(tmp_path):
    """Each record session's keys (20 frames per episode): t at 5 takes over, y / n at 19, 39, 59
    end episodes as success / failure. Demos: y, n (dropped), y. Evaluation (the policy alone, the
    person judges): the takeover at 5 ends trial 1 as a failure, trial 2 ends with y. Round 1: the
    person takes over at 5 and marks success at 19."""
    config = tmp_path / "robot_run.yaml"
    out = tmp_path / "run"
    config.write_text(ROBOT_RUN.format(out=out))
    assert main(["rounds", f"--config_path={config}"]) == 0
    rounds = json.loads((out / "results.json").read_text())["rounds"]
    assert [r["success_rate"] for r in rounds] == [0.5, 0.5]
    assert rounds[1]["team_success_rate"] == 1.0
    demos = json.loads((out / "stages" / "record_round_000.json").read_text())
    assert demos["episodes"] == 2 and demos["dropped_failed"] == 1
    deployed = read_labels(out / "rounds" / "round_001")
    assert np.flatnonzero(deployed.data_class == DataClass.INTV).tolist() == list(range(5, 20))
    trials = read_labels(next((out / "eval" / "trials").iterdir()))
    assert np.bincount(trials.episode_index).tolist() == [6, 14]  # ended at frame 5, then by y


def test_the_so101_rounds_config_builds_its_devices_and_names_the_missing_port(tmp_path, capsys):
    config = Path(__file__).resolve().parents[1] / "configs" / "so101.yaml"
    line = one_line_error(capsys, [
        "rounds", f"--config_path={config}", f"--output_dir={tmp_path / 'run'}", "--policy.device=cpu",
        "--robot.port=/dev/ttyNOPE0",
    ])  # fmt: skip
    assert "--robot.port=/dev/ttyNOPE0" in line and "lerobot-find-port" in line
    workers = one_line_error(capsys, [
        "rounds", f"--config_path={config}", f"--output_dir={tmp_path / 'run'}", "--policy.device=cpu",
        "--deployment.workers=2",
    ])  # fmt: skip
    assert "the warm-start demonstrations: --deployment.workers > 1 needs --env.type (simulation)" in workers


ARM_URDF = """<?xml version="1.0"?>
<robot name="tiny_arm">
  <link name="base"/>
  {links}
  <link name="tip"/>
  <joint name="pan" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="lift" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.05"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.15 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="gripper" type="revolute"><parent link="l3"/><child link="jaw"/><origin xyz="0.15 0 0"/>
    <axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.15 0 0"/></joint>
</robot>
"""
INERTIA = 'ixx="1e-4" iyy="1e-4" izz="1e-4" ixy="0" ixz="0" iyz="0"'
INERTIAL = f'<inertial><mass value="0.1"/><inertia {INERTIA}/></inertial>'
ARM_JOINTS = ["pan.pos", "lift.pos", "elbow.pos", "gripper.pos"]


def test_an_end_effector_device_drives_a_joint_arm_through_placo_inverse_kinematics(tmp_path):
    """The scripted person pushes +x at full deflection for the whole demonstration (30 frames of
    4 mm): the tip follows the commanded path along +x, behind it by the lag of one IK step per frame
    (measured: 97 of 120 mm, 15 mm of z drift), and the dataset keeps the joint commands and the
    device's command."""
    from lerobot.model.kinematics import RobotKinematics

    from lerobot_sirius.teleop.kinematics import KinematicsConfig
    from lerobot_sirius.testing.fakes import ScriptedOperatorConfig

    urdf = tmp_path / "arm.urdf"
    links = "".join(f'<link name="{n}">{INERTIAL}</link>' for n in ("l1", "l2", "l3", "jaw"))
    urdf.write_text(ARM_URDF.format(links=links))
    push = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    step, start = 0.004, [0.0, -60.0, 120.0, 50.0]  # the tip 0.15 m out, with room to reach
    cfg = RecordConfig(
        robot=FakeJointFollowerConfig(joints=ARM_JOINTS, start=start),
        teleop=ScriptedOperatorConfig(action=push),
        dataset=RecordDatasetConfig(
            root=tmp_path / "ee",
            single_task="reach",
            video=False,
            fps=FPS,
            episode_time_s=SECONDS,
            reset_time_s=0.0,
            num_episodes=1,
        ),
        kinematics=KinematicsConfig(urdf_path=urdf, target_frame="tip", step_m=step, gripper_speed=2.0),
        realtime=False,
    )
    record(cfg)
    ds = LeRobotDataset("local/check", root=tmp_path / "ee").hf_dataset.with_format("numpy")
    state, action, ee = (np.asarray(ds[k]) for k in ("observation.state", "action", "action.ee"))
    np.testing.assert_allclose(ee, np.tile(push, (FRAMES, 1)))
    np.testing.assert_allclose(state[1:], action[:-1], atol=1e-4)  # the joint command was sent
    kinematics = RobotKinematics(str(urdf), "tip", [j.removesuffix(".pos") for j in ARM_JOINTS])
    path = np.vstack([state, action[-1:]]).astype(np.float64)
    tip = np.array([kinematics.forward_kinematics(q)[:3, 3] for q in path])
    moved = tip[-1] - tip[0]
    assert moved[0] == pytest.approx(FRAMES * step, rel=0.25)
    assert abs(moved[1]) < 0.01 and abs(moved[2]) < 0.02
    assert np.all(np.diff(tip[:, 0]) > 0)  # every frame moves the tip forward
    assert action[-1, 3] > start[3]  # the open command moved the gripper joint away from closed (0)


def test_a_missing_placo_is_one_line_with_the_extra_to_install(tmp_path, capsys, monkeypatch):
    urdf = tmp_path / "arm.urdf"
    links = "".join(f'<link name="{n}">{INERTIAL}</link>' for n in ("l1", "l2", "l3", "jaw"))
    urdf.write_text(ARM_URDF.format(links=links))
    hide_package(monkeypatch, "placo")
    line = one_line_error(capsys, record_args(
        tmp_path, "--robot.type=fake_joint_follower", f"--robot.joints=[{','.join(ARM_JOINTS)}]",
        "--teleop.type=scripted", f"--kinematics.urdf_path={urdf}",
    ))  # fmt: skip
    assert f"--kinematics.urdf_path={urdf} needs the Python package 'placo'" in line
    assert "pip install 'lerobot-sirius[kinematics]'" in line
