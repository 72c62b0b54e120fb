"""The Sirius window sampler: class shares, memory view, dataset positions, seeds, per-timestep weights."""

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import CLASS_LABELS, DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.testing.datasets import frame_labels, write_dataset

D, R, I, P = (int(c) for c in DataClass)


def synthetic_labels(n_episodes=400, length=100, seed=0) -> FrameLabels:
    """40 demo episodes, then robot episodes with one intervention and its PREINTV lead-in each."""
    rng = np.random.default_rng(seed)
    classes = []
    for e in range(n_episodes):
        if e < 40:
            classes.append(np.full(length, D))
            continue
        ep = np.full(length, R)
        start = rng.integers(20, 80)
        ep[start : start + rng.integers(5, 20)] = I
        ep[max(0, start - 15) : start] = P
        classes.append(ep)
    return frame_labels(classes, rounds=[0 if e < 40 else 1 for e in range(n_episodes)])


@pytest.mark.parametrize("scheme", ["sirius", "iwr", "uniform"])
def test_empirical_shares_match_targets(scheme):
    labels = synthetic_labels()
    sampler = SiriusSampler(labels, WeightingConfig(scheme=scheme), seq_length=10, num_samples=100_000)
    draws = sampler.epoch_draws(0)
    shares = np.bincount(sampler.class_of_positions(draws), minlength=4) / draws.size
    np.testing.assert_allclose(shares, sampler.weights.target, atol=0.01)
    assert sampler.weights.target[I] == pytest.approx(
        0.5 if scheme != "uniform" else sampler.weights.share[I]
    )


def test_loss_mode_draws_uniformly_and_weights_timesteps():
    labels = synthetic_labels()
    cfg = WeightingConfig(mode="loss")
    sampler = SiriusSampler(labels, cfg, seq_length=10, num_samples=100_000)
    shares = np.bincount(sampler.class_of_positions(sampler.epoch_draws(0)), minlength=4) / 100_000
    np.testing.assert_allclose(shares, sampler.weights.share, atol=0.01)
    start = int(np.flatnonzero(labels.data_class == I)[0]) - 3  # three PREINTV frames, then INTV
    w = sampler.timestep_weights(torch.tensor([start]))[0]
    expected = sampler.weights.weight[labels.data_class[start : start + 10]]
    np.testing.assert_allclose(w.numpy(), expected, rtol=1e-6)
    assert w[0] == 0.0 and w[3] > 1.0


def test_sampler_mode_masks_zero_weight_timesteps_and_padding():
    labels = synthetic_labels(length=100)
    sampler = SiriusSampler(labels, WeightingConfig(), seq_length=10)
    preintv = int(np.flatnonzero(labels.data_class == P)[0])
    w = sampler.timestep_weights(torch.tensor([preintv - 2, 95]))
    assert w[0, :2].tolist() == [1.0, 1.0] and w[0, 2].item() == 0.0
    # window from frame 95 of a 100-frame episode: five real frames, five padded
    assert w[1].tolist() == [1.0] * 5 + [0.0] * 5
    assert (sampler.epoch_draws(0) != preintv).all()


def test_evicted_episodes_are_never_drawn():
    labels = synthetic_labels()
    kept = list(range(0, 400, 3))
    sampler = SiriusSampler(labels, WeightingConfig(), episodes=kept, num_samples=50_000)
    drawn_episodes = np.unique(labels.episode_index[sampler.epoch_draws(0)])
    assert set(drawn_episodes.tolist()) <= set(kept)
    # weights are computed over the kept memory only
    kept_counts = np.bincount(labels.data_class[np.isin(labels.episode_index, kept)], minlength=4)
    assert sampler.weights.counts.tolist() == kept_counts.tolist()


def test_same_seed_same_draws_and_resume_continues_the_stream():
    labels = synthetic_labels()
    a = SiriusSampler(labels, WeightingConfig(), num_samples=1000, seed=7)
    b = SiriusSampler(labels, WeightingConfig(), num_samples=1000, seed=7)
    c = SiriusSampler(labels, WeightingConfig(), num_samples=1000, seed=8)
    stream = list(a) + list(a)
    assert stream == list(b) + list(b)
    assert stream[:1000] != list(c)
    resumed = SiriusSampler(labels, WeightingConfig(), num_samples=1000, seed=7)
    resumed.set_start(1300)
    assert list(resumed) == stream[1300:]


def test_preintv_is_rederived_with_another_window():
    labels = synthetic_labels()
    sampler = SiriusSampler(labels, WeightingConfig(preintv_frames=3))
    # one intervention per deployment episode, none at an episode start
    assert sampler.weights.counts[P] == 3 * 360


def test_positions_are_valid_for_a_dataset_loaded_with_an_episode_subset(tmp_path):
    episodes = [[D] * 6] * 2 + [[R] * 4 + [I] * 3 + [R] * 3] * 4
    root = write_dataset(tmp_path / "ds", episodes, rounds=[0, 0, 1, 1, 1, 1])
    subset = [1, 3, 5]
    dataset = LeRobotDataset("local/ds", root=root, episodes=subset)
    labels = read_labels(root)
    sampler = SiriusSampler(
        labels,
        WeightingConfig(),
        episodes=subset,
        dataset_index=np.asarray(dataset.hf_dataset["index"]),
        num_samples=500,
    )
    for position in sampler.epoch_draws(0)[:100]:
        item = dataset[int(position)]
        assert int(item["episode_index"]) in subset
        assert int(item["class"]) == sampler.class_of_positions([position])[0]
    assert max(sampler.epoch_draws(0)) < len(dataset)


def test_kept_episode_missing_from_dataset_is_an_error(tmp_path):
    labels = synthetic_labels(n_episodes=50)
    with pytest.raises(SiriusDataError, match="not loaded in the dataset"):
        SiriusSampler(labels, WeightingConfig(), episodes=[1, 2], dataset_index=np.arange(100))


def test_batch_class_shares_for_logging():
    labels = synthetic_labels()
    sampler = SiriusSampler(labels, WeightingConfig())
    shares = sampler.batch_class_shares(torch.tensor([0, 1, 5000, 5001]))
    assert set(shares) == set(CLASS_LABELS)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert shares["demo"] == 0.5


def test_torch_dataloader_uses_the_sampler(tmp_path):
    root = write_dataset(tmp_path / "ds", [[R] * 5 + [I] * 5] * 3, rounds=[1, 1, 1])
    dataset = LeRobotDataset("local/ds", root=root)
    sampler = SiriusSampler(read_labels(root), WeightingConfig(), num_samples=64)
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, sampler=sampler)
    batch = next(iter(loader))
    assert batch["class"].shape == (16,)
