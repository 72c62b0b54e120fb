"""Fit risk predictors on round datasets and score them on held-out episodes.

One model is fitted per horizon of ``--risk.eval_horizons`` (and ``--risk.horizon``, the one saved for
deployment), on the same seeded three-way split by episode: frames of one episode are strongly
correlated, so a split by frame would score a model on near-copies of its training frames. Positives
are rare (a few percent of robot frames), so the loss weighs them by the negative-to-positive ratio of
the training frames. The firing threshold is chosen on the validation episodes, for
``--risk.target_recall`` or, with ``--risk.alarm_budget``, for the share of frames an operator may be
asked to watch; it is stored in the saved model's config. The held-out (test) episodes are scored
once, at that threshold, and never used for a choice (docs/risk.md).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.risk.context import context_rows
from lerobot_sirius.risk.frames import RiskFrames, load_frames
from lerobot_sirius.risk.metrics import (
    auroc,
    precision_recall,
    threshold_for_alarm_budget,
    threshold_for_recall,
)
from lerobot_sirius.risk.model import RiskModel, RiskModelConfig
from lerobot_sirius.risk.targets import risk_targets

PRETRAINED_DIR = "pretrained_model"
REPORT_FILE = "risk_report.json"


@dataclass
class RiskDatasetConfig:
    """``--dataset.roots``: the round datasets to learn from."""

    roots: list[Path] = field(default_factory=list)


@dataclass
class RiskConfig:
    """``--risk.*``: targets, split, model and optimisation of the risk predictor."""

    # Horizon (frames) of the saved model: it predicts an intervention start within this many frames.
    horizon: int = 20
    # Horizons reported on held-out episodes (one model is fitted per horizon).
    eval_horizons: list[int] = field(default_factory=lambda: [10, 20, 40])
    # The deployment threshold is the highest one whose validation recall reaches this...
    target_recall: float = 0.8
    # ...or, when given, the lowest one that fires on at most this share of validation frames.
    alarm_budget: float | None = None
    # Observation features to predict from (default: every low-dim observation feature).
    inputs: list[str] | None = None
    # Frames the predictor reads: this one and the history - 1 before it (risk/context.py).
    history: int = 1
    # Also read the frames elapsed in the attempt.
    elapsed: bool = False
    # Count DEMO frames as negatives (by default they are left out).
    demos_negative: bool = False
    # Count the last H frames of a failed episode nobody intervened in as positives (it needed help).
    unseen_failures: bool = True
    # Share of episodes held out for the report (the test episodes, scored once).
    held_out_fraction: float = 0.25
    # Share of episodes the threshold is chosen on.
    validation_fraction: float = 0.25
    hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    # A few hundred passes over a round or two of frames; 2000 steps overfitted (docs/risk.md, "Measured").
    steps: int = 300
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.target_recall <= 1:
            raise SiriusDataError(f"--risk.target_recall={self.target_recall} must be in (0, 1]")
        if not 0 < self.held_out_fraction < 1:
            raise SiriusDataError(f"--risk.held_out_fraction={self.held_out_fraction} must be in (0, 1)")
        if not 0 < self.validation_fraction < 1 - self.held_out_fraction:
            raise SiriusDataError(
                f"--risk.validation_fraction={self.validation_fraction} must be in (0, 1 - "
                f"--risk.held_out_fraction={self.held_out_fraction}): some episodes must be left to train on"
            )
        if self.alarm_budget is not None and not 0 <= self.alarm_budget <= 1:
            raise SiriusDataError(f"--risk.alarm_budget={self.alarm_budget} must be in [0, 1]")
        if self.history < 1:
            raise SiriusDataError(f"--risk.history={self.history} must be at least 1 (this frame)")
        if not self.eval_horizons:
            raise SiriusDataError("--risk.eval_horizons must name at least one horizon")
        if min([self.horizon, *self.eval_horizons]) < 1:
            raise SiriusDataError("--risk.horizon and --risk.eval_horizons must be at least 1 frame")


@dataclass
class RiskTrainConfig:
    """``lerobot-sirius risk-train``: fit, report, and save the predictor under ``output_dir``."""

    dataset: RiskDatasetConfig = field(default_factory=RiskDatasetConfig)
    risk: RiskConfig = field(default_factory=RiskConfig)
    output_dir: Path | None = None
    # Print the report as one JSON object instead of a table.
    json: bool = False
    # torch threads: a small MLP gains nothing from more, and on a busy CPU extra threads that wait
    # for cores slow every step many times over (docs/architecture.md, "Measured speeds").
    torch_threads: int = 1


@dataclass(frozen=True)
class EpisodeSplit:
    """Episodes the threshold is chosen on (``validation``) and those scored once (``test``); the
    rest train the model."""

    validation: np.ndarray
    test: np.ndarray


def split_episodes(episodes: np.ndarray, cfg: RiskConfig) -> EpisodeSplit:
    """A seeded split of ``episodes``: at least one for validation, one for the test, one to train."""
    if episodes.size < 3:
        raise SiriusDataError(
            f"--dataset.roots: {episodes.size} deployment episode(s) with robot frames; a split into "
            "training, validation and test episodes needs 3"
        )
    n_test = min(max(round(cfg.held_out_fraction * episodes.size), 1), episodes.size - 2)
    n_val = min(max(round(cfg.validation_fraction * episodes.size), 1), episodes.size - n_test - 1)
    order = np.random.default_rng(cfg.seed).permutation(episodes)
    return EpisodeSplit(validation=np.sort(order[n_test : n_test + n_val]), test=np.sort(order[:n_test]))


def choose_threshold(scores: np.ndarray, positive: np.ndarray, cfg: RiskConfig) -> float:
    """The threshold the configuration asks for, on the frames given (the validation frames)."""
    if cfg.alarm_budget is None:
        return threshold_for_recall(scores, positive, cfg.target_recall)
    return threshold_for_alarm_budget(scores, cfg.alarm_budget)


def fit(inputs: np.ndarray, positive: np.ndarray, config: RiskModelConfig, cfg: RiskConfig) -> RiskModel:
    """Train one model with class-balanced logistic loss on minibatches drawn with a seeded generator."""
    torch.manual_seed(cfg.seed)
    model = RiskModel(config)
    model.set_normalization(inputs)
    x = torch.as_tensor(inputs, dtype=torch.float32)
    y = torch.as_tensor(positive, dtype=torch.float32)
    n_pos = float(positive.sum())
    loss_fn = nn.BCEWithLogitsLoss(pos_weight=torch.tensor((positive.size - n_pos) / n_pos))
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    generator = torch.Generator().manual_seed(cfg.seed)
    model.train()
    for _ in range(cfg.steps):
        batch = torch.randint(0, x.shape[0], (cfg.batch_size,), generator=generator)
        loss = loss_fn(model(x[batch]), y[batch])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    model.eval()
    return model


def counts(positive: np.ndarray, episodes: np.ndarray) -> dict:
    return {
        "positive": int(positive.sum()),
        "negative": int((~positive).sum()),
        "episodes": int(np.unique(episodes).size),
    }


def unmeasurable(positive: np.ndarray, mask: np.ndarray, horizon: int, name: str) -> str | None:
    """Why a part of the split cannot train or score a model at ``horizon`` (None: it can)."""
    if not positive[mask].any():
        return (
            f"no intervention starts within {horizon} frames in the {name} episodes; the predictor "
            "learns from interventions (record a deployment with an operator)"
        )
    if positive[mask].all():
        return (
            f"every {name} frame is within {horizon} frames of an intervention; lower the horizon or "
            "add episodes with longer robot stretches"
        )
    return None


def fit_horizon(
    frames: RiskFrames, horizon: int, split: EpisodeSplit, cfg: RiskConfig
) -> tuple[RiskModel | None, dict]:
    """Fit at ``horizon`` on the training episodes, choose the threshold on the validation episodes and
    score on the test episodes: the model and its report row; no model, and a row saying why
    (``skipped``), where a part lacks positives or negatives."""
    used, positive = risk_targets(frames.labels, horizon, cfg.demos_negative, cfg.unseen_failures)
    episode = frames.labels.episode_index
    validation = used & np.isin(episode, split.validation)
    test = used & np.isin(episode, split.test)
    train = used & ~validation & ~test
    rule = (
        f"alarm budget {cfg.alarm_budget}" if cfg.alarm_budget is not None else f"recall {cfg.target_recall}"
    )
    row = {
        "horizon": horizon,
        "target_recall": cfg.target_recall,
        "alarm_budget": cfg.alarm_budget,
        "threshold_chosen_on": f"validation episodes, for {rule}",
        "train": counts(positive[train], episode[train]),
        "validation": counts(positive[validation], episode[validation]),
        "held_out": counts(positive[test], episode[test]),
    }
    parts = ((train, "training"), (validation, "validation"), (test, "held-out"))
    skipped = next(
        (r for r in (unmeasurable(positive, m, horizon, n) for m, n in parts) if r is not None), None
    )
    if skipped is not None:
        return None, {**row, "auroc": None, "threshold": None, "precision": None, "recall": None,
                      "alarm_rate": None, "validation_scores": None, "skipped": skipped}  # fmt: skip
    config = RiskModelConfig(frames.features, frames.dims, horizon, list(cfg.hidden_dims),
                             history=cfg.history, elapsed=cfg.elapsed)  # fmt: skip
    model = fit(frames.inputs[train], positive[train], config, cfg)
    chosen = model.predict(frames.inputs[validation])
    threshold = choose_threshold(chosen, positive[validation], cfg)
    model.config.threshold = threshold
    scores, truth = model.predict(frames.inputs[test]), positive[test]
    precision, recall = precision_recall(scores, truth, threshold)
    _, validation_recall = precision_recall(chosen, positive[validation], threshold)
    on_validation = {"auroc": auroc(chosen, positive[validation]), "recall": validation_recall,
                     "alarm_rate": float((chosen >= threshold).mean())}  # fmt: skip
    metrics = {"auroc": auroc(scores, truth), "threshold": threshold, "precision": precision,
               "recall": recall, "alarm_rate": float((scores >= threshold).mean()),
               "validation_scores": on_validation, "skipped": None}  # fmt: skip
    return model, {**row, **metrics}


def with_context(frames: RiskFrames, cfg: RiskConfig) -> RiskFrames:
    """The frames' input rows with the earlier frames and elapsed time the predictor reads."""
    labels = frames.labels
    rows = context_rows(frames.inputs, labels.episode_index, labels.frame_index, cfg.history, cfg.elapsed)
    return replace(frames, inputs=rows)


