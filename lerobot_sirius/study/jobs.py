"""What each stage of a study runs: rounds runs derived from the base config, and ablation variants.

A job is resumable by itself: a rounds run resumes from its own stage markers, a variant from its
training checkpoints and per-checkpoint evaluations. Jobs return the facts the study's marker keeps.
"""

from __future__ import annotations

import copy
import shutil
import time
from pathlib import Path

import numpy as np

from lerobot_sirius.data.frames import EpisodeTable, FrameLabels
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.memory import MemoryConfig, plan_memory
from lerobot_sirius.data.round_dataset import read_episodes, read_labels
from lerobot_sirius.data.weighting import Scheme, WeightingConfig, compute_weights, relabel
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.references import local_repo_id
from lerobot_sirius.rounds.config import CheckpointChoice, Method, RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.pipeline import run_rounds
from lerobot_sirius.rounds.stages import cached_evaluation, evaluate_policy, last_k_summary, limit_threads
from lerobot_sirius.statistics import mean_per_state
from lerobot_sirius.study.config import Part, StudyConfig
from lerobot_sirius.study.plan import Kind, Stage, StudyLayout, VariantData, method_name, warm_start_name
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train


def eval_seed(cfg: StudyConfig, seed: int) -> int:
    """First report trial of study seed ``seed``: every method and variant of the seed uses it."""
    return cfg.base.eval.seed + seed * cfg.seed_offsets.eval


def rounds_config(
    cfg: StudyConfig, seed: int, method: str, output_dir: Path, data_from: Path | None = None
) -> RoundsConfig:
    """The base rounds config for one method and study seed (seeds shifted by ``seed_offsets``)."""
    run = copy.deepcopy(cfg.base)
    offsets = cfg.seed_offsets
    run.output_dir = output_dir
    run.method = method
    run.seed = cfg.base.seed + seed * offsets.run
    run.train.seed = cfg.base.train.seed + seed * offsets.train
    run.eval.seed = eval_seed(cfg, seed)
    run.eval.selection_seed = cfg.base.eval.selection_seed + seed * offsets.eval
    run.data.from_dir = data_from
    run.rerun = False  # the study writes one recording of every run
    if method == Method.IQL:
        run.policy = copy.deepcopy(cfg.iql_policy)
    run.__post_init__()
    return run


def copy_run(source: Path, target: Path, recorded_as: Path | None = None, onto: Path | None = None) -> None:
    """Start ``target`` as a copy of the run ``source`` (laid over a copy of the run ``onto``, when
    given), the paths their markers recorded (those of ``source``, or of ``recorded_as`` for an
    archived copy, and of ``onto``) rewritten to the copy.

    The copy is made aside and renamed into place, so a kill leaves no half-copied run behind.
    """
    if target.exists():
        return
    aside = target.with_name(f".{target.name}.copy")
    shutil.rmtree(aside, ignore_errors=True)
    layers = ([(onto, onto)] if onto is not None else []) + [(source, recorded_as or source)]
    for layer, recorded in layers:
        shutil.copytree(layer, aside, symlinks=True, dirs_exist_ok=True)
        for path in [*aside.glob("stages/*.json"), *aside.glob("eval/*.json")]:
            path.write_text(path.read_text().replace(str(recorded), str(target)))
    aside.rename(target)


def run_warm_start(cfg: StudyConfig, layout: StudyLayout, stage: Stage) -> dict:
    """The demos and pi_1 of one seed (a rounds run with no deployment round)."""
    seed = stage.params["seed"]
    run = rounds_config(cfg, seed, Method.SIRIUS, layout.run(stage.name))
    run.rounds = 0
    rows = run_rounds(run)
    return {"run": str(run.output_dir), "pi_1_success": rows[0].success_rate}


