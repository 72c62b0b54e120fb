"""``lerobot-sirius study``: the tiny study end to end (killed and resumed), the report's numbers, the
paper-sized study as a dry run, bad flags, and the statistics."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rrd as rrd_file
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_sirius.cli import main
from lerobot_sirius.commands.study import parse_args as parse_study_args
from lerobot_sirius.data.round_dataset import read_labels
from lerobot_sirius.rounds.plateau import plateau_text
from lerobot_sirius.statistics import (
    detectable_over_seeds,
    detectable_pooled,
    paired_difference,
    t_interval,
)
from lerobot_sirius.study.collect import RunResult, trial_outcomes
from lerobot_sirius.study.markdown import learning_markdown
from lerobot_sirius.study.provenance import config_identity
from lerobot_sirius.study.report import learning_flags

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "configs" / "study_tiny.yaml"
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}


def study_command(out: Path) -> list[str]:
    return [sys.executable, "-m", "lerobot_sirius", "study", f"--config_path={TINY}", f"--output_dir={out}"]


def study(
    out: Path, *flags: str, timeout: float = 900, cwd: Path | None = None
) -> subprocess.CompletedProcess:
    command = [*study_command(out), *flags]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=ENV, cwd=cwd)


def kill_after_first_stage(out: Path, timeout: float = 300) -> Path:
    """Start the study, SIGKILL its whole process tree once a stage has finished; returns that marker."""
    command = study_command(out)
    log = open(out.parent / "killed.log", "w")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=ENV, start_new_session=True)
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            markers = list((out / "stages").glob("*.json")) if (out / "stages").is_dir() else []
            if markers:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                return markers[0]
            time.sleep(0.5)
    finally:
        log.close()
    pytest.fail(f"no stage finished within {timeout} s: {(out.parent / 'killed.log').read_text()[-2000:]}")


def trials(run: Path, policy: int) -> dict[int, bool]:
    """The reported trials of one policy of a rounds run: trial seed -> success."""
    report = json.loads((run / "eval" / f"policy_{policy:03d}.json").read_text())["report"][0]
    return {e["seed"]: e["success"] for e in report["episodes"]}


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "tiny"
    first = kill_after_first_stage(out)
    before = first.read_text()
    done = study(out)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return out, first, before, done


def test_tiny_study_resumes_after_a_kill_and_finishes(tiny_study):
    out, first, before, done = tiny_study
    assert first.read_text() == before  # the finished stage was not redone
    summary = json.loads((out / "study.json").read_text())
    assert (
        summary["stages"]["finished"] == summary["stages"]["total"] == 19 and not summary["stages"]["missing"]
    )
    assert len(summary["config_sha256"]) == 64 and summary["config"]["seeds"] == [0, 1]
    assert summary["measured_seed_sd"] >= 0 and "measured between-seed sd" in (out / "report.md").read_text()
    assert "report: " in done.stdout and "detectable difference" in done.stdout
    for name in (
        "report.md",
        "study.rrd",
        "plots/success_per_round.png",
        "plots/intervention_ratio.png",
        "plots/memory_strategies.png",
        "plots/p_intv.png",
    ):
        assert (out / name).is_file(), name


def test_methods_share_the_warm_start_and_are_paired(tiny_study):
    out = tiny_study[0]
    methods = json.loads((out / "study.json").read_text())["methods"]
    assert set(methods["per_method"]) == {"sirius", "iwr", "bc", "iql"}
    for seed in (0, 1):
        evals = {
            m: json.loads((out / "runs" / f"{m}_seed_{seed}" / "eval" / "policy_001.json").read_text())
            for m in ("sirius", "iwr", "bc", "iql")
        }
        outcomes = {m: e["report"][0]["episodes"] for m, e in evals.items()}
        # Sirius, IWR and BC-RNN deploy/learn from the same pi_1, IQL has its own; all on the same states
        assert outcomes["sirius"] == outcomes["iwr"] == outcomes["bc"]
        assert [e["seed"] for e in outcomes["iql"]] == [e["seed"] for e in outcomes["sirius"]]
        iql = out / "runs" / f"iql_seed_{seed}" / "policies" / "policy_002" / "checkpoints" / "last"
        assert json.loads((iql / "pretrained_model" / "config.json").read_text())["type"] == "iql"
        # the same pi_1 deployed on the same seeds records the same first round for Sirius and IWR
        rounds = [out / "runs" / f"{m}_seed_{seed}" / "rounds" / "round_001" for m in ("sirius", "iwr")]
        actions = [
            LeRobotDataset(f"local/{m}", root=r).hf_dataset.with_format("numpy")["action"]
            for m, r in zip(("sirius", "iwr"), rounds, strict=True)
        ]
        np.testing.assert_array_equal(np.asarray(actions[0]), np.asarray(actions[1]))
        # BC-RNN and IQL learn from Sirius's rounds; IWR deploys its own
        bc_info = json.loads((out / "runs" / f"bc_seed_{seed}" / "results.json").read_text())
        assert bc_info["data_from"] == str(out / "runs" / f"sirius_seed_{seed}")
    seeds = [0, 1]
    sirius = methods["per_method"]["sirius"]["success"]
    assert [e["round"] for e in sirius] == [0, 1] and all(list(e["per_seed"]) == ["0", "1"] for e in sirius)
    pairs = methods["paired"]["sirius-iql"][1]
    assert pairs["pooled"]["n"] == 2 * 3 and pairs["seeds"] == seeds
    # each method's round 1 against its own pi_1, recomputed here from the evaluation files
    for method in ("sirius", "iql"):
        (gain,) = methods["gain_over_pi_1"][method]
        differences = []
        for seed in seeds:
            after, before = (trials(out / "runs" / f"{method}_seed_{seed}", policy) for policy in (2, 1))
            differences += [float(after[state]) - float(before[state]) for state in before]
        assert gain["round"] == 1 and gain["pooled"]["n"] == len(differences) == 2 * 3
        assert gain["pooled"]["mean"] == pytest.approx(np.mean(differences))
    assert "### Gain over pi_1" in (out / "report.md").read_text()
    for entry in methods["per_method"]["iwr"]["intervention_ratio"][1:]:
        assert 0 <= entry["low"] <= entry["mean"] <= entry["high"] <= 1


def test_ablations_vary_one_setting_each(tiny_study):
    out = tiny_study[0]
    ablations = json.loads((out / "study.json").read_text())["ablations"]
    memory = {v["variant"]: v for v in ablations["memory"]["variants"]}
    assert set(memory) == {"memory_base", "memory_lfi_50pct", "memory_fifo_50pct"}
    assert memory["memory_base"]["memory"]["capacity"] is None
    demos, deployed = 3, 2  # the tiny config: 3 demos, one round of 2 kept episodes
    assert memory["memory_lfi_50pct"]["memory"]["capacity"] == demos + round(0.5 * deployed)
    assert [c["step"] for c in memory["memory_lfi_50pct"]["curve"]] == [10, 20]  # every checkpoint evaluated
    assert "paired_vs_reference" in memory["memory_fifo_50pct"]
    p_intv = sorted(v["weighting"]["p_intv"] for v in ablations["p_intv"]["variants"])
    shares = json.loads((out / "runs" / "sirius_seed_0" / "stages" / "memory_round_001.json").read_text())
    shares = shares["class_shares"]
    assert p_intv == pytest.approx([shares["intv"], 1 - shares["demo"]])
    removed = ablations["classes"]["variants"][0]
    assert removed["variant"] == "classes_no_intv" and removed["weighting"]["as_robot"] == ["intv"]
    assert removed["class_weights"]["intv"] == 0
    assert {v["weighting"]["mode"] for v in ablations["modes"]["variants"]} == {"sampler", "loss"}
    (reaction,) = ablations["reaction"]
    assert reaction["reaction_frames"] == 5 and [r["round"] for r in reaction["rounds"]] == [0, 1]
    report = (out / "report.md").read_text()
    title = report.splitlines()[0]
    assert title.startswith("# Study: Lift, seeds [0, 1], methods") and str(out) not in title
    for heading in (
        "## Methods over rounds",
        "### Paired differences",
        "### Workload",
        "### memory",
        "### p_intv",
        "### classes",
        "### modes",
        "### reaction delay",
    ):
        assert heading in report
    paths = rrd_file.entity_paths(out / "study.rrd")
    assert any(p.startswith("/timelines/sirius/seed_0") for p in paths)
    assert any(p.startswith("/timelines/reaction_5") for p in paths)


def in_process(capsys, out: Path, *flags: str) -> str:
    """``study`` run by the CLI's entry point in this process (no worker is started): its stdout."""
    assert main(["study", f"--config_path={TINY}", f"--output_dir={out}", *flags]) == 0
    return capsys.readouterr().out


