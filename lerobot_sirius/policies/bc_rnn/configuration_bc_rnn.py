"""Configuration of the ``bc_rnn`` policy (design.md section 5).

Sizes come from a preset chosen by ``--policy.preset``: ``paper`` keeps the Sirius paper's sizes,
``cpu`` shrinks the LSTM and the image features so that tests and quick runs fit a laptop CPU. Any size
given explicitly (e.g. ``--policy.rnn_hidden_dim=256``) overrides the preset.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.utils.constants import ACTION

from lerobot_sirius.labels import SiriusDataError


@dataclass(frozen=True)
class BCRNNSizes:
    """The model sizes a preset fixes."""

    rnn_num_layers: int
    rnn_hidden_dim: int
    image_keypoints: int
    image_feature_dim: int


PRESETS: dict[str, BCRNNSizes] = {
    # The paper: LSTM 2 x 1000, per camera ResNet-18 + spatial softmax (32 keypoints) + linear to 64.
    "paper": BCRNNSizes(rnn_num_layers=2, rnn_hidden_dim=1000, image_keypoints=32, image_feature_dim=64),
    # About 8x cheaper per step on a CPU (design.md section 5), same structure.
    "cpu": BCRNNSizes(rnn_num_layers=2, rnn_hidden_dim=400, image_keypoints=16, image_feature_dim=32),
}


@PreTrainedConfig.register_subclass("bc_rnn")
@dataclass
class BCRNNConfig(PreTrainedConfig):
    """BC-RNN: an LSTM over ``seq_length`` observations with a GMM over the action at every step.

    Inputs are ``observation.state``, optionally ``observation.environment_state``, and any number of
    cameras ``observation.images.*`` (each with its own ResNet-18 trunk, random init). Actions are
    normalised to [-1, 1] (MIN_MAX), the range of the tanh-bounded mixture means.
    """

    preset: str = "cpu"
    seq_length: int = 10

    # Sizes; None takes the preset's value.
    rnn_num_layers: int | None = None
    rnn_hidden_dim: int | None = None
    image_keypoints: int | None = None
    image_feature_dim: int | None = None

    # GMM head.
    gmm_num_modes: int = 5
    gmm_min_std: float = 1e-4
    # Run time: False draws a mode by its weight and returns its mean with std gmm_min_std (the paper's
    # low-noise evaluation); True samples the full mixture.
    stochastic_sampling: bool = False
    # Run time: re-initialise the LSTM state every seq_length steps, since training only ever sees
    # sequences of that length starting from a zero state (robomimic's BC-RNN rollouts do the same).
    reset_hidden_every_seq: bool = True

    # Images: random crop to this fraction of height and width in training, centre crop at run time.
    crop_ratio: float = 0.9

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    # Training presets (the paper: Adam, lr 1e-4, batch 16, constant learning rate).
    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.preset not in PRESETS:
            raise SiriusDataError(f"--policy.preset={self.preset!r} is not one of {sorted(PRESETS)}")
        sizes = PRESETS[self.preset]
        for f in fields(BCRNNSizes):
            if getattr(self, f.name) is None:
                setattr(self, f.name, getattr(sizes, f.name))
        if self.seq_length < 1:
            raise SiriusDataError(f"--policy.seq_length={self.seq_length} must be at least 1")
        if not 0.0 < self.crop_ratio <= 1.0:
            raise SiriusDataError(f"--policy.crop_ratio={self.crop_ratio} must lie in (0, 1]")
        if self.gmm_num_modes < 1 or self.gmm_min_std <= 0:
            raise SiriusDataError("--policy.gmm_num_modes must be >= 1 and --policy.gmm_min_std > 0")

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise SiriusDataError(f"bc_rnn needs an '{ACTION}' output feature")
        if not self.robot_state_feature and not self.env_state_feature and not self.image_features:
            raise SiriusDataError(
                "bc_rnn needs at least one of observation.state, observation.environment_state "
                "or observation.images.*"
            )
        for key, ft in self.image_features.items():
            if ft.type is FeatureType.VISUAL and len(ft.shape) != 3:
                raise SiriusDataError(f"image feature '{key}' must have shape (C, H, W), got {ft.shape}")

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> None:
        return None

    @property
    def observation_delta_indices(self) -> list[int]:
        return list(range(self.seq_length))

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.seq_length))

    @property
    def reward_delta_indices(self) -> None:
        return None
