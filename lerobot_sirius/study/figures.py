"""The study's pictures: success and workload per round as PNG plots, the ablations' plots, and
``study.rrd`` with every deployed run's intervention timelines (docs/study.md, "Outputs")."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
from matplotlib.figure import Figure

from lerobot_sirius.rounds.config import Method
from lerobot_sirius.study.archive import last_memory_labels
from lerobot_sirius.study.collect import RunResult
from lerobot_sirius.study.config import Part, StudyConfig
from lerobot_sirius.viz.layout import TimelineLayout
from lerobot_sirius.viz.timelines import log_timelines


def save(fig: Figure, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def band_of(entry: dict) -> tuple[float, float] | None:
    """The band drawn around a mean: its t interval over seeds, or with one seed that seed's Wilson
    interval (success only; None where neither exists)."""
    if entry["low"] is not None:
        return entry["low"], entry["high"]
    per_seed = list(entry.get("per_seed_ci95", {}).values())
    return tuple(per_seed[0]) if len(per_seed) == 1 else None


def plot_rounds(per_method: dict, key: str, ylabel: str, path: Path) -> None:
    """One line per method (mean over seeds), its interval as a band (``band_of``), the seeds as dots."""
    fig = Figure(figsize=(6, 3.8))
    ax = fig.add_subplot()
    for i, (method, summary) in enumerate(per_method.items()):
        entries = [e for e in summary[key] if e["mean"] is not None]
        x = np.array([e["round"] for e in entries]) + (i - 1.5) * 0.04
        ax.plot(x, [e["mean"] for e in entries], marker="o", label=method)
        band = [band_of(e) for e in entries]
        if all(b is not None for b in band):
            ax.fill_between(x, [b[0] for b in band], [b[1] for b in band], alpha=0.15)
        for xi, e in zip(x, entries, strict=True):
            seeds = [v for v in e["per_seed"].values() if v is not None]
            ax.scatter([xi] * len(seeds), seeds, s=8, color=ax.lines[-1].get_color(), alpha=0.6)
    ax.set_xlabel("round")
    ax.set_xticks(sorted({e["round"] for s in per_method.values() for e in s[key]}))
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    save(fig, path)


def plot_variants(entry: dict, path: Path, x_of=None, xlabel: str = "") -> None:
    """Success of each variant with its Wilson interval: bars, or a curve over ``x_of(variant)``."""
    variants = entry["variants"]
    fig = Figure(figsize=(7, 3.8))
    ax = fig.add_subplot()
    y = np.array([v["success_rate"] for v in variants])
    err = np.array(
        [
            [v["success_rate"] - v["success_ci95"][0], v["success_ci95"][1] - v["success_rate"]]
            for v in variants
        ]
    ).T
    if x_of is None:
        ax.bar(range(len(variants)), y, yerr=err, capsize=3)
        ax.set_xticks(
            range(len(variants)),
            [v["variant"].removeprefix("memory_") for v in variants],
            rotation=45,
            ha="right",
            fontsize=8,
        )
    else:
        order = np.argsort([x_of(v) for v in variants])
        ax.errorbar(
            np.array([x_of(v) for v in variants])[order], y[order], yerr=err[:, order], marker="o", capsize=3
        )
        ax.set_xlabel(xlabel)
    ax.set_ylabel("autonomous success")
    save(fig, path)


def write_plots(summary: dict, plots: Path) -> list[Path]:
    """The plots that have data so far."""
    written = []
    per_method = summary["methods"]["per_method"]
    if per_method:
        plot_rounds(per_method, "success", "autonomous success", plots / "success_per_round.png")
        plot_rounds(per_method, "intervention_ratio", "intervention ratio", plots / "intervention_ratio.png")
        written += [plots / "success_per_round.png", plots / "intervention_ratio.png"]
    ablations = summary["ablations"]
    if ablations[Part.MEMORY.value]["variants"]:
        plot_variants(ablations[Part.MEMORY.value], plots / "memory_strategies.png")
        written.append(plots / "memory_strategies.png")
    if ablations[Part.P_INTV.value]["variants"]:
        plot_variants(
            ablations[Part.P_INTV.value], plots / "p_intv.png", lambda v: v["weighting"]["p_intv"], "P*(intv)"
        )
        written.append(plots / "p_intv.png")
    return written


def write_recording(
    cfg: StudyConfig, runs: dict[str, dict[int, RunResult]], reactions: dict, path: Path
) -> Path:
    """Intervention timelines of every deployed run (Sirius, IWR, the reaction delays) and the success
    of every method per round, in one rerun recording."""
    rec = rr.RecordingStream("lerobot_sirius_study")
    deployed = [
        (f"{m}/seed_{s}", run)
        for m in (Method.SIRIUS.value, Method.IWR.value)
        for s, run in sorted(runs.get(m, {}).items())
    ]
    deployed += [(f"reaction_{frames}", run) for frames, run in sorted(reactions.items())]
    for entity, run in deployed:
        log_timelines(rec, last_memory_labels(run.root), TimelineLayout(), entity=f"timelines/{entity}")
    for method, by_seed in runs.items():
        for seed, run in by_seed.items():
            for row in run.rows:
                rec.set_time("round", sequence=row["round"])
                rec.log(f"success/{method}/seed_{seed}", rr.Scalars(row["success_rate"]))
    aside = path.with_name(f".{path.name}.tmp")
    rec.save(aside)
    rec.flush()
    rec.disconnect()
    aside.replace(path)
    return path
