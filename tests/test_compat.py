"""The two LeRobots (0.4.4 on Python 3.11, 0.7 on 3.12+) meet in ``lerobot_sirius.compat`` alone."""

from __future__ import annotations

import ast
from pathlib import Path

import draccus
import pytest

import lerobot_sirius
from lerobot_sirius import compat
from lerobot_sirius.recording.config import RecordConfig

REPO = Path(__file__).resolve().parents[1]
# Where code that must run on both LeRobots lives; compat.py is the one exemption.
CHECKED = ("lerobot_sirius", "tests", "scripts", "plugin")
COMPAT = REPO / "lerobot_sirius" / "compat.py"


def differing_imports() -> set[tuple[str, str]]:
    """(module, name) pairs that name a LeRobot path one of the two versions lacks."""
    moved = {(module, name) for name, modules in compat.MOVED.items() for module in modules}
    return moved | set(compat.REMOVED)


def in_one_version(module: str) -> bool:
    """Whether ``module`` is (inside) a module that only one of the two releases has."""
    return any(module == m or module.startswith(f"{m}.") for m in compat.ONE_VERSION_MODULES)


def lerobot_imports(path: Path) -> list[tuple[int, str, str]]:
    """(line, module, name) of every ``from lerobot... import name`` in a file, nested ones included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "lerobot":
            found += [(node.lineno, node.module, alias.name) for alias in node.names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name, "") for a in node.names if a.name.split(".")[0] == "lerobot"]
    return found


def test_no_import_outside_compat_names_a_path_that_differs_between_the_versions():
    differing = differing_imports()
    problems = []
    for top in CHECKED:
        for path in sorted((REPO / top).rglob("*.py")):
            if path == COMPAT:
                continue
            for line, module, name in lerobot_imports(path):
                if (module, name) in differing or in_one_version(module):
                    problems.append(f"{path.relative_to(REPO)}:{line}: {module}.{name}")
    assert problems == [], "import these through lerobot_sirius.compat:\n" + "\n".join(problems)


def test_the_check_finds_a_moved_import(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from lerobot.utils.train_utils import update_last_checkpoint\n")
    ((line, module, name),) = lerobot_imports(bad)
    assert (module, name) in differing_imports() and in_one_version(module) and line == 2
    assert not in_one_version("lerobot.datasets.utils")


def test_every_moved_name_resolves_in_the_installed_lerobot():
    for name, modules in compat.MOVED.items():
        assert callable(getattr(compat, name)) or name == "DEFAULT_FEATURES", (name, modules)
    assert "index" in compat.DEFAULT_FEATURES


def test_the_tracker_is_off_unless_asked_for():
    assert compat.TrackerConfig().enable is False


@pytest.mark.parametrize("teleop", ["spacemouse", "keyboard", "gamepad", "so101_leader", "simulated"])
def test_teleop_types_parse_under_the_installed_draccus(teleop):
    lerobot_sirius.plugins.register_all()
    args = [f"--teleop.type={teleop}", "--env.type=robosuite", "--env.task=Lift", "--dataset.root=/tmp/x"]
    args += ["--teleop.port=/dev/ttyACM1"] if teleop.endswith("_leader") else []
    cfg = draccus.parse(RecordConfig, args=args)
    assert cfg.teleop.type == teleop
