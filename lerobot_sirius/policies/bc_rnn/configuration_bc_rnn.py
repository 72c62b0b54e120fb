"""Configuration of the ``bc_rnn`` policy (docs/architecture.md, "Policies").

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

from lerobot_sirius.errors import SiriusDataError, check_choice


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
    # About 8x cheaper per step on a CPU (docs/architecture.md, "Policies"), same structure.
    "cpu": BCRNNSizes(rnn_num_layers=2, rnn_hidden_dim=400, image_keypoints=16, image_feature_dim=32),
}


@PreTrainedConfig.register_subclass("bc_rnn")
@dataclass
class BCRNNConfig(PreTrainedConfig):
    """BC-RNN: an LSTM over ``seq_length`` observations with a GMM over the action at every step.

    Inputs are ``observation.state``, optionally ``observation.environment_state``, and any number of
    cameras ``observation.images.*`` (each with its own ResNet-18 trunk, random init). Actions are
    normalised to [-1, 1] (MIN_MAX), the range of the tanh-bounded mixture means.

    Args:
        preset: model sizes, ``cpu`` (LSTM 2 x 400, 16 keypoints, image features 32) or ``paper``
            (LSTM 2 x 1000, 32 keypoints, image features 64). A size given explicitly overrides it.
        seq_length: training window length, and the run-time restart period of the LSTM state.
        rnn_num_layers: LSTM layers (cpu 2, paper 2; unset takes the preset's).
        rnn_hidden_dim: LSTM width (cpu 400, paper 1000; unset takes the preset's).
        image_keypoints: spatial-softmax keypoints per camera (cpu 16, paper 32).
        image_feature_dim: features per camera after the linear layer (cpu 32, paper 64).
        gmm_num_modes: mixture components of the action head.
        gmm_min_std: floor of every component's standard deviation.
        stochastic_sampling: at run time, sample the full mixture; false draws a mode by its weight
            and returns its mean with std ``gmm_min_std`` (the paper's low-noise evaluation).
        reset_hidden_every_seq: at run time, restart the LSTM state every ``seq_length`` steps, since
            training only sees windows of that length from a zero state (robomimic's rollouts do too).
        crop_ratio: random crop to this fraction of height and width in training, centre crop at run
            time.
        optimizer_lr: Adam learning rate (the paper: 1e-4, constant).
        optimizer_weight_decay: Adam weight decay.
        optimizer_grad_clip_norm: gradient clipping norm.
    """

    preset: str = "cpu"
    seq_length: int = 10
    rnn_num_layers: int | None = None
    rnn_hidden_dim: int | None = None
    image_keypoints: int | None = None
    image_feature_dim: int | None = None
    gmm_num_modes: int = 5
    gmm_min_std: float = 1e-4
    stochastic_sampling: bool = False
    reset_hidden_every_seq: bool = True
    crop_ratio: float = 0.9

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    optimizer_lr: float = 1e-4
    optimizer_weight_decay: float = 0.0
    optimizer_grad_clip_norm: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(self.preset, sorted(PRESETS), "--policy.preset")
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
