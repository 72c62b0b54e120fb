"""Class weights w(c) = P*(c) / P(c) (docs/architecture.md, "Weighting" and "Sampling").

``P(c)`` is the share of class ``c`` among the sampling units of the training memory (one unit per
frame, or per window start for sequence policies). ``P*(c)`` is the target share of each scheme:

- ``sirius``: P*(INTV) = p_intv, P*(PREINTV) = p_preintv, P*(DEMO) = P(DEMO), and ROBOT takes what
  is left, P*(ROBOT) = 1 - P*(INTV) - P*(PREINTV) - P*(DEMO).
- ``iwr``: INTV gets p_intv; every other frame shares 1 - p_intv in proportion to its count.
- ``uniform``: P* = P, so w = 1.

Edge cases: a class with no units gets no target mass (ROBOT, the remainder class, absorbs what an
absent class would have taken, and otherwise the remaining targets are renormalised); a negative
remainder for ROBOT (DEMO share above 1 - p_intv - p_preintv) is clamped to 0 and the targets are
renormalised; a memory with one class only (e.g. only DEMO) gets w = 1. Absent classes get w = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import CLASS_LABELS, NUM_CLASSES, DataClass
from lerobot_sirius.errors import SiriusDataError, check_choice


class Scheme(StrEnum):
    SIRIUS = "sirius"
    IWR = "iwr"
    UNIFORM = "uniform"


class Mode(StrEnum):
    """How weights reach the loss: by weighted sampling, or by per-timestep loss weights."""

    SAMPLER = "sampler"
    LOSS = "loss"


@dataclass
class WeightingConfig:
    """``--weighting.*`` flags."""

    # None: the policy's own, sirius for every policy but one that learns from the labels' rewards
    # instead of weights (iql), which samples uniformly (see ``resolved``).
    scheme: str | None = None
    mode: str = Mode.SAMPLER.value
    # Target share of intervention frames (the paper's P*(intv)).
    p_intv: float = 0.5
    # Target share of pre-intervention frames (paper: 0; the reference code used 0.002).
    p_preintv: float = 0.0
    # Re-derive PREINTV at training time with this window (frames); None keeps the recorded labels.
    preintv_frames: int | None = None
    # Classes counted as ROBOT before weighting, e.g. '[intv]' (the paper's class-removal ablation:
    # the class loses its own target and its frames take ROBOT's weight).
    as_robot: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.scheme is not None:
            check_choice(self.scheme, list(Scheme), "--weighting.scheme")
        for name in self.as_robot:
            check_choice(
                name, [c for c in CLASS_LABELS if c != DataClass.ROBOT.label], "--weighting.as_robot"
            )
        check_choice(self.mode, list(Mode), "--weighting.mode")
        for name in ("p_intv", "p_preintv"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise SiriusDataError(f"--weighting.{name}={value} must lie in [0, 1]")
        if self.p_intv + self.p_preintv > 1.0:
            raise SiriusDataError("--weighting.p_intv + --weighting.p_preintv must not exceed 1")
        if self.preintv_frames is not None and self.preintv_frames < 0:
            raise SiriusDataError(f"--weighting.preintv_frames={self.preintv_frames} must be >= 0")

    def resolved(self, learns_from_rewards: bool = False) -> WeightingConfig:
        """This config with its scheme chosen: the one given, else ``uniform`` for a policy that learns
        from rewards (the classes reach it through them) and ``sirius`` for any other."""
        if self.scheme is not None:
            return self
        scheme = Scheme.UNIFORM if learns_from_rewards else Scheme.SIRIUS
        return replace(self, scheme=scheme.value)


@dataclass(frozen=True)
class ClassWeights:
    """Per-class counts, shares, targets and weights, indexed by :class:`DataClass` code."""

    counts: np.ndarray
    share: np.ndarray
    target: np.ndarray
    weight: np.ndarray

    def unlearned_classes(self) -> list[DataClass]:
        """Classes that have frames but target 0 although no flag asked for it: never learned from.

        PREINTV is left out: its target is a flag of its own (``--weighting.p_preintv``, 0 by default).
        """
        return [
            c for c in DataClass if c is not DataClass.PREINTV and self.counts[c] > 0 and self.target[c] == 0
        ]

    def warnings(self) -> list[str]:
        """One line per class whose frames get no weight, with the reason, for logs and ``stats``."""
        lines = []
        for c in self.unlearned_classes():
            why = ""
            if c is DataClass.ROBOT:
                why = (
                    f" (the DEMO share {self.share[DataClass.DEMO]:.2f} leaves nothing for ROBOT after "
                    "P*(intv) and P*(preintv); record more deployment data or lower --weighting.p_intv)"
                )
            frames = int(self.counts[c])
            lines.append(f"class {c.label}: {frames} frames get weight 0 and are never learned{why}")
        return lines

    def as_dict(self) -> dict[str, dict[str, float]]:
        return {
            c.label: {
                "frames": int(self.counts[c]),
                "share": float(self.share[c]),
                "target": float(self.target[c]),
                "weight": float(self.weight[c]),
            }
            for c in DataClass
        }


def relabel(labels: FrameLabels, cfg: WeightingConfig) -> FrameLabels:
    """The labels training weighs: PREINTV re-derived (``preintv_frames``), then ``as_robot`` applied."""
    if cfg.preintv_frames is not None:
        labels = labels.with_preintv(cfg.preintv_frames)
    if cfg.as_robot:
        labels = labels.as_robot([DataClass[name.upper()] for name in cfg.as_robot])
    return labels


def class_counts(classes: np.ndarray) -> np.ndarray:
    """Number of units of each class code."""
    return np.bincount(np.asarray(classes, dtype=np.int64), minlength=NUM_CLASSES)[:NUM_CLASSES]


def target_shares(counts: np.ndarray, cfg: WeightingConfig) -> np.ndarray:
    """P*(c) for each class under ``cfg.scheme`` (sums to 1 unless there are no units)."""
    counts = np.asarray(counts, dtype=np.float64)
    total = counts.sum()
    if total == 0:
        return np.zeros(NUM_CLASSES)
    share = counts / total
    present = counts > 0
    scheme = Scheme(cfg.resolved().scheme)
    if scheme is Scheme.UNIFORM:
        return share
    target = np.zeros(NUM_CLASSES)
    if scheme is Scheme.SIRIUS:
        target[DataClass.DEMO] = share[DataClass.DEMO]
        target[DataClass.INTV] = cfg.p_intv
        target[DataClass.PREINTV] = cfg.p_preintv
        target[~present] = 0.0
        if present[DataClass.ROBOT]:
            target[DataClass.ROBOT] = max(0.0, 1.0 - target.sum())
    else:
        rest = total - counts[DataClass.INTV]
        target[DataClass.INTV] = cfg.p_intv if present[DataClass.INTV] else 0.0
        if rest > 0:
            others = np.arange(NUM_CLASSES) != DataClass.INTV
            target[others] = (1.0 - target[DataClass.INTV]) * counts[others] / rest
    mass = target.sum()
    return target / mass if mass > 0 else share


def compute_weights(
    classes_or_counts: np.ndarray, cfg: WeightingConfig, *, counts: bool = False
) -> ClassWeights:
    """Weights w(c) = P*(c) / P(c) from the class column of the sampling units (or from counts)."""
    n = np.asarray(classes_or_counts, dtype=np.int64) if counts else class_counts(classes_or_counts)
    total = n.sum()
    share = n / total if total else np.zeros(NUM_CLASSES)
    target = target_shares(n, cfg)
    weight = np.divide(target, share, out=np.zeros(NUM_CLASSES), where=share > 0)
    return ClassWeights(counts=n, share=share, target=target, weight=weight)
