"""The end-effector action space that operators, experts and the robosuite env share.

Seven numbers per step, each in [-1, 1]: a position delta (x, y, z), a rotation delta (roll, pitch,
yaw) in the robot's base frame, and the gripper command (-1 open, +1 closed). This is robosuite's
OSC_POSE controller input, and what every gated teleoperator writes when it takes over.
"""

from __future__ import annotations

ACTION_NAMES: tuple[str, ...] = ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper")
ACTION_DIM = len(ACTION_NAMES)
GRIPPER_OPEN, GRIPPER_CLOSED = -1.0, 1.0
