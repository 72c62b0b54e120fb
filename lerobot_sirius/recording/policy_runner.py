"""The deployed policy: loaded from a ``save_pretrained`` folder and stepped once per control step.

Loading and inference are LeRobot's (``PreTrainedConfig.from_pretrained``, the policy class's
``from_pretrained``, the saved pre/post-processors, ``predict_action``); importing
``lerobot_sirius.policies`` first registers ``bc_rnn``. ``check_features`` compares what the policy
expects with what the robot records, before anything moves.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.utils.constants import ACTION
from lerobot.utils.control_utils import predict_action

import lerobot_sirius.policies  # noqa: F401  (registers --policy.type=bc_rnn)
from lerobot_sirius.labels import SiriusDataError


def _dataset_shape(feature: dict, visual: bool) -> tuple[int, ...]:
    """A dataset feature's shape as a policy sees it (images channel-first)."""
    shape = tuple(feature["shape"])
    return (shape[2], shape[0], shape[1]) if visual and len(shape) == 3 else shape


class PolicyRunner:
    """Proposes one action per step; its recurrent state runs through the whole episode."""

    def __init__(self, path: Path, device: str = "cpu"):
        path = Path(path)
        if not (path / "config.json").is_file():
            raise SiriusDataError(f"--policy.path={path}: no config.json (a save_pretrained folder?)")
        config = PreTrainedConfig.from_pretrained(path)
        config.pretrained_path = path
        config.device = device
        self.config = config
        self.policy = get_policy_class(config.type).from_pretrained(path, config=config)
        self.policy.eval()
        self.preprocessor, self.postprocessor = make_pre_post_processors(
            config, pretrained_path=str(path), preprocessor_overrides={"device_processor": {"device": device}}
        )
        self.device = torch.device(device)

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

    def reset(self) -> None:
        self.policy.reset()
        self.preprocessor.reset()
        self.postprocessor.reset()

    def propose(self, observation: dict[str, np.ndarray], task: str, robot_type: str) -> np.ndarray:
        wanted = {k: v for k, v in observation.items() if k in self.config.input_features}
        action = predict_action(
            wanted, self.policy, self.device, self.preprocessor, self.postprocessor,
            use_amp=False, task=task, robot_type=robot_type,
        )  # fmt: skip
        return action.squeeze(0).cpu().numpy().astype(np.float32)
