"""BC-RNN with a Gaussian-mixture head: an LSTM over observation sequences, a GMM over each action.

Training (``forward``) scores whole windows of ``seq_length`` steps from a zero LSTM state; run time
(``select_action``) feeds one step at a time and carries the LSTM state between calls. Image encoders
(ResNet-18 trunk with random init, LeRobot's spatial softmax, a linear layer) exist only when the
config has camera features, so low-dim policies never build or run image code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
import torchvision
from lerobot.policies.diffusion.modeling_diffusion import SpatialSoftmax
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_sirius.data.keys import LOSS_WEIGHT_KEY
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig

ACTION_PAD_KEY = f"{ACTION}_is_pad"
LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class GMMParams:
    """Mixture parameters for every (batch, step): logits (..., K), means and stds (..., K, A)."""

    logits: Tensor
    means: Tensor
    stds: Tensor


def gmm_log_prob(params: GMMParams, x: Tensor) -> Tensor:
    """log p(x) under a mixture of diagonal Gaussians; x is (..., A), the result (...)."""
    z = (x.unsqueeze(-2) - params.means) / params.stds
    component = -0.5 * (z.square() + LOG_2PI) - params.stds.log()
    return torch.logsumexp(F.log_softmax(params.logits, dim=-1) + component.sum(-1), dim=-1)


def gmm_sample(params: GMMParams, generator: torch.Generator | None = None) -> Tensor:
    """One draw per (batch, step): a mode by its weight, then a Gaussian draw around its mean."""
    probs = F.softmax(params.logits, dim=-1)
    flat = probs.reshape(-1, probs.shape[-1])
    mode = torch.multinomial(flat, 1, generator=generator).reshape(*probs.shape[:-1], 1, 1)
    mode = mode.expand(*probs.shape[:-1], 1, params.means.shape[-1])
    mean = params.means.gather(-2, mode).squeeze(-2)
    std = params.stds.gather(-2, mode).squeeze(-2)
    noise = torch.randn(mean.shape, generator=generator, device=mean.device, dtype=mean.dtype)
    return mean + std * noise


class GMMHead(nn.Module):
    """Linear map to K mixture logits, tanh-bounded means and softplus std (plus a floor)."""

    def __init__(self, in_dim: int, action_dim: int, num_modes: int, min_std: float):
        super().__init__()
        self.action_dim, self.num_modes, self.min_std = action_dim, num_modes, min_std
        self.linear = nn.Linear(in_dim, num_modes * (2 * action_dim + 1))

    def forward(self, h: Tensor) -> GMMParams:
        k, a = self.num_modes, self.action_dim
        out = self.linear(h)
        means, stds, logits = out.split([k * a, k * a, k], dim=-1)
        means = torch.tanh(means.unflatten(-1, (k, a)))
        stds = F.softplus(stds.unflatten(-1, (k, a))) + self.min_std
        return GMMParams(logits=logits, means=means, stds=stds)


def crop_images(images: Tensor, ratio: float, random: bool) -> Tensor:
    """Crop (N, C, H, W) images to ``ratio`` of their size: a random crop per image, or the centre."""
    n, _, h, w = images.shape
    ch, cw = max(1, round(h * ratio)), max(1, round(w * ratio))
    if (ch, cw) == (h, w):
        return images
    if not random:
        top, left = (h - ch) // 2, (w - cw) // 2
        return images[:, :, top : top + ch, left : left + cw]
    top = torch.randint(0, h - ch + 1, (n, 1), device=images.device)
    left = torch.randint(0, w - cw + 1, (n, 1), device=images.device)
    rows = (top + torch.arange(ch, device=images.device)).view(n, 1, ch, 1)
    cols = (left + torch.arange(cw, device=images.device)).view(n, 1, 1, cw)
    batch = torch.arange(n, device=images.device).view(n, 1, 1, 1)
    channels = torch.arange(images.shape[1], device=images.device).view(1, -1, 1, 1)
    return images[batch, channels, rows, cols]


class ImageEncoder(nn.Module):
    """One camera: crop, ResNet-18 convolutional trunk (random init), spatial softmax keypoints, linear."""

    def __init__(
        self, image_shape: tuple[int, int, int], keypoints: int, feature_dim: int, crop_ratio: float
    ):
        super().__init__()
        self.crop_ratio = crop_ratio
        resnet = torchvision.models.resnet18(weights=None)
        self.trunk = nn.Sequential(*list(resnet.children())[:-2])
        c, h, w = image_shape
        crop_h, crop_w = max(1, round(h * crop_ratio)), max(1, round(w * crop_ratio))
        with torch.no_grad():
            trunk_shape = self.trunk.eval()(torch.zeros(1, c, crop_h, crop_w)).shape[1:]
        self.trunk.train()
        self.keypoints = SpatialSoftmax(tuple(trunk_shape), num_kp=keypoints)
        self.linear = nn.Linear(keypoints * 2, feature_dim)

    def forward(self, images: Tensor) -> Tensor:
        images = crop_images(images, self.crop_ratio, random=self.training)
        return self.linear(self.keypoints(self.trunk(images)).flatten(1))


class BCRNNPolicy(PreTrainedPolicy):
    """LeRobot policy ``bc_rnn``; see the module docstring."""

    config_class = BCRNNConfig
    name = "bc_rnn"

    def __init__(self, config: BCRNNConfig, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.low_dim_keys = [
            key
            for key, ft in config.input_features.items()
            if key.startswith("observation.") and len(ft.shape) == 1
        ]
        self.image_keys = sorted(config.image_features)
        self.image_encoders = nn.ModuleDict(
            {
                key.replace(".", "_"): ImageEncoder(
                    tuple(config.image_features[key].shape),
                    config.image_keypoints,
                    config.image_feature_dim,
                    config.crop_ratio,
                )
                for key in self.image_keys
            }
        )
        in_dim = sum(config.input_features[k].shape[0] for k in self.low_dim_keys)
        in_dim += config.image_feature_dim * len(self.image_keys)
        self.rnn = nn.LSTM(in_dim, config.rnn_hidden_dim, num_layers=config.rnn_num_layers, batch_first=True)
        self.head = GMMHead(
            config.rnn_hidden_dim, config.action_feature.shape[0], config.gmm_num_modes, config.gmm_min_std
        )
        self.reset()

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """Clear the LSTM state (call at every episode start)."""
        self._hidden: tuple[Tensor, Tensor] | None = None
        self._steps = 0

    def encode(self, batch: dict[str, Tensor]) -> Tensor:
        """Per-step features (B, T, F): low-dim inputs and image features, concatenated."""
        parts = [batch[key] for key in self.low_dim_keys]
        for key in self.image_keys:
            images = batch[key]
            feats = self.image_encoders[key.replace(".", "_")](images.flatten(0, 1))
            parts.append(feats.unflatten(0, images.shape[:2]))
        return torch.cat(parts, dim=-1)

    def mixture(self, batch: dict[str, Tensor], hidden: tuple[Tensor, Tensor] | None = None):
        """GMM parameters for every step of the (B, T, ...) inputs and the final LSTM state."""
        out, hidden = self.rnn(self.encode(batch), hidden)
        return self.head(out), hidden

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Negative log-likelihood of the recorded actions.

        Padded steps (``action_is_pad``) never count; optional ``loss_weight`` (B, T) multiplies each
        step. ``reduction="none"`` returns the (B, T) per-step losses; ``"mean"`` sums them and divides
        by the number of unpadded steps, so that loss weights with mean 1 keep the loss scale.
        """
        params, _ = self.mixture(batch)
        nll = -gmm_log_prob(params, batch[ACTION])
        valid = torch.ones_like(nll)
        if ACTION_PAD_KEY in batch:
            valid = (~batch[ACTION_PAD_KEY]).to(nll.dtype)
        weight = valid * batch[LOSS_WEIGHT_KEY].to(nll) if LOSS_WEIGHT_KEY in batch else valid
        losses = torch.where(weight > 0, nll * weight, torch.zeros_like(nll))
        count = valid.sum().clamp_min(1.0)
        info = {"nll": float((nll * valid).sum().detach() / count)}
        if reduction == "none":
            return losses, info
        if reduction != "mean":
            raise ValueError(f"reduction must be 'mean' or 'none', got {reduction!r}")
        return losses.sum() / count, info

    def _step_params(self, batch: dict[str, Tensor], hidden: tuple[Tensor, Tensor] | None):
        """Mixture parameters for one step of (B, ...) inputs from ``hidden``, and the next LSTM state."""
        step = {key: batch[key].unsqueeze(1) for key in (*self.low_dim_keys, *self.image_keys)}
        params, hidden = self.mixture(step, hidden)
        if not self.config.stochastic_sampling:
            params = GMMParams(
                params.logits, params.means, torch.full_like(params.stds, self.config.gmm_min_std)
            )
        return params, hidden

    def _hidden_for_next_step(self) -> tuple[Tensor, Tensor] | None:
        """The carried LSTM state, or None where robomimic's rollouts restart it (every ``seq_length``)."""
        every = self.config.seq_length if self.config.reset_hidden_every_seq else 0
        return None if every and self._steps % every == 0 else self._hidden

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The action for the current step, (B, 1, A), from the carried LSTM state; the state is unchanged.

        Only ``select_action`` advances the state, so callers that peek at a chunk (LeRobot's async
        inference, for one) do not move the policy's memory of the episode.
        """
        params, _ = self._step_params(batch, self._hidden_for_next_step())
        return gmm_sample(params)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The action (B, A) for the current observation; advances the carried LSTM state by one step."""
        self.eval()
        params, self._hidden = self._step_params(batch, self._hidden_for_next_step())
        self._steps += 1
        return gmm_sample(params)[:, 0]
