"""Scripted experts: success from privileged state, per-episode style, determinism, and getting out of
the states a policy leaves behind (a wrist wound to its limit, an arm locked straight)."""

import numpy as np
import pytest

from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.experts import ExpertStyleConfig, make_expert
from lerobot_sirius.experts.lift import LiftExpertConfig


def rollout(env, expert, seed: int) -> tuple[bool, np.ndarray]:
    env.reset(seed=seed)
    expert.reset(seed)
    actions = []
    for _ in range(env.horizon):
        action = expert.act(env)
        actions.append(action)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return bool(info["is_success"]), np.array(actions)


@pytest.fixture(scope="module")
def lift() -> RobosuiteEnv:
    return RobosuiteEnv(task="Lift")


def test_lift_expert_succeeds_on_seeds(lift):
    expert = make_expert("Lift")
    results = [rollout(lift, expert, seed) for seed in range(3)]
    assert all(success for success, _ in results)
    for _, actions in results:
        assert actions.dtype == np.float32 and ((actions >= -1) & (actions <= 1)).all()


def test_style_varies_across_episodes_and_repeats_for_a_seed(lift):
    expert = make_expert("Lift")
    _, first = rollout(lift, expert, 4)
    _, repeat = rollout(lift, make_expert("Lift"), 4)
    _, other = rollout(lift, expert, 5)
    np.testing.assert_array_equal(first, repeat)
    assert first.shape != other.shape or not np.allclose(first, other)
    speeds = set()
    for seed in range(5):
        expert.reset(seed)
        speeds.add(round(expert.style.speed, 6))
    assert len(speeds) == 5


def test_style_ranges_come_from_the_config():
    style = ExpertStyleConfig(speed=(0.5, 0.5), action_noise=(0.2, 0.2))
    expert = make_expert("Lift", config=LiftExpertConfig(style=style))
    expert.reset(0)
    assert expert.style.speed == 0.5 and expert.style.action_noise == 0.2


def test_nut_assembly_expert_succeeds_on_one_seed():
    env = RobosuiteEnv(task="NutAssemblySquare")
    success, actions = rollout(env, make_expert("NutAssemblySquare"), 0)
    assert success and len(actions) < env.horizon


@pytest.mark.slow
def test_nut_assembly_expert_succeeds_on_seeds():
    env = RobosuiteEnv(task="NutAssemblySquare")
    expert = make_expert("NutAssemblySquare")
    assert all(rollout(env, expert, seed)[0] for seed in range(1, 6))


def test_nut_assembly_expert_finishes_within_its_declared_time():
    env = RobosuiteEnv(task="NutAssemblySquare")
    expert = make_expert("NutAssemblySquare")
    success, actions = rollout(env, expert, 2)
    assert success and len(actions) <= expert.config.finish_frames[0]
    assert expert.frames_to_finish(env) == 0 and expert.stage_frames(0) > expert.stage_frames(2) > 0


def wrist(env) -> tuple[float, float]:
    """The last arm joint's angle and its upper limit."""
    sim, robot = env.sim_env.sim, env.sim_env.robots[0]
    return (
        float(sim.data.qpos[robot._ref_joint_pos_indexes[-1]]),
        float(sim.model.jnt_range[robot._ref_joint_indexes[-1]][1]),
    )


def test_grasp_heading_turns_away_from_a_wrist_wound_to_its_limit():
    env, expert = nut_assembly_episode()
    for _ in range(30):  # a policy turned the gripper clockwise, winding the wrist up
        env.step(np.array([0, 0, 0, 0, 0, -1, -1], dtype=np.float32))
    angle, limit = wrist(env)
    eef_yaw = expert.eef_yaw(env)
    # The short way to a heading 70 degrees further clockwise would wind the wrist past its limit.
    assert angle + np.radians(70) > limit
    heading = expert.grasp_heading(env, eef_yaw - np.radians(70), np.pi)
    assert heading - eef_yaw == pytest.approx(np.radians(110), abs=1e-6)
    # With room to spare the short turn is taken (what demonstrations from the start pose do).
    env.reset(seed=0)
    expert.reset(0)
    eef_yaw = expert.eef_yaw(env)
    assert expert.grasp_heading(env, eef_yaw - np.radians(70), np.pi) - eef_yaw == pytest.approx(
        -np.radians(70), abs=1e-6
    )


def nut_assembly_episode():
    """A NutAssemblySquare environment and its expert, both reset with seed 0."""
    env = RobosuiteEnv(task="NutAssemblySquare")
    expert = make_expert("NutAssemblySquare")
    env.reset(seed=0)
    expert.reset(0)
    return env, expert


