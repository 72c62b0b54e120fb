"""A round dataset and a ``pretrained_model`` written under one LeRobot (0.4.4 or 0.7) are read under
the other. The other version's interpreter is ``SIRIUS_OTHER_PYTHON`` (``.ci/run`` sets it, each
environment pointing at the other's); without it these tests are skipped."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import cross_version_probe as probe
import pytest

from lerobot_sirius.compat import LEROBOT_VERSION

OTHER_PYTHON = os.environ.get("SIRIUS_OTHER_PYTHON")
pytestmark = pytest.mark.skipif(
    not OTHER_PYTHON, reason="SIRIUS_OTHER_PYTHON (the other LeRobot's python, set by .ci/run) is not set"
)
REPO = Path(__file__).resolve().parents[1]


def other(command: str, folder: Path) -> dict:
    """Run the probe under the other LeRobot, on this checkout of the package."""
    env = {**os.environ, "PYTHONPATH": f"{REPO}{os.pathsep}{REPO / 'tests'}"}
    done = subprocess.run(
        [OTHER_PYTHON, str(REPO / "tests" / "cross_version_probe.py"), command, str(folder)],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("writer", ["here", "other"])
def test_a_round_dataset_and_a_policy_cross_versions(tmp_path, writer):
    written = other("write", tmp_path) if writer == "other" else probe.write(tmp_path)
    here, there = probe.read(tmp_path), other("read", tmp_path)
    assert here["lerobot"] == str(LEROBOT_VERSION) != there["lerobot"]
    assert written["lerobot"] == (there if writer == "other" else here)["lerobot"]
    for result in (here, there):
        assert result["frames"] == 18 and result["rounds"] == [1]
        assert result["classes"][:10] == [1, 1, 1, 3, 3, 3, 2, 2, 2, 2] and result["classes"][10:] == [1] * 8
        assert result["image_shape"] == [3, 64, 64] and result["policy_type"] == "bc_rnn"
    assert here["actions"] == there["actions"]
    assert here["action"] == pytest.approx(there["action"], abs=1e-3)