def test_report_only_and_dry_run_run_nothing(tiny_study, tmp_path, capsys):
    out = tiny_study[0]
    before = json.loads((out / "study.json").read_text())
    in_process(capsys, out, "--report_only", "--jobs=1")
    after = json.loads((out / "study.json").read_text())
    assert after["config_sha256"] == before["config_sha256"]  # --jobs does not change what is computed
    assert after["methods"] == before["methods"]
    dry = in_process(capsys, tmp_path / "dry", "--dry_run", "--only=memory")
    assert "memory_lfi_50pct" in dry and "iwr_seed_0" not in dry
    assert "sirius_seed_0" in dry and not (tmp_path / "dry").exists()
    several = in_process(capsys, tmp_path / "dry", "--dry_run", "--only=p_intv,modes")
    assert "p_intv_step_1" in several and "modes_loss" in several
    assert "memory_base" not in several and "classes_no_intv" not in several
    one = in_process(capsys, tmp_path / "dry", "--dry_run", "--only=bc_seed_1")  # a stage: with what it needs
    ran = [line.split(":")[0].strip() for line in one.splitlines() if "_seed_" in line.split(":")[0]]
    assert set(ran) == {"warm_start_seed_1", "sirius_seed_1", "bc_seed_1"}, one


def test_an_archive_carries_the_results_over_sittings(tiny_study, tmp_path):
    out, archive = tiny_study[0], tmp_path / "archive"
    exported = study(out, "--report_only", f"--archive={archive}")
    assert exported.returncode == 0 and "archived 19 stage(s)" in exported.stdout, exported.stderr[-2000:]
    files = [p for p in archive.rglob("*") if p.is_file()]
    assert not [p for p in files if p.suffix in (".parquet", ".safetensors", ".mp4")]
    assert sum(p.stat().st_size for p in files) < 2_000_000
    # A later sitting with an empty output folder reports the same numbers and runs nothing, and
    # names the archive relative to its working directory, not by this machine's absolute path.
    later = tmp_path / "later"
    report = study(later, "--report_only", "--archive=archive", cwd=tmp_path)
    assert report.returncode == 0, report.stderr[-2000:]
    assert "From the archive archive (earlier sittings)" in (later / "report.md").read_text()
    before, after = (json.loads((d / "study.json").read_text()) for d in (out, later))
    assert after["methods"] == before["methods"] and after["ablations"] == before["ablations"]
    assert after["stages"]["finished"] == 19 and len(after["stages"]["from_archive"]) == 19
    assert any(p.startswith("/timelines/iwr/seed_1") for p in rrd_file.entity_paths(later / "study.rrd"))
    # A stage the archive lacks runs, with the archived stages whose data it needs; the rest do not.
    index = json.loads((archive / "archive.json").read_text())
    assert all(e["ran_commit"] and e["ran_commit"] == e["archived_commit"] for e in index["stages"].values())
    del index["stages"]["memory_fifo_50pct"]
    (archive / "archive.json").write_text(json.dumps(index))
    dry = study(tmp_path / "next", "--dry_run", f"--archive={archive}")
    stages = dict(
        re.findall(r"^  (\w+): (?:warm_start|method|variant|reaction) .*?(\[archived\])?$", dry.stdout, re.M)
    )
    assert {name for name, status in stages.items() if not status} == {
        "warm_start_seed_0", "sirius_seed_0", "memory_fifo_50pct"
    }, dry.stdout  # fmt: skip
    assert len(stages) == 19 and "16 of them archived" in dry.stdout
    # The results of another config are refused, in one line.
    other = study(tmp_path / "next", "--dry_run", f"--archive={archive}", "--base.train.steps=21")
    assert (
        other.returncode == 1 and "--archive" in other.stderr and len(other.stderr.strip().splitlines()) == 1
    )


