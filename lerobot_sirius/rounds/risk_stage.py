"""Help requests in a rounds run: which predictor each round deploys with, and its refit per round.

With ``--risk.retrain=true`` the predictor is refitted before round r (r >= 2) on memory r-1, the data
pi_r is trained on, so it learns from the interventions of every round so far; its held-out report is
the stage's info. Round 1 (and every round without ``retrain``) deploys ``--risk.path``. A round with
no predictor raises no requests, so the simulated operator then watches every frame whatever its
``--teleop.attention``: nobody could call it.
"""

from __future__ import annotations

import time
from pathlib import Path

from lerobot_sirius.data.round_dataset import load_info
from lerobot_sirius.recording.writer import killed_in_creation
from lerobot_sirius.risk.training import PRETRAINED_DIR, RiskDatasetConfig, RiskTrainConfig, train_risk
from lerobot_sirius.rounds.config import RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.sessions import refitted


def risk_stage(r: int) -> str:
    return f"risk_{r:03d}"


def risk_roots(layout: RunLayout, r: int) -> list[Path]:
    """What the predictor of round ``r`` learns from: memory ``r - 1`` and the attempts rounds 1 to
    ``r - 1`` dropped as failed (the memory keeps successes only, so without them the predictor would
    never see a failure nobody stepped into)."""
    dropped = [layout.dropped(k) for k in range(1, r)]
    return [layout.memory(r - 1), *[d for d in dropped if d.exists() and recorded(d)]]


def recorded(root: Path) -> bool:
    """Whether the dataset at ``root`` holds a saved episode."""
    return not killed_in_creation(root) and int(load_info(root)["total_episodes"]) > 0


def ensure_risk(cfg: RoundsConfig, layout: RunLayout, r: int) -> None:
    """Refit the predictor of round ``r`` on memory ``r - 1`` (a no-op unless ``refitted``)."""
    stage = risk_stage(r)
    if not refitted(cfg, r) or layout.done(stage):
        return
    with layout.running(stage):
        start = time.perf_counter()
        out = layout.risk_run(r)
        train_cfg = RiskTrainConfig(
            dataset=RiskDatasetConfig(roots=risk_roots(layout, r)), risk=cfg.risk.train, output_dir=out
        )
        report = train_risk(train_cfg)
        row = report["saved_metrics"]
        roots = [layout.relative(root) for root in train_cfg.dataset.roots]
        info = {"memory": roots[0], "dropped": roots[1:], **row, "time_s": time.perf_counter() - start}
        layout.finish(stage, info, [out / PRETRAINED_DIR / "model.safetensors"])
        print(
            f"{stage}: AUROC {row['auroc']:.3f} at H={row['horizon']} on {row['held_out']['episodes']} "
            f"held-out episodes ({row['held_out']['positive']} positive / {row['held_out']['negative']} "
            f"negative frames), {info['time_s']:.0f} s",
            flush=True,
        )
