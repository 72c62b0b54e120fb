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


def expected_class_mass(sampler: SiriusSampler, labels: FrameLabels) -> np.ndarray:
    """Exact expected loss-weight mass per class of one draw: sum over windows of p(s) * mass(s)."""
    per_window = np.stack([sampler.class_mass(np.array([s])) for s in labels.index])
    return sampler.draw_probabilities() @ per_window


@pytest.mark.parametrize(
    ("window_start", "seq_length"), [(0, 10), (0, 100), (-1, 16)], ids=["bc_rnn", "act", "diffusion"]
)
@pytest.mark.parametrize("scheme", ["sirius", "iwr", "uniform"])
def test_sampler_and_loss_modes_put_the_same_expected_mass_on_every_class(scheme, window_start, seq_length):
    labels = synthetic_labels(n_episodes=60, length=40)
    window = {"seq_length": seq_length, "window_start": window_start}
    modes = {
        mode: SiriusSampler(labels, WeightingConfig(scheme=scheme, mode=mode), **window)
        for mode in ("sampler", "loss")
    }
    expected = {mode: expected_class_mass(sampler, labels) for mode, sampler in modes.items()}
    np.testing.assert_allclose(expected["sampler"], expected["loss"], rtol=1e-6)  # float32 weights
    # and the empirical mass of a finite stream matches it within sampling error, in both modes
    for mode, sampler in modes.items():
        draws = sampler.draw(200_000, np.random.default_rng(0))
        empirical = sampler.class_mass(draws) / draws.size
        np.testing.assert_allclose(empirical, expected[mode], rtol=0.03, atol=2e-3)


@pytest.mark.parametrize("scheme", ["sirius", "iwr", "uniform"])
def test_class_mass_shares_follow_the_targets(scheme):
    labels = synthetic_labels()
    sampler = SiriusSampler(labels, WeightingConfig(scheme=scheme), seq_length=10, num_samples=100_000)
    mass = sampler.class_mass(sampler.epoch_draws(0))
    # windows cover the first frames of an episode less often, so shares sit within ~2 % of P*(c)
    np.testing.assert_allclose(mass / mass.sum(), sampler.weights.target, atol=0.02)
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


def test_sampler_mode_draws_windows_that_reach_into_an_intervention():
    labels = synthetic_labels(length=100)
    sampler = SiriusSampler(labels, WeightingConfig(), seq_length=10)
    onset = int(np.flatnonzero(labels.data_class == I)[0])
    probability = dict(zip(labels.index.tolist(), sampler.draw_probabilities(), strict=True))
    # a window starting on PREINTV (weight 0) that reaches the onset is drawn, one that does not is not
    assert probability[onset - 5] > 0 and probability[onset - 12] == 0
    w = sampler.timestep_weights(torch.tensor([onset - 5, 95]))
    assert (w[0, :5] == 0).all() and (w[0, 5:] > 0).all()
    # each window's weights average to the mean mass over its unpadded steps: importance weights
    mass = sampler.class_mass(np.array([onset - 5]))
    assert mass.sum() == pytest.approx(float(w[0].sum()))
    # window from frame 95 of a 100-frame episode: five real frames, five padded
    assert (w[1, 5:] == 0).all() and torch.allclose(w[1, :5], w[1, :1].expand(5))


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


def test_batch_class_shares_are_shares_of_the_loss_mass():
    labels = synthetic_labels()
    sampler = SiriusSampler(labels, WeightingConfig(), seq_length=1)
    demo, intv = 0, int(np.flatnonzero(labels.data_class == I)[0])
    shares = sampler.batch_class_shares(torch.tensor([demo, intv]))
    assert set(shares) == set(CLASS_LABELS)
    assert sum(shares.values()) == pytest.approx(1.0)
    assert shares["demo"] == pytest.approx(0.5) and shares["intv"] == pytest.approx(0.5)


def test_torch_dataloader_uses_the_sampler(tmp_path):
    root = write_dataset(tmp_path / "ds", [[R] * 5 + [I] * 5] * 3, rounds=[1, 1, 1])
    dataset = LeRobotDataset("local/ds", root=root)
    sampler = SiriusSampler(read_labels(root), WeightingConfig(), num_samples=64)
    loader = torch.utils.data.DataLoader(dataset, batch_size=16, sampler=sampler)
    batch = next(iter(loader))
    assert batch["class"].shape == (16,)
