"""The bc_rnn policy: GMM likelihood, padding, presets, image encoders, run-time state, save/load."""

import numpy as np
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_policy_config, make_pre_post_processors
from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal

from lerobot_sirius.data.keys import LOSS_WEIGHT_KEY
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import (
    BCRNNPolicy,
    GMMParams,
    ImageEncoder,
    crop_images,
    gmm_log_prob,
)

STATE, ACTION = 5, 3


def features(cameras: int = 0, size: int = 32) -> dict[str, PolicyFeature]:
    feats = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(STATE,))}
    for i in range(cameras):
        feats[f"observation.images.cam{i}"] = PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size))
    return feats


def small_policy(cameras: int = 0, **overrides) -> BCRNNPolicy:
    cfg = BCRNNConfig(
        device="cpu",
        rnn_hidden_dim=32,
        input_features=features(cameras),
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION,))},
        **overrides,
    )
    return BCRNNPolicy(cfg)


def window_batch(b: int = 4, t: int = 10, cameras: int = 0) -> dict[str, torch.Tensor]:
    batch = {
        "observation.state": torch.randn(b, t, STATE),
        "action": torch.rand(b, t, ACTION) * 2 - 1,
        "action_is_pad": torch.zeros(b, t, dtype=torch.bool),
    }
    for i in range(cameras):
        batch[f"observation.images.cam{i}"] = torch.rand(b, t, 3, 32, 32)
    return batch


def test_gmm_log_prob_matches_torch_mixture():
    torch.manual_seed(0)
    logits, means = torch.randn(6, 10, 5), torch.randn(6, 10, 5, 7).tanh()
    stds = torch.rand(6, 10, 5, 7) + 1e-3
    x = torch.randn(6, 10, 7)
    reference = MixtureSameFamily(Categorical(logits=logits), Independent(Normal(means, stds), 1))
    ours = gmm_log_prob(GMMParams(logits, means, stds), x)
    torch.testing.assert_close(ours, reference.log_prob(x), rtol=1e-5, atol=1e-4)


def test_padded_timesteps_carry_no_loss():
    torch.manual_seed(0)
    policy = small_policy()
    batch = window_batch()
    batch["action_is_pad"][:, 6:] = True
    per_step, _ = policy.forward(batch, reduction="none")
    assert per_step.shape == (4, 10)
    assert torch.all(per_step[:, 6:] == 0) and torch.all(per_step[:, :6] != 0)
    mean, _ = policy.forward(batch)
    torch.testing.assert_close(mean, per_step[:, :6].mean())
    batch["action"][:, 6:] = 1e6
    torch.testing.assert_close(policy.forward(batch)[0], mean)


def test_loss_weights_scale_each_timestep():
    torch.manual_seed(0)
    policy = small_policy()
    batch = window_batch()
    plain, _ = policy.forward(batch, reduction="none")
    weights = torch.zeros(4, 10)
    weights[:, :3] = 2.0
    weighted, _ = policy.forward({**batch, LOSS_WEIGHT_KEY: weights}, reduction="none")
    torch.testing.assert_close(weighted, plain * weights)
    mean, _ = policy.forward({**batch, LOSS_WEIGHT_KEY: weights})
    torch.testing.assert_close(mean, (plain * weights).sum() / 40)


def test_presets_set_sizes_and_explicit_sizes_win():
    paper = BCRNNConfig(preset="paper", device="cpu")
    assert (paper.rnn_num_layers, paper.rnn_hidden_dim, paper.image_keypoints, paper.image_feature_dim) == (
        2,
        1000,
        32,
        64,
    )
    assert (paper.seq_length, paper.gmm_num_modes, paper.gmm_min_std, paper.optimizer_lr) == (
        10,
        5,
        1e-4,
        1e-4,
    )
    cpu = BCRNNConfig(device="cpu")
    assert cpu.preset == "cpu" and cpu.rnn_hidden_dim == 400
    assert BCRNNConfig(preset="paper", rnn_hidden_dim=256, device="cpu").rnn_hidden_dim == 256
    with pytest.raises(SiriusDataError, match=r"--policy\.preset"):
        BCRNNConfig(preset="gpu", device="cpu")


