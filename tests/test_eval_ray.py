"""``lerobot-sirius eval --eval.backend=ray`` on a real Ray instance started by the command (2 CPUs),
and on a two-node cluster whose actors cannot see the policy's path and lose one of their own: the
same per-episode outcomes as the local pool for the same seeds, and nothing of Ray left running."""

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from process_groups import wait_for_output
from ray_daemons import ONE_AT_A_TIME, left_running, ray_daemons
from test_eval import tiny_trained_policy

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


def actor_pids() -> list[int]:
    """Ray's evaluation actors on this machine, by their process titles."""
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout.splitlines()
    return [int(line.split()[0]) for line in ps if "ray::EpisodeWorker" in line]


@pytest.mark.timeout(1200)
def test_on_two_nodes_the_policy_is_shipped_and_a_killed_actor_keeps_the_local_pools_outcomes(tmp_path):
    """A two-node cluster (``ray.cluster_utils.Cluster``, the driver on a third node) whose workers run
    in another folder than the driver, which names the policy by a relative path: the actors get its
    files through the object store. One actor is killed mid-evaluation; the 20 per-seed outcomes are
    the local pool's."""
    from ray.cluster_utils import Cluster

    driver = tmp_path / "driver"
    tiny_trained_policy(driver / "policy")
    flags = ["eval", "--policy.path=policy", "--env.task=Lift", "--env.episode_length=40",
             "--eval.n_episodes=20", "--eval.n_workers=2", "--eval.seed=40"]  # fmt: skip
    command = [sys.executable, "-m", "lerobot_sirius", *flags]
    local = subprocess.run(
        [*command, "--output=local.json"], cwd=driver, capture_output=True, env=ENV, timeout=600
    )
    assert local.returncode == 0, local.stderr[-2000:]
    before = ray_daemons()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    stderr = tmp_path / "stderr"
    try:
        for _ in range(2):
            cluster.add_node(num_cpus=1, env_vars=ENV)
        ray_flags = ["--eval.backend=ray", f"--ray.address={cluster.address}", "--output=ray.json"]
        with open(stderr, "w") as err:
            proc = subprocess.Popen(
                [*command, *ray_flags], cwd=driver, stdout=subprocess.DEVNULL, stderr=err, env=ENV
            )
        wait_for_output(proc, stderr, r" [1-9]/20 ", timeout=600)
        os.kill(actor_pids()[0], signal.SIGKILL)
        assert proc.wait(timeout=600) == 0, stderr.read_text()[-2000:]
    finally:
        cluster.shutdown()
    local_run, ray_run = (json.loads((driver / name).read_text()) for name in ("local.json", "ray.json"))
    assert [e["seed"] for e in ray_run["episodes"]] == list(range(40, 60))
    assert ray_run["episodes"] == local_run["episodes"]
    assert ray_run["reruns_after_lost_worker"] == 1
    assert not left_running(before)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_mid_evaluation_on_ray_stops_it_with_one_line_and_leaves_nothing_of_ray(tmp_path, sig):
    """The Ray backend under the signal rules of the local pool (tests/test_eval.py): SIGINT to the
    command's process group as Ctrl-C sends it, SIGTERM to the command alone; it prints one line, exits
    with the signal's code, and the Ray instance it started is gone."""
    before, stderr = ray_daemons(), tmp_path / "stderr"
    argv = [*EVAL[:3], "--eval.n_episodes=40", "--eval.n_workers=2", "--eval.backend=ray", "--ray.num_cpus=2"]
    with open(stderr, "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "lerobot_sirius", *argv], stdout=subprocess.DEVNULL,
                                stderr=err, start_new_session=True, env=ENV)  # fmt: skip
    try:
        wait_for_output(proc, stderr, r" [1-9]\d*/40 ", timeout=300)
        os.killpg(proc.pid, sig) if sig == signal.SIGINT else os.kill(proc.pid, sig)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    last = stderr.read_text().strip().splitlines()[-1]
    assert code == {signal.SIGTERM: 143, signal.SIGINT: 130}[sig], stderr.read_text()[-1500:]
    assert last == f"lerobot-sirius eval: stopped by {sig.name}; run the same command again to resume"
    assert "Traceback" not in stderr.read_text()
    assert not left_running(before)
