"""The stages of a rounds run, each resumable and marked finished only when its outputs are complete.

Stages are top-level functions of picklable arguments so that the parallel protocol can run them in
worker processes (``executor.local.LocalExecutor``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import draccus
import numpy as np
import torch
from huggingface_hub.constants import SAFETENSORS_SINGLE_FILE
from lerobot.configs.policies import PreTrainedConfig
from lerobot.utils.constants import CHECKPOINTS_DIR, PRETRAINED_MODEL_DIR

from lerobot_sirius.compat import update_last_checkpoint
from lerobot_sirius.data.importing import (
    add_help_request,
    has_help_request,
    import_demonstrations,
    is_round_dataset,
)
from lerobot_sirius.data.memory import MemoryConfig
from lerobot_sirius.data.memory_store import update_memory
from lerobot_sirius.data.round_dataset import load_info, read_episodes, read_labels
from lerobot_sirius.data.weighting import compute_weights, relabel
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.evaluation import evaluate, wilson_interval
from lerobot_sirius.recording.config import FleetConfig
from lerobot_sirius.recording.dispatch import record
from lerobot_sirius.recording.fleet import fleet_metrics
from lerobot_sirius.recording.writer import killed_in_creation
from lerobot_sirius.references import local_repo_id
from lerobot_sirius.rounds.config import CheckpointChoice, RoundsConfig
from lerobot_sirius.rounds.layout import RunLayout, write_atomic
from lerobot_sirius.rounds.risk_stage import ensure_risk
from lerobot_sirius.rounds.sessions import record_config, round_help, session_config, session_dataset
from lerobot_sirius.statistics import mean_per_state, paired_difference, t_interval
from lerobot_sirius.stopping import EXIT_CODES, Interrupted
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train

# The key of a cached checkpoint evaluation that names the weights it measured.
WEIGHTS_KEY = "weights_sha256"


def limit_threads(cfg: RoundsConfig) -> None:
    """Apply ``cfg.torch_threads`` in this process (each stage may run in its own worker)."""
    torch.set_num_threads(cfg.torch_threads)


def record_stage(r: int) -> str:
    return f"record_round_{r:03d}"


def memory_stage(r: int) -> str:
    return f"memory_round_{r:03d}"


def train_stage(k: int) -> str:
    return f"train_policy_{k:03d}"


def eval_stage(k: int) -> str:
    return f"eval_policy_{k:03d}"


def discard_killed(root: Path) -> None:
    """Remove a round dataset whose creation was killed before its first episode, so it is made anew."""
    if root.exists() and killed_in_creation(root):
        shutil.rmtree(root)


def recorded_episodes(root: Path) -> int:
    """Episodes already saved in a (possibly unfinished) round dataset."""
    return 0 if killed_in_creation(root) else int(load_info(root)["total_episodes"])


def finish(layout: RunLayout, stage: str, info: dict, outputs: list[Path], line: str) -> None:
    """Mark ``stage`` finished and print its one console line."""
    layout.finish(stage, info, outputs)
    print(f"{stage}: {line}", flush=True)


def round_line(info: dict) -> str:
    """A finished round in a few words: episodes, INTV share, dropped failures, time."""
    share = info["intv_frames"] / max(1, info["frames"])
    return (
        f"{info['episodes']} episodes ({info['frames']} frames, INTV {share:.2f}), "
        f"{info['dropped_failed']} failed attempts dropped, {info['time_s']:.0f} s"
    )


def check_recording(summary: dict, stage: str) -> None:
    """A recording stopped by a signal interrupts the whole run (the round is not finished)."""
    if summary["stopped_by"] in EXIT_CODES:
        raise Interrupted(summary["stopped_by"], stage)


def round_info(layout: RunLayout, r: int, fleet: FleetConfig | None = None) -> dict:
    """What a finished round holds (episodes, frames, INTV frames) and its attempts from the outcomes
    log: how many, how many succeeded, how many failed ones were dropped, and the operator's effort
    over them (frames watched, help requests, failures it never stepped into); for a fleet round, the
    same per robot with the return on human effort."""
    episodes = read_episodes(layout.round_dataset(r))
    path = layout.outcomes(r)
    text = path.read_text() if path.exists() else ""
    lines = [json.loads(line) for line in text.splitlines() if line.strip()]
    successes = sum(bool(e["success"]) for e in lines)
    return {
        "episodes": len(episodes),
        "frames": int(episodes.length.sum()),
        "intv_frames": int(episodes.intv_frames.sum()),
        "attempts": len(lines),
        "team_successes": successes,
        "team_success_rate": successes / len(lines) if lines else None,
        "dropped_failed": sum(not e["saved"] and e["reason"] != "rerecord" for e in lines),
        "attempted_frames": sum(e["frames"] for e in lines),
        "attended_frames": sum(e.get("attended_frames", e["frames"]) for e in lines),
        "help_requests": sum(e.get("help_requests", 0) for e in lines),
        "missed_failures": sum(e.get("missed_failure", False) for e in lines),
        **({"fleet": fleet_metrics(lines, fleet.robots, fleet.operators)} if fleet and fleet.enabled else {}),
    }


def copy_demonstrations(given: Path, root: Path, help_request: bool) -> None:
    """The warm-start dataset as round 0 at ``root``: copied, or imported when it is not labelled yet,
    with ``help_request`` (false) added when the run's sessions store it and the dataset does not."""
    shutil.rmtree(root, ignore_errors=True)
    plain = root.with_name(root.name + ".plain") if help_request and not has_help_request(given) else root
    shutil.rmtree(plain, ignore_errors=True)
    if is_round_dataset(given):
        shutil.copytree(given, plain)
    else:
        import_demonstrations(given, local_repo_id(given), plain)
    if plain != root:
        add_help_request(plain, root)
        shutil.rmtree(plain)


