"""What the record loop asks of a robot beyond LeRobot's ``Robot``: resets, task success, a horizon.

Real arms do not have these (the operator resets the scene and marks success), so the loop checks
for this protocol instead of requiring it; simulated robots implement it.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class EpisodicRobot(Protocol):
    """A robot that can reset its world and report the task's reward and success after each action."""

    horizon: int
    last_reward: float
    last_success: bool

    def reset_episode(self, seed: int | None = None) -> None:
        """Put the world in a fresh (seeded) initial state."""

    @property
    def dataset_features(self) -> dict[str, dict]:
        """LeRobot dataset features (observations and action) of this robot."""

    @property
    def env(self) -> Any:
        """The simulated environment (for operators that read privileged state)."""
