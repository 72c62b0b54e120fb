"""Which study a result belongs to (``study/provenance.py``): the config's sha256 that decides whether an
archive is this study's, the machine and the commit."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

from lerobot_sirius.commands.study import parse_args
from lerobot_sirius.study.provenance import ADDED_SETTINGS, commit, config_identity, machine

REPO = Path(__file__).resolve().parents[1]
CONFIG = f"--config_path={REPO / 'configs' / 'study_tiny.yaml'}"


def digest(*flags: str) -> str:
    return config_identity(parse_args([CONFIG, *flags]))[1]


def test_the_digest_ignores_how_and_where_a_study_runs_and_follows_what_it_computes(tmp_path):
    base = digest(f"--output_dir={tmp_path / 'a'}")
    controls = [f"--output_dir={tmp_path / 'b'}", "--jobs=1", f"--archive={tmp_path / 'archive'}",
                f"--partial_store={tmp_path / 'store'}", "--only=sirius_seed_0", "--dry_run=true",
                "--report_only=true", "--base.pace.env_steps_per_s=3.0"]  # fmt: skip
    assert digest(*controls) == base
    assert len(base) == 64 and int(base, 16) >= 0
    assert digest(f"--output_dir={tmp_path / 'a'}", "--base.train.steps=21") != base
    assert digest(f"--output_dir={tmp_path / 'a'}", "--seeds=[0,1,2]") != base


def test_a_setting_added_later_counts_only_away_from_its_neutral_value(tmp_path):
    """``base.eval.last_k`` came after archives were written: at its neutral 3 the digest is the one
    those archives hold; any other value is another study."""
    assert ADDED_SETTINGS["base.eval.last_k"] == 3
    out = f"--output_dir={tmp_path}"
    assert digest(out, "--base.eval.last_k=3") == digest(out)
    assert digest(out, "--base.eval.last_k=2") != digest(out)


def test_the_machine_and_the_commit_name_where_and_from_what_a_result_came(tmp_path):
    assert f"{len(os.sched_getaffinity(0))} cores" in machine()
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    assert commit() == head.stdout.strip() and len(commit()) == 40
