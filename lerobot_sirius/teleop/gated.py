"""The contract between the record loop and whoever may take over from the robot.

A gated teleoperator is a LeRobot ``Teleoperator`` that, each control step, is shown the current
observation and the action the robot policy proposes, and answers whether it is in control and, if
so, with which action. Human devices (SpaceMouse, keyboard, gamepad) ignore what they are shown and
report what the person does; the simulated operator uses it to decide when to step in. Episode
control (mark success or failure, re-record, stop the session) comes through ``episode_events``.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from lerobot.teleoperators.teleoperator import Teleoperator

from lerobot_sirius.action_space import ACTION_NAMES


class EpisodeEvent(StrEnum):
    """Operator requests the record loop acts on after the current step."""

    SUCCESS = "success"
    FAILURE = "failure"
    RERECORD = "rerecord"
    STOP = "stop"
    # Emergency stop: torque off, the episode in progress dropped, the session ended.
    ESTOP = "estop"


@dataclass
class OperatorCommand:
    """One step's answer: whether the operator is in control, and their action (a flat float32 array).

    ``handover`` marks a frame of a leader arm's handover ramp (:mod:`lerobot_sirius.teleop.handover`);
    ``ee_action`` is the end-effector command a joint action was mapped from
    (:mod:`lerobot_sirius.teleop.kinematics`).
    """

    active: bool
    action: np.ndarray | None = None
    handover: bool = False
    ee_action: np.ndarray | None = None


class GatedTeleoperator(Teleoperator, abc.ABC):
    """A ``Teleoperator`` that can also gate control between itself and a robot policy.

    It fills in LeRobot's abstract methods that none of our operators needs (no calibration, no
    configuration, no feedback channel, the end-effector action space); a device that has them overrides.
    """

    @property
    def action_features(self) -> dict:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def feedback_features(self) -> dict:
        return {}

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to calibrate."""

    def configure(self) -> None:
        """Nothing to configure."""

    def send_feedback(self, feedback: dict) -> None:
        """No feedback channel."""

    @abc.abstractmethod
    def reset_episode(self, seed: int | None = None) -> None:
        """Called at every episode start (after the environment or robot was reset)."""

    @abc.abstractmethod
    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        """Decide this step's control. ``robot_action`` is the policy's latest proposal, None when no
        policy runs (demonstrations). While the operator holds control an action-chunking policy is not
        asked, so it is then the proposal of the frame they took over: decide hand-backs without it."""

    def observe_features(self, features: dict[str, dict]) -> None:
        """Shown the dataset features before the first episode (default: not needed)."""

    def on_help_request(self, requesting: bool) -> None:
        """Told before each ``gate`` whether the robot asks for help (default: nothing to do, a person
        is called by the terminal bell or the viewer)."""

    @property
    def attending(self) -> bool:
        """Whether the operator watched the last gated frame (default: yes, a person's gaze is not known)."""
        return True

    def episode_events(self) -> set[EpisodeEvent]:
        """Events raised since the last call (default: none)."""
        return set()

    @property
    def wants_session_keys(self) -> bool:
        """Whether the person sits at a keyboard, so the record loop listens for LeRobot's session keys
        (arrows, esc). Devices with their own episode buttons and the simulated operator don't."""
        return False

    def bindings(self) -> dict[str, str]:
        """Human-readable controls, printed by the record loop at start (default: none)."""
        return {}

    def reserved_keys(self) -> set[str]:
        """Keyboard keys the device reads itself, which the session-key listener must ignore (LeRobot
        0.7's listener also takes n, r and q as next, re-record and quit; default: none)."""
        return set()
