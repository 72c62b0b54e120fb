"""Human workload metrics of deployment data, per round and overall (docs/architecture.md, "Workload").

Only deployment episodes count (warm-start demonstrations are not workload):

- intervention ratio: INTV frames / deployment frames
- intervention frequency: intervention segments / deployment episodes
- mean intervention length: INTV frames / intervention segments
- team success rate: share of deployment episodes that end in success (needs ``next.success``)

A metric without a denominator (no deployment episodes, no interventions, no success column) is None.
Autonomous success comes from ``lerobot-sirius eval``, not from recorded data.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lerobot_sirius.data.frames import EpisodeTable

# The workload figures a report gives per round (each a field of ``Workload``).
WORKLOAD_METRICS = ("intervention_ratio", "intervention_frequency", "mean_intervention_length")


@dataclass(frozen=True)
class Workload:
    episodes: int
    frames: int
    intv_frames: int
    intv_segments: int
    intervention_ratio: float | None
    intervention_frequency: float | None
    mean_intervention_length: float | None
    team_success_rate: float | None

    def as_dict(self) -> dict:
        return asdict(self)


def _ratio(num: float, den: float) -> float | None:
    return float(num) / float(den) if den else None


def workload(episodes: EpisodeTable, mask: np.ndarray | None = None) -> Workload:
    """Workload over the deployment episodes of ``episodes`` (optionally restricted by a row mask)."""
    rows = ~episodes.is_demo if mask is None else (~episodes.is_demo & mask)
    frames = int(episodes.length[rows].sum())
    intv = int(episodes.intv_frames[rows].sum())
    segments = int(episodes.intv_segments[rows].sum())
    n = int(rows.sum())
    success = None
    if episodes.success is not None:
        success = _ratio(int(episodes.success[rows].sum()), n)
    return Workload(
        episodes=n,
        frames=frames,
        intv_frames=intv,
        intv_segments=segments,
        intervention_ratio=_ratio(intv, frames),
        intervention_frequency=_ratio(segments, n),
        mean_intervention_length=_ratio(intv, segments),
        team_success_rate=success,
    )


def workload_by_round(episodes: EpisodeTable) -> dict[int, Workload]:
    """Workload of each round present in ``episodes`` (round 0, the demos, has no deployment episodes)."""
    return {int(r): workload(episodes, episodes.round == r) for r in np.unique(episodes.round)}
