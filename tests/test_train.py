"""``lerobot-sirius train``: overfitting, images end to end, weighting behaviour, resume, LeRobot plugin."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.factory import make_pre_post_processors
from safetensors.torch import load_file

from lerobot_sirius.cli import main
from lerobot_sirius.compat import LEROBOT_TRAIN_QUIET_FLAGS
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.data.windows import WindowDataset
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy
from lerobot_sirius.testing.datasets import Episode, camera_feature, low_dim_features, write_dataset
from lerobot_sirius.training import TrainConfig, TrainDatasetConfig, train

STATE, ACTION = 4, 2
LOW_DIM = {
    "observation.state": {"dtype": "float32", "shape": (STATE,), "names": None},
    "action": {"dtype": "float32", "shape": (ACTION,), "names": None},
}
COMMON = ["--policy.type=bc_rnn", "--policy.device=cpu", "--policy.push_to_hub=false", "--log_freq=50"]


def write_episodes(
    root: Path, episodes: list[tuple[np.ndarray, np.ndarray, list[int]]], features=LOW_DIM
) -> Path:
    """One episode per (states, actions, classes)."""
    specs = [Episode(classes, states=states, actions=actions) for states, actions, classes in episodes]
    return write_dataset(root, specs, features=features, repo_id="local/test")


def load(pretrained: Path):
    policy = BCRNNPolicy.from_pretrained(pretrained)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(pretrained))
    return policy, pre, post


def rollout(pretrained: Path, states: np.ndarray) -> np.ndarray:
    policy, pre, post = load(pretrained)
    policy.reset()
    torch.manual_seed(0)
    out = [post(policy.select_action(pre({"observation.state": torch.from_numpy(s)}))) for s in states]
    return torch.cat(out).numpy()


@pytest.mark.parametrize(
    ("state", "action"),
    [(range(10), range(10)), (None, range(16)), (range(-1, 1), range(-1, 15))],
    ids=["bc_rnn", "act", "diffusion"],
)
def test_window_dataset_matches_lerobot_dataset(tmp_path, state, action):
    rng = np.random.default_rng(1)
    eps = [
        (
            rng.standard_normal((n, STATE), dtype=np.float32),
            rng.uniform(-1, 1, (n, ACTION)).astype(np.float32),
            [DataClass.DEMO] * n,
        )
        for n in (7, 12)
    ]
    root = write_episodes(tmp_path / "ds", eps)
    fast = WindowDataset(root, {"observation.state": state, "action": action})
    offsets = {"observation.state": state, "action": action}
    slow = LeRobotDataset(
        "local/test",
        root=root,
        delta_timestamps={k: [i / 20 for i in v] for k, v in offsets.items() if v is not None},
    )
    assert len(fast) == len(slow) == 19 and set(fast[0]) <= set(slow[0])
    for i in (0, 3, 6, 7, 18):
        a, b = fast[i], slow[i]
        for key, value in a.items():
            assert value.dtype == b[key].dtype and torch.equal(value, b[key]), (i, key)


def test_overfit_low_dim_reproduces_recorded_actions(tmp_path):
    rng = np.random.default_rng(0)
    weights = rng.uniform(-1, 1, (STATE, ACTION)).astype(np.float32)
    eps = []
    for _ in range(3):
        states = rng.uniform(-1, 1, (30, STATE)).astype(np.float32)
        eps.append((states, np.tanh(states @ weights), [DataClass.DEMO] * 30))
    root = write_episodes(tmp_path / "ds", eps)
    out = tmp_path / "run"
    args = [
        f"--dataset.root={root}",
        f"--output_dir={out}",
        "--steps=200",
        "--batch_size=16",
        "--save_freq=200",
        "--policy.optimizer_lr=1e-3",
        *COMMON,
    ]
    assert main(["train", *args]) == 0
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    log = sorted((out / "checkpoints").glob("*/pretrained_model"))
    assert log and pretrained.resolve() == log[-1].resolve()
    policy, pre, _ = load(pretrained)
    policy.train()
    deltas = [i / 20 for i in range(10)]
    ds = LeRobotDataset(
        "local/test", root=root, delta_timestamps={"observation.state": deltas, "action": deltas}
    )
    batch = pre(torch.utils.data.default_collate([ds[i] for i in range(0, 90, 3)]))
    with torch.no_grad():
        trained_loss = float(policy.forward(batch)[0])
        fresh_loss = float(BCRNNPolicy(policy.config).forward(batch)[0])
    assert trained_loss < fresh_loss - 3.0
    states, actions = eps[0][0], eps[0][1]
    error = np.abs(rollout(pretrained, states) - actions)
    assert error.mean() < 0.1, error.mean()


def test_two_camera_images_train_end_to_end(tmp_path):
    features = {
        **LOW_DIM,
        "observation.images.agentview": {
            "dtype": "image",
            "shape": (84, 84, 3),
            "names": ["height", "width", "channels"],
        },
        "observation.images.eye_in_hand": {
            "dtype": "image",
            "shape": (84, 84, 3),
            "names": ["height", "width", "channels"],
        },
    }
    rng = np.random.default_rng(0)
    eps = [
        (
            rng.standard_normal((6, STATE), dtype=np.float32),
            rng.uniform(-1, 1, (6, ACTION)).astype(np.float32),
            [DataClass.DEMO] * 6,
        )
        for _ in range(2)
    ]
    root = write_episodes(tmp_path / "ds", eps, features)
    out = tmp_path / "run"
    args = [
        f"--dataset.root={root}",
        f"--output_dir={out}",
        "--steps=2",
        "--batch_size=2",
        "--save_freq=2",
        "--policy.seq_length=3",
        *COMMON,
    ]
    assert main(["train", *args]) == 0
    policy, pre, post = load(out / "checkpoints" / "last" / "pretrained_model")
    assert set(policy.image_keys) == {"observation.images.agentview", "observation.images.eye_in_hand"}
    obs = {"observation.state": torch.zeros(STATE)}
    obs.update({k: torch.rand(3, 84, 84) for k in policy.image_keys})
    assert post(policy.select_action(pre(obs))).shape == (1, ACTION)


def conflicting_labels_dataset(root: Path) -> Path:
    """Same (constant) state everywhere; INTV frames act +0.5, ROBOT and PREINTV frames act -0.5.

    Each episode: 15 ROBOT, 15 PREINTV (derived), 10 INTV frames, so INTV is 25 % of the frames.
    """
    rng = np.random.default_rng(0)
    eps = []
    for _ in range(6):
        classes = [DataClass.ROBOT] * 30 + [DataClass.INTV] * 10
        sign = np.where(np.array(classes) == DataClass.INTV, 0.5, -0.5).astype(np.float32)
        actions = sign[:, None] + rng.uniform(-0.1, 0.1, (40, ACTION)).astype(np.float32)
        states = np.zeros((40, STATE), dtype=np.float32)
        eps.append((states, actions, classes))
    return write_episodes(root, eps)


@pytest.fixture(scope="module")
def conflicting(tmp_path_factory) -> Path:
    """One read-only copy of :func:`conflicting_labels_dataset` for the tests of this module."""
    return conflicting_labels_dataset(tmp_path_factory.mktemp("conflicting") / "ds")


@pytest.mark.parametrize(
    ("scheme", "mode", "learns_intv"),
    [("sirius", "sampler", True), ("sirius", "loss", True), ("uniform", "sampler", False)],
)
def test_weighting_decides_which_action_is_learned(tmp_path, scheme, mode, learns_intv, conflicting):
    # Through the Python entry point (the rounds command's way); each CLI parse costs ~3 s of draccus.
    cfg = TrainConfig(
        dataset=TrainDatasetConfig(root=conflicting),
        policy=BCRNNConfig(device="cpu", push_to_hub=False, rnn_hidden_dim=64, optimizer_lr=3e-3),
        weighting=WeightingConfig(scheme=scheme, mode=mode, p_intv=0.8),
        output_dir=tmp_path / "run",
        steps=150,
        batch_size=32,
        save_freq=150,
        log_freq=50,
    )
    pretrained = train(cfg)
    assert pretrained == tmp_path / "run" / "checkpoints" / "000150" / "pretrained_model"
    policy, pre, post = load(pretrained)
    torch.manual_seed(0)
    actions = post(policy.select_action(pre({"observation.state": torch.zeros(1000, STATE)})))
    intv_share = float((actions.mean(-1) > 0).float().mean())
    if learns_intv:
        assert intv_share > 0.65, intv_share
    else:
        assert intv_share < 0.4, intv_share


def test_lerobot_dataset_path_trains_the_same_weights_as_the_in_memory_windows(tmp_path, conflicting):
    def trained(in_memory: bool) -> dict[str, torch.Tensor]:
        cfg = TrainConfig(
            dataset=TrainDatasetConfig(root=conflicting, in_memory=in_memory),
            policy=BCRNNConfig(device="cpu", push_to_hub=False, rnn_hidden_dim=16),
            output_dir=tmp_path / f"in_memory_{in_memory}",
            steps=3,
            batch_size=4,
            save_freq=3,
        )
        return load_file(train(cfg) / "model.safetensors")

    lerobot_path, in_memory = trained(False), trained(True)
    for key, value in in_memory.items():
        torch.testing.assert_close(lerobot_path[key], value, msg=key)


def test_resume_continues_at_the_saved_step_with_the_same_batches(tmp_path, conflicting):
    root = conflicting  # shared, read-only
    args = [
        f"--dataset.root={root}",
        "--batch_size=8",
        "--save_freq=3",
        "--policy.rnn_hidden_dim=16",
        *COMMON,
    ]
    assert main(["train", *args, f"--output_dir={tmp_path / 'full'}", "--steps=6"]) == 0
    part = tmp_path / "part"
    assert main(["train", *args, f"--output_dir={part}", "--steps=3"]) == 0
    assert main(["train", "--resume=true", f"--output_dir={part}", "--steps=6"]) == 0
    state = json.loads(
        (part / "checkpoints" / "000006" / "training_state" / "training_step.json").read_text()
    )
    assert state["step"] == 6
    assert os.readlink(part / "checkpoints" / "last") == "000006"
    full = load_file(tmp_path / "full" / "checkpoints" / "000006" / "pretrained_model" / "model.safetensors")
    resumed = load_file(part / "checkpoints" / "000006" / "pretrained_model" / "model.safetensors")
    for key, value in full.items():
        torch.testing.assert_close(resumed[key], value, msg=key)


def lerobot_train(*flags: str) -> subprocess.CompletedProcess:
    """LeRobot's own ``lerobot-train`` in a fresh process, with no plugin flag: discovery must find us."""
    script = shutil.which("lerobot-train", path=str(Path(sys.executable).parent))
    assert script, "lerobot-train is not installed next to this Python"
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run([script, *flags], capture_output=True, text=True, timeout=300, env=env)


