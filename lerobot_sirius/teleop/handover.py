"""The handover ramp: how a follower arm reaches the leader's pose when the person takes over.

At a takeover the leader arm is wherever the person holds it, and the follower is wherever the policy
left it. Commanding the leader's pose at once would make the follower jump. Instead every joint moves
towards the leader by at most ``max_step`` per frame (joint units: degrees for the SO arms), until each
joint is within one step of the leader; from then on the follower follows the leader exactly. The
ramp's commands were chosen by neither the policy nor the person, so its frames are flagged
``handover`` and training gives them weight 0 (docs/hardware.md, "Handover").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_sirius.errors import SiriusDataError


@dataclass
class HandoverRamp:
    """Bounded-speed approach of a joint command to a moving target; see the module docstring."""

    max_step: float
    command: np.ndarray | None = None
    done: bool = True

    def __post_init__(self) -> None:
        if self.max_step <= 0:
            raise SiriusDataError(f"--teleop.ramp_step={self.max_step} must be > 0")

    def start(self, follower: np.ndarray) -> None:
        """Begin a handover from the follower's current joint positions."""
        self.command = np.asarray(follower, dtype=np.float32).copy()
        self.done = False

    def step(self, target: np.ndarray) -> tuple[np.ndarray, bool]:
        """This frame's joint command towards ``target`` and whether it is still a ramp frame."""
        target = np.asarray(target, dtype=np.float32)
        if self.done or self.command is None:
            self.command = target.copy()
            return self.command, False
        gap = target - self.command
        if np.all(np.abs(gap) <= self.max_step):
            self.command, self.done = target.copy(), True
            return self.command, False
        self.command = self.command + np.clip(gap, -self.max_step, self.max_step)
        return self.command, True