def test_an_archive_carries_the_data_a_later_sitting_needs(tiny_study, tmp_path):
    archive = tmp_path / "archive"
    first = study(tmp_path / "first", "--only=sirius_seed_0", f"--archive={archive}")
    assert first.returncode == 0, first.stderr[-2000:]
    data = archive / "data"
    assert sorted(p.name for p in data.iterdir()) == ["sirius_seed_0", "warm_start_seed_0"]
    assert list((data / "warm_start_seed_0").rglob("model.safetensors"))  # pi_1, for the reaction runs
    assert not list(data.rglob("training_state")) and not (data / "sirius_seed_0" / "policies").exists()
    assert not [p for p in data.rglob("*") if p.is_symlink()]  # links do not survive every checkout
    assert list((data / "sirius_seed_0" / "rounds").rglob("*.parquet")) and not list(data.glob("*/memory"))
    # The next sitting, in a new output folder, restores that data instead of rerunning its stages.
    later = tmp_path / "later"
    second = study(later, "--only=reaction_5,memory_lfi_50pct", f"--archive={archive}")
    assert second.returncode == 0, second.stderr[-2000:]
    assert "data restored from the archive: sirius_seed_0, warm_start_seed_0" in second.stdout
    assert sorted(p.stem for p in (later / "logs").iterdir()) == ["memory_lfi_50pct", "reaction_5"]
    marker = json.loads((later / "stages" / "memory_lfi_50pct.json").read_text())
    assert marker["data"].startswith(str(later / "runs" / "sirius_seed_0" / "memory"))
    # The memories rebuilt from the carried rounds keep the frames the first sitting's memories kept.
    for run, r in (("warm_start_seed_0", 0), ("sirius_seed_0", 0), ("sirius_seed_0", 1)):
        memory = Path("runs") / run / "memory" / f"round_{r:03d}"
        before, after = (read_labels(root / memory) for root in (tmp_path / "first", later))
        for column in ("index", "episode_index", "data_class", "round"):
            assert np.array_equal(getattr(before, column), getattr(after, column)), (run, r, column)
    index = json.loads((archive / "archive.json").read_text())
    assert {"reaction_5", "memory_lfi_50pct"} <= set(index["stages"])
    # Once every stage that needs the data is archived, the archive drops it.
    full = study(tiny_study[0], "--report_only", f"--archive={archive}")
    assert full.returncode == 0, full.stderr[-2000:]
    assert not [p for p in archive.rglob("*") if p.is_file() and p.suffix in (".parquet", ".safetensors")]
    assert "data_from" not in json.dumps(json.loads((archive / "archive.json").read_text()))


