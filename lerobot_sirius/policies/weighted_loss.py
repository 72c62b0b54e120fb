"""Per-timestep Sirius loss weights for LeRobot policies whose ``forward`` returns a scalar loss.

The Sirius sampler hands every batch ``batch["loss_weight"]``, one weight per frame of the policy's
action window (docs/architecture.md, "Sampling"): ``w(c_t)`` in loss mode, ``w(c_t) * mean(W) / W(s)``
in sampler mode, 0 on padding. Only with those weights applied do the two modes put the same weight
mass on every frame. ``bc_rnn`` reads them itself. LeRobot 0.4.4's ACT and Diffusion reduce their
losses over the batch inside ``forward``, so the weights would be ignored; for them this module
replaces the policy object's ``forward`` with one that computes the same loss per timestep and
weights it. The model, its parameters and its saved form are untouched (a thin wrapper, bound to the
instance, not a subclass: ``save_pretrained`` and ``from_pretrained`` still see LeRobot's class).

Both weighted losses are ``sum_t w_t * l_t / (number of unpadded timesteps)``, the normalisation of
``bc_rnn``, where ``l_t`` is the policy's own per-timestep loss averaged over the action dimensions:
ACT's L1 error of the predicted chunk, Diffusion's denoising error (noise or sample target, as its
config says). ACT's KL term regularises the latent per sample, not per frame, and stays unweighted.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import torch
import torch.nn.functional as F
from lerobot.utils.constants import ACTION, OBS_IMAGES
from torch import Tensor

from lerobot_sirius.data.keys import LOSS_WEIGHT_KEY
from lerobot_sirius.data.weighting import Scheme, WeightingConfig
from lerobot_sirius.errors import SiriusDataError

# Policies whose own forward applies batch[LOSS_WEIGHT_KEY].
READS_LOSS_WEIGHTS = ("bc_rnn",)


def _weighted_mean(per_step: Tensor, batch: dict[str, Tensor]) -> Tensor:
    """``sum_t w_t * l_t`` over the batch, divided by the number of unpadded timesteps."""
    valid = (~batch[f"{ACTION}_is_pad"]).to(per_step)
    weights = batch[LOSS_WEIGHT_KEY].to(per_step) * valid
    return (per_step * weights).sum() / valid.sum().clamp_min(1.0)


def act_loss(policy, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
    """ACT's training loss with each chunk step's L1 error weighted by ``batch["loss_weight"]``."""
    if policy.config.image_features:
        batch = {**batch, OBS_IMAGES: [batch[key] for key in policy.config.image_features]}
    actions_hat, (mu, log_sigma_x2) = policy.model(batch)
    per_step = F.l1_loss(actions_hat, batch[ACTION], reduction="none").mean(-1)
    l1 = _weighted_mean(per_step, batch)
    info = {"l1_loss": float(l1.detach())}
    if not policy.config.use_vae:
        return l1, info
    kld = (-0.5 * (1 + log_sigma_x2 - mu.pow(2) - log_sigma_x2.exp())).sum(-1).mean()
    info["kld_loss"] = float(kld.detach())
    return l1 + policy.config.kl_weight * kld, info


def diffusion_loss(policy, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
    """Diffusion Policy's denoising loss with each horizon step weighted by ``batch["loss_weight"]``."""
    config, model = policy.config, policy.diffusion
    if config.image_features:
        images = [batch[k] if batch[k].ndim == 5 else batch[k].unsqueeze(1) for k in config.image_features]
        batch = {**batch, OBS_IMAGES: torch.stack(images, dim=-4)}
    condition = model._prepare_global_conditioning(batch)
    actions = batch[ACTION]
    noise = torch.randn_like(actions)
    steps = torch.randint(
        0, model.noise_scheduler.config.num_train_timesteps, (actions.shape[0],), device=actions.device
    )
    noisy = model.noise_scheduler.add_noise(actions, noise, steps)
    prediction = model.unet(noisy, steps, global_cond=condition)
    target = noise if config.prediction_type == "epsilon" else actions
    loss = _weighted_mean(F.mse_loss(prediction, target, reduction="none").mean(-1), batch)
    return loss, {"denoise_loss": float(loss.detach())}


WEIGHTED_LOSSES: dict[str, Callable] = {"act": act_loss, "diffusion": diffusion_loss}


def apply_loss_weights(policy, weighting: WeightingConfig) -> None:
    """Make ``policy`` weight its loss per timestep (see the module docstring), or refuse clearly.

    A policy that neither reads the weights nor has a weighted loss here can only train unweighted
    (``--weighting.scheme=uniform``, where every weight is 1 and windows are drawn uniformly).
    """
    kind = policy.config.type
    if kind in READS_LOSS_WEIGHTS:
        return
    if kind in WEIGHTED_LOSSES:
        weighted = WEIGHTED_LOSSES[kind]
        unweighted = policy.forward

        def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict | None]:
            return weighted(self, batch) if LOSS_WEIGHT_KEY in batch else unweighted(batch)

        policy.forward = types.MethodType(forward, policy)
        return
    if Scheme(weighting.resolved().scheme) is not Scheme.UNIFORM:
        supported = ", ".join([*READS_LOSS_WEIGHTS, *WEIGHTED_LOSSES])
        raise SiriusDataError(
            f"--policy.type={kind}: its loss cannot take per-timestep Sirius weights (supported: "
            f"{supported}); train it with --weighting.scheme=uniform"
        )
