"""Live rerun view of a recording: cameras, state, action, the frame's class and intervention count.

Each vector feature (state, environment state, action) is logged as one batch of scalars, one series
per element, under its dataset name; LeRobot's ``log_rerun_data`` logs every element as its own entity,
which costs about three times as much per low-dim step (measured 1.0-1.3 ms against 0.2-0.5 ms, logging
alone). Cameras are logged as images. On
top come the Sirius labels: the class code as a point coloured like the intervention timelines of
``lerobot-sirius viz``, an intervention flag and the episode's running count of INTV frames; with a
risk predictor, its risk, the help-request flag and a text marker where each request starts. With
``--display_data=true`` a viewer is spawned (LeRobot's ``init_rerun``); with
``--display.save=PATH.rrd`` the stream is written to a file instead, for headless machines.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from lerobot.utils.constants import ACTION
from lerobot.utils.visualization_utils import init_rerun

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.viz.layout import CLASS_COLORS

SESSION_NAME = "lerobot_sirius_record"
CLASS_ENTITY = "sirius/class"
INTV_FLAG_ENTITY = "sirius/intervention"
INTV_COUNT_ENTITY = "sirius/episode_intv_frames"
RISK_ENTITY = "sirius/risk"
HELP_ENTITY = "sirius/help_request"
HELP_LOG_ENTITY = "sirius/help_requests"


class LiveView:
    """Logs one step at a time on the ``frame`` timeline (dataset-wide) and ``episode`` index."""

    def __init__(self, spawn: bool, save: Path | None):
        self.enabled = spawn or save is not None
        if not self.enabled:
            return
        if save is not None:
            rr.init(SESSION_NAME)
            Path(save).parent.mkdir(parents=True, exist_ok=True)
            rr.save(str(save))
        else:
            init_rerun(session_name=SESSION_NAME)
        rr.log(CLASS_ENTITY, rr.SeriesPoints(marker_sizes=4.0), static=True)

    def log_step(
        self, step: int, episode: int, frame: dict, action: np.ndarray, data_class: DataClass, intv: int
    ) -> None:
        """One control step; ``intv`` is the episode's INTV frame count so far."""
        if not self.enabled:
            return
        rr.set_time("frame", sequence=step)
        rr.set_time("episode", sequence=episode)
        for key, value in frame.items():
            if value.ndim == 3:
                rr.log(key, rr.Image(value))
            else:
                rr.log(key, rr.Scalars(value))
        rr.log(ACTION, rr.Scalars(action))
        colour = rr.SeriesPoints(colors=[CLASS_COLORS[data_class]])
        rr.log(CLASS_ENTITY, rr.Scalars(float(data_class)), colour)
        rr.log(INTV_FLAG_ENTITY, rr.Scalars(float(data_class == DataClass.INTV)))
        rr.log(INTV_COUNT_ENTITY, rr.Scalars(float(intv)))

    def log_help(self, risk: float, requested: bool, onset: bool) -> None:
        """The predictor's risk and request flag of this step; a text marker on the timeline at the
        first frame of each request (``onset``)."""
        if not self.enabled:
            return
        rr.log(RISK_ENTITY, rr.Scalars(risk))
        rr.log(HELP_ENTITY, rr.Scalars(float(requested)))
        if onset:
            rr.log(
                HELP_LOG_ENTITY, rr.TextLog(f"help requested (risk {risk:.2f})", level=rr.TextLogLevel.WARN)
            )

    def close(self) -> None:
        if self.enabled:
            rr.disconnect()
