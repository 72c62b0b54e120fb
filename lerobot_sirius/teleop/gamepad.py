"""Gamepad operator: hold the right bumper to take control, release it to hand control back.

Device reading is LeRobot's ``GamepadController`` (pygame): left stick x-y, right stick z, the bumper
intervention flag, trigger buttons for the gripper, and Y / A / X for success / failure / re-record.
This class only turns its state into a gated 7-D action (rotation stays zero) and episode events.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from lerobot.teleoperators.gamepad.gamepad_utils import GamepadController, InputController
from lerobot.teleoperators.utils import TeleopEvents

from lerobot_sirius.action_space import ACTION_NAMES, GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand

END_STATUS_EVENTS: dict[TeleopEvents, EpisodeEvent] = {
    TeleopEvents.SUCCESS: EpisodeEvent.SUCCESS,
    TeleopEvents.FAILURE: EpisodeEvent.FAILURE,
    TeleopEvents.RERECORD_EPISODE: EpisodeEvent.RERECORD,
}


@GatedTeleopConfig.register_subclass("gamepad")
@dataclass
class GamepadGatedTeleopConfig(GatedTeleopConfig):
    """``--teleop.type=gamepad``; ``speed`` scales the sticks (in [-1, 1]) to the action."""

    speed: float = 1.0
    deadzone: float = 0.1


class GamepadGatedTeleop(GatedTeleoperator):
    """Gated gamepad teleoperator; see the module docstring."""

    config_class = GamepadGatedTeleopConfig
    name = "gamepad_gated"

    def __init__(self, config: GamepadGatedTeleopConfig):
        super().__init__(config)
        self.config = config
        self.controller: InputController | None = None
        self._gripper = GRIPPER_OPEN
        self._events: set[EpisodeEvent] = set()

    @property
    def is_connected(self) -> bool:
        return self.controller is not None

    def connect(self, calibrate: bool = True) -> None:
        try:
            controller = GamepadController(deadzone=self.config.deadzone)
            controller.start()
        except ImportError as err:
            raise SiriusDataError("--teleop.type=gamepad needs pygame: pip install pygame") from err
        if controller.joystick is None:
            raise SiriusDataError("--teleop.type=gamepad: no gamepad detected; plug one in and try again")
        self.controller = controller

    def disconnect(self) -> None:
        if self.controller is not None:
            self.controller.stop()
            self.controller = None

    def poll(self) -> bool:
        """Read the controller once: update gripper and events; returns whether the bumper is held."""
        controller = self.controller
        controller.update()
        command = controller.gripper_command()
        if command != "stay":
            self._gripper = GRIPPER_CLOSED if command == "close" else GRIPPER_OPEN
        status = controller.get_episode_end_status()
        if status in END_STATUS_EVENTS:
            self._events.add(END_STATUS_EVENTS[status])
        if not controller.running:
            self._events.add(EpisodeEvent.STOP)
        return bool(controller.should_intervene())

    def _action(self) -> np.ndarray:
        deltas = np.asarray(self.controller.get_deltas(), dtype=np.float64) * self.config.speed
        deltas = np.clip(deltas, -1.0, 1.0)
        return np.concatenate([deltas, np.zeros(3), [self._gripper]]).astype(np.float32)

    def get_action(self) -> dict[str, float]:
        self.poll()
        return dict(zip(ACTION_NAMES, self._action().tolist(), strict=True))

    def reset_episode(self, seed: int | None = None) -> None:
        self._gripper = GRIPPER_OPEN
        self._events.clear()

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        active = self.poll()
        return OperatorCommand(active=active, action=self._action() if active else None)

    def episode_events(self) -> set[EpisodeEvent]:
        events, self._events = self._events, set()
        return events

    def bindings(self) -> dict[str, str]:
        return {
            "right bumper (hold)": "take control (release: back to the robot)",
            "left stick / right stick": "move x-y / z",
            "triggers": "close / open the gripper",
            "Y / A / X": "end the episode: success / failure / re-record",
        }
