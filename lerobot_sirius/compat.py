"""The one module where LeRobot 0.4.4 (Python 3.11) and LeRobot 0.7.x (Python 3.12+) differ.

Every LeRobot name the package uses that moved, vanished or changed between the two releases is
reached through here (docs/architecture.md, "Two LeRobot versions"); everything else imports LeRobot
directly, and ``tests/test_compat.py`` parses the package to keep it so. Moved names are in
``MOVED`` and resolve on first use (``from lerobot_sirius.compat import cycle``), so importing this
module imports none of them; changed behaviour has a function each.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from lerobot.utils.constants import OBS_IMAGES
from packaging.version import Version

LEROBOT_VERSION = Version(importlib.metadata.version("lerobot"))
# LeRobot 0.5 reorganised the modules (and needs Python 3.12); 0.7 is the release supported above it.
NEW_LEROBOT = LEROBOT_VERSION.release >= (0, 5)

if NEW_LEROBOT:
    from lerobot.configs.default import TrackioConfig

    @dataclass
    class TrackerConfig(TrackioConfig):
        """``--tracker.*``: LeRobot's trackio settings, off unless ``--tracker.enable=true`` (0.7 turns
        trackio on by default; a run of ours starts no tracker its user did not ask for)."""

        enable: bool = False

else:
    from lerobot.configs.default import WandBConfig

    TrackerConfig = WandBConfig

# Names that moved: name -> (its module in 0.4.4, its module in 0.7).
MOVED: dict[str, tuple[str, str]] = {
    "get_step_checkpoint_dir": ("lerobot.utils.train_utils", "lerobot.common.train_utils"),
    "save_checkpoint": ("lerobot.utils.train_utils", "lerobot.common.train_utils"),
    "update_last_checkpoint": ("lerobot.utils.train_utils", "lerobot.common.train_utils"),
    "predict_action": ("lerobot.utils.control_utils", "lerobot.common.control_utils"),
    "prepare_observation_for_inference": ("lerobot.utils.control_utils", "lerobot.policies.utils"),
    "hw_to_dataset_features": ("lerobot.datasets.utils", "lerobot.utils.feature_utils"),
    "build_dataset_frame": ("lerobot.datasets.utils", "lerobot.utils.feature_utils"),
    "combine_feature_dicts": ("lerobot.datasets.utils", "lerobot.utils.feature_utils"),
    "dataset_to_policy_features": ("lerobot.datasets.utils", "lerobot.utils.feature_utils"),
    "cycle": ("lerobot.datasets.utils", "lerobot.utils.utils"),
    "DEFAULT_FEATURES": ("lerobot.datasets.utils", "lerobot.utils.constants"),
}
# Names one release has and the other does not (module, name); used here only, behind a function.
REMOVED: tuple[tuple[str, str], ...] = (
    ("lerobot.utils.control_utils", "init_keyboard_listener"),
    ("lerobot.utils.keyboard_input", "init_keyboard_listener"),
    ("lerobot.utils.train_utils", "load_training_state"),
    ("lerobot.configs.default", "WandBConfig"),
    ("lerobot.rl.wandb_utils", "WandBLogger"),
    ("lerobot.configs.default", "TrackioConfig"),
    ("lerobot.common.trackio_utils", "TrackioLogger"),
    ("lerobot.datasets.utils", "write_info"),
    ("lerobot.datasets.dataset_writer", "DatasetWriter"),
    ("lerobot.common.train_utils", "load_training_metadata"),
)

# Modules (and packages) only one of the two releases has.
ONE_VERSION_MODULES: tuple[str, ...] = (
    "lerobot.utils.train_utils",
    "lerobot.utils.control_utils",
    "lerobot.rl.wandb_utils",
    "lerobot.common",
    "lerobot.utils.feature_utils",
    "lerobot.utils.keyboard_input",
    "lerobot.datasets.dataset_writer",
    "lerobot.datasets.dataset_metadata",
    "lerobot.datasets.feature_utils",
    "lerobot.datasets.io_utils",
)


def __getattr__(name: str) -> Any:
    """Resolve a moved name from the installed LeRobot's module, once."""
    if name not in MOVED:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(MOVED[name][NEW_LEROBOT]), name)
    globals()[name] = value
    return value


# ---- training -------------------------------------------------------------------------------------


def pipeline_kwargs(tracker: Any) -> dict[str, Any]:
    """``TrainPipelineConfig`` fields that were renamed: the tracker, and no evaluation during training."""
    if NEW_LEROBOT:
        return {"trackio": tracker, "env_eval_freq": 0}
    return {"wandb": tracker, "eval_freq": 0}