def test_lerobot_train_finds_the_plugin_and_we_fine_tune_its_checkpoint(tmp_path, conflicting):
    root = conflicting  # shared, read-only
    out = tmp_path / "lerobot"
    common = ["--dataset.repo_id=local/test", f"--dataset.root={root}", "--steps=2", "--batch_size=4",
              "--num_workers=0", "--save_freq=2", *LEROBOT_TRAIN_QUIET_FLAGS]  # fmt: skip
    done = lerobot_train("--policy.type=bc_rnn", "--policy.device=cpu", "--policy.push_to_hub=false",
                         "--policy.rnn_hidden_dim=16", f"--output_dir={out}", *common)  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    assert json.loads((pretrained / "config.json").read_text())["rnn_hidden_dim"] == 16
    tuned = tmp_path / "tuned"
    args = [
        f"--dataset.root={root}",
        f"--output_dir={tuned}",
        f"--policy.path={pretrained}",
        "--steps=2",
        "--batch_size=4",
        "--save_freq=2",
        "--policy.device=cpu",
    ]
    assert main(["train", *args]) == 0
    assert load(tuned / "checkpoints" / "last" / "pretrained_model")[0].config.rnn_hidden_dim == 16


def test_bad_flags_give_one_line_errors(tmp_path, capsys, conflicting):
    assert main(["train", "--policy.type=bc_rnn", f"--output_dir={tmp_path / 'x'}"]) == 1
    assert "--dataset.root" in capsys.readouterr().err
    root = conflicting  # shared, read-only
    assert (
        main(["train", f"--dataset.root={root}", "--resume=true", f"--output_dir={tmp_path / 'none'}"]) == 1
    )
    assert "no checkpoint" in capsys.readouterr().err


