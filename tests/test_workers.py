"""Worker processes start from one fork server per command, which keeps the environment it started
with: what a worker needs from its command reaches it as arguments, as it is when the worker starts."""

import os
from pathlib import Path

import pytest

from lerobot_sirius.console import console_mode, setup_console
from lerobot_sirius.rounds.pipeline import run_in_parallel


def report_console(path: str) -> None:
    """In a worker: write down its console mode and its parent process."""
    Path(path).write_text(f"{console_mode()} {os.getppid()}")


@pytest.fixture
def restore_console():
    yield
    setup_console()


def test_each_worker_takes_the_console_its_command_has_when_it_starts_it(tmp_path, restore_console):
    parents = set()
    for mode, verbose, quiet in (("quiet", False, True), ("verbose", True, False), ("normal", False, False)):
        setup_console(verbose=verbose, quiet=quiet)
        out = tmp_path / mode
        run_in_parallel([(report_console, (str(out),)), (report_console, (str(out.with_suffix(".2")),))])
        for path in (out, out.with_suffix(".2")):
            seen, parent = path.read_text().split()
            assert seen == mode
            parents.add(int(parent))
    # All six forked by one server that outlives each call, not by this process.
    assert len(parents) == 1 and os.getpid() not in parents