def finishes(env, expert, steps: int = 300) -> bool:
    """Whether the expert, left to itself from here, solves the task within ``steps`` steps."""
    for _ in range(steps):
        _, _, terminated, _, info = env.step(expert.act(env))
        if terminated:
            break
    return bool(info["is_success"])


def test_nut_assembly_expert_recovers_from_an_arm_locked_straight():
    env, expert = nut_assembly_episode()
    for _ in range(60):  # a policy pushed the arm out to the edge of its reach
        env.step(np.array([1, 0, 0.3, 0, 0, 0, -1], dtype=np.float32))
        if expert.outstretched(env):
            break
    assert expert.outstretched(env)
    expert.recover(env)
    assert expert.recovering
    success = finishes(env, expert)
    assert success and not expert.outstretched(env) and expert.recoveries == 1


def test_an_arm_left_with_the_wrist_against_its_stop_goes_home_in_joint_space_and_finishes():
    # A policy tipped the gripper back until the wrist flexion joint hit its stop. A move to the home
    # pose (not along the joints) keeps that joint pinned and never gets home from here.
    env, expert = nut_assembly_episode()
    for _ in range(40):
        env.step(np.array([0, 0, 0, 0, -1, 0, -1], dtype=np.float32))
    assert expert.pinned(env)
    expert.recover(env)
    frames = 0
    while expert.recovering:
        env.step(expert.act(env))
        frames += 1
    robot, recovery = env.unwrapped.sim_env.robots[0], expert.config.recovery
    angles = env.unwrapped.sim_env.sim.data.qpos[robot._ref_joint_pos_indexes]
    assert frames < recovery.home_frames and not expert.pinned(env)
    assert np.abs(np.asarray(robot.init_qpos) - angles).max() < 2 * recovery.posture_tolerance
    assert finishes(env, expert)


def test_a_badly_held_nut_over_the_peg_is_set_down_clear_of_it_and_within_reach():
    env, expert = nut_assembly_episode()
    while expert.stage(env) < 2:  # carried over the peg, at the far end of the arm's reach
        env.step(expert.act(env))
    geometry = expert.config.geometry
    twist, geometry.regrasp_twist = geometry.regrasp_twist, 0.0  # from here the grasp counts as bad
    while expert.phase != "let_go":
        env.step(expert.act(env))
    let_go = env.raw_obs["SquareNut_pos"][:2].copy()
    peg = env.sim_env.sim.data.body_xpos[env.sim_env.peg1_body_id]
    root = env.sim_env.robots[0].robot_model.root_body
    base = env.sim_env.sim.data.body_xpos[env.sim_env.sim.model.body_name2id(root)]
    assert np.linalg.norm(let_go - peg[:2]) >= geometry.set_down_clearance - 0.01
    assert np.linalg.norm(let_go - base[:2]) <= geometry.set_down_reach + 0.01
    geometry.regrasp_twist = twist
    while expert.phase == "let_go":
        env.step(expert.act(env))
    assert np.linalg.norm(env.raw_obs["SquareNut_pos"][:2] - let_go) < 0.02  # lies where it was let go
    success = finishes(env, expert)
    assert success and expert.regrasps == 1


def test_a_nut_jammed_over_the_peg_is_lifted_first_and_only_a_second_jam_goes_home():
    env, expert = nut_assembly_episode()
    start_pose = env.raw_obs["robot0_eef_pos"].copy()  # about the expert's home
    while expert.stage(env) < 2:  # carried over the peg: where a nut catches on the rim
        env.step(expert.act(env))
    start = env.raw_obs["robot0_eef_pos"].copy()
    expert.recover(env)
    lift = expert.config.recovery
    while expert.recovering:
        env.step(expert.act(env))
    risen = env.raw_obs["robot0_eef_pos"] - start
    assert expert.lifts == 1 and expert.holding(env)
    assert risen[2] == pytest.approx(lift.lift_height, abs=2 * lift.tolerance)
    assert np.linalg.norm(risen[:2]) < 2 * lift.tolerance
    expert.recover(env)  # jammed again: home this time
    while expert.recovering:
        env.step(expert.act(env))
    assert expert.lifts == 1 and np.linalg.norm(env.raw_obs["robot0_eef_pos"] - start_pose) < 0.05
    success = finishes(env, expert)
    assert success and expert.recoveries == 2


def test_unknown_expert_task_is_a_one_line_error():
    with pytest.raises(SiriusDataError, match="ToolHang"):
        make_expert("ToolHang")
