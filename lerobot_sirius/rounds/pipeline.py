"""The deployment-learning loop of the paper, under either of its two protocols, and what it reports.

Warm start: demos (round 0) -> memory 0 -> pi_1. Then, for r = 1..R, round r is deployed with the
operator, joins the memory (evicted to capacity), and pi_(r+1) is trained on memory r.

- ``rounds`` (the paper's experiments): round r is collected by pi_r, so each round waits for the
  policy of the round before.
- ``parallel`` (the paper's Algorithm 1): round r+1 is collected by pi_r while pi_(r+1) trains on
  memory r, in two processes; the deployed policy never changes within a round.

Each round deploys the checkpoint that its policy's evaluation chose. With ``--data.from`` the round
datasets of another run are reused (nothing is recorded), so several methods can be compared on the
same deployment data.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from pathlib import Path

from lerobot_sirius.data.frames import concat_labels
from lerobot_sirius.data.memory_store import merge_rounds
from lerobot_sirius.data.round_dataset import read_episodes, read_labels
from lerobot_sirius.data.workload import workload
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.executor import Exit
from lerobot_sirius.executor.local import LocalExecutor
from lerobot_sirius.references import DatasetRef
from lerobot_sirius.rounds import stages
from lerobot_sirius.rounds.config import Protocol, RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.report import (
    RoundResult,
    plot_intervention_frequency_length,
    plot_intervention_ratio,
    plot_overview,
    plot_success,
    write_results,
)
from lerobot_sirius.rounds.risk_stage import risk_stage
from lerobot_sirius.rounds.sessions import check_sessions
from lerobot_sirius.stopping import Interrupted
from lerobot_sirius.viz.figure import save_timeline_figure
from lerobot_sirius.viz.session import VizConfig, visualize


def run_in_parallel(jobs: list[tuple[Callable, tuple]]) -> None:
    """Run each ``(function, args)`` in a worker process of its own; fail if any of them fails.

    If this process is interrupted, the workers are stopped (``LocalExecutor.stop``: they stop at their
    next safe point, the recorder after its current step, or are killed after the grace time).
    """
    executor = LocalExecutor()
    running = [executor.submit(fn, args, name=fn.__name__) for fn, args in jobs]
    outcomes = []
    try:
        while running:
            for handle, outcome in executor.wait(running):
                running.remove(handle)
                outcomes.append((handle.name, outcome))
    except Interrupted:
        executor.stop(running)
        raise
    stopped = [(name, o) for name, o in outcomes if o.exit is Exit.STOPPED]
    if stopped:
        raise Interrupted(stopped[0][1].signal or "SIGTERM", stopped[0][0])
    failed = [f"{name} ({o.error})" for name, o in outcomes if o.exit is not Exit.FINISHED]
    if failed:
        raise SiriusDataError(
            f"rounds: worker(s) {', '.join(failed)} failed; rerun the same command to resume"
        )


def run_rounds(cfg: RoundsConfig) -> list[RoundResult]:
    """Run (or resume) the whole experiment and write its reports; returns the per-round rows."""
    check_sessions(cfg)
    layout = RunLayout(Path(cfg.output_dir))
    source = RunLayout(Path(cfg.source_dir)) if cfg.source_dir is not None else layout
    start = time.perf_counter()
    stages.limit_threads(cfg)
    parallel = cfg.protocol == Protocol.PARALLEL
    if source is layout:
        stages.ensure_demos(cfg, layout)
    elif not source.done(stages.record_stage(0)):
        raise SiriusDataError(f"--data.from={source.root}: no finished warm-start round there")
    stages.ensure_memory(cfg, layout, 0, source)
    stages.train_and_eval(cfg, layout, 1)
    for r in range(1, cfg.rounds + 1):
        if source is not layout:
            if not source.done(stages.record_stage(r)):
                raise SiriusDataError(f"--data.from={source.root}: round {r} is not finished there")
        elif parallel and r > 1:
            # Algorithm 1: round r is collected by pi_(r-1) while pi_r trains on memory r-1.
            deploy = (stages.ensure_deployment, (cfg, layout, r, r - 1))
            run_in_parallel([deploy, (stages.train_and_eval, (cfg, layout, r))])
        else:
            stages.ensure_deployment(cfg, layout, r, r)
        stages.ensure_memory(cfg, layout, r, source)
        if not (parallel and source is layout and r < cfg.rounds):
            # Under Algorithm 1, pi_(r+1) trains next to round r+1's deployment instead.
            stages.train_and_eval(cfg, layout, r + 1)
    rows = collect_results(cfg, layout, source)
    write_reports(cfg, layout, source, rows, time.perf_counter() - start)
    return rows


def collect_results(cfg: RoundsConfig, layout: RunLayout, source: RunLayout) -> list[RoundResult]:
    """One row per round r = 0..R: memory r, pi_(r+1) trained on it, and round r's deployment."""
    rows = []
    for r in range(cfg.rounds + 1):
        k = r + 1
        evaluation = layout.info(stages.eval_stage(k))
        memory = layout.info(stages.memory_stage(r))
        deployed = source.info(stages.record_stage(r)) if r > 0 else {}
        work = workload(read_episodes(source.round_dataset(r))) if r > 0 else None
        risk = layout.info(risk_stage(r)) if layout.done(risk_stage(r)) else {}
        attempted = deployed.get("attempted_frames")
        rows.append(RoundResult(
            round=r,
            policy=f"policy_{k:03d}",
            success_rate=evaluation["success_rate"],
            success_ci=tuple(evaluation["success_ci95"]),
            eval_episodes=evaluation["eval_episodes"],
            top_k_mean=evaluation["top_k_mean"],
            team_success_rate=deployed.get("team_success_rate") if work else None,
            attempts=deployed.get("attempts", 0),
            dropped_failed=deployed.get("dropped_failed", 0),
            intervention_ratio=work.intervention_ratio if work else None,
            intervention_frequency=work.intervention_frequency if work else None,
            mean_intervention_length=work.mean_intervention_length if work else None,
            deployment_episodes=work.episodes if work else 0,
            deployment_frames=work.frames if work else 0,
            memory_episodes=memory["episodes"],
            memory_frames=memory["frames"],
            class_shares=memory["class_shares"],
            train_time_s=layout.info(stages.train_stage(k))["train_time_s"],
            deploy_time_s=deployed.get("time_s", 0.0),
            deployed_policy=deployed.get("deployed_policy"),
            checkpoint_success=evaluation.get("checkpoint_success"),
            still_learning=evaluation.get("still_learning"),
            attention=deployed.get("attended_frames", 0) / attempted if attempted else None,
            help_requests_per_attempt=(
                deployed.get("help_requests", 0) / deployed["attempts"] if attempted else None
            ),
            missed_failures=deployed.get("missed_failures", 0),
            risk_auroc=risk.get("auroc"),
            risk_frames=(risk["held_out"]["positive"], risk["held_out"]["negative"]) if risk else None,
            fleet=deployed.get("fleet"),
        ))  # fmt: skip
    return rows