def ensure_demos(cfg: RoundsConfig, layout: RunLayout) -> None:
    """Round 0: record the warm-start demonstrations (or copy the given demo dataset)."""
    stage, root = record_stage(0), layout.round_dataset(0)
    if layout.done(stage):
        return
    with layout.running(stage):
        start = time.perf_counter()
        given = cfg.warm_start.dataset
        if given is not None:
            copy_demonstrations(given, root, round_help(cfg, layout, 0).stores_flag)
        else:
            missing = cfg.warm_start.num_demos - recorded_episodes(root)
            if missing > 0:
                discard_killed(root)
                summary = record(record_config(cfg, layout, 0, missing, None, None))
                check_recording(summary, stage)
                if recorded_episodes(root) < cfg.warm_start.num_demos:
                    raise SiriusDataError(f"round 0: recording stopped early ({summary['stopped_by']})")
        info = {**round_info(layout, 0), "time_s": time.perf_counter() - start}
        finish(layout, stage, info, [root / "meta" / "info.json"], round_line(info))


def deployment_target(cfg: RoundsConfig, layout: RunLayout) -> int | None:
    """INTV frames that end a round under the paper's protocol (a share of the demo frames)."""
    if cfg.deployment.intv_fraction is None:
        return None
    return max(1, math.ceil(cfg.deployment.intv_fraction * layout.info(record_stage(0))["frames"]))


def round_finished(cfg: RoundsConfig, root: Path, target: int | None) -> bool:
    """Whether a round has reached its INTV target, its episode count, or the episode cap.

    Only saved episodes count, and a round saves only successful ones: a failed team episode
    neither enters the data nor counts towards the target.
    """
    n = recorded_episodes(root)
    if n >= (cfg.deployment.num_episodes or cfg.deployment.max_episodes):
        return True
    return target is not None and n > 0 and int(read_episodes(root).intv_frames.sum()) >= target


def ensure_deployment(cfg: RoundsConfig, layout: RunLayout, r: int, k: int) -> None:
    """Deploy pi_k (the checkpoint its evaluation chose) with the operator into round ``r``."""
    stage, root = record_stage(r), layout.round_dataset(r)
    if layout.done(stage):
        return
    with layout.running(stage):
        limit_threads(cfg)
        target = deployment_target(cfg, layout)
        cap = cfg.deployment.num_episodes or cfg.deployment.max_episodes
        policy = layout.deployed_policy(k)
        ensure_risk(cfg, layout, r)
        start = time.perf_counter()
        if not round_finished(cfg, root, target):
            discard_killed(root)
            summary = record(record_config(cfg, layout, r, cap - recorded_episodes(root), policy, target))
            check_recording(summary, stage)
            if not round_finished(cfg, root, target):
                raise SiriusDataError(f"round {r}: recording stopped early ({summary['stopped_by']})")
        info = {
            **round_info(layout, r, cfg.fleet),
            "target_intv_frames": target,
            "deployed_policy": f"policy_{k:03d}",
            "deployed_checkpoint": layout.relative(policy),
            "time_s": time.perf_counter() - start,
        }
        finish(layout, stage, info, [root / "meta" / "info.json"], f"pi_{k}: {round_line(info)}")


