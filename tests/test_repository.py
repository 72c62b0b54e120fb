"""A fresh clone is usable as the README says: nothing machine-specific is tracked, set-up can start."""

import importlib
import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SETUP_COMMENT = "# set up"


def readme_setup_line(readme: Path) -> str:
    """The command under the README's ``# set up`` comment, in its first bash block."""
    block = re.search(r"```bash\n(.*?)```", readme.read_text(), re.S)
    assert block, f"{readme}: no bash block"
    lines = block.group(1).splitlines()
    starts = [i for i, line in enumerate(lines) if line.startswith(SETUP_COMMENT)]
    assert starts, f"{readme}: the first bash block has no '{SETUP_COMMENT}' comment"
    return lines[starts[0] + 1].strip()


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("needs git and a git checkout")
    target = tmp_path_factory.mktemp("clone") / "lerobot-sirius"
    subprocess.run(["git", "clone", "-q", str(REPO), str(target)], check=True, timeout=120)
    return target


def test_clone_has_no_link_out_of_the_tree(clone):
    outside = []
    for path in clone.rglob("*"):
        if ".git" in path.relative_to(clone).parts or not path.is_symlink():
            continue
        resolved = (path.parent / os.readlink(path)).resolve()
        if not resolved.is_relative_to(clone.resolve()):
            outside.append(f"{path.relative_to(clone)} -> {os.readlink(path)}")
    assert not outside, f"tracked links point outside the repository: {outside}"


def test_readme_setup_first_step_succeeds_in_a_fresh_clone(clone):
    first_step = readme_setup_line(clone / "README.md").split("&&")[0].strip()
    argv = shlex.split(first_step)
    assert argv[:2] == ["python3.11", "-m"], f"unexpected set-up command: {first_step}"
    if shutil.which(argv[0]) is None:
        pytest.skip(f"{argv[0]} is not on PATH")
    result = subprocess.run(argv, cwd=clone, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"{first_step!r} failed in a fresh clone: {result.stderr.strip()}"


def test_every_test_ci_leaves_out_under_lerobot_07_exists():
    """pytest ignores a ``--deselect`` that matches nothing, so a renamed test would silently run
    under 0.7 after all, or a typo hide that the list is stale."""
    script = (REPO / ".ci" / "run").read_text()
    listed = re.search(r"^slowest=\((.*?)^\)", script, re.S | re.M)
    assert listed, ".ci/run: no slowest=(...) list"
    names = listed.group(1).split()
    assert names
    for name in names:
        path, _, test = name.partition("::")
        assert (REPO / path).is_file(), f".ci/run names {path}, which does not exist"
        if test:
            assert re.search(rf"^def {re.escape(test)}\(", (REPO / path).read_text(), re.M), (
                f".ci/run names {name}, which does not exist"
            )


def test_every_test_file_that_uses_ray_daemons_runs_with_the_other_ray_files():
    """Its check sees every Ray daemon on the machine, so a Ray test on another pytest-xdist process
    at the same moment would count as a daemon left behind (tests/ray_daemons.py, ``ONE_AT_A_TIME``)."""
    tests = sorted((REPO / "tests").glob("test_*.py"))
    users = [path for path in tests if "\nfrom ray_daemons import" in path.read_text()]
    assert len(users) >= 2
    for path in users:
        module = importlib.import_module(path.stem)
        marks = getattr(module, "pytestmark", [])
        marks = marks if isinstance(marks, list) else [marks]
        groups = [m.args for m in marks if m.name == "xdist_group"]
        assert groups == [("ray",)], f"{path.name}: uses ray_daemons without pytestmark = ONE_AT_A_TIME"


# Package registries and their mirrors: a machine takes these from its own configuration (pip.conf,
# apt's sources), so none may be written into the repository.
REGISTRY_HOST = re.compile(
    r"\b(?:deb|ftp(?:\.[a-z]{2})?|security|snapshot)\.debian\.org\b|\barchive\.ubuntu\.com\b"
    r"|\b(?:test\.)?pypi\.(?:org|python\.org)\b|\bfiles\.pythonhosted\.org\b|\bdownload\.pytorch\.org\b"
    r"|\bregistry\.(?:npmjs\.org|yarnpkg\.com)\b|\b(?:conda|repo)\.anaconda\.(?:org|com)\b"
)


def test_no_package_registry_or_mirror_host_is_written_in_the_repository():
    tracked = subprocess.run(
        ["git", "ls-files", "-z"], cwd=REPO, capture_output=True, text=True, check=True
    ).stdout.split("\0")
    found = []
    for name in filter(None, tracked):
        path = REPO / name
        if path == Path(__file__).resolve() or not path.is_file():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        found += [f"{name}: {m.group(0)}" for m in REGISTRY_HOST.finditer(text)]
    assert not found, f"registry hosts in tracked files: {found}"
