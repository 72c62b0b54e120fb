"""robomimic's BC-RNN as a peer of ours: its training config, its own trainer, and a policy adapter.

The peer benchmark (docs/benchmarks.md, "Against robomimic") trains robomimic's BC-RNN with robomimic's
own ``train`` entry point on a file written by ``lerobot-sirius export --to=robomimic``, and evaluates
it in our robosuite environment on the same seeded trials as our ``bc_rnn``. The config starts from
robomimic's BC defaults and applies what robomimic's low-dim BC-RNN template changes (an LSTM over
sequences of 10, a 5-mode GMM head, no MLP between them); only the budget, batch, learning rate,
seed and checkpoint period are ours to set. The adapter (:class:`RobomimicActor`) splits our
observation features into robomimic's keys with the export's layout and steps robomimic's
``RolloutPolicy``, which restarts the LSTM every ``horizon`` steps as robomimic's rollouts do.
Needs the ``robomimic`` extra (``pip install 'lerobot-sirius[robomimic]'``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_sirius.errors import SiriusDataError

# What robomimic's train script prints last when a run ends well (it exits 0 on failure too).
SUCCESS_LINE = "finished run successfully!"
# robomimic names checkpoints after the epoch they close.
CHECKPOINT_GLOB = "model_epoch_*.pth"
# Upper bound on steps per robomimic epoch (its log and tqdm bar come once per epoch).
MAX_EPOCH_STEPS = 500


def require_robomimic() -> None:
    """A one-line error naming the extra when robomimic is not installed."""
    try:
        import robomimic  # noqa: F401
    except ImportError as err:
        raise SiriusDataError("robomimic is not installed: pip install 'lerobot-sirius[robomimic]'") from err


@dataclass
class RobomimicBCRNNSettings:
    """The settings of one robomimic BC-RNN run; the defaults are robomimic's low-dim template's."""

    steps: int
    save_every_steps: int
    batch_size: int = 100
    lr: float = 1e-4
    seed: int = 1
    rnn_hidden_dim: int = 400
    rnn_num_layers: int = 2
    rnn_horizon: int = 10
    gmm_num_modes: int = 5
    obs_keys: list[str] = field(
        default_factory=lambda: ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]
    )

    def __post_init__(self) -> None:
        if self.steps < 1 or self.save_every_steps < 1 or self.steps % self.save_every_steps:
            raise SiriusDataError(
                f"robomimic steps={self.steps} must be a positive multiple of save_every_steps="
                f"{self.save_every_steps}"
            )

    @property
    def epoch_steps(self) -> int:
        """Steps per robomimic epoch: the largest divisor of the checkpoint period up to the bound."""
        return max(d for d in range(1, MAX_EPOCH_STEPS + 1) if self.save_every_steps % d == 0)


def training_config(dataset: Path, output_dir: Path, name: str, s: RobomimicBCRNNSettings) -> dict:
    """robomimic's BC config with its low-dim BC-RNN template applied and our budget, as a dict."""
    require_robomimic()
    from robomimic.config import config_factory

    config = config_factory("bc")
    with config.values_unlocked():
        config.experiment.name = name
        config.experiment.validate = False
        config.experiment.rollout.enabled = False
        config.experiment.render_video = False
        config.experiment.logging.log_tb = False
        config.experiment.epoch_every_n_steps = s.epoch_steps
        config.experiment.save.enabled = True
        config.experiment.save.every_n_epochs = s.save_every_steps // s.epoch_steps
        config.experiment.save.on_best_rollout_success_rate = False
        config.train.data = str(dataset)
        config.train.output_dir = str(output_dir)
        config.train.num_data_workers = 0
        config.train.hdf5_cache_mode = "all"
        config.train.seq_length = s.rnn_horizon
        config.train.batch_size = s.batch_size
        config.train.num_epochs = s.steps // s.epoch_steps
        config.train.seed = s.seed
        config.train.cuda = False
        config.algo.optim_params.policy.learning_rate.initial = s.lr
        config.algo.actor_layer_dims = []
        config.algo.gmm.enabled = True
        config.algo.gmm.num_modes = s.gmm_num_modes
        config.algo.rnn.enabled = True
        config.algo.rnn.horizon = s.rnn_horizon
        config.algo.rnn.hidden_dim = s.rnn_hidden_dim
        config.algo.rnn.num_layers = s.rnn_num_layers
        config.observation.modalities.obs.low_dim = list(s.obs_keys)
        config.observation.modalities.obs.rgb = []
    return json.loads(json.dumps(config))


