"""Intervention timelines as a static matplotlib figure, for papers and reports.

One row per episode (same layout as the rerun timelines), bars coloured by class; usable on its own,
e.g. to compare the first and the last round of a run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.viz.layout import CLASS_COLORS, TimelineLayout, class_runs, episode_rows


@dataclass
class FigureConfig:
    """Size of the timeline figure."""

    width_inches: float = 8.0
    # Height per episode row, plus a fixed part for the title, axis and legend.
    row_inches: float = 0.22
    base_inches: float = 1.4
    # Many episodes: the figure stops growing at this height and rows get thinner.
    max_height_inches: float = 30.0
    # Above this many episodes only the first episode of each round is labelled.
    max_row_labels: int = 60
    # Strip at the bottom reserved for the class legend.
    legend_inches: float = 0.35
    dpi: int = 150
    layout: TimelineLayout = field(default_factory=TimelineLayout)


def _rgb(c: DataClass) -> tuple[float, float, float]:
    r, g, b = CLASS_COLORS[c]
    return (r / 255, g / 255, b / 255)


def draw_timelines(ax: Axes, labels: FrameLabels, config: FigureConfig, title: str | None = None) -> None:
    """One bar per class run of every episode of ``labels`` on ``ax``, one row per episode, grouped by
    round, top to bottom."""
    episodes = EpisodeTable.from_labels(labels)
    rows = episode_rows(episodes, config.layout)
    runs = class_runs(labels)
    palette = np.array([_rgb(c) for c in DataClass])
    centres = np.array([rows[int(e)] for e in runs.episode_index]) + 0.5
    ax.barh(
        centres,
        runs.length,
        left=runs.start,
        height=config.layout.bar_height,
        color=palette[runs.data_class],
        linewidth=0,
    )
    round_of = dict(zip(episodes.episode_index.tolist(), episodes.round.tolist(), strict=True))
    order = sorted(rows, key=rows.get)
    if len(order) > config.max_row_labels:
        order = [e for i, e in enumerate(order) if i == 0 or round_of[e] != round_of[order[i - 1]]]
    ax.set_yticks([rows[e] + 0.5 for e in order])
    ax.set_yticklabels([f"r{round_of[e]} ep{e}" for e in order], fontsize="x-small")
    ax.set_ylim(max(rows.values()) + 1, 0)
    ax.set_xlim(0, int(episodes.length.max()))
    ax.set_xlabel("frame")
    ax.set_title(title or "intervention timelines")


def class_legend(fig: Figure) -> None:
    """The class colours, in a strip along the bottom of ``fig``."""
    handles = [Patch(color=_rgb(c), label=c.name) for c in DataClass]
    fig.legend(handles=handles, ncols=len(handles), loc="lower center", frameon=False, fontsize="small")


def selected(labels: FrameLabels, rounds: Sequence[int] | None) -> FrameLabels:
    """The frames of ``rounds`` (all where None); an error where none is left to plot."""
    if rounds is not None:
        labels = labels.select(np.isin(labels.round, np.asarray(rounds)))
    if len(labels) == 0:
        raise SiriusDataError(f"no episodes to plot (rounds {list(rounds) if rounds is not None else 'all'})")
    return labels


def timeline_figure(
    labels: FrameLabels,
    rounds: Sequence[int] | None = None,
    title: str | None = None,
    config: FigureConfig | None = None,
) -> Figure:
    """Figure with one row per episode of ``labels`` (optionally only the given rounds), top to bottom."""
    config = config or FigureConfig()
    labels = selected(labels, rounds)
    n_rows = max(episode_rows(EpisodeTable.from_labels(labels), config.layout).values()) + 1
    height = min(config.max_height_inches, config.base_inches + config.row_inches * n_rows)
    fig = Figure(figsize=(config.width_inches, height), dpi=config.dpi)
    draw_timelines(fig.add_subplot(), labels, config, title)
    class_legend(fig)
    fig.tight_layout(rect=(0, config.legend_inches / fig.get_figheight(), 1, 1))
    return fig


def save_timeline_figure(
    labels: FrameLabels,
    path: str | Path,
    rounds: Sequence[int] | None = None,
    title: str | None = None,
    config: FigureConfig | None = None,
) -> Path:
    """Write :func:`timeline_figure` to ``path`` (format from the suffix, e.g. .png or .pdf)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    config = config or FigureConfig()
    timeline_figure(labels, rounds, title, config).savefig(path, dpi=config.dpi)
    return path
