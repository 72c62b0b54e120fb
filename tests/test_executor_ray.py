"""The executor's Ray backend on a real Ray instance (2 CPUs) started here: the same four exits as the
local backend, a lost task retried as ``--ray.max_retries`` says, and nothing of Ray left running."""

import os
import signal
import time

from ray_daemons import ONE_AT_A_TIME, left_running, ray_daemons

from lerobot_sirius.executor import Exit, Resources
from lerobot_sirius.executor.ray_engine import RayExecutor
from lerobot_sirius.ray_session import RayConfig, ray_session
from lerobot_sirius.testing.worker_probes import Tally, die_once, nap

pytestmark = ONE_AT_A_TIME


def wait_one(executor: RayExecutor, handle):
    [(done, outcome)] = executor.wait([handle])
    assert done is handle
    return outcome


def test_each_call_ends_finished_failed_lost_or_stopped_on_ray(tmp_path):
    before = ray_daemons()
    with ray_session(RayConfig(num_cpus=2), "--eval.backend=ray") as ray:
        executor = RayExecutor(ray, RayConfig(max_retries=1))
        tally = executor.actor(Tally, (10,), Resources(cpus=1))
        assert [wait_one(executor, executor.call(tally, "add", k)).value for k in (1, 2)] == [11, 13]
        failed = wait_one(executor, executor.call(tally, "fail", "no such file"))
        assert failed.exit is Exit.FAILED and isinstance(failed.exception, ValueError)
        assert "no such file" in failed.error
        pid = wait_one(executor, executor.call(tally, "pid")).value
        call = executor.call(tally, "nap", 60)
        time.sleep(1.0)
        os.kill(pid, signal.SIGKILL)
        assert wait_one(executor, call).exit is Exit.LOST

        retried = wait_one(executor, executor.submit(die_once, (str(tmp_path / "marker"),)))
        assert (retried.exit, retried.value) == (Exit.FINISHED, "second try")
        no_retry = RayExecutor(ray, RayConfig(max_retries=0))
        lost = wait_one(no_retry, no_retry.submit(die_once, (str(tmp_path / "marker2"),)))
        assert lost.exit is Exit.LOST and lost.exit_code() == 1

        sleeper = executor.submit(nap, (60,))
        assert executor.wait([sleeper], timeout=1.0) == []
        executor.stop([sleeper])
        assert wait_one(executor, sleeper).exit is Exit.STOPPED
    assert not left_running(before)
