"""Workload metrics per round in rerun (docs/architecture.md, "Workload";
computed by ``lerobot_sirius.data.workload``).

Each metric is logged under ``metrics/<name>`` as a static bar chart over the rounds that have it,
which stays visible whatever timeline the viewer is scrubbing (the rollout uses ``index``). A metric
with one round gets no chart: rerun's viewer rejects a one-bar chart as not 1-D.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from lerobot_sirius.data.frames import EpisodeTable
from lerobot_sirius.data.workload import workload_by_round

METRICS_ENTITY = "metrics"
MIN_BAR_ROUNDS = 2
WORKLOAD_METRICS: tuple[str, ...] = (
    "intervention_ratio",
    "intervention_frequency",
    "mean_intervention_length",
    "team_success_rate",
)


def metric_entity(name: str) -> str:
    """Entity path of one workload metric."""
    return f"{METRICS_ENTITY}/{name}"


def workload_series(episodes: EpisodeTable) -> dict[str, dict[int, float]]:
    """Per metric, its value in every round that has one (rounds without deployment episodes have none)."""
    by_round = workload_by_round(episodes)
    series: dict[str, dict[int, float]] = {}
    for name in WORKLOAD_METRICS:
        values = {
            r: float(getattr(w, name)) for r, w in sorted(by_round.items()) if getattr(w, name) is not None
        }
        if values:
            series[name] = values
    return series


def has_bar_chart(values: dict[int, float]) -> bool:
    """Whether a metric's per-round values are also logged as a bar chart."""
    return len(values) >= MIN_BAR_ROUNDS


def log_workload(rec: rr.RecordingStream, series: dict[str, dict[int, float]]) -> None:
    """Log each metric of :func:`workload_series` as a static bar chart over its rounds."""
    for name, values in series.items():
        if has_bar_chart(values):
            rounds = np.array(list(values), dtype=np.int64)
            points = np.array(list(values.values()), dtype=np.float64)
            rec.log(metric_entity(name), rr.BarChart(points, abscissa=rounds), static=True)
