"""Help requests in a rounds run: which predictor each round deploys with, and its refit per round.

With ``--risk.retrain=true`` the predictor is refitted before round r (r >= 2) on memory r-1, the data
pi_r is trained on, so it learns from the interventions of every round so far; its held-out report is
the stage's info. Round 1 (and every round without ``retrain``) deploys ``--risk.path``. A round with
no predictor raises no requests, so the simulated operator then watches every frame whatever its
``--teleop.attention``: nobody could call it.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from lerobot_sirius.risk.help import HelpConfig
from lerobot_sirius.risk.training import PRETRAINED_DIR, RiskDatasetConfig, RiskTrainConfig, train_risk
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.teleop.config import Attention, GatedTeleopConfig, waits_for_requests


def risk_stage(r: int) -> str:
    return f"risk_{r:03d}"


def refitted(cfg: RoundsConfig, r: int) -> bool:
    """Whether round ``r`` deploys a predictor refitted on the run's own memory."""
    return cfg.risk.retrain and r >= 2


def round_predictor(cfg: RoundsConfig, layout: RunLayout, r: int) -> Path | None:
    """The predictor folder round ``r`` deploys with (None: no requests)."""
    if refitted(cfg, r):
        return layout.risk_run(r) / PRETRAINED_DIR
    return cfg.risk.path if r >= 1 else None


def round_help(cfg: RoundsConfig, layout: RunLayout, r: int) -> HelpConfig:
    """``record``'s ``--risk.*`` for round ``r``: every session of a run with requests stores the flag."""
    path = round_predictor(cfg, layout, r)
    return HelpConfig(path=path, threshold=cfg.risk.threshold if path else None, flag=cfg.risk.enabled)


def round_teleop(teleop: GatedTeleopConfig, help_cfg: HelpConfig) -> GatedTeleopConfig:
    """The operator of a round: one that waits for requests watches every frame when none can come."""
    if waits_for_requests(teleop) and not help_cfg.enabled:
        return dataclasses.replace(teleop, attention=Attention.ALWAYS)
    return teleop


def ensure_risk(cfg: RoundsConfig, layout: RunLayout, r: int) -> None:
    """Refit the predictor of round ``r`` on memory ``r - 1`` (a no-op unless ``refitted``)."""
    stage = risk_stage(r)
    if not refitted(cfg, r) or layout.done(stage):
        return
    with layout.running(stage):
        start = time.perf_counter()
        out = layout.risk_run(r)
        train_cfg = RiskTrainConfig(
            dataset=RiskDatasetConfig(roots=[layout.memory(r - 1)]), risk=cfg.risk.train, output_dir=out
        )
        report = train_risk(train_cfg)
        row = report["saved_metrics"]
        info = {"memory": layout.relative(layout.memory(r - 1)), **row, "time_s": time.perf_counter() - start}
        layout.finish(stage, info, [out / PRETRAINED_DIR / "model.safetensors"])
        print(
            f"{stage}: AUROC {row['auroc']:.3f} at H={row['horizon']} on {row['held_out']['episodes']} "
            f"held-out episodes ({row['held_out']['positive']} positive / {row['held_out']['negative']} "
            f"negative frames), {info['time_s']:.0f} s",
            flush=True,
        )