def ensure_memory(cfg: RoundsConfig, layout: RunLayout, r: int, rounds_root: RunLayout) -> None:
    """Memory after round ``r``: memory ``r-1`` plus round ``r``, evicted to capacity, as one dataset."""
    stage, out = memory_stage(r), layout.memory(r)
    if layout.done(stage):
        return
    with layout.running(stage):
        sources = (
            [rounds_root.round_dataset(r)] if r == 0 else [layout.memory(r - 1), rounds_root.round_dataset(r)]
        )
        shutil.rmtree(out, ignore_errors=True)
        plan = update_memory(sources, out, cfg.memory)
        labels = relabel(read_labels(out), cfg.weighting)
        weights = compute_weights(labels.trained_classes(), cfg.weighting)
        shares = {c: v["share"] for c, v in weights.as_dict().items()}
        info = {"episodes": len(plan.kept), "frames": len(labels), "evicted": len(plan.evicted),
                "class_shares": shares}  # fmt: skip
        line = f"{len(plan.kept)} episodes kept, {len(plan.evicted)} evicted, {len(labels)} frames (" + (
            ", ".join(f"{c} {v:.2f}" for c, v in shares.items()) + ")"
        )
        finish(layout, stage, info, [out / "meta" / "info.json"], line)


def policy_config(cfg: RoundsConfig, layout: RunLayout, k: int) -> PreTrainedConfig:
    """pi_k's config: fresh from the run's policy config, or pi_(k-1)'s weights to fine-tune."""
    if k > 1 and cfg.train.init_from_previous:
        previous = layout.deployed_policy(k - 1)
        policy_cfg = PreTrainedConfig.from_pretrained(previous)
        policy_cfg.pretrained_path = previous
        return policy_cfg
    return dataclasses.replace(cfg.policy)


def adopt_policy(given: Path, run: Path) -> None:
    """A policy trained elsewhere becomes the run's checkpoint 0 (and ``last``) of ``run``."""
    checkpoint = run / CHECKPOINTS_DIR / f"{0:06d}"
    shutil.rmtree(run, ignore_errors=True)
    shutil.copytree(given, checkpoint / PRETRAINED_MODEL_DIR)
    update_last_checkpoint(checkpoint)


def ensure_policy(cfg: RoundsConfig, layout: RunLayout, k: int) -> None:
    """Train pi_k on the memory after round k-1, continuing from a checkpoint if one exists (pi_1 may
    be a policy the user trained before: ``warm_start.policy``)."""
    stage, run = train_stage(k), layout.policy_run(k)
    if layout.done(stage):
        return
    with layout.running(stage):
        if k == 1 and cfg.warm_start.policy is not None:
            adopt_policy(cfg.warm_start.policy, run)
            info = {"steps": 0, "train_time_s": 0.0, "given": str(cfg.warm_start.policy)}
            finish(layout, stage, info, [layout.policy(k) / "model.safetensors"],
                   f"given ({cfg.warm_start.policy})")  # fmt: skip
            return
        resume = (run / "checkpoints" / "last").is_dir()
        if run.exists() and not resume:
            shutil.rmtree(run)
        finetune = k > 1 and cfg.train.init_from_previous
        budget = cfg.train.budget(layout.info(memory_stage(k - 1))["frames"])
        steps = cfg.train.finetune_steps if finetune and cfg.train.finetune_steps else budget
        train_cfg = TrainConfig(
            dataset=TrainDatasetConfig(
                root=layout.memory(k - 1), repo_id=local_repo_id(f"{cfg.output_dir.name}_memory_{k - 1:03d}")
            ),
            policy=None if resume else policy_config(cfg, layout, k),
            weighting=cfg.weighting,
            memory=MemoryConfig(),
            output_dir=run,
            steps=steps,
            batch_size=cfg.train.batch_size,
            num_workers=cfg.train.num_workers,
            seed=cfg.train.seed + k,
            resume=resume,
            save_freq=cfg.train.save_freq,
            log_freq=cfg.train.log_freq,
            inputs=cfg.train.inputs,
        )
        start = time.perf_counter()
        if cfg.train.launcher:
            launch_training(cfg.train.launcher, train_cfg)
        else:
            train(train_cfg)
        info = {"steps": steps, "train_time_s": time.perf_counter() - start, "resumed": resume}
        line = f"{steps} steps at batch {cfg.train.batch_size}, {info['train_time_s']:.0f} s"
        finish(layout, stage, info, [layout.policy(k) / "model.safetensors"], line)


