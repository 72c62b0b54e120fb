"""Test-wide settings: no network, headless rendering, one thread per process (2-core CI machine),
and ordinary CPU scheduling for the test process."""

import os
import warnings

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")


@pytest.fixture(autouse=True)
def ordinary_scheduling(request):
    """Put the test process back on the ordinary scheduling policy if a test left it real-time.

    A test of the full suite (not yet identified) leaves this process on SCHED_FIFO 99; every process
    started afterwards inherits it, and two real-time training threads on two cores then starve any
    other real-time process of the tests (tests/test_stopping.py's watcher waited 13 s for a core).
    The warning names the test, so the cause can be found.
    """
    yield
    if os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        message = f"{request.node.nodeid} left the test process on a real-time scheduling policy; reset"
        warnings.warn(message, stacklevel=2)