def run_method(cfg: StudyConfig, layout: StudyLayout, stage: Stage) -> dict:
    """One method over the rounds of one seed (docs/study.md, "Stages")."""
    seed, method = stage.params["seed"], stage.params["method"]
    target = layout.run(stage.name)
    data_from = None
    if method in (Method.BC, Method.IQL):
        data_from = layout.run(method_name(Method.SIRIUS, seed))
    if method != Method.IQL:  # IQL trains its own pi_1; the others share the warm start's
        copy_run(layout.run(warm_start_name(seed)), target)
    rows = run_rounds(rounds_config(cfg, seed, method, target, data_from))
    return {"run": str(target), "success": [row.success_rate for row in rows]}


def run_reaction(cfg: StudyConfig, layout: StudyLayout, stage: Stage) -> dict:
    """Rounds deployed from the ablation seed's warm start by an operator with another reaction delay."""
    a = cfg.ablations
    check_stage(cfg, stage)
    target = layout.run(stage.name)
    copy_run(layout.run(warm_start_name(a.seed)), target)
    run = rounds_config(cfg, a.seed, Method.SIRIUS, target)
    run.rounds = a.reaction_rounds
    run.teleop.reaction_frames = stage.params["frames"]
    run.weighting.preintv_frames = a.reaction_preintv_frames
    run.eval.n_episodes = a.n_episodes
    rows = run_rounds(run)
    return {"run": str(target), "success": [row.success_rate for row in rows]}


def variant_data(cfg: StudyConfig, layout: StudyLayout, stage: Stage) -> Path:
    source = RunLayout(layout.run(method_name(Method.SIRIUS, cfg.ablations.seed)))
    last = VariantData(stage.params["data"]) is VariantData.LAST_MEMORY
    return source.memory(cfg.base.rounds if last else 1)


def p_intv_range(cfg: StudyConfig, data: Path) -> list[float]:
    """P*(intv) from the data's own INTV share to the share that leaves ROBOT no target, evenly spaced."""
    weighting = copy.deepcopy(cfg.base.weighting)
    shares = compute_weights(relabel(read_labels(data), weighting).trained_classes(), weighting).share
    low = float(shares[DataClass.INTV])
    high = float(1.0 - shares[DataClass.DEMO] - weighting.p_preintv)
    if high <= low:
        raise SiriusDataError(f"{data}: the DEMO share {shares[DataClass.DEMO]:.2f} leaves no P*(intv) range")
    return np.linspace(low, high, cfg.ablations.p_intv_steps).tolist()


def variant_weighting(cfg: StudyConfig, stage: Stage, data: Path | None) -> WeightingConfig:
    """Sirius weighting of the base config, with the variant's one change (P*(intv) needs the data)."""
    weighting = copy.deepcopy(cfg.base.weighting)
    weighting.scheme = Scheme.SIRIUS.value
    params = stage.params
    if "p_intv_step" in params and data is not None:
        weighting.p_intv = p_intv_range(cfg, data)[params["p_intv_step"]]
    if "as_robot" in params:
        weighting.as_robot = [params["as_robot"]]
    if "mode" in params:
        weighting.mode = params["mode"]
    weighting.__post_init__()
    return weighting


def variant_memory(cfg: StudyConfig, stage: Stage, data: Path) -> MemoryConfig:
    """Keep everything (Base), or the demos plus ``share`` of the deployment episodes under a strategy."""
    if "strategy" not in stage.params:
        return MemoryConfig()
    episodes = read_episodes(data)
    demos = int(np.count_nonzero(episodes.is_demo))
    deployed = len(episodes) - demos
    capacity = demos + max(1, round(stage.params["share"] * deployed))
    return MemoryConfig(capacity=capacity, strategy=stage.params["strategy"], seed=cfg.base.memory.seed)


def convergence(curve: list[dict]) -> dict:
    """Steps to reach 90 % success (the paper's measure) and to reach 90 % of the final success."""
    final = curve[-1]["success_rate"]
    absolute = next((c["step"] for c in curve if c["success_rate"] >= 0.9), None)
    relative = (
        next((c["step"] for c in curve if c["success_rate"] >= 0.9 * final), None) if final > 0 else None
    )
    return {"steps_to_90pct_success": absolute, "steps_to_90pct_of_final": relative}


