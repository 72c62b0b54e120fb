"""The rerun blueprint of ``lerobot-sirius viz``: timelines on top, workload per round, then the rollout.

The time panel starts on the ``index`` timeline, so scrubbing walks through the selected episodes
frame by frame while the class and intervention flag are plotted next to the cameras, state and action.
Every view it lays out has data on that timeline or static data: the workload is drawn as static bar
charts over the rounds (a time-series view plots against the active timeline, on which the per-round
values have no place), and the rollout's feature plots share one tabbed view at a readable height.
"""

from __future__ import annotations

from dataclasses import dataclass

import rerun.blueprint as rrb

from lerobot_sirius.viz.metrics import has_bar_chart, metric_entity
from lerobot_sirius.viz.rollout import CLASS_ENTITY, INDEX_TIMELINE, INTERVENTION_ENTITY, rollout_entity
from lerobot_sirius.viz.timelines import TIMELINES_ENTITY


@dataclass
class BlueprintShares:
    """Relative heights of the default layout's rows, and of the rollout's label plot over its tabs."""

    timelines: float = 4.0
    workload: float = 2.0
    rollout: float = 4.0
    labels: float = 1.0
    features: float = 3.0


def _rollout_panel(camera_keys: list[str], series_keys: list[str], shares: BlueprintShares) -> rrb.Container:
    labels = rrb.TimeSeriesView(
        origin="/", contents=[CLASS_ENTITY, INTERVENTION_ENTITY], name="class / intervention"
    )
    series = [rrb.TimeSeriesView(origin=rollout_entity(k), name=k) for k in series_keys]
    plots = (
        rrb.Vertical(labels, rrb.Tabs(*series), row_shares=[shares.labels, shares.features])
        if series
        else labels
    )
    if not camera_keys:
        return plots
    cameras = [rrb.Spatial2DView(origin=rollout_entity(k), name=k) for k in camera_keys]
    return rrb.Horizontal(rrb.Vertical(*cameras), plots)


def viz_blueprint(
    metrics: dict[str, dict[int, float]],
    camera_keys: list[str],
    series_keys: list[str],
    rollout: bool,
    timeline_extent: tuple[tuple[float, float], tuple[float, float]],
    shares: BlueprintShares | None = None,
) -> rrb.Blueprint:
    """Layout for the logged workload charts and, when ``rollout``, the given camera and series features;
    the timelines view is framed on ``timeline_extent`` (x and y ranges) so that every row shows."""
    shares = shares or BlueprintShares()
    x_range, y_range = timeline_extent
    timelines = rrb.Spatial2DView(
        origin=TIMELINES_ENTITY,
        name="intervention timelines",
        visual_bounds=rrb.VisualBounds2D(x_range=x_range, y_range=y_range),
    )
    rows: list[rrb.Container | rrb.View] = [timelines]
    heights = [shares.timelines]
    bars = [
        rrb.BarChartView(origin=metric_entity(m), name=f"{m.replace('_', ' ')} per round")
        for m, values in metrics.items()
        if has_bar_chart(values)
    ]
    if bars:
        rows.append(rrb.Horizontal(*bars))
        heights.append(shares.workload)
    if rollout:
        rows.append(_rollout_panel(camera_keys, series_keys, shares))
        heights.append(shares.rollout)
    return rrb.Blueprint(
        rrb.Vertical(*rows, row_shares=heights),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=INDEX_TIMELINE, state="collapsed"),
    )