def test_a_report_on_nothing_says_what_has_not_run(tmp_path):
    empty = study(tmp_path / "empty", "--report_only")
    assert empty.returncode == 0, empty.stderr[-2000:]
    report = (tmp_path / "empty" / "report.md").read_text()
    for part in ("memory", "p_intv", "classes", "modes", "reaction delay"):
        assert f"### {part}\n\nnot run yet\n" in report, part
    assert json.loads((tmp_path / "empty" / "study.json").read_text())["stages"]["finished"] == 0


def test_cpu_study_builds_every_stage_and_states_its_cost(capsys):
    config = REPO / "configs" / "study_cpu.yaml"
    code = main(["study", f"--config_path={config}", "--output_dir=/nonexistent/x", "--dry_run"])
    out = capsys.readouterr().out
    hours = float(re.search(r"expected run time of the 39 stages to run: about ([\d.]+) h", out).group(1))
    # the archive's stage markers hold each stage's measured wall time (two stages side by side)
    markers = (REPO / "docs" / "results" / "archive" / "stages").glob("*.json")
    measured = sum(json.loads(m.read_text())["wall_s"] for m in markers) / 3600 / 2
    assert code == 0 and "39 stages" in out and abs(hours - measured) <= 0.25 * measured, (hours, measured)
    assert "methods: 0.14 on 150 paired trials, 0.26 over 3 seeds" in out