def evaluate_checkpoints(cfg: StudyConfig, run: RoundsConfig, folder: Path, paths: list[Path]) -> list[dict]:
    """Each checkpoint on the ablation trials, cached per checkpoint (``cached_evaluation``: a rerun
    skips evaluated ones)."""

    def measured(path: Path) -> dict:
        step = int(path.parent.name)
        return cached_evaluation(folder / "eval" / f"{step:06d}.json", path, lambda: {
            "step": step, "checkpoint": str(path),
            **evaluate_policy(run, path, cfg.ablations.n_episodes, run.eval.seed),
        })  # fmt: skip

    return [measured(path) for path in paths]


def train_variant(
    cfg: StudyConfig, stage: Stage, data: Path, weighting: WeightingConfig, memory: MemoryConfig, seed: int
) -> list[Path]:
    """Train (or finish training) a variant's policy on the budget of the frames its memory keeps (as a
    rounds run trains on its memory); returns its checkpoints in step order."""
    folder = StudyLayout(cfg.output_dir).variant(stage.name)
    inner, policy_run = RunLayout(folder), folder / "policy"
    start = time.perf_counter()
    if not inner.done("train"):
        resume = (policy_run / "checkpoints" / "last").is_dir()
        if policy_run.exists() and not resume:
            shutil.rmtree(policy_run)
        train(
            TrainConfig(
                dataset=TrainDatasetConfig(
                    root=data, repo_id=local_repo_id(f"{cfg.output_dir.name}_{stage.name}")
                ),
                policy=None if resume else copy.deepcopy(cfg.base.policy),
                weighting=weighting,
                memory=memory,
                output_dir=policy_run,
                steps=cfg.base.train.budget(len(kept_labels(data, weighting, memory))),
                batch_size=cfg.base.train.batch_size,
                num_workers=cfg.base.train.num_workers,
                seed=seed,
                resume=resume,
                save_freq=cfg.ablations.save_freq,
                log_freq=cfg.base.train.log_freq,
                inputs=cfg.base.train.inputs,
            )
        )
        inner.finish("train", {"train_time_s": time.perf_counter() - start}, [policy_run / "checkpoints"])
    steps = sorted(p for p in (policy_run / "checkpoints").iterdir() if p.name.isdigit())
    return [p / "pretrained_model" for p in steps]


def kept_labels(data: Path, weighting: WeightingConfig, memory: MemoryConfig) -> FrameLabels:
    """The frame labels of the episodes the variant's memory keeps, as training sees them."""
    labels = relabel(read_labels(data), weighting)
    return labels.in_episodes(plan_memory(EpisodeTable.from_labels(labels), memory).kept)


def trained_weights(data: Path, weighting: WeightingConfig, memory: MemoryConfig) -> dict:
    """P(c), P*(c) and w(c) over the episodes the variant's memory keeps, as training saw them."""
    return compute_weights(kept_labels(data, weighting, memory).trained_classes(), weighting).as_dict()


def variant_evaluated(cfg: StudyConfig, stage: Stage) -> int | None:
    """How many of a variant's last checkpoints are evaluated: every one for the memory ablation (its
    convergence), the last ``last_k`` under ``eval.checkpoints: last_k``, else the last one."""
    if stage.part is Part.MEMORY:
        return None
    return cfg.base.eval.last_k if cfg.base.eval.checkpoints == CheckpointChoice.LAST_K else 1


def final_result(curve: list[dict], last: int | None) -> dict:
    """What a variant reports: its last checkpoint's evaluation or, over its ``last`` last checkpoints
    (``last_k``), their mean success per trial state with its t interval and the still-learning flag,
    as a rounds run reports its policies."""
    keys = ("step", "success_rate", "success_ci95", "episodes")
    if last is None or last == 1:
        return {key: curve[-1][key] for key in keys}
    summary = last_k_summary(curve)
    per_state = mean_per_state([{e["seed"]: e["success"] for e in c["episodes"]} for c in curve])
    return {
        **summary,
        "step": curve[-1]["step"],
        "episodes": [{"seed": seed, "success": mean} for seed, mean in per_state.items()],
    }