def checkpoints(output_dir: Path, name: str) -> dict[int, Path]:
    """The run's checkpoints by epoch (robomimic writes ``<output_dir>/<name>/<time>/models``)."""
    found = sorted((output_dir / name).glob(f"*/models/{CHECKPOINT_GLOB}"))
    return {int(p.stem.rsplit("_", 1)[1]): p for p in found}


def train_robomimic(
    dataset: Path, output_dir: Path, name: str, settings: RobomimicBCRNNSettings, log: Path
) -> dict[int, Path]:
    """Train with robomimic's own ``robomimic.scripts.train``; returns checkpoint path by step.

    A run left unfinished is started again from scratch: robomimic's trainer cannot resume.
    """
    config = training_config(dataset, output_dir, name, settings)
    run = output_dir / name
    if run.exists():
        import shutil

        shutil.rmtree(run)
    output_dir.mkdir(parents=True, exist_ok=True)
    config_path = output_dir / f"{name}.robomimic_config.json"  # not <name>.json: a caller's marker may be
    config_path.write_text(json.dumps(config, indent=2))
    with log.open("w") as out:
        code = subprocess.call(
            [sys.executable, "-m", "robomimic.scripts.train", "--config", str(config_path)],
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    text = log.read_text()
    if code != 0 or SUCCESS_LINE not in text:
        tail = " | ".join(text.strip().splitlines()[-3:])
        raise SiriusDataError(f"robomimic training {name} failed (exit {code}; see {log}): {tail}")
    epochs = checkpoints(output_dir, name)
    return {epoch * settings.epoch_steps: path for epoch, path in epochs.items()}


class RobomimicActor:
    """A robomimic checkpoint acting in a ``RobosuiteEnv`` through the export's observation layout."""

    def __init__(self, path: Path, device: str = "cpu"):
        import torch

        from lerobot_sirius.data.robomimic_hdf5 import obs_layout
        from lerobot_sirius.envs.robosuite_env import dataset_features

        torch.set_num_threads(1)
        # robomimic prints a macro-file warning when imported and its observation modalities while
        # loading, on stdout; what eval prints there is ours (its table, its JSON).
        with contextlib.redirect_stdout(io.StringIO()):
            require_robomimic()
            import robomimic.utils.file_utils as file_utils

            self.policy, checkpoint = file_utils.policy_from_checkpoint(ckpt_path=str(path), device=device)
        env_meta = checkpoint.get("env_metadata", {})
        self.layout = obs_layout(dataset_features(env_meta.get("env_name", "NutAssemblySquare")))
        self.keys = list(checkpoint["shape_metadata"]["all_obs_keys"])

    def reset(self, seed: int) -> None:
        import torch

        torch.manual_seed(seed)
        self.policy.start_episode()

    def act(self, env: Any, observation: dict) -> np.ndarray:
        from lerobot_sirius.data.robomimic_hdf5 import split_observation
        from lerobot_sirius.envs.robosuite_env import lerobot_observation

        obs = split_observation(lerobot_observation(observation), self.layout)
        action = self.policy(ob={key: obs[key].astype(np.float32) for key in self.keys})
        return np.asarray(action, dtype=np.float32)


def window_budget_steps(windows: int, batch_size: int) -> int:
    """Gradient steps that draw ``windows`` training windows at ``batch_size`` (rounded up)."""
    return math.ceil(windows / batch_size)