def write_reports(
    cfg: RoundsConfig, layout: RunLayout, source: RunLayout, rows: list[RoundResult], wall_s: float
) -> None:
    """``results.json``, the plots, the first/last round timelines and the rerun recording."""
    write_results(layout.results, rows, {
        "method": cfg.method, "task": cfg.task_name, "num_rounds": cfg.rounds, "protocol": cfg.protocol,
        "eval": {"checkpoints": cfg.eval.checkpoints, "report_trials": cfg.eval.n_episodes,
                 "report_seed": cfg.eval.seed, "selection_trials": cfg.eval.selection_episodes,
                 "selection_seed": cfg.eval.selection_seed, "top_k": cfg.eval.top_k,
                 "last_k": cfg.eval.last_k},
        "memory": {"capacity": cfg.memory.capacity, "strategy": cfg.memory.strategy},
        "data_from": None if source is layout else str(source.root), "wall_s": wall_s,
    })  # fmt: skip
    plots = layout.plots
    plots.mkdir(parents=True, exist_ok=True)
    plot_success(rows, plots / "success.png")
    plot_intervention_ratio(rows, plots / "intervention_ratio.png")
    plot_intervention_frequency_length(rows, plots / "intervention_frequency_length.png")
    if cfg.rounds >= 1:
        deployed = {r: read_labels(source.round_dataset(r)) for r in range(1, cfg.rounds + 1)}
        for r in sorted({1, cfg.rounds}):
            title = f"round {r}: interventions per episode"
            save_timeline_figure(deployed[r], plots / f"timelines_round_{r:03d}.png", title=title)
        plot_overview(rows, concat_labels(list(deployed.values())), plots / "overview.png")
    if cfg.rerun:
        write_recording(cfg, layout, source)


def write_recording(cfg: RoundsConfig, layout: RunLayout, source: RunLayout) -> Path:
    """A rerun recording of every round's timelines, workload series and rollouts."""
    merged = layout.root / "all_rounds"
    shutil.rmtree(merged, ignore_errors=True)
    merge_rounds([source.round_dataset(r) for r in range(cfg.rounds + 1)], merged)
    aside = layout.recording.with_name(f".{layout.recording.stem}.tmp{layout.recording.suffix}")
    visualize(VizConfig(dataset=DatasetRef(root=merged), save=aside))
    aside.replace(layout.recording)
    shutil.rmtree(merged)
    return layout.recording