def test_registered_with_lerobot_factories():
    cfg = make_policy_config("bc_rnn", device="cpu")
    assert isinstance(cfg, BCRNNConfig) and "bc_rnn" in PreTrainedConfig.get_known_choices()
    assert get_policy_class("bc_rnn") is BCRNNPolicy


def test_low_dim_policy_builds_no_image_code():
    policy = small_policy()
    assert not any(isinstance(m, ImageEncoder) for m in policy.modules())
    with_cameras = small_policy(cameras=2)
    assert sum(isinstance(m, ImageEncoder) for m in with_cameras.modules()) == 2


def test_random_crop_in_training_and_centre_crop_at_run_time():
    images = torch.arange(2 * 20 * 20, dtype=torch.float32).reshape(2, 1, 20, 20).repeat(1, 3, 1, 1)
    centre = crop_images(images, 0.9, random=False)
    assert centre.shape == (2, 3, 18, 18)
    torch.testing.assert_close(centre, images[:, :, 1:19, 1:19])
    torch.manual_seed(0)
    crops = [crop_images(images, 0.9, random=True) for _ in range(20)]
    assert all(c.shape == (2, 3, 18, 18) for c in crops)
    corners = {(int(c[0, 0, 0, 0]), int(c[1, 0, 0, 0])) for c in crops}
    assert len(corners) > 1


def test_image_policy_forward_and_select_action():
    torch.manual_seed(0)
    policy = small_policy(cameras=2)
    loss, _ = policy.forward(window_batch(b=2, cameras=2))
    loss.backward()
    grads = [p.grad for p in policy.image_encoders.parameters() if p.grad is not None]
    assert grads and any(g.abs().sum() > 0 for g in grads)
    policy.eval()
    obs = {k: v[:, 0] for k, v in window_batch(b=2, cameras=2).items() if k.startswith("observation.")}
    assert policy.select_action(obs).shape == (2, ACTION)


def test_select_action_carries_hidden_state_and_reset_clears_it():
    torch.manual_seed(0)
    policy = small_policy(reset_hidden_every_seq=False).eval()
    obs = {"observation.state": torch.randn(1, STATE)}
    policy.select_action(obs)
    first = [h.clone() for h in policy._hidden]
    policy.select_action(obs)
    assert not torch.allclose(first[0], policy._hidden[0])
    policy.reset()
    policy.select_action(obs)
    torch.testing.assert_close(policy._hidden[0], first[0])


def test_hidden_state_restarts_every_sequence_by_default():
    torch.manual_seed(0)
    policy = small_policy(seq_length=3).eval()
    obs = {"observation.state": torch.randn(1, STATE)}
    hidden = []
    for _ in range(4):
        policy.select_action(obs)
        hidden.append(policy._hidden[0].clone())
    torch.testing.assert_close(hidden[3], hidden[0])
    assert not torch.allclose(hidden[1], hidden[0])


def test_low_noise_eval_returns_mode_means_and_stochastic_flag_spreads():
    torch.manual_seed(0)
    obs = {"observation.state": torch.zeros(512, STATE)}
    low = small_policy(gmm_num_modes=1).eval()
    actions = low.select_action(obs)
    assert actions.std(0).max() < 1e-3
    wide = small_policy(gmm_num_modes=1, stochastic_sampling=True).eval()
    wide.load_state_dict(low.state_dict())
    assert wide.select_action(obs).std(0).min() > 0.1


def test_save_and_load_give_identical_actions(tmp_path):
    torch.manual_seed(0)
    policy = small_policy().eval()
    stats = {
        "observation.state": {"mean": torch.full((STATE,), 0.5), "std": torch.full((STATE,), 2.0)},
        "action": {"min": -torch.ones(ACTION) * 3, "max": torch.ones(ACTION) * 3},
    }
    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    loaded = BCRNNPolicy.from_pretrained(tmp_path)
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    states = torch.from_numpy(np.random.default_rng(0).standard_normal((12, STATE)).astype(np.float32))

    def rollout(p, pre_, post_):
        torch.manual_seed(1)
        p.reset()
        return torch.stack([post_(p.select_action(pre_({"observation.state": s}))) for s in states])

    a, b = rollout(policy, pre, post), rollout(loaded, pre2, post2)
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    raw = rollout(policy, pre, lambda x: x)
    torch.testing.assert_close(a, 3 * raw)  # min/max [-3, 3] maps [-1, 1] back by a factor 3
