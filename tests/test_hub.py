"""``lerobot-sirius push`` / ``pull``: the real huggingface_hub client against a hub server on loopback."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from hub_server import HubServer, point_client_at, reset_sessions
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import make_pre_post_processors
from round_datasets import write_camera_rounds

from lerobot_sirius.cli import main as cli
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy

TOKEN = "hf_loopback_test_token"
USER = "sirius-tester"


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    return write_camera_rounds(tmp_path_factory.mktemp("hub") / "rounds")


@pytest.fixture
def hub(monkeypatch):
    server = HubServer().start()
    point_client_at(monkeypatch, server.url, TOKEN)
    yield server
    server.stop()
    reset_sessions()


def files_of(folder) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and ".cache" not in p.parts and p.name != "README.md" and p.name != ".gitattributes"
    }


def test_dataset_round_trip_is_identical(root, hub, tmp_path, capsys):
    repo = f"{USER}/square-rounds"
    assert cli(["push", f"--dataset.root={root}", f"--dataset.repo_id={repo}"]) == 0
    assert f"{hub.url}/datasets/{repo}" in capsys.readouterr().out
    pulled = tmp_path / "pulled"
    assert cli(["pull", f"--dataset.repo_id={repo}", f"--dataset.root={pulled}"]) == 0
    expected = {k: v for k, v in files_of(root).items() if not k.startswith("images/")}
    assert files_of(pulled) == expected
    a, b = read_labels(root), read_labels(pulled)
    np.testing.assert_array_equal(a.data_class, b.data_class)
    np.testing.assert_array_equal(a.round, b.round)
    data = sorted((pulled / "data").glob("*/*.parquet"))
    assert pq.read_table(data).column("class").to_pylist() == a.data_class.tolist()
    card = (pulled / "README.md").read_text()
    assert "PREINTV" in card and "intervention ratio" in card and "| 2 | 2 |" in card
    assert json.loads((pulled / "meta" / "info.json").read_text())["features"]["class"]["dtype"] == "int64"


def test_pull_chosen_revision(root, hub, tmp_path, capsys):
    repo = f"{USER}/rev-rounds"
    assert cli(["push", f"--dataset.root={root}", f"--dataset.repo_id={repo}", "--branch=round-2"]) == 0
    state = hub.state.repos[("dataset", repo)]
    assert set(state.branches) == {"main", "round-2"}
    assert "meta/info.json" not in state.resolve("main").files
    pulled = tmp_path / "branch"
    assert cli(["pull", f"--dataset.repo_id={repo}", f"--dataset.root={pulled}", "--revision=round-2"]) == 0
    assert (pulled / "meta" / "info.json").is_file()
    bad_revision = [
        "pull",
        f"--dataset.repo_id={repo}",
        f"--dataset.root={tmp_path / 'x'}",
        "--revision=nope",
    ]
    assert cli(bad_revision) == 1
    assert "no revision 'nope'" in capsys.readouterr().err


def small_bc_rnn(folder) -> BCRNNPolicy:
    torch.manual_seed(0)
    config = BCRNNConfig(
        device="cpu",
        rnn_hidden_dim=16,
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(3,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))},
    )
    policy = BCRNNPolicy(config).eval()
    stats = {
        "observation.state": {"mean": torch.zeros(3), "std": torch.ones(3)},
        "action": {"min": -torch.ones(2), "max": torch.ones(2)},
    }
    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    for part in (policy, pre, post):
        part.save_pretrained(folder)
    return policy


def test_policy_round_trip_loads_the_same_weights(hub, tmp_path):
    folder = tmp_path / "pretrained_model"
    policy = small_bc_rnn(folder)
    repo = f"{USER}/bc-rnn-square"
    assert cli(["push", f"--policy.path={folder}", f"--policy.repo_id={repo}"]) == 0
    pulled = tmp_path / "pulled_policy"
    assert cli(["pull", f"--policy.repo_id={repo}", f"--policy.path={pulled}"]) == 0
    assert files_of(pulled) == files_of(folder)
    loaded = BCRNNPolicy.from_pretrained(pulled)
    for (name, a), (_, b) in zip(policy.state_dict().items(), loaded.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=0, msg=name)


def test_errors_say_what_to_do(root, hub, tmp_path, monkeypatch, capsys):
    missing = f"{USER}/does-not-exist"
    assert cli(["pull", f"--dataset.repo_id={missing}", f"--dataset.root={tmp_path / 'm'}"]) == 1
    assert "not found" in capsys.readouterr().err
    assert cli(["pull", f"--policy.repo_id={missing}", f"--policy.path={tmp_path / 'p'}"]) == 1
    assert f"{missing} not found" in capsys.readouterr().err
    assert cli(["push", f"--policy.path={root}", f"--policy.repo_id={USER}/x"]) == 1
    assert "config.json" in capsys.readouterr().err

    point_client_at(monkeypatch, hub.url, token=None)
    assert cli(["push", f"--dataset.root={root}", f"--dataset.repo_id={USER}/x"]) == 1
    assert "no Hugging Face token" in capsys.readouterr().err

    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", True)
    assert cli(["pull", f"--dataset.repo_id={USER}/x", f"--dataset.root={tmp_path / 'o'}"]) == 1
    assert "HF_HUB_OFFLINE" in capsys.readouterr().err

    point_client_at(monkeypatch, "http://127.0.0.1:9", TOKEN)
    assert cli(["pull", f"--policy.repo_id={USER}/x", f"--policy.path={tmp_path / 'c'}"]) == 1
    assert "cannot reach http://127.0.0.1:9" in capsys.readouterr().err
    assert cli(["pull", f"--dataset.repo_id={USER}/x", f"--dataset.root={tmp_path / 'd'}"]) == 1
    assert "cannot reach http://127.0.0.1:9" in capsys.readouterr().err
