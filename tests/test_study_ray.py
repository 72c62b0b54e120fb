"""``lerobot-sirius study --launcher=ray`` on a real Ray instance started by the command (2 CPUs): a
failing stage is reported while the others finish, a SIGTERM stops the tasks and the rerun resumes, the
tiny study gives the local launcher's figures, nothing of Ray outlives a command, and without Ray the
flag is one line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ray_daemons import ONE_AT_A_TIME, left_running, ray_daemons

from lerobot_sirius.cli import main
from lerobot_sirius.commands.study import parse_args
from lerobot_sirius.executor import Resources
from lerobot_sirius.study.launcher import on_node, stage_resources
from lerobot_sirius.study.plan import build_plan

pytestmark = ONE_AT_A_TIME

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "study_tiny.yaml"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
RAY = ["--launcher=ray", "--ray.num_cpus=2"]
# A warm start small enough for the default suite.
SMALL = ["--base.warm_start.num_demos=2", "--base.eval.n_episodes=1"]


def command(out: Path, *flags: str) -> list[str]:
    study_flags = [f"--config_path={TINY}", f"--output_dir={out}", *flags]
    return [sys.executable, "-m", "lerobot_sirius", "study", *study_flags]


def study(out: Path, *flags: str, timeout: float = 1800) -> subprocess.CompletedProcess:
    return subprocess.run(command(out, *flags), capture_output=True, text=True, timeout=timeout, env=ENV)


def figures(out: Path) -> dict:
    """What a study computed: its methods and ablations (not wall times, paths or how it ran)."""
    summary = json.loads((out / "study.json").read_text())
    return {key: summary[key] for key in ("config_sha256", "methods", "ablations", "measured_seed_sd")}


def test_a_failing_stage_under_ray_is_reported_and_the_others_finish(tmp_path):
    out, before = tmp_path / "study", ray_daemons()
    (out / "runs").mkdir(parents=True)
    (out / "runs" / "warm_start_seed_1").write_text("a file where the stage's folder goes")
    done = study(out, *RAY, *SMALL, "--only=warm_start_seed_0,warm_start_seed_1", timeout=600)
    assert done.returncode == 1, done.stdout[-3000:] + done.stderr[-3000:]
    assert "as Ray tasks on a Ray instance started here" in done.stdout
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .startswith(
            "lerobot-sirius study: error: study: stage(s) ['warm_start_seed_1'] failed (0 skipped after them)"
        )
    )
    assert (out / "stages" / "warm_start_seed_0.json").is_file()
    assert not (out / "stages" / "warm_start_seed_1.json").exists()
    assert "Error" in (out / "logs" / "warm_start_seed_1.log").read_text()
    assert json.loads((out / "study.json").read_text())["stages"]["finished"] == 1
    assert not left_running(before)


def test_without_ray_the_launcher_flag_is_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # what an install without the extra sees
    code = main(["study", f"--config_path={TINY}", f"--output_dir={tmp_path}", "--launcher=ray"])
    assert code == 1
    assert capsys.readouterr().err.strip() == (
        "lerobot-sirius study: error: --launcher=ray needs Ray: pip install 'lerobot-sirius[ray]'"
    )


def test_a_bad_launcher_is_one_line(tmp_path, capsys):
    argv = ["study", f"--config_path={TINY}", f"--output_dir={tmp_path}", "--launcher=slurm", "--dry_run"]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 1 and "--launcher='slurm' is not one of ['local', 'ray']" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_the_tiny_study_on_ray_stops_resumes_and_matches_the_local_launcher(tmp_path):
    ray_out, local_out, before = tmp_path / "ray", tmp_path / "local", ray_daemons()
    log = open(tmp_path / "stopped.log", "w")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(command(ray_out, *RAY), stdout=log, stderr=subprocess.STDOUT, env=ENV)
    try:
        deadline = time.monotonic() + 900
        while not list(ray_out.glob("stages/*.json")) and time.monotonic() < deadline:
            time.sleep(0.5)
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(120) == 143, (tmp_path / "stopped.log").read_text()[-3000:]
    finally:
        log.close()
    assert "run the same command again to resume" in (tmp_path / "stopped.log").read_text()
    assert not left_running(before)
    finished = {p.name: p.read_text() for p in ray_out.glob("stages/*.json")}
    assert 0 < len(finished) < 19
    resumed = study(ray_out, *RAY)
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert all((ray_out / "stages" / name).read_text() == text for name, text in finished.items())
    assert not left_running(before)
    local = study(local_out)
    assert local.returncode == 0, local.stdout[-3000:] + local.stderr[-3000:]
    assert figures(ray_out) == figures(local_out)
    assert json.loads((ray_out / "study.json").read_text())["stages"]["finished"] == 19


def test_with_train_gpus_a_stage_asks_ray_for_a_gpu_and_trains_on_cuda_there(tmp_path, capsys):
    """A driver without CUDA (this machine, a head node) resolves ``device: cuda`` to cpu; with
    --ray.train_gpus=1 each stage still asks for a GPU, and given one by Ray it trains on cuda."""
    cfg = parse_args([f"--config_path={TINY}", f"--output_dir={tmp_path}", *RAY, "--ray.train_gpus=1",
                      "--base.policy.device=cuda"])  # fmt: skip
    assert cfg.base.policy.device == "cpu"  # LeRobot's parse on a machine without CUDA
    stage = build_plan(cfg)[0]
    assert stage_resources(cfg, stage) == Resources(cpus=1, gpus=1)
    on_gpu = on_node(cfg, gpu_ids=["0"])  # what ray.get_gpu_ids() returns in a task given a GPU
    assert (on_gpu.base.policy.device, on_gpu.iql_policy.device) == ("cuda", "cuda")
    assert on_node(cfg, gpu_ids=[]) is cfg and cfg.base.policy.device == "cpu"
    default = parse_args([f"--config_path={TINY}", f"--output_dir={tmp_path}", *RAY])
    assert stage_resources(default, stage).gpus == 0
    recorders = parse_args([f"--config_path={TINY}", "--base.deployment.workers=3"])
    assert stage_resources(recorders, stage).cpus == 3  # a stage's recording workers run in its task
    capsys.readouterr()  # the parses above logged LeRobot's switch to cpu
    bad = ["study", f"--config_path={TINY}", f"--output_dir={tmp_path}", "--ray.train_gpus=-1", "--dry_run"]
    code = main(bad)
    err = capsys.readouterr().err
    assert code == 1 and "--ray.train_gpus=-1.0 must be >= 0" in err and len(err.strip().splitlines()) == 1
