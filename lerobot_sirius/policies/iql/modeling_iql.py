"""Implicit Q-Learning (Kostrikov et al., 2022) as a LeRobot policy, on Sirius's labelled data.

One ``forward`` computes the three IQL losses on a batch of transitions and returns their sum, so
LeRobot's training loop (one optimizer, ``update_policy``) trains all networks; each loss only
reaches its own networks because the other terms are detached:

- V fits the ``expectile`` of the target Q: ``|expectile - 1(u < 0)| * u**2`` with
  ``u = min(Q1', Q2')(s, a) - V(s)``;
- Q1 and Q2 fit ``r + discount * V(s')``;
- the actor maximises ``w * log pi(a | s)`` with ``w = min(exp(beta * (Q' - V)), max_weight)``.

The target Qs (``Q'``) follow Q1 and Q2 by Polyak averaging in ``update``, which LeRobot's training
loop calls after every optimizer step. Observations are encoded as ``bc_rnn`` encodes them (low-dim
features as they are, a ResNet-18 + spatial-softmax trunk per camera), one shared encoder for all
networks. The actor is ``hidden_dims`` ReLU layers and a GMM head, Q1, Q2 and V the same layers and a
linear output. At run time the actor's mixture gives the action, as ``bc_rnn``'s does.
"""

from __future__ import annotations

import copy

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_sirius.data.keys import REWARD_KEY
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import (
    GMMHead,
    GMMParams,
    ImageEncoder,
    gmm_log_prob,
    gmm_sample,
)
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig


def hidden_layers(in_dim: int, hidden: list[int]) -> list[nn.Module]:
    """A linear layer and a ReLU per width of ``hidden``."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), nn.ReLU()]
        in_dim = width
    return layers


def mlp(in_dim: int, hidden: list[int], out_dim: int) -> nn.Sequential:
    """Hidden layers, then a linear output (the Q and V networks)."""
    return nn.Sequential(*hidden_layers(in_dim, hidden), nn.Linear(hidden[-1] if hidden else in_dim, out_dim))


class IQLPolicy(PreTrainedPolicy):
    """IQL with a GMM actor; see the module docstring."""

    config_class = IQLConfig
    name = "iql"

    def __init__(self, config: IQLConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.low_dim_keys = [
            key for key, ft in config.input_features.items()
            if key.startswith("observation.") and len(ft.shape) == 1
        ]  # fmt: skip
        self.image_keys = sorted(config.image_features)
        self.image_encoders = nn.ModuleDict({
            key.replace(".", "_"): ImageEncoder(
                tuple(config.image_features[key].shape), config.image_keypoints, config.image_feature_dim,
                config.crop_ratio,
            )
            for key in self.image_keys
        })  # fmt: skip
        state_dim = sum(config.input_features[k].shape[0] for k in self.low_dim_keys)
        state_dim += config.image_feature_dim * len(self.image_keys)
        action_dim = config.action_feature.shape[0]
        hidden = list(config.hidden_dims)
        # Every hidden layer ends in a ReLU, the last one too, as in robomimic's GMM actor: a linear
        # last layer would fold into the head's linear map and leave one hidden layer fewer.
        self.actor = nn.Sequential(*hidden_layers(state_dim, hidden))
        self.actor_head = GMMHead(hidden[-1], action_dim, config.gmm_num_modes, config.gmm_min_std)
        self.q = nn.ModuleList([mlp(state_dim + action_dim, hidden, 1) for _ in range(2)])
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.v = mlp(state_dim, hidden, 1)

    def get_optim_params(self) -> dict:
        return [p for p in self.parameters() if p.requires_grad]

    def reset(self) -> None:
        """Nothing carries over between steps."""

    def encode(self, batch: dict[str, Tensor], step: int | None = None) -> Tensor:
        """Features of the observation at window ``step`` (None: inputs without a time axis)."""
        pick = (lambda x: x) if step is None else (lambda x: x[:, step])
        parts = [pick(batch[key]) for key in self.low_dim_keys]
        parts += [self.image_encoders[key.replace(".", "_")](pick(batch[key])) for key in self.image_keys]
        return torch.cat(parts, dim=-1)

    def q_values(self, nets: nn.ModuleList, state: Tensor, action: Tensor) -> Tensor:
        """min over the two Q networks, (B,)."""
        both = torch.cat([state, action], dim=-1)
        return torch.min(nets[0](both), nets[1](both)).squeeze(-1)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        cfg = self.config
        state, next_state = self.encode(batch, 0), self.encode(batch, 1)
        action, reward = batch[ACTION][:, 0], batch[REWARD_KEY].to(state)
        with torch.no_grad():
            target_q = self.q_values(self.q_target, state, action)
            next_v = self.v(next_state).squeeze(-1)
        v = self.v(state).squeeze(-1)
        gap = target_q - v
        value_loss = (torch.abs(cfg.expectile - (gap < 0).to(gap)) * gap.square()).mean()
        target = reward + cfg.discount * next_v
        both = torch.cat([state, action], dim=-1)
        q_loss = sum(((net(both).squeeze(-1) - target) ** 2).mean() for net in self.q)
        weight = self.actor_weight(gap.detach())
        log_prob = gmm_log_prob(self.actor_head(self.actor(state)), action)
        actor_loss = -(weight * log_prob).mean()
        parts = {"value_loss": value_loss, "q_loss": q_loss, "actor_loss": actor_loss, "mean_v": v.mean()}
        info = {name: float(part.detach()) for name, part in parts.items()}
        return value_loss + q_loss + actor_loss, info

    def actor_weight(self, advantage: Tensor) -> Tensor:
        """What the actor loss multiplies a transition's log-likelihood by: ``exp(beta * (Q' - V))``,
        clipped at ``max_weight``."""
        return torch.exp(self.config.beta * advantage).clamp(max=self.config.max_weight)

    def update(self) -> None:
        """Polyak step of the target Q networks towards Q1 and Q2 (after every optimizer step)."""
        with torch.no_grad():
            for target, online in zip(self.q_target.parameters(), self.q.parameters(), strict=True):
                target.lerp_(online, self.config.target_tau)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """(B, 1, A): the actor's action for the current observation."""
        return self.select_action(batch).unsqueeze(1)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The action (B, A): a mode drawn by its weight, its mean plus ``gmm_min_std`` noise."""
        self.eval()
        params = self.actor_head(self.actor(self.encode(batch)))
        low_noise = torch.full_like(params.stds, self.config.gmm_min_std)
        return gmm_sample(GMMParams(params.logits, params.means, low_noise))
