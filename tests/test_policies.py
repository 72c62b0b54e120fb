"""LeRobot's ACT and Diffusion under Sirius: their own windows, weighted per-timestep losses, training."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.act.modeling_act import ACTPolicy
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy

from lerobot_sirius.cli import main
from lerobot_sirius.data.keys import LOSS_WEIGHT_KEY
from lerobot_sirius.data.labels import CLASS_LABELS, DataClass
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.weighted_loss import apply_loss_weights
from lerobot_sirius.testing.datasets import Episode, write_dataset

D, R, I = DataClass.DEMO, DataClass.ROBOT, DataClass.INTV
STATE, ENV, ACTION = 4, 3, 2
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (STATE,), "names": None},
    "observation.environment_state": {"dtype": "float32", "shape": (ENV,), "names": None},
    "action": {"dtype": "float32", "shape": (ACTION,), "names": None},
}
INPUTS = {
    "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(STATE,)),
    "observation.environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV,)),
}
OUTPUTS = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION,))}
# Tiny sizes that train in seconds on a CPU (the flags a user passes to shrink them).
TINY = {
    "act": ["--policy.chunk_size=8", "--policy.n_action_steps=8", "--policy.dim_model=32",
            "--policy.n_heads=2",
            "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1",
            "--policy.n_vae_encoder_layers=1", "--policy.latent_dim=8"],
    "diffusion": ["--policy.horizon=8", "--policy.n_action_steps=4", "--policy.down_dims=[16,32]",
                  "--policy.diffusion_step_embed_dim=16", "--policy.n_groups=4", "--policy.kernel_size=3",
                  "--policy.num_train_timesteps=10", "--policy.num_inference_steps=4"],
}


def tiny_policy(kind: str, use_vae: bool = True):
    if kind == "act":
        config = ACTConfig(chunk_size=8, n_action_steps=8, dim_model=32, n_heads=2, dim_feedforward=64,
                           n_encoder_layers=1, n_decoder_layers=1, n_vae_encoder_layers=1, latent_dim=8,
                           use_vae=use_vae, input_features=INPUTS, output_features=OUTPUTS, device="cpu")
        return ACTPolicy(config)
    config = DiffusionConfig(horizon=8, n_action_steps=4, down_dims=(16, 32), diffusion_step_embed_dim=16,
                             n_groups=4, kernel_size=3, num_train_timesteps=10, input_features=INPUTS,
                             output_features=OUTPUTS, device="cpu")
    return DiffusionPolicy(config)


def tiny_batch(policy, batch_size: int = 3) -> dict[str, torch.Tensor]:
    """A random normalised batch with the policy's own window shapes and no padding."""
    cfg = policy.config
    obs = cfg.observation_delta_indices
    steps = len(cfg.action_delta_indices)
    batch = {
        key: torch.randn(batch_size, *([] if obs is None else [len(obs)]), ft.shape[0])
        for key, ft in INPUTS.items()
    }
    batch["action"] = torch.randn(batch_size, steps, ACTION)
    batch["action_is_pad"] = torch.zeros(batch_size, steps, dtype=torch.bool)
    return batch


@pytest.mark.parametrize("kind", ["act", "diffusion"])
def test_weighted_loss_with_unit_weights_is_lerobots_own_loss(kind):
    torch.manual_seed(0)
    policy = tiny_policy(kind).train()
    batch = tiny_batch(policy)
    torch.manual_seed(1)
    reference, _ = policy.forward(batch)
    apply_loss_weights(policy, WeightingConfig())
    torch.manual_seed(1)
    weighted, _ = policy.forward({**batch, LOSS_WEIGHT_KEY: torch.ones(batch["action_is_pad"].shape)})
    assert weighted.item() == pytest.approx(reference.item(), rel=1e-5)


@pytest.mark.parametrize("kind", ["act", "diffusion"])
def test_the_loss_is_the_weighted_sum_of_per_step_losses(kind):
    torch.manual_seed(0)
    policy = tiny_policy(kind, use_vae=False).train()  # ACT's KL term is per sample, not per step
    apply_loss_weights(policy, WeightingConfig())
    batch = tiny_batch(policy)
    shape = batch["action_is_pad"].shape

    def loss(weights: torch.Tensor) -> float:
        torch.manual_seed(1)
        return policy.forward({**batch, LOSS_WEIGHT_KEY: weights})[0].item()

    per_step = torch.tensor([[loss(torch.eye(shape[1])[t].expand(shape)) for t in range(shape[1])]])
    assert loss(torch.zeros(shape)) == 0.0 and (per_step > 0).all()
    # linear in the weights: sum_t w_t l_t, with l_t the step's share of the loss at unit weight
    weights = torch.rand(1, shape[1]).expand(shape)
    assert loss(weights) == pytest.approx(float((weights[:1] * per_step).sum()), rel=1e-4)
    padded = {**batch, "action_is_pad": torch.zeros(shape, dtype=torch.bool)}
    padded["action_is_pad"][:, -1] = True
    torch.manual_seed(1)
    masked = policy.forward({**padded, LOSS_WEIGHT_KEY: torch.ones(shape)})[0].item()
    assert masked == pytest.approx(float(per_step[0, :-1].sum()) * shape[1] / (shape[1] - 1), rel=1e-4)


def test_a_policy_without_weighted_loss_is_refused_unless_uniform():
    class Other(torch.nn.Module):
        config = type("Config", (), {"type": "smolvla"})()

    with pytest.raises(SiriusDataError, match=r"--policy.type=smolvla.*--weighting.scheme=uniform"):
        apply_loss_weights(Other(), WeightingConfig())
    apply_loss_weights(Other(), WeightingConfig(scheme="uniform"))


def round_dataset(root: Path) -> Path:
    """Demos, then robot episodes with an intervention each (PREINTV derived at save)."""
    episodes = [Episode([D] * 30) for _ in range(4)]
    episodes += [Episode([R] * 20 + [I] * 8 + [R] * 12, round=1, success=True) for _ in range(6)]
    return write_dataset(root, episodes, features=FEATURES, repo_id="local/policies")


@pytest.mark.parametrize("kind", ["act", "diffusion"])
def test_trains_on_a_round_dataset_with_sirius_weights_and_logs_class_shares(tmp_path, kind):
    root = round_dataset(tmp_path / "ds")
    out = tmp_path / kind
    args = [f"--dataset.root={root}", f"--output_dir={out}", f"--policy.type={kind}", "--policy.device=cpu",
            "--policy.push_to_hub=false", "--steps=20", "--batch_size=8", "--save_freq=20", "--log_freq=10",
            *TINY[kind]]
    assert main(["train", *args]) == 0
    logs = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert len(logs) == 2 and all(np.isfinite(log["loss"]) for log in logs)
    shares = np.mean([[log[name] for name in CLASS_LABELS] for log in logs], axis=0)
    assert shares[I] > 0.3 and shares.sum() == pytest.approx(1.0)  # P*(intv) = 0.5 targets, not 8/40
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