def train_risk(cfg: RiskTrainConfig) -> dict:
    """Fit and report every horizon, save the ``--risk.horizon`` model; returns the report."""
    frames = with_context(load_frames(cfg.dataset.roots, cfg.risk.inputs), cfg.risk)
    if not (frames.labels.data_class == DataClass.INTV).any():
        raise SiriusDataError(
            f"--dataset.roots={[str(r) for r in cfg.dataset.roots]}: no INTV frames; the predictor learns "
            "from interventions (record a deployment with an operator)"
        )
    used_any, _ = risk_targets(
        frames.labels, max(cfg.risk.eval_horizons), cfg.risk.demos_negative, cfg.risk.unseen_failures
    )
    split = split_episodes(np.unique(frames.labels.episode_index[used_any]), cfg.risk)
    rows, saved, deployed = [], None, None
    for horizon in sorted({*cfg.risk.eval_horizons, cfg.risk.horizon}):
        model, row = fit_horizon(frames, horizon, split, cfg.risk)
        if horizon in cfg.risk.eval_horizons:
            rows.append(row)
        if horizon != cfg.risk.horizon:
            continue
        if model is None:
            raise SiriusDataError(f"--dataset.roots (--risk.horizon={horizon}): {row['skipped']}")
        deployed = row
        if cfg.output_dir is not None:
            saved = model.save_pretrained(Path(cfg.output_dir) / PRETRAINED_DIR)
    report = {
        "datasets": [str(r) for r in cfg.dataset.roots],
        "inputs": frames.features,
        "history": cfg.risk.history,
        "elapsed": cfg.risk.elapsed,
        "held_out_episodes": int(split.test.size),
        "validation_episodes": int(split.validation.size),
        "split_seed": cfg.risk.seed,
        "split": {"validation": split.validation.tolist(), "held_out": split.test.tolist()},
        "horizons": rows,
        "saved": None if saved is None else str(saved),
        "saved_horizon": cfg.risk.horizon,
        "saved_metrics": deployed,
    }
    if cfg.output_dir is not None:
        (Path(cfg.output_dir) / REPORT_FILE).write_text(json.dumps(report, indent=2))
    return report
