"""``lerobot-sirius eval``: expert and pretrained-policy evaluation, JSON shape, confidence interval."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import make_pre_post_processors
from process_groups import group_gone, wait_for_output

from lerobot_sirius.cli import main as cli_main
from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.evaluation import evaluate, wilson_interval
from lerobot_sirius.experts import make_expert
from lerobot_sirius.policies.bc_rnn.configuration_bc_rnn import BCRNNConfig
from lerobot_sirius.policies.bc_rnn.modeling_bc_rnn import BCRNNPolicy

EPISODE_KEYS = {"seed", "success", "length"}


def check_result(result: dict, n: int, seed: int) -> None:
    assert result["n_episodes"] == n
    assert [e["seed"] for e in result["episodes"]] == list(range(seed, seed + n))
    assert all(set(e) == EPISODE_KEYS for e in result["episodes"])
    successes = sum(e["success"] for e in result["episodes"])
    assert result["success_rate"] == successes / n
    low, high = result["success_ci95"]
    assert 0.0 <= low <= result["success_rate"] <= high <= 1.0
    assert result["mean_episode_length"] == np.mean([e["length"] for e in result["episodes"]])
    json.dumps(result)


def test_cli_expert_json_over_two_workers(capsys):
    argv = [
        "eval",
        "--policy.type=expert",
        "--env.task=Lift",
        "--eval.n_episodes=2",
        "--eval.n_workers=2",
        "--eval.seed=10",
        "--json",
    ]
    assert cli_main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    check_result(result, n=2, seed=10)
    assert result["policy"] == "expert" and result["success_rate"] == 1.0
    assert all(e["length"] < result["horizon"] for e in result["episodes"])


def tiny_trained_policy(path, steps: int = 5) -> None:
    """A small bc_rnn fitted for a few steps on windows of one Lift expert episode, saved LeRobot-style."""
    env, expert = RobosuiteEnv(task="Lift"), make_expert("Lift")
    obs, _ = env.reset(seed=0)
    expert.reset(0)
    states, actions = [], []
    for _ in range(30):
        action = expert.act(env)
        states.append(obs["agent_pos"])
        actions.append(action)
        obs, *_ = env.step(action)
    states, actions = torch.from_numpy(np.array(states)), torch.from_numpy(np.array(actions))
    config = BCRNNConfig(
        device="cpu",
        rnn_hidden_dim=16,
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(9,))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(7,))},
    )
    policy = BCRNNPolicy(config)
    stats = {
        "observation.state": {"mean": states.mean(0), "std": states.std(0) + 1e-3},
        "action": {"min": -torch.ones(7), "max": torch.ones(7)},
    }
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    optimizer = torch.optim.Adam(policy.parameters(), lr=1e-3)
    windows = torch.stack([torch.arange(i, i + config.seq_length) for i in range(0, 20, 5)])
    batch = pre({"observation.state": states[windows], "action": actions[windows]})
    batch["action_is_pad"] = torch.zeros(windows.shape, dtype=torch.bool)
    for _ in range(steps):
        loss, _ = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    policy.save_pretrained(path)
    pre.save_pretrained(path)
    post.save_pretrained(path)


def test_eval_on_a_tiny_trained_policy_returns_well_formed_json(tmp_path, capsys):
    tiny_trained_policy(tmp_path / "policy")
    argv = [
        "eval",
        f"--policy.path={tmp_path / 'policy'}",
        "--env.type=robosuite",
        "--env.task=Lift",
        "--env.episode_length=15",
        "--eval.n_episodes=2",
        "--eval.seed=3",
        f"--output={tmp_path / 'out.json'}",
        "--json",
    ]
    assert cli_main(argv) == 0
    printed = json.loads(capsys.readouterr().out)
    check_result(printed, n=2, seed=3)
    assert printed == json.loads((tmp_path / "out.json").read_text())
    assert printed["policy"] == str(tmp_path / "policy")
    assert all(e["length"] == 15 and e["success"] is False for e in printed["episodes"])


def test_a_checkpoint_missing_weights_loads_with_a_warning_naming_them(tmp_path, capsys):
    """LeRobot loads weights with ``strict=False``: a parameter the file lacks keeps its initial value,
    and the warning must name it (and any key the policy does not use)."""
    from safetensors.torch import load_file, save_file

    tiny_trained_policy(tmp_path / "policy")
    weights = tmp_path / "policy" / "model.safetensors"
    state = load_file(str(weights))
    dropped = sorted(state)[0]
    state["stray.weight"] = state.pop(dropped)
    save_file(state, str(weights))
    argv = ["eval", f"--policy.path={tmp_path / 'policy'}", "--env.task=Lift", "--env.episode_length=2",
            "--eval.n_episodes=1", "--eval.n_workers=1"]  # fmt: skip
    assert cli_main(argv) == 0
    err = capsys.readouterr().err
    assert re.search(rf"Missing key\(s\) when loading model: .*{re.escape(dropped)}", err), err[-2000:]
    assert re.search(r"Unexpected key\(s\) when loading model: .*stray\.weight", err), err[-2000:]


def test_missing_policy_is_a_one_line_error(tmp_path, capsys):
    assert cli_main(["eval", "--env.task=Lift"]) == 1
    assert cli_main(["eval", f"--policy.path={tmp_path}", "--env.task=Lift"]) == 1
    err = capsys.readouterr().err
    assert "--policy.path=DIR" in err and f"--policy.path={tmp_path}: no config.json" in err


def test_wilson_interval_bounds():
    assert wilson_interval(0, 50)[0] == 0.0 and 0.0 < wilson_interval(0, 50)[1] < 0.1
    assert wilson_interval(50, 50)[1] == 1.0 and 0.9 < wilson_interval(50, 50)[0] < 1.0
    low, high = wilson_interval(25, 50)
    assert low == pytest.approx(1 - high) and 0.35 < low < 0.37


def test_python_entry_point_matches_cli_seeds():
    result = evaluate("Lift", n_episodes=1, n_workers=1, seed=10)
    assert result["episodes"][0]["seed"] == 10 and result["episodes"][0]["success"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_episode_stops_a_two_worker_eval_and_leaves_no_process(tmp_path, sig):
    """The signal lands while both pool workers run an episode (one has already finished): SIGINT to
    the whole process group, as a terminal's Ctrl-C sends it, SIGTERM to the command alone, as ``kill``
    or a study stopping its stages sends it. The command prints one line and exits with the signal's
    code, and its fork server and workers are gone."""
    argv = ["eval", "--policy.type=expert", "--env.task=Lift", "--eval.n_episodes=40", "--eval.n_workers=2"]
    stderr = tmp_path / "stderr"
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    with open(stderr, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "lerobot_sirius", *argv], stdout=subprocess.DEVNULL,
                                stderr=err, start_new_session=True, env=env)  # fmt: skip
    try:
        wait_for_output(proc, stderr, r" [1-9]\d*/40 ", timeout=180)
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else os.kill(proc.pid, sig)
        code = proc.wait(timeout=30)
        gone = time.monotonic() + 10
        while not group_gone(proc.pid) and time.monotonic() < gone:
            time.sleep(0.1)
        last = stderr.read_text().strip().splitlines()[-1]
        assert code == {signal.SIGTERM: 143, signal.SIGINT: 130}[sig], stderr.read_text()[-1500:]
        assert last == f"lerobot-sirius eval: stopped by {sig.name}; run the same command again to resume"
        text = stderr.read_text()  # no worker's traceback, no leaked semaphore or shared memory
        assert "Traceback" not in text and "leaked" not in text, text[-2000:]
        assert group_gone(proc.pid)
    finally:
        if not group_gone(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