def launch_training(launcher: list[str], train_cfg: TrainConfig) -> None:
    """``lerobot-sirius train`` under ``launcher`` (several processes), from the stage's config file."""
    config = train_cfg.output_dir.parent / f"{train_cfg.output_dir.name}_train_config.json"
    config.parent.mkdir(parents=True, exist_ok=True)
    with open(config, "w") as f, draccus.config_type("json"):
        draccus.dump(train_cfg, f, indent=2)
    command = [*launcher, "-m", "lerobot_sirius", "train", f"--config_path={config}"]
    if train_cfg.resume:
        command.append("--resume=true")
    done = subprocess.run(command, stdin=subprocess.DEVNULL)
    if done.returncode != 0:
        raise SiriusDataError(f"--train.launcher: '{' '.join(command)}' exited with {done.returncode}")


def judged_trials(cfg: RoundsConfig, path: Path, n_episodes: int, seed: int) -> dict:
    """``n_episodes`` trials of one checkpoint alone on the real robot, each judged by the operator.

    The trials are recorded (``eval/trials/``), so a stopped evaluation continues where it stopped.
    """
    name = f"{path.parents[2].name}_{path.parents[0].name}_{seed}"  # policy_001_002000_100000
    root = cfg.output_dir / "eval" / "trials" / name
    done = recorded_episodes(root)
    start = time.perf_counter()
    if done < n_episodes:
        discard_killed(root)
        dataset = session_dataset(cfg, root, f"trials_{name}", n_episodes - done, 1)
        summary = record(session_config(cfg, dataset, path, judge_only=True, seed=seed + done))
        check_recording(summary, f"evaluation of {path}")
    episodes = read_episodes(root)
    if len(episodes) < n_episodes:
        raise SiriusDataError(f"evaluation of {path}: trials stopped early ({len(episodes)} of {n_episodes})")
    successes = int(np.count_nonzero(episodes.success)) if episodes.success is not None else 0
    low, high = wilson_interval(successes, len(episodes))
    return {
        "task": cfg.task_name, "policy": str(path), "n_episodes": len(episodes), "judged_by": "operator",
        "success_rate": successes / len(episodes), "success_ci95": [low, high],
        "mean_episode_length": float(episodes.length.mean()), "wall_s": time.perf_counter() - start,
        "trials": str(root),
    }  # fmt: skip


def evaluate_policy(cfg: RoundsConfig, path: Path, n_episodes: int, seed: int) -> dict:
    """``n_episodes`` seeded trials (from ``seed``) of one checkpoint alone in the run's environment,
    or operator-judged trials on the run's robot."""
    if cfg.robot is not None:
        return judged_trials(cfg, path, n_episodes, seed)
    return evaluate(
        task=cfg.env.task,
        policy_path=path,
        n_episodes=n_episodes,
        n_workers=cfg.eval.n_workers,
        seed=seed,
        horizon=cfg.env.episode_length,
        cameras=tuple(cfg.env.cameras),
        image_size=cfg.env.image_size,
        device=cfg.policy.device or "cpu",
        progress=True,
    )


def select_checkpoints(cfg: RoundsConfig, layout: RunLayout, k: int) -> tuple[list[Path], list[dict]]:
    """The checkpoints to report on, best first, and the selection trials that ranked them.

    Ties keep the later checkpoint first (it has trained longer).
    """
    if cfg.eval.checkpoints == CheckpointChoice.LAST:
        return [layout.policy(k)], []
    if cfg.eval.checkpoints == CheckpointChoice.LAST_K:  # the last first: it is the one deployed
        return layout.checkpoints(k)[-cfg.eval.last_k :][::-1], []
    trials, seed = cfg.eval.selection_episodes, cfg.eval.selection_seed
    scored = [evaluated_checkpoint(cfg, layout, path, trials, seed) for path in layout.checkpoints(k)]
    ranked = sorted(enumerate(scored), key=lambda item: (item[1]["success_rate"], item[0]), reverse=True)
    return [layout.resolve(entry["checkpoint"]) for _, entry in ranked[: cfg.eval.top_k]], scored


