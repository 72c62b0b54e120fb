"""The ``iql`` policy: rewards from the labels, what it learns on data whose rewards favour one action,
and saving / loading through LeRobot's factory."""

import json
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

from lerobot_sirius.cli import main
from lerobot_sirius.data.frames import FrameLabels
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.rewards import RewardConfig, frame_rewards
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.iql.configuration_iql import IQLConfig
from lerobot_sirius.testing.datasets import Episode, write_dataset
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, setup, train

D, R, I, P = (int(c) for c in DataClass)
STATE, ACTION = 3, 2
FEATURES = {
    "observation.state": {"dtype": "float32", "shape": (STATE,), "names": None},
    "action": {"dtype": "float32", "shape": (ACTION,), "names": None},
    "next.success": {"dtype": "bool", "shape": (1,), "names": None},
}


def test_rewards_follow_the_papers_table_frame_by_frame():
    labels = FrameLabels(
        index=np.arange(8), episode_index=np.zeros(8, dtype=int), frame_index=np.arange(8),
        data_class=np.array([D, R, P, P, I, I, R, I]), round=np.ones(8, dtype=int),
        success=np.array([0, 0, 0, 0, 0, 0, 0, 1], dtype=bool),
    )  # fmt: skip
    np.testing.assert_array_equal(frame_rewards(labels, RewardConfig()),
                                  [0, 0, -0.25, -0.25, 0.25, 0.25, 0, 1.0])  # fmt: skip
    custom = RewardConfig(success=5.0, intv=1.0, preintv=-1.0, other=0.5)
    np.testing.assert_array_equal(frame_rewards(labels, custom), [0.5, 0.5, -1, -1, 1, 1, 0.5, 5])


def rewarded_dataset(root):
    """A constant state; INTV frames act +0.5, ROBOT and PREINTV frames act -0.5 (ROBOT is the
    majority, so plain BC would copy -0.5; the rewards favour +0.5)."""
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(6):
        classes = [R] * 30 + [I] * 10
        sign = np.where(np.array(classes) == I, 0.5, -0.5).astype(np.float32)
        actions = sign[:, None] + rng.uniform(-0.1, 0.1, (40, ACTION)).astype(np.float32)
        episodes.append(Episode(classes, round=1, states=np.zeros((40, STATE), np.float32), actions=actions))
    return write_dataset(root, episodes, features=FEATURES, repo_id="local/rewarded")


def test_v_q_and_the_actor_prefer_the_rewarded_action(tmp_path):
    root = rewarded_dataset(tmp_path / "ds")
    config = IQLConfig(device="cpu", push_to_hub=False, hidden_dims=[64, 64], optimizer_lr=1e-3, beta=3.0,
                       reward=RewardConfig(intv=1.0, preintv=-1.0))  # fmt: skip
    cfg = TrainConfig(dataset=TrainDatasetConfig(root=root), policy=config,
                      weighting=WeightingConfig(scheme="uniform"), output_dir=tmp_path / "run", steps=400,
                      batch_size=64, save_freq=400, log_freq=200)  # fmt: skip
    pretrained = train(cfg)
    loaded = PreTrainedConfig.from_pretrained(pretrained)
    policy = get_policy_class(loaded.type).from_pretrained(pretrained, config=loaded).eval()
    pre, post = make_pre_post_processors(loaded, pretrained_path=str(pretrained))
    batch = pre({"observation.state": torch.zeros(500, STATE)})
    with torch.no_grad():
        state = policy.encode(batch)
        rewarded, other = (torch.full((500, ACTION), sign) for sign in (1.0, -1.0))  # normalised +0.5 / -0.5
        q_rewarded = policy.q_values(policy.q, state, rewarded).mean()
        q_other = policy.q_values(policy.q, state, other).mean()
        v = policy.v(state).mean()
    # V is an upper expectile of Q over the data's actions (a quarter +0.5, three quarters -0.5)
    assert q_rewarded > q_other and 0.25 * q_rewarded + 0.75 * q_other < v < q_rewarded
    torch.manual_seed(0)
    actions = post(policy.select_action(batch))
    assert float((actions.mean(-1) > 0).float().mean()) > 0.8


