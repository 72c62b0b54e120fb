"""A rerun session of a Sirius dataset: intervention timelines, workload per round, rollout playback.

Sinks: spawn a local viewer (default), ``--save=PATH.rrd`` (headless, open later with ``rerun PATH``),
or ``--serve`` (gRPC server plus rerun's web viewer, for remote machines). ``--png=PATH`` also writes
the timelines as a static figure. A dedicated recording stream is used instead of LeRobot's
``init_rerun``, which only spawns or connects and has no file or web-serving mode.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import quote

import numpy as np
import rerun as rr
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import DatasetRef
from lerobot_sirius.viz.blueprint import BlueprintShares, viz_blueprint
from lerobot_sirius.viz.figure import FigureConfig, save_timeline_figure
from lerobot_sirius.viz.layout import TimelineLayout, timeline_extent
from lerobot_sirius.viz.metrics import log_workload, workload_series
from lerobot_sirius.viz.rollout import log_rollout, series_features
from lerobot_sirius.viz.timelines import log_timelines

APPLICATION_ID = "lerobot_sirius_viz"


@dataclass
class ServeConfig:
    """Ports of ``--serve``."""

    web_port: int = 9090
    grpc_port: int = 9876


@dataclass
class VizConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    # Episode indices to show (default: all), e.g. --episodes='[0,3,4]'.
    episodes: list[int] | None = None
    # Rounds to show (default: all), e.g. --rounds='[0,5]'.
    rounds: list[int] | None = None
    # Write the recording to this .rrd file instead of opening a viewer.
    save: Path | None = None
    # Serve the recording to rerun's web viewer instead of spawning a local one.
    serve: bool = False
    serve_ports: ServeConfig = field(default_factory=ServeConfig)
    # Also write the timelines as a static figure (.png, .pdf, ...).
    png: Path | None = None
    # Log the per-frame rollout streams (cameras, state, action); false: timelines and metrics only.
    rollout: bool = True
    layout: TimelineLayout = field(default_factory=TimelineLayout)
    figure: FigureConfig = field(default_factory=FigureConfig)
    # Row heights of the default layout (--blueprint.rollout=6 gives the rollout more room).
    blueprint: BlueprintShares = field(default_factory=BlueprintShares)


def select_frames(labels: FrameLabels, cfg: VizConfig, root: Path) -> FrameLabels:
    """The frames of the episodes picked by ``--episodes`` and ``--rounds``, with errors naming the flag."""
    mask = np.ones(len(labels), dtype=bool)
    if cfg.episodes is not None:
        missing = sorted(set(cfg.episodes) - set(np.unique(labels.episode_index).tolist()))
        if missing:
            raise SiriusDataError(f"--episodes: {root} has no episodes {missing}")
        mask &= np.isin(labels.episode_index, cfg.episodes)
    if cfg.rounds is not None:
        mask &= np.isin(labels.round, cfg.rounds)
    if not mask.any():
        present = sorted(np.unique(labels.round).tolist())
        raise SiriusDataError(
            f"--episodes/--rounds select nothing (episodes {cfg.episodes}, rounds {cfg.rounds}); "
            f"{root} has rounds {present}"
        )
    return labels.select(mask)


def open_sink(rec: rr.RecordingStream, cfg: VizConfig, blueprint: rr.blueprint.Blueprint) -> str | None:
    """Attach the recording to a file, a web-served gRPC server or a spawned viewer; returns the web URL."""
    if cfg.save is not None:
        cfg.save.parent.mkdir(parents=True, exist_ok=True)
        rec.save(cfg.save, default_blueprint=blueprint)
        return None
    if cfg.serve:
        uri = rec.serve_grpc(grpc_port=cfg.serve_ports.grpc_port, default_blueprint=blueprint)
        rr.serve_web_viewer(web_port=cfg.serve_ports.web_port, open_browser=False, connect_to=uri)
        return f"http://localhost:{cfg.serve_ports.web_port}/?url={quote(uri, safe='')}"
    rec.spawn(default_blueprint=blueprint)
    return None


def visualize(cfg: VizConfig) -> dict:
    """Log the selected episodes to the configured sink; returns a summary of what was logged."""
    if cfg.save is not None and cfg.serve:
        raise SiriusDataError("--save and --serve exclude each other; pick one")
    root = cfg.dataset.resolve_root()
    labels = select_frames(read_labels(root), cfg, root)
    episodes = EpisodeTable.from_labels(labels)
    meta = LeRobotDatasetMetadata(cfg.dataset.resolved_repo_id(), root=root) if cfg.rollout else None
    if cfg.png is not None:
        save_timeline_figure(labels, cfg.png, config=cfg.figure)
    metrics = workload_series(episodes)
    rec = rr.RecordingStream(APPLICATION_ID)
    cameras = meta.camera_keys if meta else []
    series = series_features(meta) if meta else []
    url = open_sink(
        rec,
        cfg,
        viz_blueprint(
            metrics, cameras, series, cfg.rollout, timeline_extent(episodes, cfg.layout), cfg.blueprint
        ),
    )
    log_timelines(rec, labels, cfg.layout)
    log_workload(rec, metrics)
    frames = log_rollout(rec, meta, episodes.episode_index.tolist()) if meta else 0
    rec.flush()
    return {"episodes": len(episodes), "frames": frames, "metrics": metrics, "url": url}
