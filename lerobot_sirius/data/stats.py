"""The ``stats`` report of a dataset: class counts, P(c), P*(c), w(c) and workload, overall and per round.

Overall figures use the whole dataset as the training memory; each round's figures treat that round
alone as the memory. With ``--sampler.draws=N`` the sampler is run N times and the empirical class
shares of the draws are shown next to the targets.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.labels import CLASS_LABELS
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.weighting import WeightingConfig, compute_weights, relabel
from lerobot_sirius.data.workload import workload, workload_by_round
from lerobot_sirius.references import DatasetRef


@dataclass
class SamplerDrawsConfig:
    # Number of sampler draws for the empirical class shares (0: skip).
    draws: int = 0
    seed: int = 0
    # Window length of the sampled units (a policy's seq_length; 1: single frames).
    seq_length: int = 1


@dataclass
class StatsConfig:
    dataset: DatasetRef = field(default_factory=DatasetRef)
    weighting: WeightingConfig = field(default_factory=WeightingConfig)
    sampler: SamplerDrawsConfig = field(default_factory=SamplerDrawsConfig)
    # Print one JSON object instead of tables.
    json: bool = False


def sampled_shares(labels: FrameLabels, cfg: StatsConfig) -> dict[str, float]:
    """Each class's share of the loss-weight mass over ``cfg.sampler.draws`` draws of the Sirius sampler."""
    sampler = SiriusSampler(
        labels,
        cfg.weighting,
        seq_length=cfg.sampler.seq_length,
        seed=cfg.sampler.seed,
        num_samples=cfg.sampler.draws,
    )
    mass = sampler.class_mass(sampler.epoch_draws(0))
    return {name: float(m) / mass.sum() for name, m in zip(CLASS_LABELS, mass, strict=True)}


def summarize(labels: FrameLabels, weighting: WeightingConfig) -> dict:
    """Frames, episodes, per-class weights and workload of a set of frames.

    The weights are those training uses: over the frames it learns from, so a leader arm's handover
    ramp frames (counted in ``handover_frames``) are left out of P(c), as in the sampler, and the
    classes are relabelled as training relabels them; the workload counts the recorded labels.
    """
    episodes = EpisodeTable.from_labels(labels)
    weights = compute_weights(relabel(labels, weighting).trained_classes(), weighting)
    return {
        "frames": len(labels),
        "episodes": len(episodes),
        "handover_frames": int((~labels.trainable()).sum()),
        "classes": weights.as_dict(),
        "warnings": weights.warnings(),
        "workload": workload(episodes).as_dict(),
    }


def compute_stats(cfg: StatsConfig) -> dict:
    """The full ``stats`` report as a JSON-ready dict."""
    root = cfg.dataset.resolve_root()
    labels = read_labels(root)
    cfg = replace(cfg, weighting=cfg.weighting.resolved())
    report = {"dataset": str(root), "scheme": cfg.weighting.scheme, **summarize(labels, cfg.weighting)}
    by_round = workload_by_round(EpisodeTable.from_labels(labels))
    report["rounds"] = {
        str(r): {**summarize(labels.select(labels.round == r), cfg.weighting), "workload": w.as_dict()}
        for r, w in by_round.items()
    }
    if cfg.sampler.draws > 0:
        report["sampled"] = sampled_shares(labels, cfg)
    return report