def test_iql_saves_loads_through_lerobots_factory_and_selects_actions(tmp_path):
    root = rewarded_dataset(tmp_path / "ds")
    out = tmp_path / "run"
    args = [
        "train",
        f"--dataset.root={root}",
        "--policy.type=iql",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.hidden_dims=[16,16]",
        "--policy.reward.intv=0.5",
        "--weighting.scheme=uniform",
        "--steps=4",
        "--batch_size=8",
        "--save_freq=4",
        f"--output_dir={out}",
    ]
    assert main(args) == 0
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    loaded = PreTrainedConfig.from_pretrained(pretrained)
    assert loaded.type == "iql" and loaded.reward.intv == 0.5 and loaded.discount == 0.99
    policy = get_policy_class("iql").from_pretrained(pretrained, config=loaded)
    pre, post = make_pre_post_processors(loaded, pretrained_path=str(pretrained))
    assert post(policy.select_action(pre({"observation.state": torch.zeros(STATE)}))).shape == (1, ACTION)


def test_the_papers_defaults_and_explicit_sirius_weighting_is_refused(tmp_path):
    paper = IQLConfig(preset="paper")
    assert paper.hidden_dims == [1024, 1024]
    assert (paper.expectile, paper.beta, paper.discount) == (0.75, 1.0, 0.99)
    assert paper.optimizer_lr == 1e-4 and paper.lr_decay_factor == 0.1
    root = rewarded_dataset(tmp_path / "ds")
    policy = IQLConfig(device="cpu", hidden_dims=[8, 8])
    for scheme in ("sirius", "iwr"):
        cfg = TrainConfig(dataset=TrainDatasetConfig(root=root), policy=policy, output_dir=tmp_path / scheme,
                          weighting=WeightingConfig(scheme=scheme), steps=1)  # fmt: skip
        with pytest.raises(SiriusDataError, match=r"--policy.type=iql.*--weighting.scheme=uniform"):
            train(cfg)


def test_iql_trains_with_uniform_sampling_by_default_and_says_so(tmp_path, capsys):
    root = rewarded_dataset(tmp_path / "ds")
    out = tmp_path / "run"
    args = ["train", f"--dataset.root={root}", "--policy.type=iql", "--policy.device=cpu",
            "--policy.push_to_hub=false", "--policy.hidden_dims=[8,8]", "--steps=2", "--batch_size=8",
            "--save_freq=2", f"--output_dir={out}"]  # fmt: skip
    assert main(args) == 0
    err = capsys.readouterr().err
    said = [line for line in err.splitlines() if " weighting " in line]
    uniform = "weighting uniform, mode sampler (the classes reach it through its rewards)"
    assert len(said) == 1 and said[0].endswith(uniform)
    shares = [line for line in err.splitlines() if " class intv " in line]
    assert len(shares) == 1 and shares[0].endswith("w=1.000")


def test_rewards_follow_the_relabelled_preintv_window(tmp_path):
    """--weighting.preintv_frames re-derives PREINTV once, for the sampler and the rewards alike."""
    root = rewarded_dataset(tmp_path / "ds")  # recorded with PREINTV = the 15 frames before each INTV
    policy = IQLConfig(device="cpu", hidden_dims=[8, 8])
    rewards = {}
    for window in (None, 30):
        cfg = TrainConfig(dataset=TrainDatasetConfig(root=root), policy=policy, steps=1,
                          output_dir=tmp_path / f"run_{window}",
                          weighting=WeightingConfig(preintv_frames=window))  # fmt: skip
        run, _, _ = setup(cfg)
        labels = run.sampler.labels
        np.testing.assert_array_equal(run.rewards[labels.index], frame_rewards(labels, policy.reward))
        rewards[window] = run.rewards[labels.index].reshape(6, 40)
    np.testing.assert_array_equal(rewards[None][:, :15], 0.0)
    np.testing.assert_array_equal(rewards[None][:, 15:30], -0.25)
    np.testing.assert_array_equal(rewards[30][:, :30], -0.25)
    np.testing.assert_array_equal(rewards[30][:, 30:], 0.25)