def test_the_converged_study_trains_pi_1_to_the_plateau_its_learning_curve_chose(capsys):
    config = REPO / "configs" / "study_cpu_converged.yaml"
    code = main(["study", f"--config_path={config}", "--output_dir=/nonexistent/x", "--dry_run"])
    out = capsys.readouterr().out
    assert code == 0 and "24 stages" in out and "classes_no_preintv" in out and "memory_base" not in out
    assert "modes_sampler" in out and "modes_loss" not in out  # the ablations' reference, alone
    cfg = parse_study_args([f"--config_path={config}", "--output_dir=/nonexistent/x"])
    assert "pi_1 trains 512k windows, on the plateau of its setting (from 512k, 2 training seeds)" in (
        plateau_text(cfg.base)
    )
    assert cfg.base.eval.checkpoints == "last_k" and cfg.base.eval.last_k == 3


def test_the_committed_archive_names_no_absolute_checkpoint_path():
    evaluations = sorted((REPO / "docs" / "results" / "archive" / "runs").glob("*/eval/*.json"))
    assert evaluations
    for path in evaluations:
        for entry in (e for part in ("selection", "report") for e in json.loads(path.read_text())[part]):
            for key in ("checkpoint", "policy"):
                assert not Path(entry[key]).is_absolute(), (path, key, entry[key])


def test_paper_sized_study_builds_every_stage(capsys):
    code = main(
        [
            "study",
            f"--config_path={REPO / 'configs' / 'study_paper.yaml'}",
            "--output_dir=/nonexistent/x",
            "--dry_run",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert (
        "39 stages" in out and "memory_uniform_30pct" in out and "reaction_40" in out and "iql_seed_2" in out
    )


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("--only=everything", "--only"),
        ("--methods=[iwr]", "must include sirius"),
        ("--ablations.seed=7", "--ablations.seed"),
        ("--ablations.classes=[robot]", "--ablations.classes"),
        ("--jobs=0", "--jobs"),
    ],
)
def test_bad_flags_give_one_line(flag, message, capsys, tmp_path):
    code = main(["study", f"--config_path={TINY}", f"--output_dir={tmp_path}", "--dry_run", flag])
    err = capsys.readouterr().err
    assert code == 1 and message in err and len(err.strip().splitlines()) == 1


def test_the_last_checkpoints_give_per_state_means_and_still_learning_flags_name_the_policies(tmp_path):
    """Under eval.checkpoints=last_k a state's outcome is its mean over the checkpoints (so the pooled
    mean is the reported success), and the report names every policy flagged as still learning, the
    ablation variants' included."""
    runs = {}
    for seed, flags in ((0, [True, None]), (1, [False, False])):
        root = tmp_path / f"sirius_seed_{seed}"
        (root / "eval").mkdir(parents=True)
        report = [{"checkpoint": f"policies/policy_001/checkpoints/{step:06d}/pretrained_model",
                   "episodes": [{"seed": s, "success": bool((s + step) % 3 == 0)} for s in range(6)]}
                  for step in (30, 20, 10)]  # fmt: skip
        (root / "eval" / "policy_001.json").write_text(json.dumps({"protocol": "last_k", "report": report}))
        outcomes = trial_outcomes(root / "eval" / "policy_001.json")
        expected = {s: sum((s + step) % 3 == 0 for step in (10, 20, 30)) / 3 for s in range(6)}
        assert outcomes == pytest.approx(expected)
        runs[seed] = RunResult(root.name, root, [{"still_learning": f} for f in flags], [outcomes])
    variants = {name: (None, {"final": {"still_learning": f}}) for name, f in (("a", True), ("b", False))}
    flags = learning_flags({"sirius": runs}, variants)
    assert flags["measured"] and flags["flagged"] == ["sirius_seed_0 pi_1", "a"]
    assert flags["stages"] == {"sirius_seed_0": [True, None], "sirius_seed_1": [False, False]}
    assert flags["variants"] == {"a": True, "b": False}
    assert "sirius_seed_0 pi_1, a." in learning_markdown(flags)[0]
    unflagged = {"sirius": {0: RunResult("x", tmp_path, [{"still_learning": None}], [{}])}}
    unmeasured = learning_flags(unflagged, {})
    assert learning_markdown(unmeasured)[0].startswith("Still learning: not measured")


