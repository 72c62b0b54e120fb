"""Keyboard operator: a toggle key takes and releases control; held letter keys move the arm.

Key events come from LeRobot's ``KeyboardTeleop`` (its pynput listener and event queue, which also
handle the no-display case); this class only turns them into a gated 7-D action. Keys are letters
because LeRobot's listener queues character keys only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_sirius.action_space import ACTION_NAMES, GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand

# key -> (action dimension, direction)
DEFAULT_MOTION_KEYS: dict[str, tuple[int, int]] = {
    "w": (0, 1), "s": (0, -1), "a": (1, 1), "d": (1, -1), "r": (2, 1), "f": (2, -1),
    "j": (3, 1), "l": (3, -1), "i": (4, 1), "k": (4, -1), "u": (5, 1), "o": (5, -1),
}  # fmt: skip


@GatedTeleopConfig.register_subclass("keyboard")
@dataclass
class KeyboardGatedTeleopConfig(GatedTeleopConfig):
    """``--teleop.type=keyboard``; ``speed`` is the action magnitude of a held motion key."""

    speed: float = 0.5
    take_key: str = "t"
    gripper_key: str = "g"
    success_key: str = "y"
    failure_key: str = "n"
    motion_keys: dict[str, tuple[int, int]] = field(default_factory=lambda: dict(DEFAULT_MOTION_KEYS))


class KeyboardGatedTeleop(GatedTeleoperator):
    """Gated keyboard teleoperator; see the module docstring."""

    config_class = KeyboardGatedTeleopConfig
    name = "keyboard_gated"

    def __init__(self, config: KeyboardGatedTeleopConfig):
        super().__init__(config)
        self.config = config
        from lerobot.teleoperators.keyboard import KeyboardTeleop, KeyboardTeleopConfig  # imports pynput

        self.keys = KeyboardTeleop(KeyboardTeleopConfig(id=config.id, calibration_dir=config.calibration_dir))
        self.held: set[str] = set()
        self._active = False
        self._gripper = GRIPPER_OPEN
        self._events: set[EpisodeEvent] = set()

    @property
    def is_connected(self) -> bool:
        return self.keys.is_connected

    def connect(self, calibrate: bool = True) -> None:
        self.keys.connect()
        if not self.keys.is_connected:
            raise SiriusDataError("--teleop.type=keyboard needs a display to read keys (is DISPLAY set?)")

    def disconnect(self) -> None:
        if self.keys.is_connected:
            self.keys.disconnect()

    def handle_key(self, key: str, pressed: bool) -> None:
        """Apply one key press or release; toggles and events fire on the press edge only."""
        if not pressed:
            self.held.discard(key)
            return
        if key in self.held:
            return
        self.held.add(key)
        cfg = self.config
        if key == cfg.take_key:
            self._active = not self._active
        elif key == cfg.gripper_key:
            self._gripper = GRIPPER_CLOSED if self._gripper == GRIPPER_OPEN else GRIPPER_OPEN
        elif key == cfg.success_key:
            self._events.add(EpisodeEvent.SUCCESS)
        elif key == cfg.failure_key:
            self._events.add(EpisodeEvent.FAILURE)

    def _drain(self) -> None:
        queue = self.keys.event_queue
        while not queue.empty():
            self.handle_key(*queue.get_nowait())

    def _action(self) -> np.ndarray:
        motion = np.zeros(len(ACTION_NAMES) - 1)
        for key in self.held:
            if key in self.config.motion_keys:
                dim, sign = self.config.motion_keys[key]
                motion[dim] += sign * self.config.speed
        return np.append(np.clip(motion, -1.0, 1.0), self._gripper).astype(np.float32)

    def get_action(self) -> dict[str, float]:
        self._drain()
        return dict(zip(ACTION_NAMES, self._action().tolist(), strict=True))

    def reset_episode(self, seed: int | None = None) -> None:
        self._active = False
        self._gripper = GRIPPER_OPEN
        self._events.clear()

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        was_active = self._active
        self._drain()
        if self._active and not was_active and robot_action is not None:
            self._gripper = GRIPPER_CLOSED if robot_action[-1] > 0 else GRIPPER_OPEN
        return OperatorCommand(active=self._active, action=self._action() if self._active else None)

    def episode_events(self) -> set[EpisodeEvent]:
        events, self._events = self._events, set()
        return events

    @property
    def wants_session_keys(self) -> bool:
        return True

    def reserved_keys(self) -> set[str]:
        cfg = self.config
        return {cfg.take_key, cfg.gripper_key, cfg.success_key, cfg.failure_key, *cfg.motion_keys}

    def bindings(self) -> dict[str, str]:
        cfg = self.config
        return {
            cfg.take_key: "take / release control",
            "w s / a d / r f": "move x / y / z",
            "j l / i k / u o": "roll / pitch / yaw",
            cfg.gripper_key: "toggle the gripper",
            cfg.success_key: "end the episode: success",
            cfg.failure_key: "end the episode: failure",
        }
