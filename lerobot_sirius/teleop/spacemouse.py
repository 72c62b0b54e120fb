"""SpaceMouse operator: a 6-DoF delta plus gripper, gated by whether the person is moving the device.

As in the Sirius paper, moving the SpaceMouse beyond its deadzone takes control from the robot and
letting it go (``release_steps`` control steps at rest) hands control back. The left button toggles the
gripper; the right button ends the episode: a short press marks it a success, a press held for
``long_press_s`` a failure. Reports are read with hidapi (the ``spacemouse`` extra) and decoded by
``spacemouse_hid`` in our code, so everything past the USB read is testable by feeding report bytes.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from lerobot_sirius.action_space import ACTION_NAMES, GRIPPER_CLOSED, GRIPPER_OPEN
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.teleop.config import GatedTeleopConfig
from lerobot_sirius.teleop.gated import EpisodeEvent, GatedTeleoperator, OperatorCommand
from lerobot_sirius.teleop.spacemouse_hid import SPACEMOUSE_VENDOR_IDS, SpaceMouseState

GRIPPER_BUTTON = 0
EPISODE_BUTTON = 1
UDEV_RULE = 'SUBSYSTEM=="hidraw", ATTRS{idVendor}=="256f", MODE="0666"'
MAX_REPORTS_PER_STEP = 64
REPORT_SIZE = 13


@GatedTeleopConfig.register_subclass("spacemouse")
@dataclass
class SpaceMouseTeleopConfig(GatedTeleopConfig):
    """``--teleop.type=spacemouse``; axes are scaled to [-1, 1] by ``full_scale`` before the deadzone."""

    vendor_id: int | None = None
    product_id: int | None = None
    full_scale: float = 350.0
    deadzone: float = 0.1
    pos_sensitivity: float = 1.0
    rot_sensitivity: float = 1.0
    # Device axes (tx, ty, tz, rx, ry, rz) feeding action dx, dy, dz, droll, dpitch, dyaw, with signs:
    # the orientation of robosuite's SpaceMouse driver for an arm facing the operator.
    axis_order: tuple[int, ...] = (1, 0, 2, 4, 3, 5)
    axis_signs: tuple[float, ...] = (1.0, 1.0, -1.0, 1.0, 1.0, -1.0)
    release_steps: int = 5
    long_press_s: float = 1.0

    def __post_init__(self) -> None:
        if sorted(self.axis_order) != list(range(6)) or len(self.axis_signs) != 6:
            raise SiriusDataError("--teleop.axis_order must permute 0..5, --teleop.axis_signs have 6 entries")
        if not 0.0 <= self.deadzone < 1.0:
            raise SiriusDataError(f"--teleop.deadzone must be in [0, 1), got {self.deadzone}")


class SpaceMouseTeleop(GatedTeleoperator):
    """LeRobot ``Teleoperator`` over a SpaceMouse; see the module docstring for the controls."""

    config_class = SpaceMouseTeleopConfig
    name = "spacemouse"

    def __init__(self, config: SpaceMouseTeleopConfig):
        super().__init__(config)
        self.config = config
        self.state = SpaceMouseState()
        self.device: Any = None
        self._active = False
        self._rest_steps = 0
        self._gripper = GRIPPER_OPEN
        self._gripper_toggles = 0
        self._pressed_at: float | None = None
        self._prev_buttons = 0
        self._events: set[EpisodeEvent] = set()

    @property
    def is_connected(self) -> bool:
        return self.device is not None

    def connect(self, calibrate: bool = True) -> None:
        self.device = open_spacemouse(self.config.vendor_id, self.config.product_id)

    def disconnect(self) -> None:
        if self.device is not None:
            self.device.close()
            self.device = None

    def feed(self, report: bytes | bytearray | list[int], now: float | None = None) -> None:
        """Apply one HID input report read from the device (or recorded) at time ``now``."""
        if not self.state.update(report):
            return
        now = time.monotonic() if now is None else now
        pressed = self.state.buttons & ~self._prev_buttons
        released = self._prev_buttons & ~self.state.buttons
        self._prev_buttons = self.state.buttons
        if pressed >> GRIPPER_BUTTON & 1:
            self._gripper_toggles += 1
        if pressed >> EPISODE_BUTTON & 1:
            self._pressed_at = now
        if released >> EPISODE_BUTTON & 1 and self._pressed_at is not None:
            long_press = now - self._pressed_at >= self.config.long_press_s
            self._events.add(EpisodeEvent.FAILURE if long_press else EpisodeEvent.SUCCESS)
            self._pressed_at = None

    def motion(self) -> np.ndarray:
        """The six device axes in action order, scaled to [-1, 1], with the deadzone zeroed."""
        cfg = self.config
        raw = self.state.axes[list(cfg.axis_order)] * np.asarray(cfg.axis_signs) / cfg.full_scale
        scaled = np.clip(raw, -1.0, 1.0)
        scaled[np.abs(scaled) < cfg.deadzone] = 0.0
        return scaled

    def _apply_gripper_toggles(self) -> None:
        if self._gripper_toggles % 2:
            self._gripper = GRIPPER_CLOSED if self._gripper == GRIPPER_OPEN else GRIPPER_OPEN
        self._gripper_toggles = 0

    def _read_device(self) -> None:
        if self.device is None:
            return
        for _ in range(MAX_REPORTS_PER_STEP):
            report = self.device.read(REPORT_SIZE)
            if not report:
                break
            self.feed(report)

    def get_action(self) -> dict[str, float]:
        self._read_device()
        self._apply_gripper_toggles()
        return dict(zip(ACTION_NAMES, self._action().tolist(), strict=True))

    def _action(self) -> np.ndarray:
        cfg = self.config
        motion = self.motion()
        scale = np.array([cfg.pos_sensitivity] * 3 + [cfg.rot_sensitivity] * 3)
        return np.append(np.clip(motion * scale, -1.0, 1.0), self._gripper).astype(np.float32)

    def reset_episode(self, seed: int | None = None) -> None:
        self._active = False
        self._rest_steps = 0
        self._gripper = GRIPPER_OPEN
        self._gripper_toggles = 0
        self._events.clear()

    def gate(self, observation: dict, robot_action: np.ndarray | None) -> OperatorCommand:
        """Active while the device is moved or the gripper button pressed, and ``release_steps`` after.

        On taking over, the gripper starts where the robot's proposed action had it.
        """
        was_active = self._active
        self._read_device()
        if np.any(self.motion() != 0.0) or self._gripper_toggles:
            self._active, self._rest_steps = True, 0
        elif self._active:
            self._rest_steps += 1
            self._active = self._rest_steps < self.config.release_steps
        if self._active and not was_active and robot_action is not None:
            self._gripper = GRIPPER_CLOSED if robot_action[-1] > 0 else GRIPPER_OPEN
        self._apply_gripper_toggles()
        return OperatorCommand(active=self._active, action=self._action() if self._active else None)

    def episode_events(self) -> set[EpisodeEvent]:
        events, self._events = self._events, set()
        return events

    def bindings(self) -> dict[str, str]:
        return {
            "move / twist the SpaceMouse": "take control (released: back to the robot)",
            "left button": "toggle the gripper",
            "right button (short press)": "end the episode: success",
            f"right button (held {self.config.long_press_s:g} s)": "end the episode: failure",
        }


def open_spacemouse(vendor_id: int | None = None, product_id: int | None = None) -> Any:
    """Open the first matching SpaceMouse with hidapi, non-blocking; one-line errors say what to fix."""
    try:
        import hid
    except ImportError as err:
        raise SiriusDataError(
            "--teleop.type=spacemouse needs hidapi: pip install 'lerobot-sirius[spacemouse]'"
        ) from err
    vendors = (vendor_id,) if vendor_id is not None else SPACEMOUSE_VENDOR_IDS
    found = [
        d
        for d in hid.enumerate()
        if d["vendor_id"] in vendors and (product_id is None or d["product_id"] == product_id)
    ]
    if not found:
        ids = ", ".join(f"{v:04x}" for v in vendors)
        raise SiriusDataError(f"no SpaceMouse found (USB vendor id {ids}); is it plugged in and switched on?")
    info = found[0]
    device = hid.device()
    try:
        device.open_path(info["path"])
    except OSError as err:
        path = info["path"].decode(errors="replace") if isinstance(info["path"], bytes) else info["path"]
        raise SiriusDataError(
            f"cannot open the SpaceMouse at {path} ({err}); if it is a permission problem, add the udev rule "
            f"'{UDEV_RULE}' to /etc/udev/rules.d/99-spacemouse.rules, run "
            "'sudo udevadm control --reload-rules && sudo udevadm trigger' and plug it in again"
        ) from err
    device.set_nonblocking(1)
    return device
