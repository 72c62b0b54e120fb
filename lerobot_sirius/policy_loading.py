"""The one way a saved policy is loaded and stepped: recording, evaluation and rounds all use it.

Loading and inference are LeRobot's: ``PreTrainedConfig.from_pretrained``, the policy class's
``from_pretrained``, the processors saved next to the weights, and ``predict_action``. Importing
``lerobot_sirius`` has registered our policy types, so LeRobot finds ``bc_rnn`` by its name.
``check_features`` compares what the policy expects with what a robot records, before anything moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.configs.types import FeatureType
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.utils.constants import ACTION

from lerobot_sirius.compat import policy_config, predict_action
from lerobot_sirius.console import third_party_output
from lerobot_sirius.errors import SiriusDataError

CONFIG_FILE = "config.json"
# Policies whose state is a recurrent memory of the whole episode (they are stepped every frame, the
# operator's included); every other policy's state is a queue of planned actions (see
# ``on_takeover``).
RECURRENT_TYPES = ("bc_rnn",)


def _dataset_shape(feature: dict, visual: bool) -> tuple[int, ...]:
    """A dataset feature's shape as a policy sees it (images channel-first)."""
    shape = tuple(feature["shape"])
    return (shape[2], shape[0], shape[1]) if visual and len(shape) == 3 else shape


def check_policy_path(path: str | Path, flag: str = "--policy.path") -> Path:
    """``path`` if it holds a saved policy, else a one-line error naming the flag."""
    path = Path(path)
    if not (path / CONFIG_FILE).is_file():
        raise SiriusDataError(f"{flag}={path}: no {CONFIG_FILE} there (not a save_pretrained folder)")
    return path


class LoadedPolicy:
    """A pretrained policy with its pre/post-processors; proposes one action per control step."""

    def __init__(self, path: str | Path, device: str = "cpu"):
        path = check_policy_path(path)
        config = policy_config(path)
        config.pretrained_path = path
        config.device = device
        self.config = config
        with third_party_output("lerobot.policies"):  # LeRobot prints a note while loading weights
            self.policy = get_policy_class(config.type).from_pretrained(path, config=config)
        self.policy.eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
        )
        self.device = torch.device(device)

    @property
    def path(self) -> Path:
        return Path(self.config.pretrained_path)

    def check_features(self, features: dict[str, dict]) -> None:
        """One-line error naming every policy input/output the recorded features do not provide."""
        problems = []
        wanted = {**self.config.input_features, **self.config.output_features}
        for name, ft in wanted.items():
            if name not in features:
                problems.append(f"policy needs '{name}', which the robot does not provide")
                continue
            have = _dataset_shape(features[name], ft.type is FeatureType.VISUAL)
            if have != tuple(ft.shape):
                problems.append(f"'{name}' is {tuple(ft.shape)} for the policy but {have} for the robot")
        if ACTION not in self.config.output_features:
            problems.append(f"policy has no '{ACTION}' output")
        if problems:
            raise SiriusDataError(f"--policy.path={self.config.pretrained_path}: " + "; ".join(problems))

    def reset(self, seed: int | None = None) -> None:
        """Start an episode: clear the policy's state (and seed its sampling, for reproducible trials)."""
        if seed is not None:
            torch.manual_seed(seed)
        self.policy.reset()
        self.preprocessor.reset()
        self.postprocessor.reset()

    @property
    def recurrent(self) -> bool:
        """Whether the policy carries a recurrent state over the episode (stepped exactly once a frame)."""
        return self.config.type in RECURRENT_TYPES

    def on_takeover(self) -> None:
        """The operator took over: an action-chunking policy (ACT, Diffusion, ...) forgets its queued
        actions and its observation history, both of a state that no longer holds; it is not stepped
        until the hand-back, where it starts afresh from the current observation (a full reset under
        either LeRobot version: 0.7's ``drop_queued_actions`` would keep Diffusion's stale history). A
        recurrent policy keeps its state, which follows the episode."""
        if not self.recurrent:
            self.policy.reset()

    def propose(
        self, observation: dict[str, np.ndarray], task: str, robot_type: str | None = None
    ) -> np.ndarray:
        """The policy's action for one observation (dataset feature names, unbatched numpy arrays)."""
        wanted = {k: v for k, v in observation.items() if k in self.config.input_features}
        action = predict_action(
            wanted, self.policy, self.device, self.preprocessor, self.postprocessor,
            use_amp=False, task=task, robot_type=robot_type,
        )  # fmt: skip
        return action.squeeze(0).cpu().numpy().astype(np.float32)
