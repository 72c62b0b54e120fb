"""RobosuiteEnv: features, observations, seeding, success flag, and LeRobot's make_env."""

import gymnasium as gym
import numpy as np
import pytest
from lerobot.envs.utils import env_to_policy_features

from lerobot_sirius.compat import env_batch, lerobot_env
from lerobot_sirius.envs import RobosuiteEnvConfig
from lerobot_sirius.envs.robosuite_env import (
    ENV_STATE_DIMS,
    RobosuiteEnv,
    dataset_features,
    lerobot_observation,
)
from lerobot_sirius.errors import SiriusDataError


@pytest.fixture(scope="module")
def lift() -> RobosuiteEnv:
    env = RobosuiteEnv(task="Lift", horizon=5)
    yield env
    env.close()


def test_low_dim_features_names_shapes_dtypes(lift):
    features = lift.features
    assert list(features) == ["observation.state", "observation.environment_state", "action"]
    assert features["observation.state"]["shape"] == (9,)
    assert features["observation.state"]["names"][:3] == ["eef_pos_x", "eef_pos_y", "eef_pos_z"]
    assert features["observation.environment_state"]["shape"] == (ENV_STATE_DIMS["Lift"],)
    assert features["action"] == {
        "dtype": "float32",
        "shape": (7,),
        "names": ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"],
    }
    obs, info = lift.reset(seed=0)
    assert info == {"is_success": False}
    assert lift.observation_space.contains(obs)
    frame = lerobot_observation(obs)
    assert set(frame) == set(features) - {"action"}
    for key, value in frame.items():
        assert value.dtype == np.float32 and value.shape == features[key]["shape"]


def test_camera_features_and_images():
    env = RobosuiteEnv(task="Lift", cameras=["agentview", "robot0_eye_in_hand"], image_size=32, horizon=3)
    obs, _ = env.reset(seed=0)
    features = env.features
    for cam in ("agentview", "robot0_eye_in_hand"):
        assert features[f"observation.images.{cam}"]["dtype"] == "video"
        assert features[f"observation.images.{cam}"]["shape"] == (32, 32, 3)
        image = obs["pixels"][cam]
        assert image.dtype == np.uint8 and image.shape == (32, 32, 3)
        assert image.std() > 5  # a rendered scene, not a blank buffer
    assert env.observation_space.contains(obs)
    assert env.render().shape == (32, 32, 3)
    env.close()


def test_same_seed_same_first_observation(lift):
    other = RobosuiteEnv(task="Lift")
    first, _ = lift.reset(seed=7)
    for _ in range(3):
        lift.step(lift.action_space.sample())
    again, _ = lift.reset(seed=7)
    fresh, _ = other.reset(seed=7)
    different, _ = other.reset(seed=8)
    np.testing.assert_array_equal(first["environment_state"], again["environment_state"])
    np.testing.assert_array_equal(first["agent_pos"], fresh["agent_pos"])
    np.testing.assert_array_equal(first["environment_state"], fresh["environment_state"])
    assert not np.array_equal(first["environment_state"], different["environment_state"])
    other.close()


def test_is_success_every_step_and_truncation_at_horizon(lift):
    lift.reset(seed=1)
    flags = []
    for _ in range(lift.horizon):
        _, _, terminated, truncated, info = lift.step(np.zeros(7))
        flags.append((info["is_success"], terminated, truncated))
    assert [f[0] for f in flags] == [False] * 5
    assert [f[2] for f in flags] == [False] * 4 + [True]


def test_nut_assembly_reset_features_and_steps():
    env = RobosuiteEnv(task="NutAssemblySquare")
    assert env.horizon == 400
    obs, _ = env.reset(seed=0)
    assert obs["environment_state"].shape == (14,)
    assert env.features["observation.environment_state"]["shape"] == (14,)
    for _ in range(3):
        obs, _, terminated, _, info = env.step(np.zeros(7))
        assert not terminated and info["is_success"] is False
    assert env.raw_obs["SquareNut_pos"].shape == (3,)  # privileged state for experts
    env.close()


def test_unknown_task_or_camera_is_a_one_line_error():
    with pytest.raises(SiriusDataError, match=r"--env\.task='Stack'"):
        RobosuiteEnv(task="Stack")
    with pytest.raises(SiriusDataError, match=r"--env\.cameras"):
        dataset_features("Lift", cameras=["frontview"])


def test_lerobot_make_env_and_policy_features():
    cfg = RobosuiteEnvConfig(task="Lift", episode_length=4, render_mode=None)
    vec = lerobot_env(cfg, n_envs=1)
    obs, _ = vec.reset(seed=[3])
    batch = env_batch(obs)
    assert batch["observation.state"].shape == (1, 9)
    assert batch["observation.environment_state"].shape == (1, 10)
    assert vec.call("_max_episode_steps") == (4,)
    # LeRobot 0.7 names a vector env's task after its suite entry
    assert vec.call("task_description") in (("lift the cube",), ("Lift",))
    _, _, _, _, info = vec.step(np.zeros((1, 7)))
    assert "is_success" in info
    expected = {"action", "observation.state", "observation.environment_state"}
    assert set(env_to_policy_features(cfg)) == expected
    vec.close()
    assert f"lerobot_sirius/{cfg.task}" in gym.registry
