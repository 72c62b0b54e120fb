"""Commands a test started: waiting for their progress, and their process groups (own sessions)."""

import os
import re
import subprocess
import time
from pathlib import Path


def wait_for_output(proc: subprocess.Popen, output: Path, pattern: str, timeout: float) -> None:
    """Wait until the file ``proc`` writes its output to matches ``pattern``; fails, with the output's
    tail, if the command ends first or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while not re.search(pattern, output.read_text()):
        assert proc.poll() is None and time.monotonic() < deadline, output.read_text()[-2000:]
        time.sleep(0.05)


def group_gone(pgid: int) -> bool:
    """No process of group ``pgid`` is left: the command and everything it started have ended."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return True
    return False
