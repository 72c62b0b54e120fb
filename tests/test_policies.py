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
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.weighted_loss import apply_loss_weights
from lerobot_sirius.testing.datasets import Episode, write_dataset
from lerobot_sirius.training import action_window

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
    "act": [
        "--policy.chunk_size=8",
        "--policy.n_action_steps=8",
        "--policy.dim_model=32",
        "--policy.n_heads=2",
        "--policy.dim_feedforward=64",
        "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1",
        "--policy.n_vae_encoder_layers=1",
        "--policy.latent_dim=8",
    ],
    "diffusion": [
        "--policy.horizon=8",
        "--policy.n_action_steps=4",
        "--policy.down_dims=[16,32]",
        "--policy.diffusion_step_embed_dim=16",
        "--policy.n_groups=4",
        "--policy.kernel_size=3",
        "--policy.num_train_timesteps=10",
        "--policy.num_inference_steps=4",
    ],
}


# The tiny ACT of the tests that build one in Python (the same sizes as the "act" flags above).
TINY_ACT = {
    "chunk_size": 8, "n_action_steps": 8, "dim_model": 32, "n_heads": 2, "dim_feedforward": 64,
    "n_encoder_layers": 1, "n_decoder_layers": 1, "n_vae_encoder_layers": 1, "latent_dim": 8,
}  # fmt: skip


def tiny_config(kind: str, use_vae: bool = True):
    if kind == "act":
        return ACTConfig(
            **TINY_ACT,
            use_vae=use_vae,
            input_features=INPUTS,
            output_features=OUTPUTS,
            device="cpu",
        )
    return DiffusionConfig(
        horizon=8,
        n_action_steps=4,
        down_dims=(16, 32),
        diffusion_step_embed_dim=16,
        n_groups=4,
        kernel_size=3,
        num_train_timesteps=10,
        input_features=INPUTS,
        output_features=OUTPUTS,
        device="cpu",
    )


def tiny_policy(kind: str, use_vae: bool = True):
    config = tiny_config(kind, use_vae)
    return ACTPolicy(config) if kind == "act" else DiffusionPolicy(config)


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
    args = [
        f"--dataset.root={root}",
        f"--output_dir={out}",
        f"--policy.type={kind}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--steps=20",
        "--batch_size=8",
        "--save_freq=20",
        "--log_freq=10",
        *TINY[kind],
    ]
    assert main(["train", *args]) == 0
    logs = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert len(logs) == 2 and all(np.isfinite(log["loss"]) for log in logs)
    assert {log["processes"] for log in logs} == {1}
    # the class shares of the weight mass the loss saw, against the loss mode's exact expectation
    window_start, window_length = action_window(tiny_config(kind))
    sampler = SiriusSampler(
        read_labels(root), WeightingConfig(mode="loss"), seq_length=window_length, window_start=window_start
    )
    per_window = np.stack([sampler.class_mass(np.array([i])) for i in read_labels(root).index])
    expected = sampler.draw_probabilities() @ per_window
    shares = np.mean([[log[name] for name in CLASS_LABELS] for log in logs], axis=0)
    np.testing.assert_allclose(shares, expected / expected.sum(), atol=0.08)  # 160 windows drawn
    assert expected[I] / expected.sum() > 0.3  # P*(intv) = 0.5 steers the loss, not the 20 % of frames
    assert (out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()


def saved_lift_act(path: Path) -> Path:
    """A randomly initialised tiny ACT for robosuite Lift (low-dim), saved the LeRobot way."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_sirius.envs.robosuite_env import ENV_STATE_DIMS, STATE_NAMES

    torch.manual_seed(0)
    dims = {"observation.state": len(STATE_NAMES), "observation.environment_state": ENV_STATE_DIMS["Lift"]}
    inputs = {
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(dims["observation.state"],)),
        "observation.environment_state": PolicyFeature(
            type=FeatureType.ENV, shape=(dims["observation.environment_state"],)
        ),
    }
    config = ACTConfig(
        **TINY_ACT,
        input_features=inputs,
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(7,))},
        device="cpu",
    )
    dims["action"] = 7
    stats = {key: {"mean": torch.zeros(n), "std": torch.ones(n)} for key, n in dims.items()}
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    for part in (ACTPolicy(config), pre, post):
        part.save_pretrained(path)
    return path


def test_a_deployed_act_drops_its_plan_once_at_a_takeover_and_plans_once_at_the_hand_back(
    tmp_path, monkeypatch
):
    from lerobot_sirius.envs.configuration_robosuite import RobosuiteEnvConfig
    from lerobot_sirius.recording import RecordConfig, record
    from lerobot_sirius.recording.config import RecordDatasetConfig
    from lerobot_sirius.references import PolicyRef
    from lerobot_sirius.testing.fakes import ScriptedOperatorConfig

    queued, events = [], []  # actions still queued each time the policy is asked; asks and flushes
    select_action, reset = ACTPolicy.select_action, ACTPolicy.reset

    def asked(self, batch, *args, **kwargs):
        queued.append(len(self._action_queue))
        events.append("ask")
        return select_action(self, batch, *args, **kwargs)

    def flushed(self):
        events.append("flush")
        return reset(self)

    monkeypatch.setattr(ACTPolicy, "select_action", asked)
    monkeypatch.setattr(ACTPolicy, "reset", flushed)
    takeover = ScriptedOperatorConfig(takeovers=[(5, 12)], action=(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0))
    cfg = RecordConfig(
        env=RobosuiteEnvConfig(task="Lift", episode_length=20, render_mode=None),
        teleop=takeover,
        policy=PolicyRef(path=saved_lift_act(tmp_path / "act")),
        dataset=RecordDatasetConfig(
            root=tmp_path / "round1", round=1, num_episodes=1, video=False, keep_failed=True
        ),
    )
    summary = record(cfg)
    assert summary["episodes_saved"] == 1
    # frames 0-4 robot (plan at 0), 5 the takeover (asked, then flushed), 6-11 the operator's (not
    # asked), 12 the hand-back (asked once, plans from its own observation), 13-19 the new plan
    assert queued == [0, 7, 6, 5, 4, 3, 0, 7, 6, 5, 4, 3, 2, 1]
    start = events.index("ask")
    assert events[start:] == ["ask"] * 6 + ["flush"] + ["ask"] * 8  # one flush per intervention
