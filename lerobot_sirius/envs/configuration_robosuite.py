"""LeRobot ``EnvConfig`` for the robosuite tasks: ``--env.type=robosuite --env.task=NutAssemblySquare``.

``make_env`` builds environments with ``gym.make(cfg.gym_id, **cfg.gym_kwargs)``; the gym ids are
registered by importing ``lerobot_sirius.envs`` (``package_name``), which ``make_env`` does itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import draccus
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_sirius.envs.robosuite_env import (
    ACTION_DIM,
    DEFAULT_CONTROL_FREQ,
    DEFAULT_IMAGE_SIZE,
    ENV_STATE_DIMS,
    STATE_NAMES,
    TASK_HORIZONS,
    check_cameras,
    check_task,
)

GYM_NAMESPACE = "lerobot_sirius"
ROBOSUITE = "robosuite"


@EnvConfig.register_subclass(ROBOSUITE)
@dataclass
class RobosuiteEnvConfig(EnvConfig):
    """A robosuite task; ``episode_length`` defaults to the task's horizon (400 NutAssemblySquare)."""

    task: str | None = "NutAssemblySquare"
    fps: int = DEFAULT_CONTROL_FREQ
    episode_length: int | None = None
    cameras: list[str] = field(default_factory=list)
    image_size: int = DEFAULT_IMAGE_SIZE
    render_mode: str | None = "rgb_array"
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_task(self.task)
        check_cameras(self.cameras)
        if self.episode_length is None:
            self.episode_length = TASK_HORIZONS[self.task]
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(len(STATE_NAMES),)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIMS[self.task],)),
        }
        self.features_map = {ACTION: ACTION, "agent_pos": OBS_STATE, "environment_state": OBS_ENV_STATE}
        for cam in self.cameras:
            shape = (self.image_size, self.image_size, 3)
            self.features[f"pixels/{cam}"] = PolicyFeature(type=FeatureType.VISUAL, shape=shape)
            self.features_map[f"pixels/{cam}"] = f"{OBS_IMAGES}.{cam}"

    @property
    def package_name(self) -> str:
        return "lerobot_sirius.envs"

    @property
    def gym_id(self) -> str:
        return f"{GYM_NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "horizon": self.episode_length,
            "cameras": tuple(self.cameras),
            "image_size": self.image_size,
            "control_freq": self.fps,
            "render_mode": self.render_mode,
        }


@dataclass
class SimEnvConfig(EnvConfig, draccus.ChoiceRegistry):
    """``--env.*`` of our commands: a LeRobot env choice where ``--env.type`` may be left out.

    It has a registry of its own, holding the simulated envs that have a scripted expert and an
    operator (``robosuite``), with ``robosuite`` as the default, so ``--env.task=Lift`` and
    ``--env.type=robosuite --env.task=Lift`` (as ``lerobot-eval`` and ``record`` take it) both parse.
    ``draccus.ChoiceRegistry`` is a direct base for draccus 0.11 (see ``GatedTeleopConfig``).
    """

    _choice_registry: ClassVar[dict[str, Any]] = {}

    @classmethod
    def default_choice_name(cls) -> str:
        return ROBOSUITE


SimEnvConfig.register_subclass(ROBOSUITE, RobosuiteEnvConfig)