def trained_run(run, beta: float, steps: int):
    """An iql rounds-run layout: ``memory/round_000`` (the rewarded dataset) and pi_1 trained on it."""
    root = rewarded_dataset(run / "memory" / "round_000")
    config = IQLConfig(device="cpu", push_to_hub=False, hidden_dims=[64, 64], optimizer_lr=1e-3, beta=beta,
                       reward=RewardConfig(intv=1.0, preintv=-1.0))  # fmt: skip
    train(TrainConfig(dataset=TrainDatasetConfig(root=root), policy=config,
                      weighting=WeightingConfig(scheme="uniform"), output_dir=run / "policies" / "policy_001",
                      steps=steps, batch_size=64, save_freq=steps, log_freq=steps))  # fmt: skip


def iql_weights(run, out, monkeypatch, capsys) -> dict:
    """``python scripts/iql_weights.py RUN --json OUT`` (run in this process): its table and its JSON."""
    script = Path(__file__).resolve().parents[1] / "scripts" / "iql_weights.py"
    monkeypatch.setattr(sys, "argv", [str(script), str(run), "--json", str(out)])
    runpy.run_path(str(script), run_name="__main__")
    return {"printed": capsys.readouterr().out, **json.loads(out.read_text())}


def test_the_weights_script_shows_the_weights_favouring_the_rewarded_class(tmp_path, monkeypatch, capsys):
    """Where the rewards favour INTV's action, the weights give INTV more than its share of the frames
    and PREINTV less; with beta 0 every weight is 1, so each class's weight share is its frame share."""
    shares = {"robot": 0.375, "preintv": 0.375, "intv": 0.25}
    for beta, steps in ((3.0, 400), (0.0, 2)):
        trained_run(tmp_path / f"beta_{beta}", beta, steps)
        report = iql_weights(tmp_path / f"beta_{beta}", tmp_path / f"beta_{beta}.json", monkeypatch, capsys)
        (row,) = report["policies"]
        classes = row["classes"]
        assert row["policy"] == "pi_1" and row["frames"] == 240 and "pi_1" in report["printed"]
        assert {name: c["frame_share"] for name, c in classes.items()} == shares
        assert sum(c["weight_share"] for c in classes.values()) == pytest.approx(1.0)
        if beta:
            assert classes["intv"]["weight_share"] > 0.25 and classes["preintv"]["weight_share"] < 0.375
            assert classes["intv"]["median_advantage"] > classes["preintv"]["median_advantage"]
        else:
            assert row["ess_over_n"] == pytest.approx(1.0) and row["weight_max"] == 1.0
            assert all(c["weight_share"] == pytest.approx(c["frame_share"]) for c in classes.values())


def test_the_actor_has_a_relu_after_every_hidden_layer_as_robomimics_gmm_actor():
    """``hidden_dims`` [32, 16] is two hidden layers, each with its ReLU, before the GMM head (a linear
    last layer would fold into the head's own linear map)."""
    state = {"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(STATE,))}
    action = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(ACTION,))}
    config = IQLConfig(device="cpu", hidden_dims=[32, 16], input_features=state, output_features=action)
    policy = get_policy_class("iql")(config)
    widths = [m.out_features for m in policy.actor.modules() if isinstance(m, torch.nn.Linear)]
    features = policy.actor(torch.randn(256, STATE) * 10)
    assert widths == [32, 16] and features.shape == (256, 16) and bool((features >= 0).all())
    assert bool((features == 0).any()) and policy.actor_head.linear.in_features == 16
