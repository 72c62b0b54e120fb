"""``lerobot-sirius eval --eval.backend=ray`` on a real Ray instance started by the command (2 CPUs):
the same per-episode outcomes as the local pool for the same seeds, and nothing of Ray left running."""

import json
import os
import subprocess
import sys
from pathlib import Path

from ray_daemons import ONE_AT_A_TIME, left_running, ray_daemons

pytestmark = ONE_AT_A_TIME

ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
# The expert's style is drawn from each trial's seed, so the trials differ in length.
EVAL = ["eval", "--policy.type=expert", "--env.task=Lift", "--eval.n_episodes=4", "--eval.n_workers=2",
        "--eval.seed=20"]  # fmt: skip


def evaluate(out: Path, *flags: str) -> dict:
    command = [sys.executable, "-m", "lerobot_sirius", *EVAL, *flags, f"--output={out}", "--json"]
    done = subprocess.run(command, capture_output=True, text=True, timeout=600, env=ENV)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return json.loads(out.read_text())


def test_ray_workers_give_the_local_pool_episodes(tmp_path):
    before = ray_daemons()
    local = evaluate(tmp_path / "local.json")
    ray = evaluate(tmp_path / "ray.json", "--eval.backend=ray", "--ray.num_cpus=2")
    assert ray["backend"] == "ray" and local["backend"] == "local"
    assert [e["seed"] for e in ray["episodes"]] == [20, 21, 22, 23]
    assert ray["episodes"] == local["episodes"]
    assert len({e["length"] for e in ray["episodes"]}) > 1
    assert not left_running(before)
