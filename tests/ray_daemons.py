"""Ray's own daemons on this machine: a test's command must leave none of those it started behind."""

import subprocess
import time

import pytest

# How long a finished command's Ray shutdown may take to end its daemons.
SHUTDOWN_S = 15
# ray_daemons() sees every Ray daemon on the machine, so the test files that start Ray mark
# themselves with this: pytest-xdist runs them on one process, one test after the other.
ONE_AT_A_TIME = pytest.mark.xdist_group("ray")


def ray_daemons() -> set[str]:
    """``ps`` lines (pid first) of the raylet and GCS server processes running now."""
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout.splitlines()
    return {line.strip() for line in ps if "raylet" in line or "gcs_server" in line}


def left_running(before: set[str]) -> set[str]:
    """The daemons not in ``before`` still running after up to ``SHUTDOWN_S`` seconds."""
    deadline = time.monotonic() + SHUTDOWN_S
    while (new := ray_daemons() - before) and time.monotonic() < deadline:
        time.sleep(0.5)
    return new
