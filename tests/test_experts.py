"""Scripted experts: success from privileged state, per-episode style, determinism."""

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


def test_unknown_expert_task_is_a_one_line_error():
    with pytest.raises(SiriusDataError, match="ToolHang"):
        make_expert("ToolHang")