def checkpoint_result(layout: RunLayout, path: Path, result: dict) -> dict:
    """One checkpoint's evaluation as the run's eval file keeps it: paths relative to the run."""
    return {**result, "checkpoint": layout.relative(path), "policy": layout.relative(path)}


def weights_sha256(checkpoint: Path) -> str:
    """sha256 of a checkpoint's weights (LeRobot's ``model.safetensors``)."""
    return hashlib.sha256((checkpoint / SAFETENSORS_SINGLE_FILE).read_bytes()).hexdigest()


def cached_evaluation(cache: Path, checkpoint: Path, evaluate_once: Callable[[], dict]) -> dict:
    """``evaluate_once()``'s evaluation of ``checkpoint``, kept in ``cache`` as soon as it ends and read
    back while the checkpoint holds the weights it measured (their sha256): a stopped evaluation of
    several checkpoints redoes none that had finished, and a policy trained again is evaluated again."""
    weights = weights_sha256(checkpoint)
    if cache.is_file():
        kept = json.loads(cache.read_text())
        if kept.get(WEIGHTS_KEY) == weights:
            return kept
    result = {**evaluate_once(), WEIGHTS_KEY: weights}
    cache.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(cache, json.dumps(result, indent=2))
    return result


def evaluated_checkpoint(
    cfg: RoundsConfig, layout: RunLayout, path: Path, n_episodes: int, seed: int
) -> dict:
    """``checkpoint_result`` of one checkpoint on the given trials, measured once
    (``cached_evaluation`` in ``RunLayout.checkpoint_eval``)."""
    cache = layout.checkpoint_eval(path, n_episodes, seed)
    return cached_evaluation(
        cache, path, lambda: checkpoint_result(layout, path, evaluate_policy(cfg, path, n_episodes, seed))
    )


def ensure_eval(cfg: RoundsConfig, layout: RunLayout, k: int) -> None:
    """Autonomous success of pi_k on the report trials, and the checkpoint the next round deploys.

    See ``RoundsEvalConfig`` for the protocol: selection and report use disjoint seeds.
    """
    stage = eval_stage(k)
    if layout.done(stage):
        return
    with layout.running(stage):
        chosen, selection = select_checkpoints(cfg, layout, k)
        trials, seed = cfg.eval.n_episodes, cfg.eval.seed
        reports = [evaluated_checkpoint(cfg, layout, path, trials, seed) for path in chosen]
        best = reports[0]
        top_mean = float(np.mean([r["success_rate"] for r in reports]))
        result = {"protocol": cfg.eval.checkpoints, "selection": selection, "report": reports}
        path = layout.eval_result(k)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(result, indent=2))
        info = {
            "success_rate": best["success_rate"],
            "success_ci95": best["success_ci95"],
            "top_k_mean": top_mean,
            "top_k": len(reports),
            "eval_episodes": cfg.eval.n_episodes,
            "deployed": best["checkpoint"],
        }
        if cfg.eval.checkpoints == CheckpointChoice.LAST_K:
            info.update(last_k_summary(reports[::-1]))
        low, high = info["success_ci95"]
        line = f"success {info['success_rate']:.2f} [{low:.2f}, {high:.2f}] on {cfg.eval.n_episodes} trials"
        if info.get("still_learning") is not None:
            line += ", still learning" if info["still_learning"] else ", no longer improving"
        finish(layout, stage, info, [path], line)


def last_k_summary(reports: list[dict]) -> dict:
    """The last checkpoints' evaluations (in step order) as one figure: their mean success with a 95 %
    t interval over the trial states, and whether the policy was still improving over them."""
    outcomes = [{e["seed"]: e["success"] for e in r["episodes"]} for r in reports]
    per_state = t_interval(list(mean_per_state(outcomes).values()))
    gain = paired_difference(outcomes[-1], outcomes[0]) if len(outcomes) > 1 else None
    return {
        "success_rate": per_state.mean,
        "success_ci95": [per_state.low, per_state.high],
        "checkpoint_success": [r["success_rate"] for r in reports],
        "learning_gain": gain.as_dict() if gain else None,
        "still_learning": bool(gain.low is not None and gain.low > 0) if gain else None,
    }


def train_and_eval(cfg: RoundsConfig, layout: RunLayout, k: int) -> None:
    """The learning worker: train pi_k, then evaluate it."""
    limit_threads(cfg)
    ensure_policy(cfg, layout, k)
    ensure_eval(cfg, layout, k)
