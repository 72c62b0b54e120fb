"""Per-frame rewards from the Sirius labels, for offline RL on deployment data (the ``iql`` policy).

The paper's IQL baseline rewards the transition from frame ``t``: ``success`` (1) when the task is
solved after its action (the frame's ``next.success`` flag), else ``intv`` (0.25) on an intervention
frame and ``preintv`` (-0.25) on a pre-intervention frame, else ``other`` (0). A success frame takes the
success reward whatever its class. A dataset without ``next.success`` gets no success reward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import DataClass


@dataclass
class RewardConfig:
    """Reward values by outcome and class (``--policy.reward.*``); the paper's by default."""

    success: float = 1.0
    intv: float = 0.25
    preintv: float = -0.25
    other: float = 0.0


def frame_rewards(labels: FrameLabels, cfg: RewardConfig) -> np.ndarray:
    """Reward of every frame's transition, indexed by absolute frame ``index`` (float32)."""
    by_class = np.full(len(DataClass), cfg.other, dtype=np.float32)
    by_class[DataClass.INTV] = cfg.intv
    by_class[DataClass.PREINTV] = cfg.preintv
    reward = by_class[labels.data_class]
    if labels.success is not None:
        reward = np.where(labels.success.reshape(-1), np.float32(cfg.success), reward)
    table = np.zeros(int(labels.index.max()) + 1, dtype=np.float32)
    table[labels.index] = reward
    return table
