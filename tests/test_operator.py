"""SimulatedOperator: late takeover, hand-back past the bottleneck, team success, determinism."""

import numpy as np
import pytest

from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.experts import make_expert
from lerobot_sirius.teleop.gated import GatedTeleoperator
from lerobot_sirius.teleop.simulated import SimulatedOperator, SimulatedOperatorConfig


def operator(env: RobosuiteEnv, **overrides) -> SimulatedOperator:
    op = SimulatedOperator(SimulatedOperatorConfig(task=env.task, **overrides))
    op.attach(env)
    op.connect()
    return op


def run_team(env, op, policy, seed: int) -> list[dict]:
    """Gated episode; one record per frame: who acted, the operator's trouble state, the stage."""
    obs, _ = env.reset(seed=seed)
    op.reset_episode(seed)
    frames = []
    for frame in range(env.horizon):
        proposal = policy(env, frame)
        command = op.gate(obs, proposal)
        frames.append({"active": command.active, "trouble_since": op.watch.trouble_since,
                       "stage": op.expert.stage(env), "success": False})
        obs, _, terminated, truncated, info = env.step(command.action if command.active else proposal)
        frames[-1]["success"] = info["is_success"]
        if terminated or truncated:
            break
    return frames


def zeros(env, frame):
    return np.zeros(7, dtype=np.float32)


@pytest.fixture(scope="module")
def lift() -> RobosuiteEnv:
    return RobosuiteEnv(task="Lift")


def test_is_a_gated_teleoperator_that_always_acts_without_a_policy(lift):
    op = operator(lift)
    assert isinstance(op, GatedTeleoperator)
    assert list(op.action_features) == ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"]
    obs, _ = lift.reset(seed=0)
    op.reset_episode(0)
    for _ in range(3):
        command = op.gate(obs, None)
        assert command.active and command.action.shape == (7,)
        obs, *_ = lift.step(command.action)
    assert set(op.get_action()) == set(op.action_features)


@pytest.mark.parametrize("reaction_frames", [15, 4])
def test_takes_over_exactly_reaction_frames_after_trouble_starts(lift, reaction_frames):
    op = operator(lift, reaction_frames=reaction_frames, no_progress_frames=10)
    frames = run_team(lift, op, zeros, seed=2)
    takeover = next(i for i, f in enumerate(frames) if f["active"])
    trouble_start = frames[takeover - 1]["trouble_since"]
    assert takeover - trouble_start == reaction_frames
    assert all(f["trouble_since"] is not None for f in frames[trouble_start:takeover])
    assert op.reason == "no_progress"
    assert frames[-1]["success"]


def test_a_competent_robot_is_left_alone(lift):
    robot_expert = make_expert("Lift")
    robot_expert.reset(11)
    frames = run_team(lift, operator(lift), lambda env, frame: robot_expert.act(env), seed=6)
    assert frames[-1]["success"] and not any(f["active"] for f in frames)


def test_dropped_object_triggers_a_late_takeover(lift):
    robot_expert = make_expert("Lift")
    robot_expert.reset(3)

    def drops_after_grasp(env, frame):
        action = robot_expert.act(env)
        if robot_expert.stage(env) >= 1 or getattr(drops_after_grasp, "released", False):
            drops_after_grasp.released = True
            action = np.zeros(7, dtype=np.float32)
            action[6] = -1.0
        return action

    op = operator(lift, no_progress_frames=1000, divergence_threshold=100.0)
    frames = run_team(lift, op, drops_after_grasp, seed=3)
    takeover = next(i for i, f in enumerate(frames) if f["active"])
    assert op.reason == "dropped"
    assert takeover - frames[takeover - 1]["trouble_since"] == op.config.reaction_frames
    assert frames[-1]["success"]


def test_nut_assembly_zero_policy_team_succeeds_and_hands_back_past_bottleneck():
    env = RobosuiteEnv(task="NutAssemblySquare")
    op = operator(env)
    frames = run_team(env, op, zeros, seed=0)
    assert frames[-1]["success"]
    assert op.watch.handbacks, "the operator should hand control back after the grasp/carry bottleneck"
    for handback in op.watch.handbacks:
        assert frames[handback]["active"] is False and frames[handback - 1]["active"] is True
        assert frames[handback]["stage"] >= 2  # holding the nut over the peg, at least
    assert len(op.watch.takeovers) == len(op.watch.handbacks) + 1


def test_deterministic_for_a_seed(lift):
    first = run_team(lift, operator(lift, seed=5), zeros, seed=4)
    second = run_team(lift, operator(lift, seed=5), zeros, seed=4)
    assert [f["active"] for f in first] == [f["active"] for f in second]


def test_gate_needs_an_attached_env():
    op = SimulatedOperator(SimulatedOperatorConfig(task="Lift"))
    with pytest.raises(SiriusDataError, match="attach"):
        op.gate({}, np.zeros(7))


@pytest.mark.slow
def test_zero_policy_team_success_rate_nut_assembly():
    env = RobosuiteEnv(task="NutAssemblySquare")
    op = operator(env)
    outcomes = [run_team(env, op, zeros, seed)[-1]["success"] for seed in range(20)]
    assert sum(outcomes) >= 19
