"""SpaceMouse HID decoding and gating, and the gating of the keyboard and gamepad operators."""

import os

import numpy as np
import pytest
from lerobot.teleoperators.gamepad.gamepad_utils import InputController
from lerobot.teleoperators.utils import TeleopEvents

from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.teleop.config import GatedTeleopConfig, make_gated_teleoperator
from lerobot_sirius.teleop.gamepad import GamepadGatedTeleop, GamepadGatedTeleopConfig
from lerobot_sirius.teleop.gated import EpisodeEvent
from lerobot_sirius.teleop.keyboard import KeyboardGatedTeleop, KeyboardGatedTeleopConfig
from lerobot_sirius.teleop.spacemouse import SpaceMouseTeleop, SpaceMouseTeleopConfig, open_spacemouse
from lerobot_sirius.teleop.spacemouse_hid import SpaceMouseState


def int16(value: int) -> list[int]:
    return list(value.to_bytes(2, "little", signed=True))


def combined_report(*axes: int) -> bytes:
    """A 13-byte report 1 as sent by a SpaceMouse Wireless: all six axes."""
    return bytes([1, *(b for a in axes for b in int16(a))])


# Recorded from a SpaceMouse Wireless: push right (+x) and a little forward, then at rest.
PUSH_RIGHT = bytes.fromhex("015e01d8ff0000000000000000")
AT_REST = bytes.fromhex("01000000000000000000000000")
# A SpaceMouse Compact sends translation and rotation in separate 7-byte reports.
COMPACT_TRANSLATION = bytes.fromhex("01640038ff0a00")
COMPACT_ROTATION = bytes.fromhex("02f6ff2c01d4fe")
LEFT_DOWN, RIGHT_DOWN, BOTH_UP = bytes([3, 1]), bytes([3, 2]), bytes([3, 0])


def make_mouse(**overrides) -> SpaceMouseTeleop:
    return SpaceMouseTeleop(SpaceMouseTeleopConfig(**overrides))


def test_combined_report_parses_six_axes():
    state = SpaceMouseState()
    assert state.update(PUSH_RIGHT)
    assert state.axes.tolist() == [350, -40, 0, 0, 0, 0]
    assert state.update(combined_report(-1, 2, -300, 32767, -32768, 7))
    assert state.axes.tolist() == [-1, 2, -300, 32767, -32768, 7]


def test_split_reports_update_their_half():
    state = SpaceMouseState()
    state.update(COMPACT_TRANSLATION)
    assert state.axes.tolist() == [100, -200, 10, 0, 0, 0]
    state.update(COMPACT_ROTATION)
    assert state.axes.tolist() == [100, -200, 10, -10, 300, -300]


def test_buttons_and_unknown_reports():
    state = SpaceMouseState()
    state.update(RIGHT_DOWN)
    assert state.pressed(1) and not state.pressed(0)
    state.update(bytes([3, 3]))
    assert state.pressed(0) and state.pressed(1)
    assert not state.update(bytes([23, 1, 2, 3]))
    assert not state.update(b"")
    assert state.buttons == 3


def test_motion_is_scaled_remapped_and_deadzoned():
    mouse = make_mouse(deadzone=0.2)
    mouse.feed(combined_report(350, -40, 175, 0, 0, 700))
    # action dx <- device ty, dy <- tx, dz <- -tz, dyaw <- -rz; |ty| / 350 is inside the deadzone.
    np.testing.assert_allclose(mouse.motion(), [0.0, 1.0, -0.5, 0.0, 0.0, -1.0])


def test_gating_turns_on_above_deadzone_and_off_on_release():
    mouse = make_mouse(deadzone=0.1, release_steps=2)
    robot_action = np.array([0, 0, 0, 0, 0, 0, -1.0], dtype=np.float32)
    mouse.feed(combined_report(20, 0, 0, 0, 0, 0))  # 20 / 350 < 0.1: still robot
    assert not mouse.gate({}, robot_action).active
    mouse.feed(PUSH_RIGHT)
    command = mouse.gate({}, robot_action)
    assert command.active
    assert command.action.shape == (7,) and command.action[1] == pytest.approx(1.0)
    mouse.feed(AT_REST)
    assert mouse.gate({}, robot_action).active  # one step at rest: still held
    released = mouse.gate({}, robot_action)
    assert not released.active and released.action is None
    mouse.feed(PUSH_RIGHT)
    assert mouse.gate({}, robot_action).active


def test_gripper_follows_robot_on_takeover_and_left_button_toggles():
    mouse = make_mouse(release_steps=1)
    closed = np.array([0, 0, 0, 0, 0, 0, 1.0], dtype=np.float32)
    mouse.feed(PUSH_RIGHT)
    assert mouse.gate({}, closed).action[-1] == 1.0
    mouse.feed(LEFT_DOWN)
    mouse.feed(BOTH_UP)
    assert mouse.gate({}, closed).action[-1] == -1.0
    mouse.feed(AT_REST)
    assert not mouse.gate({}, closed).active


