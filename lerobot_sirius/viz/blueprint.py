"""The rerun blueprint of ``lerobot-sirius viz``: timelines on top, workload per round, then the rollout.

The time panel starts on the ``index`` timeline, so scrubbing walks through the selected episodes
frame by frame while the class and intervention flag are plotted next to the cameras, state and action.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from lerobot_sirius.viz.metrics import METRICS_ENTITY, has_bar_chart, metric_entity
from lerobot_sirius.viz.rollout import CLASS_ENTITY, INDEX_TIMELINE, INTERVENTION_ENTITY, rollout_entity
from lerobot_sirius.viz.timelines import TIMELINES_ENTITY


def _rollout_panel(camera_keys: list[str], series_keys: list[str]) -> rrb.Container:
    cameras = [rrb.Spatial2DView(origin=rollout_entity(k), name=k) for k in camera_keys]
    series = [rrb.TimeSeriesView(origin=rollout_entity(k), name=k) for k in series_keys]
    labels = rrb.TimeSeriesView(
        origin="/", contents=[CLASS_ENTITY, INTERVENTION_ENTITY], name="class / intervention"
    )
    plots = rrb.Vertical(labels, *series)
    return rrb.Horizontal(rrb.Vertical(*cameras), plots) if cameras else plots


def viz_blueprint(
    metrics: dict[str, dict[int, float]], camera_keys: list[str], series_keys: list[str], rollout: bool
) -> rrb.Blueprint:
    """Layout for the logged workload series and, when ``rollout``, the given camera and series features."""
    rows: list[rrb.Container | rrb.View] = [
        rrb.Spatial2DView(origin=TIMELINES_ENTITY, name="intervention timelines")
    ]
    if metrics:
        bars = [
            rrb.BarChartView(origin=metric_entity(m), name=m.replace("_", " "))
            for m, values in metrics.items()
            if has_bar_chart(values)
        ]
        by_round = rrb.TimeSeriesView(origin=METRICS_ENTITY, name="workload (round timeline)")
        rows.append(rrb.Horizontal(*bars, by_round))
    if rollout:
        rows.append(_rollout_panel(camera_keys, series_keys))
    return rrb.Blueprint(rrb.Vertical(*rows), rrb.TimePanel(timeline=INDEX_TIMELINE), collapse_panels=False)
