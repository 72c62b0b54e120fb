"""Robots and operators that need no hardware, behind LeRobot's ``Robot`` and ``Teleoperator`` APIs.

The record loop treats them exactly as it treats a real arm and a person:

- ``--robot.type=fake_follower``: a follower without a simulator (no horizon, no success signal, so
  episodes last ``--dataset.episode_time_s`` and the loop waits ``--dataset.reset_time_s`` between
  them), whose end-effector position integrates the commands it is sent;
- ``--teleop.type=scripted``: an operator who takes over during given frames of every episode and
  drives with a fixed action;
- ``--robot.type=fake_joint_follower``: a joint-space arm (the SO-101's joint names by default) whose
  servos reach each commanded position within the frame, with a motor bus whose torque can be cut;
- ``fake_leader``: a LeRobot leader arm whose pose a script moves (keyframes, linear in between),
  and, gated, ``--teleop.type=fake_leader`` (the same takeover rules as ``so101_leader``);
- ``fake_keys``: a LeRobot teleoperator that holds given keys down at given frames, the scripted
  person's hand on the keyboard or pedal (``--teleop.switch.type=fake_keys``).

Importing this module registers all of them; tests and examples import it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from lerobot.robots.config import RobotConfig
from lerobot.robots.robot import Robot
from lerobot.teleoperators.config import TeleoperatorConfig
from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import GatedTeleoperator, OperatorCommand
from lerobot_sirius.teleop.leader import register_gated_leader

POSITION_NAMES: tuple[str, ...] = ("x", "y", "z")
SO101_JOINTS: tuple[str, ...] = tuple(
    f"{motor}.pos"
    for motor in ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
)


class NoHardware:
    """What a device without hardware does for LeRobot's connection and calibration API: connecting
    flips a flag, there is nothing to calibrate or configure, and no feedback channel."""

    _connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    @property
    def is_calibrated(self) -> bool:
        return True

    def connect(self, calibrate: bool = True) -> None:
        self._connected = True

    def disconnect(self) -> None:
        self._connected = False

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    @property
    def feedback_features(self) -> dict:
        return {}

    def send_feedback(self, feedback: dict[str, Any]) -> None:
        """No feedback channel."""


@RobotConfig.register_subclass("fake_follower")
@dataclass
class FakeFollowerConfig(RobotConfig):
    """A follower whose position moves by ``step_m`` metres per unit of the dx, dy, dz commands."""

    step_m: float = 0.01
    calibration_dir: Path | None = None


class FakeFollower(NoHardware, Robot):
    """Integrates its end-effector commands into a position; see the module docstring."""

    config_class = FakeFollowerConfig
    name = "fake_follower"

    def __init__(self, config: FakeFollowerConfig):
        super().__init__(config)
        self.config = config
        self.position = np.zeros(len(POSITION_NAMES))
        self.sent: list[np.ndarray] = []

    @property
    def observation_features(self) -> dict:
        return dict.fromkeys(POSITION_NAMES, float)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    def get_observation(self) -> dict[str, Any]:
        return dict(zip(POSITION_NAMES, self.position.tolist(), strict=True))

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        command = np.array([action[name] for name in ACTION_NAMES], dtype=np.float32)
        self.sent.append(command)
        self.position += self.config.step_m * command[: len(POSITION_NAMES)]
        return action


@GatedTeleopConfig.register_subclass("scripted")
@dataclass(kw_only=True)
class ScriptedOperatorConfig(GatedTeleopConfig):
    """Take over during frames ``[start, end)`` of every episode, for each pair in ``takeovers``."""

    takeovers: list[tuple[int, int]] = field(default_factory=list)
    action: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)


class ScriptedOperator(NoHardware, GatedTeleoperator):
    """A person who follows a script; with no policy running it acts at every frame (demonstrations)."""

    config_class = ScriptedOperatorConfig
    name = "scripted"

    def __init__(self, config: ScriptedOperatorConfig):
        super().__init__(config)
        self.config = config
        self.frame = 0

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


class FakeBus:
    """The part of a LeRobot motor bus the emergency stop uses."""

    def __init__(self) -> None:
        self.torque_enabled = True

    def disable_torque(self) -> None:
        self.torque_enabled = False


@RobotConfig.register_subclass("fake_joint_follower")
@dataclass
class FakeJointFollowerConfig(RobotConfig):
    """A joint-space follower starting at ``start`` (zeros by default); with ``fail_at_frame`` its
    bus fails at that command (counted over the session), like a servo that overloads."""

    joints: list[str] = field(default_factory=lambda: list(SO101_JOINTS))
    start: list[float] | None = None
    fail_at_frame: int | None = None
    calibration_dir: Path | None = None


class FakeJointFollower(NoHardware, Robot):
    """Servos that reach each commanded joint position within the frame; see the module docstring."""

    config_class = FakeJointFollowerConfig
    name = "fake_joint_follower"
    # Every follower built, newest last: tests inspect the one a command used.
    instances: ClassVar[list[FakeJointFollower]] = []

    def __init__(self, config: FakeJointFollowerConfig):
        super().__init__(config)
        FakeJointFollower.instances.append(self)
        self.config = config
        start = np.zeros(len(config.joints)) if config.start is None else config.start
        self.position = np.array(start, dtype=float)
        self.positions: list[np.ndarray] = [self.position.copy()]
        self.bus = FakeBus()

    @property
    def observation_features(self) -> dict:
        return dict.fromkeys(self.config.joints, float)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.config.joints, float)

    def get_observation(self) -> dict[str, Any]:
        return dict(zip(self.config.joints, self.position.tolist(), strict=True))

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        if len(self.positions) - 1 == self.config.fail_at_frame:
            raise RuntimeError(f"servo overload at command {self.config.fail_at_frame}")
        if self.bus.torque_enabled:
            self.position = np.array([action[name] for name in self.config.joints], dtype=float)
        self.positions.append(self.position.copy())
        return action


@TeleoperatorConfig.register_subclass("fake_leader")
@dataclass
class FakeLeaderConfig(TeleoperatorConfig):
    """A leader whose pose follows ``script``: (frame, pose) keyframes, linear in between, held after
    the last one. Frames count ``get_action`` calls (one per control step of the record loop)."""

    port: str = "fake"
    joints: list[str] = field(default_factory=lambda: list(SO101_JOINTS))
    script: list[tuple[int, list[float]]] = field(default_factory=list)


class FakeLeader(NoHardware, Teleoperator):
    """The scripted leader arm; see :class:`FakeLeaderConfig`."""

    config_class = FakeLeaderConfig
    name = "fake_leader"

    def __init__(self, config: FakeLeaderConfig):
        super().__init__(config)
        self.config = config
        self.frame = 0

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self.config.joints, float)

    def pose_at(self, frame: int) -> np.ndarray:
        if not self.config.script:
            return np.zeros(len(self.config.joints))
        frames = np.array([f for f, _ in self.config.script], dtype=float)
        poses = np.array([p for _, p in self.config.script], dtype=float)
        return np.array([np.interp(frame, frames, poses[:, j]) for j in range(poses.shape[1])])

    def get_action(self) -> dict[str, Any]:
        pose = self.pose_at(self.frame)
        self.frame += 1
        return dict(zip(self.config.joints, pose.tolist(), strict=True))


@TeleoperatorConfig.register_subclass("fake_keys")
@dataclass
class FakeKeysConfig(TeleoperatorConfig):
    """Keys held down at given frames (``get_action`` calls): ``presses[frame]`` is the key."""

    presses: dict[int, str] = field(default_factory=dict)


class FakeKeys(NoHardware, Teleoperator):
    """A scripted hand on the keyboard or pedal; ``get_action`` names the keys held, like LeRobot's
    ``keyboard`` teleoperator."""

    config_class = FakeKeysConfig
    name = "fake_keys"

    def __init__(self, config: FakeKeysConfig):
        super().__init__(config)
        self.config = config
        self.frame = 0

    @property
    def action_features(self) -> dict:
        return {}

    def get_action(self) -> dict[str, Any]:
        key = self.config.presses.get(self.frame)
        self.frame += 1
        return {} if key is None else {key: None}


GatedFakeLeaderConfig = register_gated_leader("fake_leader")