def test_intervals_are_clipped_and_paired_by_state():
    estimate = t_interval([0.0, 0.02, 0.04])
    assert estimate.low == 0.0 and estimate.high < 1 and estimate.mean == pytest.approx(0.02)
    assert t_interval([0.5]).low is None and t_interval([]).mean is None
    a = {1: True, 2: True, 3: False, 4: True}
    b = {2: False, 3: False, 4: True, 5: True}
    diff = paired_difference(a, b)
    assert diff.n == 3 and diff.mean == pytest.approx(1 / 3) and -1 <= diff.low <= diff.high <= 1
    # more trials or seeds detect smaller differences; the numbers follow the normal / t formulas
    assert detectable_pooled(0.25, 150, 0.8) == pytest.approx(
        2.8016 * math.sqrt(2 * 0.25 * 0.75 / 150), rel=1e-3
    )
    assert detectable_pooled(0.25, 600, 0.8) < detectable_pooled(0.25, 150, 0.8)
    assert detectable_over_seeds(0.06, 1, 0.8) is None
    assert detectable_over_seeds(0.06, 5, 0.8) < detectable_over_seeds(0.06, 3, 0.8)
    assert np.isfinite(detectable_over_seeds(0.06, 3, 0.8))


@pytest.mark.parametrize(
    ("archive", "config"), [("archive", "study_cpu"), ("archive_converged", "study_cpu_converged")]
)
def test_the_committed_archive_belongs_to_its_config(archive, config, tmp_path):
    """Settings added since a committed archive was written keep the config's hash at their neutral
    values (provenance.ADDED_SETTINGS), and so do the config fields only LeRobot 0.7 has, so the archive of
    each study config (written under 0.4.4) is still accepted, under either release, and the study
    in progress can go on from it."""
    sha = json.loads((REPO / "docs" / "results" / archive / "archive.json").read_text())["config_sha256"]
    config = REPO / "configs" / f"{config}.yaml"
    cfg = parse_study_args([f"--config_path={config}", f"--output_dir={tmp_path}"])
    assert config_identity(cfg)[1] == sha


