"""Intervention timelines in rerun: each episode a row of boxes coloured by class, one entity per round.

The boxes are static 2D geometry (x: frame index, y: episode row, stretched to ``layout.aspect``),
logged under ``timelines/round_<r>``, with the class codes as rerun class ids and an annotation
context that names and colours them; an unlabelled point at each round's first row carries the
round's name (one label per episode piles up into an unreadable block once a round has a few dozen
episodes).
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.viz.layout import CLASS_COLORS, TimelineLayout, class_runs, episode_rows, row_scale

TIMELINES_ENTITY = "timelines"


def round_entity(round_index: int, entity: str = TIMELINES_ENTITY) -> str:
    """Entity path of one round's timeline boxes."""
    return f"{entity}/round_{int(round_index):03d}"


def annotation_context() -> rr.AnnotationContext:
    """Names and colours of the class codes, for every entity under ``timelines``."""
    return rr.AnnotationContext([(int(c), c.name, CLASS_COLORS[c]) for c in DataClass])


def log_timelines(
    rec: rr.RecordingStream, labels: FrameLabels, layout: TimelineLayout, entity: str = TIMELINES_ENTITY
) -> None:
    """Log the timelines of every episode in ``labels``, grouped by round, under ``entity`` (a study
    logs one run's timelines under each of several entities)."""
    episodes = EpisodeTable.from_labels(labels)
    rows = episode_rows(episodes, layout)
    runs = class_runs(labels)
    scale = row_scale(episodes, layout)
    run_rows = np.array([rows[int(e)] for e in runs.episode_index], dtype=np.float64)
    margin = (1.0 - layout.bar_height) / 2
    rec.log(entity, annotation_context(), static=True)
    for r in np.unique(runs.round):
        mask = runs.round == r
        mins = np.c_[runs.start[mask], (run_rows[mask] + margin) * scale]
        sizes = np.c_[runs.length[mask], np.full(int(mask.sum()), layout.bar_height * scale)]
        rec.log(
            round_entity(r, entity),
            rr.Boxes2D(mins=mins, sizes=sizes, class_ids=runs.data_class[mask]),
            static=True,
        )
        first_row = min(rows[int(e)] for e in episodes.episode_index[episodes.round == r])
        rec.log(
            f"{round_entity(r, entity)}/label",
            rr.Points2D([[0.0, (first_row + 0.5) * scale]], labels=[round_label(int(r))], radii=0.0),
            static=True,
        )


def round_label(round_index: int) -> str:
    """The name a round's block of rows carries at its top left."""
    return "round 0 (demonstrations)" if round_index == 0 else f"round {round_index}"