# ``lerobot-train`` flags for a run with no evaluation in a simulator and no tracker (0.7 renamed the
# first and turns trackio on by default).
LEROBOT_TRAIN_QUIET_FLAGS = (
    ("--env_eval_freq=0", "--trackio.enable=false") if NEW_LEROBOT else ("--eval_freq=0",)
)


def make_tracker_logger(lerobot_cfg: Any) -> Any | None:
    """The tracker's logger for a run whose ``--tracker.enable`` is set (``log_dict``, ``log_policy``)."""
    if NEW_LEROBOT:
        from lerobot.common.trackio_utils import TrackioLogger

        return TrackioLogger(lerobot_cfg)
    from lerobot.rl.wandb_utils import WandBLogger

    return WandBLogger(lerobot_cfg)


def metrics_tracker(
    batch_size: int, num_frames: int, num_episodes: int, metrics: dict, step: int, accelerator
):
    """LeRobot's ``MetricsTracker``; 0.7 takes the number of data-parallel processes instead of the
    accelerator."""
    from lerobot.utils.logging_utils import MetricsTracker

    if NEW_LEROBOT:
        return MetricsTracker(
            batch_size, num_frames, num_episodes, metrics, initial_step=step,
            dp_world_size=accelerator.num_processes,
        )  # fmt: skip
    return MetricsTracker(
        batch_size, num_frames, num_episodes, metrics, initial_step=step, accelerator=accelerator
    )


def load_training_state(checkpoint_dir: Path, optimizer, scheduler) -> tuple[int, Any, Any]:
    """Step, optimizer and scheduler state and RNG state of a checkpoint, for ``--resume``."""
    if not NEW_LEROBOT:
        from lerobot.utils.train_utils import load_training_state as load

        return load(checkpoint_dir, optimizer, scheduler)
    from lerobot.common.train_utils import load_training_metadata
    from lerobot.optim.optimizers import load_optimizer_state
    from lerobot.optim.schedulers import load_scheduler_state
    from lerobot.utils.constants import TRAINING_STATE_DIR
    from lerobot.utils.random_utils import load_rng_state

    state_dir = Path(checkpoint_dir) / TRAINING_STATE_DIR
    if not state_dir.is_dir():
        raise NotADirectoryError(state_dir)
    load_rng_state(state_dir)
    step = load_training_metadata(state_dir)["step"]
    optimizer = load_optimizer_state(optimizer, state_dir)
    if scheduler is not None:
        scheduler = load_scheduler_state(scheduler, state_dir)
    return step, optimizer, scheduler


def float_images(batch: dict) -> dict:
    """Camera frames in [0, 1] floats, as 0.4.4's ``make_dataset`` gives them (0.7's gives uint8)."""
    for key, value in batch.items():
        if key.startswith(OBS_IMAGES) and isinstance(value, torch.Tensor) and value.dtype == torch.uint8:
            batch[key] = value.to(torch.float32) / 255.0
    return batch


# ---- policies -------------------------------------------------------------------------------------


# Keys a 0.7 ``PreTrainedConfig`` saves that 0.4.4's config classes (draccus 0.10) reject.
NEW_POLICY_CONFIG_KEYS = ("dtype", "pretrained_revision")
# Fields that only 0.7's base config classes have (``PreTrainedConfig``, ``EnvConfig``), with their
# defaults: a config that holds these computes what it would compute under 0.4.4.
NEW_CONFIG_FIELD_DEFAULTS: dict[str, object] = {
    "dtype": None, "pretrained_revision": None, "trust_remote_code": False, "server": None,
}  # fmt: skip


def policy_config(path: str | Path, **kwargs: Any):
    """``PreTrainedConfig.from_pretrained`` of a saved policy folder; under 0.4.4 a ``config.json``
    that 0.7 saved is read without the keys 0.7 added."""
    from lerobot.configs.policies import PreTrainedConfig

    config_file = Path(path) / "config.json"
    saved = json.loads(config_file.read_text()) if config_file.is_file() else {}
    if NEW_LEROBOT or not any(key in saved for key in NEW_POLICY_CONFIG_KEYS):
        return PreTrainedConfig.from_pretrained(path, **kwargs)
    with tempfile.TemporaryDirectory() as stripped:
        kept = {key: value for key, value in saved.items() if key not in NEW_POLICY_CONFIG_KEYS}
        (Path(stripped) / "config.json").write_text(json.dumps(kept))
        return PreTrainedConfig.from_pretrained(stripped, **kwargs)


