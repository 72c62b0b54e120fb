"""``lerobot-sirius study --storage``: stages whose nodes share no disk meet through a storage URI.

A stage on another node's working copy (``LEROBOT_SIRIUS_NODE_DIR``) fetches what it needs and puts
what it made; the driver fetches every ended stage, so its output folder and figures are those of a
study run in one folder. On a real two-node Ray cluster (``ray.cluster_utils.Cluster``, the driver on
a third node) with a worker killed mid-stage, the study still gives those figures. The Hub kind of
storage round-trips a stage folder through a loopback Hub server.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hub_server import HubServer, point_client_at, reset_sessions
from ray_daemons import ONE_AT_A_TIME, left_running, ray_daemons

from lerobot_sirius.cli import main
from lerobot_sirius.study.plan import Kind, Part, Stage
from lerobot_sirius.study.storage import FETCHED_FILE, NODE_DIR_ENV, StageStorage

pytestmark = ONE_AT_A_TIME

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "study_tiny.yaml"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
# The Sirius run of seed 0 and the warm start it needs, small enough for the default suite.
TWO_STAGES = ["--only=sirius_seed_0", "--base.warm_start.num_demos=2", "--base.eval.n_episodes=1"]


def study(out: Path, *flags: str, env: dict | None = None) -> subprocess.CompletedProcess:
    command = [
        sys.executable,
        "-m",
        "lerobot_sirius",
        "study",
        f"--config_path={TINY}",
        f"--output_dir={out}",
    ]
    done = subprocess.run([*command, *TWO_STAGES, *flags], capture_output=True, text=True, timeout=900,
                          env={**ENV, **(env or {})})  # fmt: skip
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return done


def figures(out: Path) -> dict:
    summary = json.loads((out / "study.json").read_text())
    return {key: summary[key] for key in ("config_sha256", "methods", "ablations", "measured_seed_sd")}


def texts(folder: Path) -> str:
    return "".join(p.read_text() for p in [*folder.rglob("*.json"), *folder.rglob("*.jsonl")])


@pytest.fixture(scope="module")
def one_folder(tmp_path_factory) -> Path:
    """The two stages run in one output folder, without storage."""
    out = tmp_path_factory.mktemp("plain") / "study"
    study(out)
    return out


def test_stages_on_other_nodes_meet_through_the_storage_and_give_one_folders_figures(one_folder, tmp_path):
    driver, storage, node = tmp_path / "driver" / "study", tmp_path / "storage", tmp_path / "node_a"
    done = study(driver, f"--storage=file://{storage}", env={NODE_DIR_ENV: str(node)})
    assert f"stages meet through --storage=file://{storage}" in done.stdout
    assert figures(driver) == figures(one_folder)
    assert sorted(p.name for p in (storage / "manifests").iterdir()) == [
        "sirius_seed_0.json", "warm_start_seed_0.json"
    ]  # fmt: skip
    assert (node / "study" / "runs" / "sirius_seed_0" / "stages").is_dir()  # the stage ran there
    assert str(node) not in texts(driver / "runs") + texts(driver / "stages")  # paths moved to the driver's
    assert (
        driver / "runs" / "sirius_seed_0" / "policies" / "policy_001" / "checkpoints" / "last"
    ).is_symlink()

    # A fresh node with nothing on its disk runs Sirius again from the warm start the storage holds.
    marker = driver / "stages" / "sirius_seed_0.json"
    marker.unlink()
    fresh = tmp_path / "node_b"
    study(driver, f"--storage={storage}", env={NODE_DIR_ENV: str(fresh)})
    assert (fresh / "study" / "runs" / "warm_start_seed_0" / FETCHED_FILE).is_file()
    assert (fresh / "study" / "logs" / "warm_start_seed_0.log").read_text().count(
        "(pid "
    ) == 1  # fetched, not rerun
    assert figures(driver) == figures(one_folder)


def test_a_bad_storage_is_one_line(tmp_path, capsys):
    for uri, message in [
        ("nosuch://bucket/study", "--storage=nosuch://bucket/study: Protocol not known: nosuch"),
        ("hf://models/user/name", "--storage=hf://models/user/name: give a dataset repo, hf://datasets/USER/NAME"),
    ]:  # fmt: skip
        code = main(
            ["study", f"--config_path={TINY}", f"--output_dir={tmp_path}", f"--storage={uri}", "--dry_run"]
        )
        err = capsys.readouterr().err
        assert code == 1 and message in err and len(err.strip().splitlines()) == 1, err


def start_pid(log: Path) -> int | None:
    found = re.findall(r"\(pid (\d+)\)", log.read_text()) if log.is_file() else []
    return int(found[0]) if found else None


@pytest.mark.timeout(1200)
def test_on_a_two_node_ray_cluster_without_a_shared_disk_a_killed_stage_is_retried(one_folder, tmp_path):
    from ray.cluster_utils import Cluster

    before = ray_daemons()
    nodes = [tmp_path / "node_a", tmp_path / "node_b"]
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    try:
        for node in nodes:
            cluster.add_node(num_cpus=1, env_vars={NODE_DIR_ENV: str(node), **ENV})
        driver, storage = tmp_path / "driver" / "study", tmp_path / "storage"
        command = [sys.executable, "-m", "lerobot_sirius", "study", f"--config_path={TINY}",
                   f"--output_dir={driver}", *TWO_STAGES, "--launcher=ray",
                   f"--ray.address={cluster.address}", f"--storage={storage}"]  # fmt: skip
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ENV)
        logs = [node / "study" / "logs" / "warm_start_seed_0.log" for node in nodes]
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not any(start_pid(log) for log in logs):
            time.sleep(0.2)
        [pid] = [start_pid(log) for log in logs if start_pid(log)]
        os.kill(pid, signal.SIGKILL)  # the stage's Ray worker, mid-stage
        output = proc.communicate(timeout=900)[0]
        assert proc.returncode == 0, output[-3000:]
    finally:
        cluster.shutdown()
    assert "a task lost with its worker or node is run again up to 1 time(s)" in output
    # The stage's log is on the node that ran it last, and on a node whose stage fetched it as an input.
    starts = {pid for log in logs if log.is_file() for pid in re.findall(r"\(pid (\d+)\)", log.read_text())}
    assert len(starts) == 2  # killed once, run again in a new worker
    assert figures(driver) == figures(one_folder)
    assert not (driver.parent / "node").exists() and all(
        str(n) not in texts(driver / "stages") for n in nodes
    )
    assert not left_running(before)


@pytest.fixture
def hub(monkeypatch):
    server = HubServer().start()
    point_client_at(monkeypatch, server.url, "hf_loopback_test_token")
    yield server
    server.stop()
    reset_sessions()


def test_the_hub_storage_round_trips_a_stage_folder_with_its_links_and_paths(hub, tmp_path):
    stage = Stage("warm_start_seed_0", Part.METHODS, Kind.WARM_START)
    node, driver = tmp_path / "node" / "study", tmp_path / "driver" / "study"
    run = node / "runs" / stage.name
    (run / "policies" / "policy_001" / "checkpoints" / "000020").mkdir(parents=True)
    (run / "policies" / "policy_001" / "checkpoints" / "000020" / "weights.bin").write_bytes(b"\x00\x01")
    (run / "policies" / "policy_001" / "checkpoints" / "last").symlink_to("000020")
    (run / "stages").mkdir()
    (run / "stages" / "eval_policy_1.json").write_text(json.dumps({"policy": str(run / "policies")}))
    (node / "logs").mkdir()
    (node / "logs" / f"{stage.name}.log").write_text("=== a log\n")
    uri = "hf://datasets/sirius-tester/study-storage"
    StageStorage(uri, node).put(stage)
    (run / "stages" / "eval_policy_1.json").write_text("a later, unsaved change")
    StageStorage(uri, node).put(stage)  # a second upload replaces the first
    manifest = StageStorage(uri, driver).fetch(stage)
    assert manifest["root"] == str(node) and manifest["files"] == 2
    got = driver / "runs" / stage.name
    assert (got / "policies" / "policy_001" / "checkpoints" / "last").resolve().name == "000020"
    assert (
        got / "policies" / "policy_001" / "checkpoints" / "000020" / "weights.bin"
    ).read_bytes() == b"\x00\x01"
    assert (got / "stages" / "eval_policy_1.json").read_text() == "a later, unsaved change"
    assert (driver / "logs" / f"{stage.name}.log").read_text() == "=== a log\n"
    assert StageStorage(uri, driver).fetch(stage) == manifest  # already here: nothing fetched again


def test_the_ray_up_example_is_a_valid_cluster_file_whose_workers_keep_their_own_working_copies():
    """configs/ray_cluster.yaml (not run here: no cloud) passes Ray's own cluster-file schema, and its
    worker nodes start Ray with a node directory, so the stages share no disk."""
    import yaml
    from ray.autoscaler._private.util import fillout_defaults, validate_config

    cluster = yaml.safe_load((REPO / "configs" / "ray_cluster.yaml").read_text())
    validate_config(fillout_defaults(cluster))
    assert cluster["available_node_types"][cluster["head_node_type"]]["resources"] == {"CPU": 0}
    assert any(
        f"{NODE_DIR_ENV}=" in line and "ray start" in line for line in cluster["worker_start_ray_commands"]
    )
