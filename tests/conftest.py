"""Test-wide settings: no network, headless rendering, one thread per process (2-core CI machine),
each test file on one pytest-xdist process, ordinary CPU scheduling for the test process, and no
logging to a closed capture stream."""

import logging
import os

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "osmesa")
os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Give every test without an ``xdist_group`` mark its file's group.

    Under ``--dist=loadgroup`` (pyproject.toml) a group runs on one process, so a module fixture is
    built once, as without xdist, and tests that share a machine-wide resource name a group of their
    own (tests/ray_daemons.py).
    """
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(item.path.name))


@pytest.fixture(autouse=True)
def ordinary_scheduling(request):
    """Fail a test that leaves the test process on a real-time scheduling policy, and reset it.

    SVT-AV1 moves the thread that encodes a video to SCHED_FIFO 99 when run as root; every process
    started afterwards would inherit it (docs/architecture.md, "Video encoding as root"). The project
    restores the policy after each of its encoding calls; a failure here names a path that does not.
    """
    yield
    if hasattr(os, "sched_getscheduler") and os.sched_getscheduler(0) != os.SCHED_OTHER:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        pytest.fail(f"{request.node.nodeid} left the test process on a real-time scheduling policy")


@pytest.fixture(autouse=True)
def no_logging_to_closed_streams():
    """Drop logging handlers left on a stream that is now closed.

    A command run in-process under ``capsys`` (``main([...])``) sets LeRobot's console logging up on
    the test's capture stream, which is closed after the test; a later test that logs before running
    a command of its own would print a "Logging error" traceback into its own captured stderr.
    """
    yield
    root = logging.getLogger()
    for handler in list(root.handlers):
        if getattr(getattr(handler, "stream", None), "closed", False):
            root.removeHandler(handler)