def keyboard_listener(reserved_keys: set[str]) -> tuple[Any, dict[str, bool]]:
    """LeRobot's session-key listener (arrows and esc; 0.7 also n, r, q, and reads the terminal when
    there is no display) and its event flags; 0.7 is told to ignore the operator's own keys."""
    if NEW_LEROBOT:
        from lerobot.utils.keyboard_input import init_keyboard_listener

        return init_keyboard_listener(reserved_keys=sorted(reserved_keys))
    from lerobot.utils.control_utils import init_keyboard_listener

    return init_keyboard_listener()


# ---- datasets -------------------------------------------------------------------------------------


def lerobot_env(env_config, n_envs: int = 1):
    """The one vector env LeRobot's ``make_env`` builds for a single-task config (0.4.4 keys it by env
    type, 0.7 by task)."""
    from lerobot.envs.factory import make_env

    (envs,) = make_env(env_config, n_envs=n_envs).values()
    return envs[0]


def env_batch(observation: dict) -> dict:
    """A vector env's observation as LeRobot's policy batch (0.7's envs already name the features)."""
    if NEW_LEROBOT:
        return {key: torch.as_tensor(value) for key, value in observation.items()}
    from lerobot.envs.utils import preprocess_observation

    return preprocess_observation(observation)


def episode_buffer(dataset) -> dict | None:
    """The frames of the episode being recorded (0.7 keeps them on the dataset's writer)."""
    return dataset.writer.episode_buffer if NEW_LEROBOT else dataset.episode_buffer


def open_for_append(repo_id: str, root: Path, image_writer_threads: int):
    """An existing dataset opened to record more episodes into (0.7: ``LeRobotDataset.resume``)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if NEW_LEROBOT:
        return LeRobotDataset.resume(repo_id, root=root, image_writer_threads=image_writer_threads)
    dataset = LeRobotDataset(repo_id, root=root)
    if image_writer_threads:
        dataset.start_image_writer(num_threads=image_writer_threads)
    return dataset


def reopen(dataset, last_episode: dict, image_writer_threads: int) -> None:
    """Open a dataset that was just finalized (every file complete on disk) for the next episode.

    The next episode goes into new data, metadata and video files, the way LeRobot resumes a
    dataset; only ``last_episode`` (the metadata row of the last saved episode) is what LeRobot's
    resume reads, so it is set instead of reloading every episode. 0.7's ``finalize()`` is terminal,
    so a fresh writer (and image writer) replaces the finalized one.
    """
    dataset.meta.latest_episode = None
    dataset.meta.episodes = [last_episode]
    if not NEW_LEROBOT:
        dataset.latest_episode = None
        return
    from lerobot.datasets.dataset_writer import DatasetWriter

    old = dataset.writer
    dataset.meta._finalized = False
    dataset.writer = DatasetWriter(
        meta=dataset.meta,
        root=dataset.root,
        rgb_encoder=old._rgb_encoder,
        depth_encoder=old._depth_encoder,
        encoder_threads=old._encoder_threads,
        batch_encoding_size=old._batch_encoding_size,
        initial_frames=dataset.meta.total_frames,
    )
    if image_writer_threads:
        dataset.writer.start_image_writer(num_threads=image_writer_threads)
    dataset._is_finalized = False


def close_dataset(dataset) -> None:
    """Finalize a dataset being recorded and stop its image writer."""
    dataset.finalize()
    if not NEW_LEROBOT:
        dataset.stop_image_writer()


def lerobot_info(info: dict):
    """An ``info.json`` dict as LeRobot's functions take it (0.7: a ``DatasetInfo``)."""
    if not NEW_LEROBOT:
        return info
    from lerobot.datasets.utils import DatasetInfo

    return DatasetInfo.from_dict(info)


def info_dict(meta) -> dict:
    """``meta.info`` as a dict (0.7 holds a ``DatasetInfo``)."""
    info = meta.info
    return info.to_dict() if hasattr(info, "to_dict") else info


# ---- hub ------------------------------------------------------------------------------------------


def hub_connection_errors() -> tuple[type[Exception], ...]:
    """What huggingface-hub raises when the hub cannot be reached: requests' errors before 1.0
    (LeRobot 0.4.4), httpx's from 1.0 on (LeRobot 0.7)."""
    try:
        from huggingface_hub.utils import httpx
    except ImportError:
        import requests

        return (requests.ConnectionError,)
    return (httpx.TransportError,)


# The command that stores a hub token (huggingface-hub 1.x renamed its CLI).
HUB_LOGIN_COMMAND = "hf auth login" if NEW_LEROBOT else "huggingface-cli login"