def run_variant(cfg: StudyConfig, layout: StudyLayout, stage: Stage) -> dict:
    """Train one ablation variant on the ablation seed's data and evaluate it (every checkpoint for
    the memory ablation, which reports convergence; the last one otherwise)."""
    data = variant_data(cfg, layout, stage)
    run = rounds_config(cfg, cfg.ablations.seed, Method.SIRIUS, layout.variant(stage.name))
    weighting = variant_weighting(cfg, stage, data)
    memory = variant_memory(cfg, stage, data)
    paths = train_variant(cfg, stage, data, weighting, memory, run.train.seed)
    last = variant_evaluated(cfg, stage)
    curve = evaluate_checkpoints(cfg, run, layout.variant(stage.name), paths[-last:] if last else paths)
    return {
        "data": str(data),
        "weighting": {"p_intv": weighting.p_intv, "as_robot": weighting.as_robot, "mode": weighting.mode},
        "memory": {"capacity": memory.capacity, "strategy": memory.strategy},
        "classes": trained_weights(data, weighting, memory),
        "curve": [{key: c[key] for key in ("step", "success_rate", "success_ci95")} for c in curve],
        "final": final_result(curve, last),
        "convergence": convergence(curve) if last is None else None,
    }


def variant_minutes(cfg: StudyConfig, stage: Stage, run: RoundsConfig) -> float:
    """Training plus the evaluation of each evaluated checkpoint, at ``run.pace``."""
    pace = run.pace
    steps = run.train.estimated_steps()
    checkpoints = variant_evaluated(cfg, stage) or steps // cfg.ablations.save_freq
    frames = cfg.ablations.n_episodes * checkpoints * run.episode_frames() * pace.episode_length_share
    eval_s = frames / pace.env_steps_per_s / run.eval.n_workers
    seconds = pace.train_seconds(steps, run.train.batch_size) + eval_s
    return seconds / 60


def stage_minutes(cfg: StudyConfig, stage: Stage) -> float:
    """Rough run time of one stage at ``base.pace`` (the banner's estimate)."""
    seed, method = stage.params.get("seed", cfg.ablations.seed), stage.params.get("method", Method.SIRIUS)
    run = rounds_config(cfg, seed, method, cfg.output_dir)
    if stage.kind is Kind.VARIANT:
        return variant_minutes(cfg, stage, run)
    if stage.kind is Kind.WARM_START:
        run.rounds = 0
    if stage.kind is Kind.REACTION:
        run.rounds, run.eval.n_episodes = cfg.ablations.reaction_rounds, cfg.ablations.n_episodes
    if stage.kind is Kind.WARM_START or method == Method.IQL:
        return run.estimated_minutes()
    run.warm_start.num_demos = 0  # the warm start is copied: no demos, no pi_1 to train and evaluate
    return run.estimated_minutes() * run.rounds / (run.rounds + 1)


def check_stage(cfg: StudyConfig, stage: Stage) -> None:
    """Build what ``stage`` would run, without running it (``--dry_run``): bad settings fail here."""
    layout = StudyLayout(cfg.output_dir)
    seed = stage.params.get("seed", cfg.ablations.seed)
    run = rounds_config(cfg, seed, stage.params.get("method", Method.SIRIUS), layout.run(stage.name))
    if stage.kind is Kind.REACTION and not hasattr(run.teleop, "reaction_frames"):
        raise SiriusDataError("--only=reaction needs the simulated operator (--base.teleop.type=simulated)")
    if stage.kind is Kind.VARIANT:
        variant_weighting(cfg, stage, None)


JOBS = {
    Kind.WARM_START: run_warm_start,
    Kind.METHOD: run_method,
    Kind.REACTION: run_reaction,
    Kind.VARIANT: run_variant,
}


def run_stage(cfg: StudyConfig, stage: Stage) -> dict:
    """Run one stage in this process (the scheduler's worker) and return what its marker keeps."""
    limit_threads(cfg.base)
    return JOBS[stage.kind](cfg, StudyLayout(cfg.output_dir), stage)
