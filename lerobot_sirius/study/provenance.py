"""Which study a result belongs to, and where and from what code it came: the config's sha256 that
decides whether an archive is this study's (docs/study.md, "Sittings"), the machine, and the commit.

Stage runners, the archive and the partial store import this module alone, not the report's
statistics or its rendering.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import subprocess
from pathlib import Path

import draccus

from lerobot_sirius.compat import NEW_CONFIG_FIELD_DEFAULTS
from lerobot_sirius.recording.config import FleetConfig
from lerobot_sirius.rounds.config import RoundsRiskConfig
from lerobot_sirius.study.config import StudyConfig
from lerobot_sirius.teleop.simulated import SimulatedOperatorConfig

# Settings that change how or where a study runs, not what it computes: left out of the config's
# hash (``base.pace`` only feeds the banner's run-time estimate).
RUN_CONTROLS = (
    "jobs", "launcher", "ray", "only", "dry_run", "report_only", "archive", "partial_store", "storage",
    "output_dir",
    "base.output_dir", "base.pace", "base.deployment.workers",
)  # fmt: skip


def encoded_default(config: type, name: str | None = None) -> object:
    """A config's default (or one field's default) as the hash sees it: encoded, through JSON."""
    value = config() if name is None else {f.name: f for f in dataclasses.fields(config)}[name].default
    return json.loads(json.dumps(draccus.encode(value), default=str))


# Settings added after studies were archived, with the value that computes what a study computed before
# they existed: left out of the hash while they hold it, so those archives stay valid (a test checks
# the committed archive against its config).
ADDED_SETTINGS: dict[str, object] = {
    "base.train.epochs": None, "base.train.max_steps": None, "base.eval.last_k": 3,
    "base.risk": encoded_default(RoundsRiskConfig),
    "base.teleop.attention": encoded_default(SimulatedOperatorConfig, "attention"),
    "base.teleop.attention_frames": encoded_default(SimulatedOperatorConfig, "attention_frames"),
    "base.fleet": encoded_default(FleetConfig),
}  # fmt: skip


def without_release_fields(tree: object) -> object:
    """``tree`` without the fields only LeRobot 0.7's config classes have, where they hold their
    defaults (``compat.NEW_CONFIG_FIELD_DEFAULTS``), so a config hashes alike under both releases."""
    if isinstance(tree, list):
        return [without_release_fields(v) for v in tree]
    if not isinstance(tree, dict):
        return tree
    return {
        k: without_release_fields(v)
        for k, v in tree.items()
        if not (k in NEW_CONFIG_FIELD_DEFAULTS and v == NEW_CONFIG_FIELD_DEFAULTS[k])
    }


def config_identity(cfg: StudyConfig) -> tuple[dict, str]:
    """The config as JSON, and the sha256 of everything in it but ``RUN_CONTROLS``, the
    ``ADDED_SETTINGS`` that hold their neutral value, and the fields of one LeRobot release only."""
    encoded = json.loads(json.dumps(draccus.encode(cfg), default=str))
    kept = without_release_fields(encoded)
    for dotted in (*RUN_CONTROLS, *ADDED_SETTINGS):
        *parents, key = dotted.split(".")
        group = kept
        for name in parents:
            group = group.get(name, {})
        if dotted in RUN_CONTROLS or group.get(key) == ADDED_SETTINGS[dotted]:
            group.pop(key, None)
    digest = hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()
    return encoded, digest


def machine() -> str:
    """The CPU model, cores and platform of this machine: a training on another CPU model need not
    reproduce bit for bit, so each stage's marker names where it ran."""
    cpuinfo = Path("/proc/cpuinfo")
    names = [line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines()
             if line.startswith("model name")] if cpuinfo.is_file() else []  # fmt: skip
    model = names[0] if names else platform.processor() or platform.machine()
    return f"{model} ({platform.machine()}), {len(os.sched_getaffinity(0))} cores, {platform.platform()}"


def commit() -> str | None:
    """The git commit of the code that wrote the report (None outside a git checkout)."""
    here = Path(__file__).resolve().parent
    done = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() if done.returncode == 0 else None