def test_round_datasets_merge_into_the_memory_and_evicted_episodes_are_not_sampled(tmp_path, capsys):
    rng = np.random.default_rng(0)

    def episode(classes):
        n = len(classes)
        return rng.standard_normal((n, STATE), dtype=np.float32), np.zeros((n, ACTION), np.float32), classes

    demos = write_episodes(tmp_path / "round0", [episode([DataClass.DEMO] * 12) for _ in range(2)])
    deployed = [episode([DataClass.ROBOT] * 6 + [DataClass.INTV] * 6) for _ in range(2)]
    round1 = write_episodes(tmp_path / "round1", deployed)
    out = tmp_path / "run"
    args = [
        f"--dataset.roots=[{demos},{round1}]",
        f"--output_dir={out}",
        "--steps=4",
        "--batch_size=8",
        "--save_freq=4",
        "--memory.capacity=2",
        "--policy.rnn_hidden_dim=16",
        *COMMON,
        "--log_freq=1",
    ]
    assert main(["train", *args]) == 0
    assert sorted(np.unique(read_labels(out / "memory").episode_index)) == [0, 1, 2, 3]
    err = capsys.readouterr().err
    assert "2 episodes kept, 2 evicted" in err
    shares = [line for line in err.splitlines() if "loss:" in line]
    assert len(shares) == 4 and all("demo:1.00" in line and "intv:0.00" in line for line in shares)
    records = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [r["steps"] for r in records] == [1, 2, 3, 4] and all(r["demo"] == 1.0 for r in records)


