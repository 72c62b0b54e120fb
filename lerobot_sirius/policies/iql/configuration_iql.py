"""Configuration of the ``iql`` policy: Implicit Q-Learning with the paper's intervention rewards.

Defaults are the Sirius paper's IQL baseline: discount 0.99, reward scale 1, no termination, V
expectile 0.75, an advantage-weighted actor with an exponential filter and beta 1, actor and critic
MLPs of 1024 x 1024 (``--policy.preset=paper``), Adam at 1e-4 decaying to a tenth of it. The ``cpu``
preset (default) shrinks the MLPs to 256 x 256 and the image features as ``bc_rnn``'s does. The
rewards come from the frames' classes and success flags (``--policy.reward.*``,
``lerobot_sirius.data.rewards``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import NormalizationMode
from lerobot.optim.optimizers import AdamConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from lerobot.utils.constants import ACTION

from lerobot_sirius.data.rewards import RewardConfig
from lerobot_sirius.errors import SiriusDataError, check_choice

# Hidden layer sizes of the actor, the two Q functions and V; image features per camera.
PRESETS: dict[str, dict] = {
    "paper": {"hidden_dims": [1024, 1024], "image_keypoints": 32, "image_feature_dim": 64},
    "cpu": {"hidden_dims": [256, 256], "image_keypoints": 16, "image_feature_dim": 32},
}


@PreTrainedConfig.register_subclass("iql")
@dataclass
class IQLConfig(PreTrainedConfig):
    """IQL on single transitions (s_t, a_t, r_t, s_t+1); the actor is a GMM head like ``bc_rnn``'s.

    Args:
        preset: ``cpu`` or ``paper`` sizes; explicit sizes override it.
        hidden_dims: hidden layers of every MLP (actor, Q1, Q2, V).
        discount: gamma of the Q target ``r + gamma * V(s')``. No termination: every transition
            bootstraps, the last of an episode from its own final state.
        expectile: the expectile of ``Q - V`` that V fits (0.5 would be the mean).
        beta: inverse temperature of the actor's weights ``exp(beta * (Q - V))`` ...
        max_weight: ... clipped at this value (the exponential filter).
        target_tau: Polyak rate of the target Q networks, updated after every step.
        gmm_num_modes / gmm_min_std: the actor's mixture.

    The reward values by success and class are the ``reward`` group (the paper's by default).
    """

    preset: str = "cpu"
    hidden_dims: list[int] | None = None
    image_keypoints: int | None = None
    image_feature_dim: int | None = None
    crop_ratio: float = 0.9
    discount: float = 0.99
    expectile: float = 0.75
    beta: float = 1.0
    max_weight: float = 100.0
    target_tau: float = 0.005
    gmm_num_modes: int = 5
    gmm_min_std: float = 1e-4
    reward: RewardConfig = field(default_factory=RewardConfig)

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    optimizer_lr: float = 1e-4
    # The rate decays (cosine) to this fraction of optimizer_lr over lr_decay_steps (or the whole run).
    lr_decay_factor: float = 0.1
    lr_decay_steps: int = 1_000_000
    optimizer_grad_clip_norm: float = 10.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check_choice(self.preset, sorted(PRESETS), "--policy.preset")
        for name, value in PRESETS[self.preset].items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        if not 0.0 < self.expectile < 1.0:
            raise SiriusDataError(f"--policy.expectile={self.expectile} must lie in (0, 1)")
        if not 0.0 <= self.discount < 1.0:
            raise SiriusDataError(f"--policy.discount={self.discount} must lie in [0, 1)")

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise SiriusDataError(f"iql needs an '{ACTION}' output feature")
        if not self.robot_state_feature and not self.env_state_feature and not self.image_features:
            raise SiriusDataError(
                "iql needs at least one of observation.state, observation.environment_state "
                "or observation.images.*"
            )

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig(lr=self.optimizer_lr, grad_clip_norm=self.optimizer_grad_clip_norm)

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            num_warmup_steps=0,
            num_decay_steps=self.lr_decay_steps,
            peak_lr=self.optimizer_lr,
            decay_lr=self.optimizer_lr * self.lr_decay_factor,
        )

    @property
    def observation_delta_indices(self) -> list[int]:
        return [0, 1]  # the state and the next state

    @property
    def action_delta_indices(self) -> list[int]:
        return [0]

    @property
    def reward_delta_indices(self) -> None:
        return None
