"""Policy training on LeRobot's training loop, with the Sirius sampler, loss weights and memory view.

This composes the pieces of ``lerobot.scripts.lerobot_train`` rather than forking the script: the
dataset and policy factories, the policy's optimizer and scheduler presets, ``update_policy``,
``save_checkpoint`` / ``load_training_state`` (``checkpoints/<step>/pretrained_model`` and the
``last`` link), ``MetricsTracker`` logging and the optional experiment tracker. What Sirius adds:

- the memory view: only the episodes kept by ``plan_memory`` are sampled (eviction without rewriting
  the dataset); several round datasets are first merged into ``<output_dir>/memory``;
- the :class:`~lerobot_sirius.data.sampler.SiriusSampler` draws each policy's own action window by
  class weight, and its per-timestep weights reach the policy as ``batch["loss_weight"]``, so
  ``update_policy`` runs unchanged (``bc_rnn`` reads them; ACT's and Diffusion's losses are weighted
  by :mod:`lerobot_sirius.policies.weighted_loss`);
- every log line carries the class shares of the sampled window starts next to the loss, and is
  also appended to ``<output_dir>/train_log.jsonl``;
- low-dim policies read their windows (each input's and the action's frame offsets) from columns held
  in memory (:mod:`lerobot_sirius.data.windows`).

Resume restores the step, optimizer, scheduler and RNG state from the last checkpoint and restarts
the sampler's draw stream at draw ``step * batch_size``, so a resumed run draws the same batches.

Several processes (``accelerate launch --multi_gpu``, ``torchrun``): each process draws its own part
of the one global stream of weighted draws (see the sampler), trains on ``batch_size`` windows per
step (the global batch is ``batch_size x processes``, LeRobot's convention), and only the main process
logs, writes ``train_log.jsonl`` (which records the number of processes) and saves checkpoints.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime as dt
import json
import logging
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch
from accelerate import Accelerator, PartialState
from lerobot.configs.default import DatasetConfig
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.train import TrainPipelineConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.datasets.factory import make_dataset
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.optim.factory import make_optimizer_and_scheduler
from lerobot.policies.factory import make_policy, make_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline
from lerobot.scripts.lerobot_train import update_policy
from lerobot.utils.constants import CHECKPOINTS_DIR, LAST_CHECKPOINT_LINK, PRETRAINED_MODEL_DIR
from lerobot.utils.logging_utils import AverageMeter, MetricsTracker
from lerobot.utils.random_utils import set_seed
from torch.optim.lr_scheduler import LRScheduler
from tqdm import tqdm

from lerobot_sirius.compat import (
    TrackerConfig,
    cycle,
    dataset_to_policy_features,
    float_images,
    get_step_checkpoint_dir,
    load_training_state,
    make_tracker_logger,
    metrics_tracker,
    pipeline_kwargs,
    save_checkpoint,
    update_last_checkpoint,
)
from lerobot_sirius.console import logs_above_progress_bars
from lerobot_sirius.data.frames import EpisodeTable
from lerobot_sirius.data.keys import LOSS_WEIGHT_KEY, REWARD_KEY
from lerobot_sirius.data.labels import CLASS_LABELS
from lerobot_sirius.data.memory import MemoryConfig, MemoryPlan, plan_memory
from lerobot_sirius.data.memory_store import merge_rounds
from lerobot_sirius.data.rewards import frame_rewards
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.video import decoding_backend
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.data.windows import WindowDataset
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig
from lerobot_sirius.policies.weighted_loss import apply_loss_weights
from lerobot_sirius.references import DatasetRef, local_repo_id

SIRIUS_CONFIG_NAME = "sirius_train_config.json"
# One JSON object per log line (step, loss, timings, class shares), for scripts and reports.
TRAIN_LOG_NAME = "train_log.jsonl"
MEMORY_DIR = "memory"


@dataclass
class TrainDatasetConfig:
    """``--dataset.*``: one dataset (``root`` or ``repo_id``), or several round datasets (``roots``)."""

    root: Path | None = None
    repo_id: str | None = None
    # Round datasets merged into one memory dataset at <output_dir>/memory before training.
    roots: list[Path] = field(default_factory=list)
    # Low-dim policies slice windows from columns in memory; false reads them through LeRobotDataset.
    in_memory: bool = True
    # Video decoder (torchcodec or pyav); default: torchcodec where FFmpeg's libraries load, else pyav.
    video_backend: str | None = None


@dataclass
class TrainConfig:
    """``lerobot-sirius train`` flags (LeRobot's names where LeRobot has the same flag)."""

    dataset: TrainDatasetConfig = field(default_factory=TrainDatasetConfig)
    policy: PreTrainedConfig | None = None
    weighting: WeightingConfig = field(default_factory=WeightingConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    output_dir: Path | None = None
    steps: int = 20_000
    batch_size: int = 16
    num_workers: int = 0
    seed: int = 1000
    resume: bool = False
    save_freq: int = 5_000
    log_freq: int = 100
    # Experiment tracker (wandb under LeRobot 0.4.4, trackio under 0.7), off unless --tracker.enable=true.
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    # Observation features the policy gets, e.g. '[observation.state,observation.images.agentview]'.
    # Default: every observation feature of the dataset, except the object state when cameras are
    # used (it is privileged simulator state that a real camera policy never has, as in the paper).
    inputs: list[str] | None = None

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "save_freq", "log_freq"):
            if getattr(self, name) < 1:
                raise SiriusDataError(f"--{name}={getattr(self, name)} must be at least 1")
        if self.num_workers < 0:
            raise SiriusDataError(f"--num_workers={self.num_workers} must be >= 0")


def last_checkpoint(output_dir: Path) -> Path:
    """``<output_dir>/checkpoints/last``, or a clear error when the run has no checkpoint."""
    path = Path(output_dir) / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK
    if not path.is_dir():
        raise SiriusDataError(f"--output_dir={output_dir}: no checkpoint to resume from ({path} is missing)")
    return path


def resolve_output_dir(cfg: TrainConfig) -> Path:
    """The run folder; a new run refuses an existing one, a resumed run needs it."""
    if cfg.output_dir is None:
        if cfg.resume:
            raise SiriusDataError("--resume=true needs --output_dir of the run to continue")
        policy_type = cfg.policy.type if cfg.policy is not None else "policy"
        return Path("outputs/train") / f"{dt.datetime.now():%Y-%m-%d/%H-%M-%S}_sirius_{policy_type}"
    out = Path(cfg.output_dir)
    if not cfg.resume and out.exists():
        raise SiriusDataError(
            f"--output_dir={out} already exists; pass --resume=true or choose another folder"
        )
    return out


def resolve_dataset(cfg: TrainDatasetConfig, output_dir: Path) -> tuple[Path, str]:
    """Root and repo id of the training dataset, merging ``roots`` into the run's memory first."""
    if cfg.roots:
        if cfg.root is not None:
            raise SiriusDataError("give either --dataset.root or --dataset.roots, not both")
        merged = output_dir / MEMORY_DIR
        if not merged.exists():
            merge_rounds(list(cfg.roots), merged, cfg.repo_id)
        return merged, cfg.repo_id or local_repo_id(f"{output_dir.name}_{MEMORY_DIR}")
    if cfg.root is None and not cfg.repo_id:
        raise SiriusDataError(
            "give --dataset.root=DIR (or --dataset.roots=[DIR,...] or --dataset.repo_id=ID)"
        )
    ref = DatasetRef(cfg.root, cfg.repo_id)
    return ref.resolve_root(), ref.resolved_repo_id()


def lerobot_config(cfg: TrainConfig, policy_cfg: PreTrainedConfig, root: Path, repo_id: str, out: Path):
    """The equivalent LeRobot ``TrainPipelineConfig``: what its factories and checkpoints expect."""
    lr_cfg = TrainPipelineConfig(
        dataset=DatasetConfig(
            repo_id=repo_id,
            root=str(root),
            use_imagenet_stats=False,
            video_backend=cfg.dataset.video_backend or decoding_backend(),
        ),
        policy=policy_cfg,
        output_dir=out,
        job_name=f"sirius_{policy_cfg.type}",
        resume=cfg.resume,
        seed=cfg.seed,
        num_workers=cfg.num_workers,
        batch_size=cfg.batch_size,
        steps=cfg.steps,
        log_freq=cfg.log_freq,
        save_freq=cfg.save_freq,
        **pipeline_kwargs(cfg.tracker),
    )
    lr_cfg.optimizer = policy_cfg.get_optimizer_preset()
    lr_cfg.scheduler = policy_cfg.get_scheduler_preset()
    return lr_cfg


@contextlib.contextmanager
def loading_checkpoint(out: Path, resume: bool) -> Iterator[None]:
    """When resuming, a checkpoint that cannot be loaded (a write cut short) is a one-line error."""
    try:
        yield
    except SiriusDataError:
        raise
    except Exception as err:
        if not resume:
            raise
        damaged = last_checkpoint(out).resolve()
        raise SiriusDataError(
            f"{damaged}: checkpoint cannot be loaded ({type(err).__name__}: {err}); delete it and point "
            f"{out / CHECKPOINTS_DIR / LAST_CHECKPOINT_LINK} at the previous checkpoint, or delete {out} "
            "to train again"
        ) from err


def build_policy_config(cfg: TrainConfig, out: Path) -> PreTrainedConfig:
    """The policy config: from the last checkpoint when resuming, else the one given by flags."""
    if cfg.resume:
        pretrained = last_checkpoint(out) / PRETRAINED_MODEL_DIR
        policy_cfg = PreTrainedConfig.from_pretrained(pretrained)
        policy_cfg.pretrained_path = pretrained
        return policy_cfg
    if cfg.policy is None:
        raise SiriusDataError(
            "give --policy.type=bc_rnn (train from scratch) or --policy.path=DIR (fine-tune)"
        )
    return cfg.policy


def policy_inputs(meta: LeRobotDatasetMetadata, wanted: list[str] | None) -> dict[str, PolicyFeature]:
    """The observation features a new policy is built with (see ``TrainConfig.inputs``)."""
    features = {
        key: ft
        for key, ft in dataset_to_policy_features(meta.features).items()
        if ft.type is not FeatureType.ACTION
    }
    if wanted is not None:
        missing = [key for key in wanted if key not in features]
        if missing:
            raise SiriusDataError(f"--inputs: {meta.root} has no observation features {missing}")
        return {key: features[key] for key in wanted}
    if any(ft.type is FeatureType.VISUAL for ft in features.values()):
        return {key: ft for key, ft in features.items() if ft.type is not FeatureType.ENV}
    return features


def build_processors(policy, policy_cfg: PreTrainedConfig, meta: LeRobotDatasetMetadata, resume: bool):
    """LeRobot's processors: fresh from dataset stats, loaded from a checkpoint, or loaded with new stats."""
    if policy_cfg.pretrained_path is None:
        return make_pre_post_processors(policy_cfg, dataset_stats=meta.stats)
    kwargs: dict = {"preprocessor_overrides": {"device_processor": {"device": policy_cfg.device}}}
    if not resume:
        features = {**policy.config.input_features, **policy.config.output_features}
        norm_map = policy.config.normalization_mapping
        kwargs["preprocessor_overrides"]["normalizer_processor"] = {
            "stats": meta.stats,
            "features": features,
            "norm_map": norm_map,
        }
        kwargs["postprocessor_overrides"] = {
            "unnormalizer_processor": {
                "stats": meta.stats,
                "features": policy.config.output_features,
                "norm_map": norm_map,
            }
        }
    return make_pre_post_processors(policy_cfg, pretrained_path=str(policy_cfg.pretrained_path), **kwargs)


def action_window(policy_cfg: PreTrainedConfig) -> tuple[int, int]:
    """First frame offset and length of the action window a policy's loss sees (its sampling unit)."""
    deltas = list(policy_cfg.action_delta_indices or [0])
    if deltas != list(range(deltas[0], deltas[0] + len(deltas))):
        raise SiriusDataError(
            f"--policy.type={policy_cfg.type}: action offsets {deltas} are not consecutive frames"
        )
    return deltas[0], len(deltas)


def window_offsets(policy_cfg: PreTrainedConfig) -> dict[str, list[int] | None]:
    """Frame offsets of every low-dim input and of the action, as LeRobot's delta timestamps give them."""
    observation = policy_cfg.observation_delta_indices
    offsets: dict[str, list[int] | None] = {
        key: None if observation is None else list(observation)
        for key, ft in policy_cfg.input_features.items()
        if len(ft.shape) == 1
    }
    offsets.update({key: list(policy_cfg.action_delta_indices or [0]) for key in policy_cfg.output_features})
    return offsets


def build_dataset(cfg: TrainConfig, lr_cfg: TrainPipelineConfig, policy_cfg: PreTrainedConfig, root: Path):
    """Windows for training: in-memory columns for low-dim policies, LeRobotDataset with cameras."""
    if cfg.dataset.in_memory and not policy_cfg.image_features:
        return WindowDataset(root, window_offsets(policy_cfg))
    return make_dataset(lr_cfg)


def make_tracker(
    cfg: TrainConfig, num_frames: int, num_episodes: int, step: int, accelerator
) -> MetricsTracker:
    """LeRobot's metrics line, extended with the class shares of the sampled window starts."""
    metrics = {
        "loss": AverageMeter("loss", ":.3f"),
        "grad_norm": AverageMeter("grdn", ":.3f"),
        "lr": AverageMeter("lr", ":0.1e"),
        "update_s": AverageMeter("updt_s", ":.3f"),
        "dataloading_s": AverageMeter("data_s", ":.3f"),
        **{name: AverageMeter(name, ":.2f") for name in CLASS_LABELS},
    }
    return metrics_tracker(cfg.batch_size, num_frames, num_episodes, metrics, step, accelerator)


def append_log(path: Path, record: dict) -> None:
    """Append one log record as a JSON line."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


def save_run_config(cfg: TrainConfig, checkpoint_dir: Path) -> None:
    """Our flags next to LeRobot's ``train_config.json``, so ``--resume`` restores the Sirius settings."""
    with (
        open(checkpoint_dir / PRETRAINED_MODEL_DIR / SIRIUS_CONFIG_NAME, "w") as f,
        draccus.config_type("json"),
    ):
        draccus.dump(cfg, f, indent=4)


@dataclass
class Run:
    """Everything one training run holds between steps."""

    cfg: TrainConfig
    out: Path
    lerobot_cfg: TrainPipelineConfig
    policy: torch.nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: LRScheduler | None
    preprocessor: PolicyProcessorPipeline
    postprocessor: PolicyProcessorPipeline
    sampler: SiriusSampler
    loader: torch.utils.data.DataLoader
    accelerator: Accelerator
    device: torch.device
    step: int
    # Reward of every frame's transition (by absolute index), for policies that learn from rewards.
    rewards: np.ndarray | None = None


def setup(cfg: TrainConfig) -> tuple[Run, int, int]:
    """Build dataset, memory view, sampler, policy, processors and optimizer (restored when resuming).

    Also returns the number of frames and episodes in the memory view, for LeRobot's metrics line.
    """
    out = resolve_output_dir(cfg)
    with loading_checkpoint(out, cfg.resume):
        policy_cfg = build_policy_config(cfg, out)
    cfg = dataclasses.replace(cfg, weighting=cfg.weighting.resolved(learns_from_rewards(policy_cfg)))
    device = torch.device(policy_cfg.device)
    processes = PartialState(cpu=device.type == "cpu")
    if processes.num_processes > 1 and cfg.output_dir is None:
        raise SiriusDataError("--output_dir is needed when training on several processes")
    processes.wait_for_everyone()  # every process has checked the folder before the first one writes
    with processes.main_process_first():  # the main process merges the rounds, the others reuse them
        root, repo_id = resolve_dataset(cfg.dataset, out)
    set_seed(cfg.seed)
    labels = read_labels(root)
    plan = plan_memory(EpisodeTable.from_labels(labels), cfg.memory)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    with loading_checkpoint(out, cfg.resume):
        if policy_cfg.pretrained_path is None:
            policy_cfg.input_features = policy_inputs(meta, cfg.inputs)
        logging.info("policy inputs: %s", ", ".join(policy_cfg.input_features))
        policy = make_policy(policy_cfg, ds_meta=meta)
        apply_loss_weights(policy, cfg.weighting)
        preprocessor, postprocessor = build_processors(policy, policy_cfg, meta, cfg.resume)
        lr_cfg = lerobot_config(cfg, policy_cfg, root, repo_id, out)
        optimizer, scheduler = make_optimizer_and_scheduler(lr_cfg, policy)
        step = 0
        if cfg.resume:
            step, optimizer, scheduler = load_training_state(
                last_checkpoint(out).resolve(), optimizer, scheduler
            )
    accelerator = Accelerator(step_scheduler_with_optimizer=False, cpu=device.type == "cpu")
    kept_frames = int(labels.in_episodes(plan.kept).index.size)
    window_start, window_length = action_window(policy_cfg)
    sampler = SiriusSampler(
        labels,
        cfg.weighting,
        seq_length=window_length,
        window_start=window_start,
        episodes=plan.kept,
        num_samples=cfg.batch_size * math.ceil(kept_frames / cfg.batch_size),
        seed=cfg.seed,
        rank=accelerator.process_index,
        world_size=accelerator.num_processes,
    )
    sampler.set_start(step * cfg.batch_size)
    if accelerator.is_main_process:
        log_weights(sampler, plan, root, policy_cfg)
        logging.info(
            "processes: %d (batch %d per process, %d in all)",
            accelerator.num_processes,
            cfg.batch_size,
            cfg.batch_size * accelerator.num_processes,
        )
    loader = torch.utils.data.DataLoader(
        build_dataset(cfg, lr_cfg, policy_cfg, root),
        batch_size=cfg.batch_size,
        sampler=sampler,
        num_workers=cfg.num_workers,
        pin_memory=device.type == "cuda",
        prefetch_factor=2 if cfg.num_workers > 0 else None,
    )
    policy, optimizer = accelerator.prepare(policy, optimizer)
    run = Run(
        cfg=dataclasses.replace(cfg, policy=policy_cfg, output_dir=out),
        out=out,
        lerobot_cfg=lr_cfg,
        policy=policy,
        optimizer=optimizer,
        scheduler=scheduler,
        preprocessor=preprocessor,
        postprocessor=postprocessor,
        sampler=sampler,
        loader=loader,
        accelerator=accelerator,
        device=device,
        step=step,
        rewards=frame_rewards(sampler.labels, policy_cfg.reward) if learns_from_rewards(policy_cfg) else None,
    )
    return run, kept_frames, len(plan.kept)


def next_batch(run: Run, batches: Iterator[dict], tracker: MetricsTracker) -> dict:
    """The next preprocessed batch with its per-timestep loss weights; logs class shares and wait time."""
    start = time.perf_counter()
    batch = next(batches)
    for name, share in run.sampler.batch_class_shares(batch["index"]).items():
        setattr(tracker, name, share)
    batch = run.preprocessor(float_images(batch))
    batch[LOSS_WEIGHT_KEY] = run.sampler.timestep_weights(batch["index"]).to(run.device)
    if run.rewards is not None:
        batch[REWARD_KEY] = torch.from_numpy(run.rewards[batch["index"].cpu().numpy()]).to(run.device)
    tracker.dataloading_s = time.perf_counter() - start
    return batch


def save(run: Run) -> Path:
    """A LeRobot checkpoint at the current step (plus our flags), and the ``last`` link to it."""
    checkpoint = get_step_checkpoint_dir(run.out, run.cfg.steps, run.step)
    policy = run.accelerator.unwrap_model(run.policy)
    save_checkpoint(
        checkpoint,
        run.step,
        run.lerobot_cfg,
        policy,
        run.optimizer,
        run.scheduler,
        run.preprocessor,
        run.postprocessor,
    )
    save_run_config(run.cfg, checkpoint)
    update_last_checkpoint(checkpoint)
    return checkpoint


def train(cfg: TrainConfig) -> Path:
    """Train (or resume) and return the ``pretrained_model`` folder of the last checkpoint."""
    run, frames, episodes = setup(cfg)
    main = run.accelerator.is_main_process
    tracker_logger = make_tracker_logger(run.lerobot_cfg) if cfg.tracker.enable and main else None
    tracker = make_tracker(cfg, frames, episodes, run.step, run.accelerator)
    batches = cycle(run.loader)
    progress = tqdm(total=cfg.steps, initial=run.step, desc="train", unit="step", disable=not main)
    checkpoint = last_checkpoint(run.out) if cfg.resume else None
    with logs_above_progress_bars():
        try:
            checkpoint = run_steps(cfg, run, tracker, batches, progress, tracker_logger, checkpoint)
        finally:
            progress.close()  # before an interruption's message, not after it
    return checkpoint / PRETRAINED_MODEL_DIR


def run_steps(
    cfg: TrainConfig,
    run: Run,
    tracker: MetricsTracker,
    batches: Iterator[dict],
    progress: tqdm,
    tracker_logger,
    checkpoint: Path | None,
) -> Path:
    """The step loop: update, log (log lines above the progress bar), checkpoint; returns the last one."""
    while run.step < cfg.steps:
        batch = next_batch(run, batches, tracker)
        tracker, output = update_policy(
            tracker,
            run.policy,
            batch,
            run.optimizer,
            run.lerobot_cfg.optimizer.grad_clip_norm,
            accelerator=run.accelerator,
            lr_scheduler=run.scheduler,
        )
        run.step += 1
        tracker.step()
        progress.update(1)
        main = run.accelerator.is_main_process
        if main and (run.step % cfg.log_freq == 0 or run.step == cfg.steps):
            logging.info(tracker)
            record = {**tracker.to_dict(), "processes": run.accelerator.num_processes}
            append_log(run.out / TRAIN_LOG_NAME, record)
            progress.set_postfix_str(f"loss={tracker.loss.avg:.3f}")
            if tracker_logger:
                tracker_logger.log_dict({**tracker.to_dict(), **output}, run.step)
            tracker.reset_averages()
        if run.step % cfg.save_freq == 0 or run.step == cfg.steps:
            checkpoint = get_step_checkpoint_dir(run.out, cfg.steps, run.step)
            if main:
                save(run)
                if tracker_logger and not cfg.tracker.disable_artifact:
                    tracker_logger.log_policy(checkpoint)
            run.accelerator.wait_for_everyone()
    return checkpoint


def learns_from_rewards(policy_cfg: PreTrainedConfig) -> bool:
    """Whether the policy learns from per-frame rewards derived from the classes (``iql``)."""
    return isinstance(policy_cfg, IQLConfig)


def log_weights(sampler: SiriusSampler, plan: MemoryPlan, root: Path, policy_cfg: PreTrainedConfig) -> None:
    """The memory view, the scheme, and one line per class: frames, P(c), P*(c), w(c)."""
    logging.info(
        "memory %s: %d episodes kept, %d evicted (strategy=%s)",
        root,
        len(plan.kept),
        len(plan.evicted),
        plan.strategy,
    )
    why = " (the classes reach it through its rewards)" if learns_from_rewards(policy_cfg) else ""
    logging.info("weighting %s, mode %s%s", sampler.weighting.scheme, sampler.weighting.mode, why)
    for name, row in sampler.weights.as_dict().items():
        logging.info(
            "class %-8s frames=%-7d P=%.3f P*=%.3f w=%.3f",
            name,
            row["frames"],
            row["share"],
            row["target"],
            row["weight"],
        )
    for line in sampler.weights.warnings():
        logging.warning(line)