def stop_when(proc: subprocess.Popen, ready, timeout: float = 600) -> None:
    """SIGTERM ``proc`` (as a user stops a study) once ``ready()`` holds, and wait for it to end."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None and not ready():
        time.sleep(0.1)
    assert proc.poll() is None, "the study ended before it could be stopped"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=120)


def test_a_stage_stopped_in_one_sitting_resumes_in_the_next_from_the_archive(tmp_path):
    """A sitting stopped in the middle of a method stage keeps what that stage had done in the partial
    store, outside the archive, and the archive records where; the next sitting, in an empty output
    folder, resumes it there (its finished round and the checkpoint its training had reached are not
    redone) and finishes it. A sitting whose store lacks the snapshot starts the stage again."""
    archive, first, later = tmp_path / "archive", tmp_path / "first", tmp_path / "later"
    store = tmp_path / "store"
    flags = ["--only=sirius_seed_0", f"--archive={archive}", f"--partial_store={store}",
             "--base.train.steps=600", "--base.train.save_freq=100"]  # fmt: skip
    log = open(tmp_path / "first.log", "w")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen([*study_command(first), *flags], stdout=log, stderr=subprocess.STDOUT, env=ENV)
    run = first / "runs" / "sirius_seed_0"
    stop_when(proc, lambda: (run / "policies" / "policy_002" / "checkpoints" / "last").is_dir())
    log.close()
    output = (tmp_path / "first.log").read_text()
    assert proc.returncode == 143 and "kept 1 unfinished stage(s) to resume" in output, output[-3000:]
    index = json.loads((archive / "archive.json").read_text())
    assert set(index["stages"]) == {"warm_start_seed_0"} and set(index["partial"]) == {"sirius_seed_0"}
    snapshot = store / "sirius_seed_0"
    assert index["partial"]["sirius_seed_0"]["stored_at"] == str(snapshot.resolve())
    assert not (archive / "partial").exists() and snapshot.is_dir()
    assert "record_round_001" in index["partial"]["sirius_seed_0"]["finished_inner_stages"]
    # Nothing of the warm start (the archive carries it); of pi_2, still training, its last checkpoint
    # with the optimizer state.
    assert index["partial"]["sirius_seed_0"]["onto"] == "warm_start_seed_0"
    assert not [p for p in ("policies/policy_001", "rounds/round_000") if (snapshot / p).exists()]
    states = list(snapshot.rglob("training_state"))
    assert states and all(p.parents[2].name == "policy_002" for p in states)
    assert len(list((snapshot / "policies" / "policy_002" / "checkpoints").iterdir())) == 1
    assert not (snapshot / "memory").exists() and not [p for p in snapshot.rglob("*") if p.is_symlink()]
    recorded = (snapshot / "stages" / "record_round_001.json").read_text()
    # A store carried elsewhere is found there; a sitting that has it nowhere starts the stage again.
    carried = tmp_path / "carried"
    store.rename(carried)
    other = [f for f in flags if not f.startswith("--partial_store")]
    gone = study(tmp_path / "elsewhere", *other, f"--partial_store={tmp_path / 'empty'}", "--dry_run")
    assert gone.returncode == 0, gone.stderr[-2000:]
    assert "nor where the archive recorded them: sirius_seed_0" in gone.stdout, gone.stdout
    second = study(later, *other, f"--partial_store={carried}")
    assert second.returncode == 0, second.stdout[-2000:] + second.stderr[-2000:]
    assert "resumed from where an earlier sitting stopped: sirius_seed_0" in second.stdout
    resumed = later / "runs" / "sirius_seed_0"
    marker = (resumed / "stages" / "record_round_001.json").read_text()
    assert marker == recorded.replace(str(run), str(resumed))
    assert json.loads((resumed / "stages" / "train_policy_002.json").read_text())["resumed"] is True
    index = json.loads((archive / "archive.json").read_text())
    assert "sirius_seed_0" in index["stages"] and "partial" not in index
    assert not carried.exists()


def test_an_ablation_variant_trains_on_its_memory_budget_and_reports_its_last_checkpoints(tmp_path):
    """Under a budget in passes over the memory and ``eval.checkpoints: last_k``, a variant trains as
    many steps as a rounds run would on its data, and reports the mean of its last checkpoints with a
    still-learning flag that the report names."""
    out = tmp_path / "study"
    flags = ["--only=classes_no_intv", "--base.train.epochs=1", "--base.eval.checkpoints=last_k",
             "--base.eval.last_k=2"]  # fmt: skip
    done = study(out, *flags)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    frames = len(read_labels(out / "runs" / "sirius_seed_0" / "memory" / "round_001"))
    checkpoints = out / "variants" / "classes_no_intv" / "policy" / "checkpoints"
    steps = sorted(int(p.name) for p in checkpoints.iterdir() if p.name.isdigit())
    assert steps[-1] == math.ceil(frames / 8)  # one pass at batch 8 (study_tiny.yaml)
    final = json.loads((out / "stages" / "classes_no_intv.json").read_text())["final"]
    assert len(final["checkpoint_success"]) == 2 and isinstance(final["still_learning"], bool)
    assert final["success_rate"] == pytest.approx(np.mean(final["checkpoint_success"]))
    summary = json.loads((out / "study.json").read_text())
    assert summary["still_learning"]["variants"] == {"classes_no_intv": final["still_learning"]}
