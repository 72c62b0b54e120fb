"""A robot and an operator that need no hardware, behind LeRobot's ``Robot`` and ``Teleoperator`` APIs.

The record loop treats them exactly as it treats a real arm and a person: ``--robot.type=fake_follower``
is a follower without a simulator (no horizon, no success signal, so episodes last
``--dataset.episode_time_s`` and the loop waits ``--dataset.reset_time_s`` between them), whose
end-effector position integrates the commands it is sent; ``--teleop.type=scripted`` is an operator
who takes over during given frames of every episode and drives with a fixed action. Importing this
module registers both types; tests and examples import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import GatedTeleoperator, OperatorCommand

POSITION_NAMES: tuple[str, ...] = ("x", "y", "z")


@RobotConfig.register_subclass("fake_follower")
@dataclass
class FakeFollowerConfig(RobotConfig):
    """A follower whose position moves by ``step_m`` metres per unit of the dx, dy, dz commands."""

    step_m: float = 0.01
    calibration_dir: Path | None = None


class FakeFollower(Robot):
    """Integrates its end-effector commands into a position; see the module docstring."""

    config_class = FakeFollowerConfig
    name = "fake_follower"

    def __init__(self, config: FakeFollowerConfig):
        super().__init__(config)
        self.config = config
        self.position = np.zeros(len(POSITION_NAMES))
        self.sent: list[np.ndarray] = []
        self._connected = False

    @property
    def observation_features(self) -> dict:
        return dict.fromkeys(POSITION_NAMES, float)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        self._connected = True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    def get_observation(self) -> dict[str, Any]:
        return dict(zip(POSITION_NAMES, self.position.tolist(), strict=True))

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        command = np.array([action[name] for name in ACTION_NAMES], dtype=np.float32)
        self.sent.append(command)
        self.position += self.config.step_m * command[: len(POSITION_NAMES)]
        return action

    def disconnect(self) -> None:
        self._connected = False


@GatedTeleopConfig.register_subclass("scripted")
@dataclass(kw_only=True)
class ScriptedOperatorConfig(GatedTeleopConfig):
    """Take over during frames ``[start, end)`` of every episode, for each pair in ``takeovers``."""

    takeovers: list[tuple[int, int]] = field(default_factory=list)
    action: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)


class ScriptedOperator(GatedTeleoperator):
    """A person who follows a script; with no policy running it acts at every frame (demonstrations)."""

    config_class = ScriptedOperatorConfig
    name = "scripted"

    def __init__(self, config: ScriptedOperatorConfig):
        super().__init__(config)
        self.config = config
        self.frame = 0
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    def connect(self, calibrate: bool = True) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    def get_action(self) -> dict[str, float]:
        return dict(zip(ACTION_NAMES, self.config.action, strict=True))

    def reset_episode(self, seed: int | None = None) -> None:
        self.frame = 0

    def in_control(self, frame: int) -> bool:
        return any(start <= frame < end for start, end in self.config.takeovers)

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        active = robot_action is None or self.in_control(self.frame)
        self.frame += 1
        action = np.asarray(self.config.action, dtype=np.float32) if active else None
        return OperatorCommand(active=active, action=action)
