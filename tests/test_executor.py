"""The one way this package runs work in other processes (``lerobot_sirius.executor``), on its local
backend: what each of the four exits means, and the signal rules (SIGTERM, SIGKILL; Ctrl-C is tested
through the commands that use it, in test_eval, test_parallel_recording and test_stopping)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from process_groups import group_gone, wait_for_output

from lerobot_sirius.executor import Exit
from lerobot_sirius.executor.local import LocalExecutor
from lerobot_sirius.testing.worker_probes import Tally, deaf_sleep, double, fail, sleep_then_note


def wait_one(executor: LocalExecutor, handle):
    [(done, outcome)] = executor.wait([handle])
    assert done is handle
    return outcome


def test_each_call_ends_finished_failed_lost_or_stopped(tmp_path):
    executor = LocalExecutor(grace_s=1.0)
    assert wait_one(executor, executor.submit(double, (21,))).value == 42
    failed = wait_one(executor, executor.submit(fail, ("no such file",)))
    assert failed.exit is Exit.FAILED and failed.error == "ValueError: no such file"
    assert isinstance(failed.exception, ValueError) and failed.exit_code() == 1

    tally = executor.actor(Tally, (10,))
    assert [wait_one(executor, executor.call(tally, "add", k)).value for k in (1, 2, 3)] == [11, 13, 16]
    pid = wait_one(executor, executor.call(tally, "pid")).value
    call = executor.call(tally, "nap", 60)
    os.kill(pid, signal.SIGKILL)
    lost = wait_one(executor, call)
    assert lost.exit is Exit.LOST and "killed by SIGKILL" in lost.error

    note = tmp_path / "note"
    sleeper = executor.submit(sleep_then_note, (60, str(note)))
    assert executor.wait([sleeper], timeout=0.5) == []
    time.sleep(1.0)  # past the worker's start
    os.kill(sleeper.worker.pid, signal.SIGTERM)
    stopped = wait_one(executor, sleeper)
    assert (stopped.exit, stopped.signal, stopped.exit_code()) == (Exit.STOPPED, "SIGTERM", 143)
    assert note.read_text() == "stopped cleanly"

    deaf = executor.submit(deaf_sleep, (60,))
    time.sleep(1.0)
    start = time.monotonic()
    executor.stop([deaf])
    assert deaf.worker.process.exitcode == -signal.SIGKILL and time.monotonic() - start < 5


def worker_pids(parent: int) -> list[int]:
    """Processes whose parent's parent is ``parent``: a command's fork-server children."""
    ppid = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError):
                continue
    server = [p for p, q in ppid.items() if q == parent]
    return [p for p, q in ppid.items() if q in server]


@pytest.mark.timeout(600)
def test_an_evaluation_worker_killed_mid_episode_is_replaced_and_its_seed_run_again(tmp_path):
    """SIGKILL to one of two evaluation workers while it runs an episode: the episode runs again on a
    new worker, and the per-seed outcomes are those of a run nobody disturbed."""
    env = {**os.environ, "MUJOCO_GL": "osmesa", "HF_HUB_OFFLINE": "1"}
    argv = [sys.executable, "-m", "lerobot_sirius", "eval", "--policy.type=expert", "--env.task=Lift",
            "--eval.n_episodes=6", "--eval.n_workers=2", "--eval.seed=30"]  # fmt: skip
    stderr = tmp_path / "stderr"
    with open(stderr, "w") as err:
        proc = subprocess.Popen([*argv, f"--output={tmp_path / 'killed.json'}"], stdout=subprocess.DEVNULL,
                                stderr=err, start_new_session=True, env=env)  # fmt: skip
    try:
        wait_for_output(proc, stderr, r" [1-9]/6 ", timeout=300)
        workers = worker_pids(proc.pid)
        assert len(workers) == 2, workers
        os.kill(workers[0], signal.SIGKILL)
        assert proc.wait(timeout=300) == 0, stderr.read_text()[-1500:]
    finally:
        if not group_gone(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    calm = subprocess.run(
        [*argv, f"--output={tmp_path / 'calm.json'}"], capture_output=True, env=env, timeout=300
    )
    assert calm.returncode == 0, calm.stderr[-1500:]
    killed, undisturbed = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("killed", "calm"))
    assert [e["seed"] for e in killed["episodes"]] == list(range(30, 36))
    assert killed["episodes"] == undisturbed["episodes"]
    assert (killed["reruns_after_lost_worker"], undisturbed["reruns_after_lost_worker"]) == (1, 0)
