"""The per-episode style of a scripted expert: how it varies from one demonstration to the next.

Kept apart from the experts themselves, which need robosuite, so that configs holding a style (the
simulated operator's, evaluation's) can be parsed without importing the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ExpertStyleConfig:
    """Ranges the per-episode style is drawn from (uniformly); set low == high to fix a value."""

    speed: tuple[float, float] = (0.6, 1.0)  # multiplier on the position gain
    approach_offset: float = 0.01  # metres: max xy offset of the hover point before descending
    grasp_offset: float = 0.005  # metres: max shift of the grasp point along the object
    hover_height: tuple[float, float] = (0.06, 0.12)  # metres above the grasp point
    action_noise: tuple[float, float] = (0.0, 0.05)  # std of Gaussian noise on arm actions

    def sample(self, rng: np.random.Generator) -> EpisodeStyle:
        """Draw one episode's style."""
        angle = rng.uniform(0, 2 * np.pi)
        return EpisodeStyle(
            speed=float(rng.uniform(*self.speed)),
            approach_offset=self.approach_offset * rng.uniform() * np.array([np.cos(angle), np.sin(angle)]),
            grasp_offset=float(rng.uniform(-self.grasp_offset, self.grasp_offset)),
            hover_height=float(rng.uniform(*self.hover_height)),
            action_noise=float(rng.uniform(*self.action_noise)),
        )


@dataclass
class EpisodeStyle:
    """One episode's concrete style values."""

    speed: float
    approach_offset: np.ndarray
    grasp_offset: float
    hover_height: float
    action_noise: float
