"""End-effector devices on a joint-space arm: SpaceMouse, keyboard or gamepad deltas become joints.

Our devices give the 7-D end-effector delta of ``action_space`` (dx, dy, dz, droll, dpitch, dyaw in
[-1, 1], gripper -1 open / +1 closed). A joint-space arm (SO-100/SO-101, Koch, OMX) takes joint
positions. :class:`EndEffectorOnJoints` wraps the device and maps each of its commands with LeRobot's
own kinematics processors, as LeRobot's phone-to-SO-100 example does: ``EEReferenceAndDelta`` (a
target relative to the pose latched, by forward kinematics, when the person took over),
``EEBoundsAndSafety`` (the workspace box), ``GripperVelocityToJoint`` and
``InverseKinematicsEEToJoints`` (placo on the arm's URDF). The device's deltas are velocities, so they
are summed into the target offset since the takeover: one IK step per frame only closes part of the
gap to a target, and a target re-anchored at the current pose every frame would leave the arm far
slower than the device commands, while a target that integrates the commands is reached with a lag
of a few frames. The settings are ``--kinematics.*`` flags of ``record`` rather than ``--robot.*``
ones, because LeRobot's robot configs have no such fields. The dataset keeps the joint command in
``action`` and the device's end-effector command in ``action.ee`` (zeros on frames the device did not
drive).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_sirius.action_space import ACTION_NAMES
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.hardware import device_errors
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand

EE_ACTION_FEATURE = "action.ee"
EE_ACTION_FEATURES: dict[str, dict] = {
    EE_ACTION_FEATURE: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": list(ACTION_NAMES)}
}
JOINT_SUFFIX = ".pos"


@dataclass
class KinematicsConfig:
    """``--kinematics.*``: map an end-effector device onto a joint-space arm (unset ``urdf_path``: off).

    Args:
        urdf_path: the arm's URDF (for the SO-101, the one LeRobot's docs point to).
        target_frame: the URDF frame the device moves (the SO-101's ``gripper_frame_link``).
        step_m: metres per frame of a translation axis at full deflection (the largest step).
        rotation_step_rad: radians per frame of a rotation axis at full deflection.
        bounds_min / bounds_max: the workspace box of the target frame, metres in the URDF's base frame.
        max_ee_step_m: LeRobot's jump guard between two consecutive targets.
        gripper_speed: gripper joint units per frame at a full open or close command.
        gripper_close_sign: the direction in which the gripper joint closes (-1: towards 0).
    """

    urdf_path: Path | None = None
    target_frame: str = "gripper_frame_link"
    step_m: float = 0.01
    rotation_step_rad: float = 0.05
    bounds_min: list[float] = field(default_factory=lambda: [-0.5, -0.5, 0.0])
    bounds_max: list[float] = field(default_factory=lambda: [0.5, 0.5, 0.5])
    max_ee_step_m: float = 0.05
    gripper_speed: float = 5.0
    gripper_close_sign: float = -1.0

    @property
    def enabled(self) -> bool:
        return self.urdf_path is not None

    def __post_init__(self) -> None:
        if self.urdf_path is not None and not Path(self.urdf_path).is_file():
            raise SiriusDataError(f"--kinematics.urdf_path={self.urdf_path}: no such file")
        if self.step_m <= 0 or self.max_ee_step_m <= 0:
            raise SiriusDataError("--kinematics.step_m and --kinematics.max_ee_step_m must be > 0")


class EndEffectorOnJoints(GatedTeleoperator):
    """An end-effector device driving a joint-space arm; see the module docstring."""

    def __init__(self, device: GatedTeleoperator, config: KinematicsConfig):
        self.name = f"{device.name}_on_joints"
        super().__init__(device.config)
        self.device = device
        self.config = config
        self._joints: list[str] = []
        self._state_index: np.ndarray | None = None
        self._pipeline = None
        self._offset: np.ndarray | None = None  # summed device deltas since the takeover (None: released)

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(self._joints, float)

    @property
    def is_connected(self) -> bool:
        return self.device.is_connected

    def connect(self, calibrate: bool = True) -> None:
        self.device.connect(calibrate)

    def disconnect(self) -> None:
        self.device.disconnect()

    def get_action(self) -> dict:
        return self.device.get_action()

    def observe_features(self, features: dict[str, dict]) -> None:
        """Build the kinematics pipeline for the robot's joints (its action names)."""
        self._joints = list(features[ACTION]["names"])
        if not all(name.endswith(JOINT_SUFFIX) for name in self._joints):
            raise SiriusDataError(
                f"--kinematics.urdf_path: the robot's actions {self._joints} are not joint positions (*.pos)"
            )
        state = list(features.get(OBS_STATE, {}).get("names") or [])
        missing = [n for n in self._joints if n not in state]
        if missing:
            raise SiriusDataError(f"--kinematics.urdf_path: the robot's {OBS_STATE} lacks {missing}")
        self._state_index = np.array([state.index(n) for n in self._joints])
        motors = [name.removesuffix(JOINT_SUFFIX) for name in self._joints]
        with device_errors(f"--kinematics.urdf_path={self.config.urdf_path}"):
            self._pipeline = kinematics_pipeline(self.config, motors)
        self.device.observe_features(features)

    def reset_episode(self, seed: int | None = None) -> None:
        self.device.reset_episode(seed)
        self._release()

    def _release(self) -> None:
        """Control went back to the policy (or a new episode began): the next takeover re-latches."""
        self._offset = None
        if self._pipeline is not None:
            self._pipeline.reset()

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        command = self.device.gate(observation, robot_action)
        if not command.active or command.action is None:
            self._release()
            return command
        joints = np.asarray(observation[OBS_STATE], dtype=np.float64)[self._state_index]
        ee = np.asarray(command.action, dtype=np.float32)
        return OperatorCommand(active=True, action=self.to_joints(ee, joints), ee_action=ee)

    def to_joints(self, ee: np.ndarray, joints: np.ndarray) -> np.ndarray:
        """The joint command for this frame's end-effector delta, from the follower's current joints."""
        cfg = self.config
        delta = np.asarray(ee[:6], dtype=np.float64) * np.r_[np.ones(3), np.full(3, cfg.rotation_step_rad)]
        self._offset = delta if self._offset is None else self._offset + delta
        x, y, z, wx, wy, wz = self._offset.tolist()
        device_action = {
            "enabled": True, "target_x": x, "target_y": y, "target_z": z,
            "target_wx": wx, "target_wy": wy, "target_wz": wz,
            "gripper_vel": float(ee[6]) * cfg.gripper_close_sign,
        }  # fmt: skip
        observation = dict(zip(self._joints, joints.tolist(), strict=True))
        out = self._pipeline((device_action, observation))
        return np.array([out[name] for name in self._joints], dtype=np.float32)

    def episode_events(self) -> set[EpisodeEvent]:
        return self.device.episode_events()

    @property
    def wants_session_keys(self) -> bool:
        return self.device.wants_session_keys

    def bindings(self) -> dict[str, str]:
        return self.device.bindings()

    def reserved_keys(self) -> set[str]:
        return self.device.reserved_keys()


def kinematics_pipeline(cfg: KinematicsConfig, motors: list[str]):
    """LeRobot's end-effector-delta-to-joints processor pipeline for ``motors`` (placo on the URDF)."""
    from lerobot.model.kinematics import RobotKinematics
    from lerobot.processor import RobotProcessorPipeline
    from lerobot.processor.converters import (
        robot_action_observation_to_transition,
        transition_to_robot_action,
    )
    from lerobot.robots.so_follower.robot_kinematic_processor import (
        EEBoundsAndSafety,
        EEReferenceAndDelta,
        GripperVelocityToJoint,
        InverseKinematicsEEToJoints,
    )

    kinematics = RobotKinematics(str(cfg.urdf_path), target_frame_name=cfg.target_frame, joint_names=motors)
    steps = {"x": cfg.step_m, "y": cfg.step_m, "z": cfg.step_m}
    bounds = {"min": cfg.bounds_min, "max": cfg.bounds_max}
    return RobotProcessorPipeline(
        steps=[
            EEReferenceAndDelta(
                kinematics=kinematics,
                end_effector_step_sizes=steps,
                motor_names=motors,
                use_latched_reference=True,
            ),
            EEBoundsAndSafety(end_effector_bounds=bounds, max_ee_step_m=cfg.max_ee_step_m),
            GripperVelocityToJoint(speed_factor=cfg.gripper_speed),
            InverseKinematicsEEToJoints(kinematics=kinematics, motor_names=motors),
        ],
        to_transition=robot_action_observation_to_transition,
        to_output=transition_to_robot_action,
    )
