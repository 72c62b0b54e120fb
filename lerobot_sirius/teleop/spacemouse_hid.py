"""Decoding of 3Dconnexion SpaceMouse HID input reports into axes and buttons.

The device sends short input reports whose first byte is the report id: id 1 carries the translation
(three signed little-endian 16-bit values: x, y, z), id 2 the rotation (rx, ry, rz) and id 3 a button
bit mask. Newer devices (SpaceMouse Wireless, Pro Wireless, universal receiver) send all six axes in one
13-byte report 1; older ones (SpaceNavigator, SpaceMouse Compact, Pro) send 7-byte reports 1 and 2.
The decoder tells them apart by report length, so it needs no per-model table. It lives in our code,
not in a driver, so that it can be tested by feeding it recorded report bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

TRANSLATION_REPORT = 1
ROTATION_REPORT = 2
BUTTON_REPORT = 3
AXES_PER_REPORT = 3
COMBINED_REPORT_LEN = 1 + 2 * 2 * AXES_PER_REPORT
SPLIT_REPORT_LEN = 1 + 2 * AXES_PER_REPORT
# 3Dconnexion's own USB vendor id, and Logitech's, under which the older devices were sold.
SPACEMOUSE_VENDOR_IDS: tuple[int, ...] = (0x256F, 0x046D)


def _int16_le(data: bytes, offset: int) -> int:
    return int.from_bytes(data[offset : offset + 2], "little", signed=True)


def _axes(data: bytes, count: int) -> list[int]:
    """The first ``count`` int16 values after the report id."""
    return [_int16_le(data, 1 + 2 * i) for i in range(count)]


@dataclass
class SpaceMouseState:
    """Latest raw readings: six device-frame axes (tx, ty, tz, rx, ry, rz) and the pressed-button mask."""

    axes: np.ndarray = field(default_factory=lambda: np.zeros(2 * AXES_PER_REPORT, dtype=np.int64))
    buttons: int = 0

    def pressed(self, button: int) -> bool:
        """Whether button number ``button`` (0 = left, 1 = right) is held."""
        return bool(self.buttons >> button & 1)

    def update(self, report: bytes | bytearray | list[int]) -> bool:
        """Apply one input report; returns False for report ids or lengths this decoder does not know."""
        data = bytes(report)
        if not data:
            return False
        report_id = data[0]
        if report_id == TRANSLATION_REPORT and len(data) >= COMBINED_REPORT_LEN:
            self.axes[:] = _axes(data, 2 * AXES_PER_REPORT)
        elif report_id == TRANSLATION_REPORT and len(data) >= SPLIT_REPORT_LEN:
            self.axes[:AXES_PER_REPORT] = _axes(data, AXES_PER_REPORT)
        elif report_id == ROTATION_REPORT and len(data) >= SPLIT_REPORT_LEN:
            self.axes[AXES_PER_REPORT:] = _axes(data, AXES_PER_REPORT)
        elif report_id == BUTTON_REPORT and len(data) >= 2:
            self.buttons = int.from_bytes(data[1:], "little")
        else:
            return False
        return True
