"""Training on several processes (torchrun, gloo on this CPU): each process draws its own part of one
global stream of weighted windows, one process logs and saves, and a resumed run continues the stream."""

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.data.sampler import SiriusSampler
from lerobot_sirius.data.weighting import WeightingConfig
from lerobot_sirius.testing.datasets import Episode, write_dataset

D, R, I = DataClass.DEMO, DataClass.ROBOT, DataClass.INTV
PROBE = Path(__file__).with_name("distributed_probe.py")
BATCH, STEPS, SEQ, SEED = 32, 6, 10, 1000  # the probe's batch, steps drawn; bc_rnn's window; train's seed


def torchrun(*args: str, timeout: int = 300) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", *args]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return done


@pytest.fixture(scope="module")
def root(tmp_path_factory) -> Path:
    episodes = [Episode([D] * 30) for _ in range(4)]
    episodes += [Episode([R] * 20 + [I] * 8 + [R] * 12, round=1, success=True) for _ in range(6)]
    return write_dataset(tmp_path_factory.mktemp("dist") / "ds", episodes)


def global_stream(root: Path) -> tuple[SiriusSampler, np.ndarray]:
    """The one-process stream of window starts that two processes share out between them."""
    labels = read_labels(root)
    per_process = BATCH * math.ceil(len(labels) / BATCH)
    sampler = SiriusSampler(labels, WeightingConfig(), seq_length=SEQ, num_samples=2 * per_process, seed=SEED)
    return sampler, sampler.epoch_draws(0)


def probe(root: Path, out: Path, dump: Path, resume: bool) -> dict[int, dict]:
    dump.mkdir(parents=True, exist_ok=True)
    flags = [str(root), str(out), str(STEPS), str(BATCH), "true" if resume else "false", str(dump)]
    torchrun(str(PROBE), *flags)
    return {r: json.loads((dump / f"rank{r}.json").read_text()) for r in (0, 1)}


def test_two_processes_draw_distinct_shares_of_one_stream_that_follow_the_targets(root, tmp_path):
    drawn = probe(root, tmp_path / "never_written", tmp_path / "draws", resume=False)
    first = {r: np.array(d["indices"]).ravel() for r, d in drawn.items()}
    assert not np.array_equal(first[0], first[1])
    sampler, stream = global_stream(root)
    for r in (0, 1):
        np.testing.assert_array_equal(first[r], stream[r::2][: STEPS * BATCH])
    both = np.concatenate([first[0], first[1]])
    mass = sampler.class_mass(both)
    np.testing.assert_allclose(mass / mass.sum(), sampler.weights.target, atol=0.06)


def test_a_two_process_run_logs_once_and_resumes_the_same_global_stream(root, tmp_path):
    out = tmp_path / "run"
    entry = ["-m", "lerobot_sirius", "train"]
    flags = [
        f"--dataset.root={root}",
        f"--output_dir={out}",
        "--policy.type=bc_rnn",
        "--policy.device=cpu",
        "--policy.rnn_hidden_dim=8",
        "--policy.rnn_num_layers=1",
        f"--batch_size={BATCH}",
        "--steps=4",
        "--save_freq=4",
        "--log_freq=2",
    ]
    done = torchrun(*entry, *flags)
    assert done.stdout.count("pretrained_model") == 1  # printed by the main process only
    logs = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [log["steps"] for log in logs] == [2, 4] and {log["processes"] for log in logs} == {2}
    assert logs[-1]["samples"] == 4 * BATCH * 2
    drawn = probe(root, out, tmp_path / "resumed", resume=True)
    _, stream = global_stream(root)
    for r in (0, 1):
        assert drawn[r]["step"] == 4
        resumed = np.array(drawn[r]["indices"]).ravel()
        np.testing.assert_array_equal(resumed, stream[r::2][4 * BATCH : (4 + STEPS) * BATCH])
    torchrun(*entry, *[f for f in flags if not f.startswith("--steps")], "--steps=8", "--resume=true")
    logs = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    assert [log["steps"] for log in logs] == [2, 4, 6, 8] and {log["processes"] for log in logs} == {2}


def test_rounds_hand_their_training_to_a_launcher(tmp_path):
    config = Path(__file__).resolve().parents[1] / "configs" / "lift_tiny.yaml"
    out = tmp_path / "rounds"
    launcher = f"--train.launcher=[{sys.executable},-m,torch.distributed.run,--standalone,--nproc_per_node=2]"
    command = [
        sys.executable,
        "-m",
        "lerobot_sirius",
        "rounds",
        f"--config_path={config}",
        f"--output_dir={out}",
        "--rounds=1",
        "--rerun=false",
        launcher,
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    for k in (1, 2):
        logs = (out / "policies" / f"policy_{k:03d}" / "train_log.jsonl").read_text().splitlines()
        assert {json.loads(line)["processes"] for line in logs} == {2}
    assert [r["round"] for r in json.loads((out / "results.json").read_text())["rounds"]] == [0, 1]
