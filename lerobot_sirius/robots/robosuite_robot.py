"""A LeRobot ``Robot`` backed by a robosuite task, so simulation runs through the real-robot loop.

The record loop drives every robot (simulated or real) through ``get_observation`` and
``send_action``; this class maps those onto ``RobosuiteEnv.reset``/``step``. Observations are flat
scalar names (the names of ``observation.state`` and ``observation.environment_state`` in
``RobosuiteEnv.features``) plus one ``(H, W, 3)`` image per camera, so LeRobot's
``build_dataset_frame`` turns them into dataset frames with the schema of docs/architecture.md. It
also implements ``EpisodicRobot`` (seeded resets, reward, success, horizon) and exposes the
environment so the simulated operator can attach to it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import gymnasium as gym
import numpy as np
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot
from lerobot.utils.constants import ACTION, OBS_IMAGES

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
from lerobot_sirius.envs.robosuite_env import (
    DEFAULT_CONTROL_FREQ,
    DEFAULT_IMAGE_SIZE,
    RobosuiteEnv,
    dataset_features,
    seeded_global_rngs,
)
from lerobot_sirius.errors import SiriusDataError


@RobotConfig.register_subclass("robosuite_sim")
@dataclass
class RobosuiteRobotConfig(RobotConfig):
    """``--robot.type=robosuite_sim``: the options of ``--env.type=robosuite``."""

    task: str = "Lift"
    horizon: int | None = None
    # robosuite camera names (LeRobot's ``cameras`` field holds camera device configs instead).
    camera_names: list[str] = field(default_factory=list)
    image_size: int = DEFAULT_IMAGE_SIZE
    control_freq: int = DEFAULT_CONTROL_FREQ
    # robosuite draws from the global RNGs while it builds the scene; seeding them makes two runs with
    # the same episode seeds record the same episodes.
    build_seed: int = 0

    @classmethod
    def from_env_config(cls, env: RobosuiteEnvConfig) -> RobosuiteRobotConfig:
        return cls(
            task=env.task,
            horizon=env.episode_length,
            camera_names=list(env.cameras),
            image_size=env.image_size,
            control_freq=env.fps,
        )


class RobosuiteRobot(Robot):
    """Simulated Panda on a robosuite task; see the module docstring."""

    config_class = RobosuiteRobotConfig
    name = "robosuite_sim"

    def __init__(self, config: RobosuiteRobotConfig, env: gym.Env | None = None):
        super().__init__(config)
        self.config = config
        self._env = env
        self._obs: dict[str, np.ndarray] | None = None
        self.last_reward = 0.0
        self.last_success = False
        self.horizon = config.horizon or 0

    @classmethod
    def from_gym(cls, env_config: RobosuiteEnvConfig) -> RobosuiteRobot:
        """The robot around an environment made the gym way (``gym.make`` on the EnvConfig's id).

        The robot renders only its cameras, so the EnvConfig's ``render_mode`` (an extra offscreen view
        for evaluation videos) is not passed on.
        """
        config = RobosuiteRobotConfig.from_env_config(env_config)
        kwargs = {**env_config.gym_kwargs, "render_mode": None}
        with seeded_global_rngs(config.build_seed):
            env = gym.make(env_config.gym_id, disable_env_checker=True, **kwargs)
        return cls(config, env=env)

    @property
    def env(self) -> gym.Env | None:
        """The environment (None until ``connect``)."""
        return self._env

    @cached_property
    def dataset_features(self) -> dict[str, dict]:
        cfg = self.config
        return dataset_features(cfg.task, cfg.camera_names, cfg.image_size)

    @property
    def observation_features(self) -> dict:
        features: dict[str, Any] = {}
        for key, ft in self.dataset_features.items():
            if key == ACTION:
                continue
            if ft["dtype"] == "video":
                features[key.removeprefix(f"{OBS_IMAGES}.")] = tuple(ft["shape"])
            else:
                features.update(dict.fromkeys(ft["names"], float))
        return features

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self._env is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """A simulated arm needs no calibration."""

    def configure(self) -> None:
        """Nothing to configure beyond the config."""

    def connect(self, calibrate: bool = True) -> None:
        if self._env is None:
            cfg = self.config
            with seeded_global_rngs(cfg.build_seed):
                self._env = RobosuiteEnv(
                    task=cfg.task,
                    horizon=cfg.horizon,
                    cameras=cfg.camera_names,
                    image_size=cfg.image_size,
                    control_freq=cfg.control_freq,
                )
        self.horizon = self._env.unwrapped.horizon

    def reset_episode(self, seed: int | None = None) -> None:
        if self._env is None:
            raise SiriusDataError("robosuite_sim: connect() the robot before reset_episode()")
        obs, _ = self._env.reset(seed=seed)
        self._store(obs, reward=0.0, success=False)

    def _store(self, obs: dict, reward: float, success: bool) -> None:
        flat: dict[str, Any] = {}
        for key, ft in self.dataset_features.items():
            if key == ACTION or ft["dtype"] == "video":
                continue
            source = obs["agent_pos"] if key == "observation.state" else obs["environment_state"]
            flat.update(zip(ft["names"], source.tolist(), strict=True))
        flat.update(obs.get("pixels", {}))
        self._obs = flat
        self.last_reward, self.last_success = reward, success

    def get_observation(self) -> dict[str, Any]:
        if self._obs is None:
            raise SiriusDataError("robosuite_sim: reset_episode() before the first observation")
        return dict(self._obs)

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        vector = np.array([action[name] for name in ACTION_NAMES], dtype=np.float32)
        obs, reward, _, _, info = self._env.step(vector)
        self._store(obs, reward=float(reward), success=bool(info["is_success"]))
        return action

    def disconnect(self) -> None:
        if self._env is not None:
            self._env.close()
            self._env = None