@pytest.mark.slow
def test_lerobot_train_fine_tunes_a_sirius_checkpoint(tmp_path, conflicting):
    root = conflicting  # shared, read-only
    ours = tmp_path / "ours"
    args = [
        f"--dataset.root={root}",
        f"--output_dir={ours}",
        "--steps=2",
        "--batch_size=4",
        "--save_freq=2",
        "--policy.rnn_hidden_dim=16",
        *COMMON,
    ]
    assert main(["train", *args]) == 0
    done = lerobot_train(
        f"--policy.path={ours / 'checkpoints' / 'last' / 'pretrained_model'}",
        "--policy.push_to_hub=false",
        "--dataset.repo_id=local/test",
        f"--dataset.root={root}",
        f"--output_dir={tmp_path / 'lerobot'}",
        "--steps=2",
        "--batch_size=4",
        "--num_workers=0",
        "--save_freq=2",
        *LEROBOT_TRAIN_QUIET_FLAGS,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert (
        tmp_path / "lerobot" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    ).is_file()


def test_camera_policies_get_no_object_state_and_inputs_can_be_named(tmp_path):
    features = {
        **low_dim_features(state_dim=STATE, action_dim=ACTION, success=False),
        "observation.environment_state": {"dtype": "float32", "shape": (5,), "names": None},
        "observation.images.agentview": camera_feature(32, dtype="image"),
    }
    root = write_dataset(tmp_path / "cams", [[DataClass.DEMO] * 8] * 2, features=features)

    def inputs(**options) -> set[str]:
        cfg = TrainConfig(
            dataset=TrainDatasetConfig(root=root),
            policy=BCRNNConfig(device="cpu", push_to_hub=False, rnn_hidden_dim=8, rnn_num_layers=1),
            output_dir=tmp_path / f"run{len(list(tmp_path.iterdir()))}",
            steps=1, batch_size=2, save_freq=1, **options,
        )  # fmt: skip
        return set(json.loads((train(cfg) / "config.json").read_text())["input_features"])

    assert inputs() == {"observation.state", "observation.images.agentview"}
    assert inputs(inputs=["observation.state", "observation.environment_state"]) == {
        "observation.state",
        "observation.environment_state",
    }
    with pytest.raises(SiriusDataError, match="--inputs"):
        inputs(inputs=["observation.images.wrist"])