def test_left_button_alone_takes_control():
    mouse = make_mouse(release_steps=3)
    mouse.feed(LEFT_DOWN)
    command = mouse.gate({}, np.zeros(7, dtype=np.float32))
    assert command.active and command.action[-1] == 1.0


def test_right_button_marks_success_or_failure_by_press_length():
    mouse = make_mouse(long_press_s=1.0)
    mouse.feed(RIGHT_DOWN, now=10.0)
    mouse.feed(BOTH_UP, now=10.3)
    assert mouse.episode_events() == {EpisodeEvent.SUCCESS}
    assert mouse.episode_events() == set()
    mouse.feed(RIGHT_DOWN, now=20.0)
    mouse.feed(BOTH_UP, now=21.5)
    assert mouse.episode_events() == {EpisodeEvent.FAILURE}


def test_reset_episode_hands_control_back():
    mouse = make_mouse()
    mouse.feed(PUSH_RIGHT)
    assert mouse.gate({}, None).active
    mouse.reset_episode()
    mouse.feed(AT_REST)
    assert not mouse.gate({}, None).active


def test_bad_axis_order_is_refused():
    with pytest.raises(SiriusDataError, match="axis_order"):
        SpaceMouseTeleopConfig(axis_order=(0, 0, 1, 2, 3, 4))


def test_connect_without_device_is_a_clear_error():
    try:
        import hid  # noqa: F401
    except ImportError:
        expected = "pip install 'lerobot-sirius\\[spacemouse\\]'"
    else:
        expected = "no SpaceMouse found"
    with pytest.raises(SiriusDataError, match=expected):
        open_spacemouse()


def test_keyboard_take_key_toggles_control():
    keys = KeyboardGatedTeleop(KeyboardGatedTeleopConfig(speed=0.5))
    assert not keys.gate({}, None).active
    keys.handle_key("w", True)
    assert not keys.gate({}, None).active  # motion alone does not take control
    keys.keys.event_queue.put(("t", True))  # through LeRobot's listener queue
    command = keys.gate({}, None)
    assert command.active
    np.testing.assert_allclose(command.action, [0.5, 0, 0, 0, 0, 0, -1.0])
    keys.handle_key("t", False)
    keys.handle_key("g", True)
    assert keys.gate({}, None).action[-1] == 1.0
    keys.handle_key("t", True)
    assert not keys.gate({}, None).active


def test_keyboard_events_fire_once_per_press():
    keys = KeyboardGatedTeleop(KeyboardGatedTeleopConfig())
    keys.handle_key("y", True)
    keys.handle_key("y", True)  # auto-repeat while held
    assert keys.episode_events() == {EpisodeEvent.SUCCESS}
    assert keys.episode_events() == set()
    keys.handle_key("n", True)
    assert keys.episode_events() == {EpisodeEvent.FAILURE}


@pytest.mark.skipif("DISPLAY" in os.environ, reason="a display is there, so the listener starts")
def test_keyboard_without_display_is_a_clear_error():
    with pytest.raises(SiriusDataError, match="needs a display"):
        KeyboardGatedTeleop(KeyboardGatedTeleopConfig()).connect()


class StickController(InputController):
    """LeRobot's controller base with the sticks held at fixed deflections (no pygame device)."""

    def __init__(self, deltas: tuple[float, float, float]):
        super().__init__()
        self.deltas = deltas

    def get_deltas(self):
        return self.deltas


def test_gamepad_bumper_gates_and_buttons_raise_events():
    pad = GamepadGatedTeleop(GamepadGatedTeleopConfig(speed=0.5))
    pad.controller = StickController((1.0, -0.4, 0.0))
    assert not pad.gate({}, None).active
    pad.controller.intervention_flag = True
    pad.controller.close_gripper_command = True
    command = pad.gate({}, None)
    assert command.active
    np.testing.assert_allclose(command.action, [0.5, -0.2, 0, 0, 0, 0, 1.0])
    pad.controller.intervention_flag = False
    pad.controller.episode_end_status = TeleopEvents.RERECORD_EPISODE
    assert not pad.gate({}, None).active
    assert pad.episode_events() == {EpisodeEvent.RERECORD}


def test_teleop_types_are_registered_and_built_by_the_factory():
    assert {"spacemouse", "keyboard", "gamepad", "simulated"} <= set(GatedTeleopConfig.get_known_choices())
    assert isinstance(make_gated_teleoperator(SpaceMouseTeleopConfig()), SpaceMouseTeleop)
