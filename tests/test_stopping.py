"""Stopping and resuming ``rounds``: signals at every stage, hard kills, a second run, damaged files.

The interruptions are timed by the stages' own progress (files they write), not by sleeps, so each
signal lands in the stage it is meant for. Two sequences run side by side (this machine has two
cores): one stops the run with SIGTERM in each stage, the other kills it with SIGKILL. Each runs in a
freshly spawned interpreter: a watcher inside the suite's own process (a thread, or a fork of it),
late in a CI run, once paused 13 s between two polls and missed a whole training stage.
"""

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
from process_groups import group_gone

from lerobot_sirius.cli import main
from lerobot_sirius.data.round_dataset import read_episodes
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.run_lock import LOCK_NAME, Lease, locked_by, read_lease, run_lock, write_lease
from lerobot_sirius.stopping import Interrupted, signals_deferred, stop_on_signals
from lerobot_sirius.testing.datasets import write_dataset

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "lift_tiny.yaml"
# 4000 steps: training lasts about 15 s even on an idle machine (the tiny policy trains ~270 steps/s),
# longer than the longest pause seen between two polls, so the watcher sees the stage under way.
STEPS, EVAL_TRIALS, DEMOS, EPISODES = 4000, 3, 3, 2
FLAGS = ["--rounds=1", f"--train.steps={STEPS}", "--train.save_freq=250", "--train.log_freq=10",
         f"--eval.n_episodes={EVAL_TRIALS}", "--rerun=false"]  # fmt: skip
STOP_S = 10.0


def start(out: Path) -> subprocess.Popen:
    """The rounds command; its stdout goes to ``<out>.stdout`` (the banner says it has started), its
    stderr to ``<out>.stderr``. Files, not pipes: nobody reads a pipe while the watcher polls, and a
    child whose logs fill the pipe's buffer blocks in the middle of a stage."""
    cmd = [sys.executable, "-m", "lerobot_sirius", "rounds", f"--config_path={CONFIG}", f"--output_dir={out}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
    out.parent.mkdir(parents=True, exist_ok=True)
    stdout = open(out.with_suffix(".stdout"), "w")  # noqa: SIM115  (the child holds it)
    stderr = open(out.with_suffix(".stderr"), "w")  # noqa: SIM115
    return subprocess.Popen(
        [*cmd, *FLAGS], stdout=stdout, stderr=stderr, text=True, env=env, start_new_session=True,
    )  # fmt: skip


def stderr_of(out: Path) -> str:
    return out.with_suffix(".stderr").read_text()


def started(out: Path) -> bool:
    """The run printed its banner: its signal handlers are in place."""
    path = out.with_suffix(".stdout")
    return path.exists() and "lerobot-sirius rounds:" in path.read_text()


@dataclass(frozen=True)
class Moment:
    """A stage is under way when its progress file exists and its own marker does not yet."""

    progress: str
    finished: str

    def reached(self, out: Path) -> bool:
        return (out / self.progress).exists() and not (out / "stages" / self.finished).exists()


# Where each stage is provably under way, from files that stay in place for seconds while it runs (the
# training moment is its first complete checkpoint, 3750 of 4000 steps before the end, not its log,
# which a poll could see only once).
MOMENTS: dict[str, Moment] = {
    "warm start": Moment("rounds/round_000.outcomes.jsonl", "record_round_000.json"),
    "training": Moment("policies/policy_001/checkpoints/last", "train_policy_001.json"),
    "evaluation": Moment("stages/train_policy_001.json", "eval_policy_001.json"),
    "deployment": Moment("rounds/round_001.outcomes.jsonl", "record_round_001.json"),
}


# The stages SIGKILL interrupts: those that write files while they run (round datasets, checkpoints).
KILL_MOMENTS = ("warm start", "training", "deployment")


def interrupt_at(out: Path, moment: str, sig: signal.Signals) -> dict:
    """Start the run, send ``sig`` once ``moment`` is reached, and report how the run ended with what
    the watcher saw (when the banner, the progress file and the stage's marker first appeared)."""
    proc = start(out)
    begin = time.monotonic()
    deadline = begin + 600
    seen: dict[str, float] = {}
    checks = {"banner": lambda: started(out), "progress": lambda: (out / MOMENTS[moment].progress).exists(),
              "marker": lambda: (out / "stages" / MOMENTS[moment].finished).exists()}  # fmt: skip
    ready = lambda: started(out) and MOMENTS[moment].reached(out)  # noqa: E731
    polled, longest_gap = begin, 0.0
    while not ready() and proc.poll() is None and time.monotonic() < deadline:
        longest_gap = max(longest_gap, time.monotonic() - polled)
        polled = time.monotonic()
        for name, check in checks.items():
            if name not in seen and check():
                seen[name] = round(time.monotonic() - begin, 2)
        time.sleep(0.05)
    reached = ready() and proc.poll() is None
    watched = {"seen_s": seen, "watched_s": round(time.monotonic() - begin, 2), "exited": proc.poll(),
               "longest_poll_gap_s": round(longest_gap, 2)}  # fmt: skip
    sent = time.monotonic()
    if reached and sig is signal.SIGKILL:
        os.killpg(proc.pid, sig)
    elif reached:
        proc.send_signal(sig)  # the main process alone: it must stop its workers itself
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    stopped_s = time.monotonic() - sent
    time.sleep(0.2)
    return {"reached": reached, "code": proc.returncode, "stopped_s": stopped_s, "stderr": stderr_of(out),
            "tree_gone": group_gone(proc.pid), "watched": watched}  # fmt: skip


def finish(out: Path) -> subprocess.CompletedProcess:
    proc = start(out)
    proc.wait(timeout=600)
    return subprocess.CompletedProcess(proc.args, proc.returncode, "", stderr_of(out))


def check_configured_counts(out: Path) -> None:
    """The outputs of an uninterrupted run: configured demos, episodes, steps and trials, no duplicate."""
    assert len(read_episodes(out / "rounds" / "round_000")) == DEMOS
    assert len(read_episodes(out / "rounds" / "round_001")) == EPISODES
    for r, saved in ((0, DEMOS), (1, EPISODES)):
        log = out / "rounds" / f"round_{r:03d}.outcomes.jsonl"
        lines = [json.loads(x) for x in log.read_text().splitlines()]
        assert sum(e["saved"] for e in lines) == saved  # every saved attempt is in the dataset once
        assert len({e["seed"] for e in lines}) == len(lines)
    for k in (1, 2):
        state = out / "policies" / f"policy_{k:03d}" / "checkpoints" / "last" / "training_state"
        assert json.loads((state / "training_step.json").read_text())["step"] == STEPS
        evaluation = json.loads((out / "eval" / f"policy_{k:03d}.json").read_text())
        assert evaluation["report"][0]["n_episodes"] == EVAL_TRIALS
    results = json.loads((out / "results.json").read_text())
    assert [row["round"] for row in results["rounds"]] == [0, 1]


def sigterm_sequence(out: Path) -> dict:
    log = {moment: interrupt_at(out, moment, signal.SIGTERM) for moment in MOMENTS}
    return {**log, "rerun": finish(out)}


def sigkill_sequence(out: Path) -> dict:
    log = {moment: interrupt_at(out, moment, signal.SIGKILL) for moment in KILL_MOMENTS}
    return {**log, "rerun": finish(out)}


@pytest.fixture(scope="module")
def interrupted_runs(tmp_path_factory) -> dict:
    base = tmp_path_factory.mktemp("stopping")
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as pool:
        term = pool.submit(sigterm_sequence, base / "term")
        kill = pool.submit(sigkill_sequence, base / "kill")
        return {"base": base, "term": term.result(), "kill": kill.result()}


@pytest.mark.parametrize("moment", list(MOMENTS))
def test_sigterm_stops_every_stage_quickly_with_one_line(interrupted_runs, moment):
    run = interrupted_runs["term"][moment]
    assert run["reached"], f"the run never reached {moment}: {run['watched']} {run['stderr'][-2000:]}"
    assert run["code"] == 143, run["stderr"][-2000:]
    assert run["stopped_s"] < STOP_S and run["tree_gone"], (run["stopped_s"], run["watched"])
    hint = [line for line in run["stderr"].splitlines() if "stopped by SIGTERM" in line]
    assert len(hint) == 1 and "run the same command again to resume" in hint[0], run["stderr"][-2000:]
    assert "Traceback" not in run["stderr"]


def test_rerun_after_sigterms_finishes_with_the_configured_counts(interrupted_runs):
    rerun = interrupted_runs["term"]["rerun"]
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    check_configured_counts(interrupted_runs["base"] / "term")


def test_rerun_after_sigkills_finishes_with_the_configured_counts(interrupted_runs):
    kills = interrupted_runs["kill"]
    for moment in ("warm start", "training"):
        run = kills[moment]
        assert run["reached"] and run["code"] == -signal.SIGKILL, (
            moment, run["code"], run["watched"], run["stderr"][-2000:]
        )  # fmt: skip
    rerun = kills["rerun"]
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    check_configured_counts(interrupted_runs["base"] / "kill")


def test_a_signal_a_library_turned_into_its_own_error_still_stops_the_stage(tmp_path):
    """MuJoCo's pybind11 extension, imported when SIGTERM lands, reports 'ImportError: initialization
    failed' instead of our Interrupted (seen in CI): the stage must still stop as interrupted."""
    lost, stage = False, RunLayout(tmp_path).running("eval_policy_001")
    with pytest.raises(Interrupted) as stopped, stop_on_signals(), stage:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except Interrupted:
            lost = True  # the extension swallows it ...
        if lost:
            raise ImportError("initialization failed")  # ... and raises its own, with no context
    assert stopped.value.exit_code == 143
    assert str(stopped.value) == "stopped by SIGTERM during eval_policy_001"


def test_a_signal_inside_a_deferred_block_stops_the_run_when_the_block_ends():
    """Importing robosuite starts glfw's version-check child; cut short, it outlives the run (seen in CI)."""
    finished = False
    with pytest.raises(Interrupted) as stopped, stop_on_signals():
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.5)
            finished = True
        time.sleep(5)  # not reached
    assert finished and stopped.value.exit_code == 143


IMPORT_STOPPED_AT_ITS_CHILD = """
import os, signal, sys, time
from lerobot_sirius.stopping import Interrupted, stop_on_signals
children = []
def stop_at_first_child(event, args):
    if event == "subprocess.Popen" and not children:
        children.append(args[0])
        os.kill(os.getpid(), signal.SIGTERM)
sys.addaudithook(stop_at_first_child)
try:
    with stop_on_signals():
        import lerobot_sirius.envs.robosuite_lib
        time.sleep(30)
except Interrupted as stop:
    print(len(children), "glfw.library" in sys.modules, flush=True)
    sys.exit(stop.exit_code)
"""


def test_a_sigterm_while_robosuite_starts_glfws_child_leaves_nothing_behind():
    """The signal lands as glfw starts its version-check child: the import still completes (so glfw
    waits for its child), then the run stops."""
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    proc = subprocess.Popen([sys.executable, "-c", IMPORT_STOPPED_AT_ITS_CHILD], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, env=env)  # fmt: skip
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 143 and out.split() == ["1", "True"], (out, err[-1500:])
    assert group_gone(proc.pid)


def test_a_second_run_on_the_same_folder_is_refused_and_a_stale_lock_taken_over(tmp_path):
    out = tmp_path / "run"
    with run_lock(out):
        second = start(out)
        second.wait(timeout=120)
        err = stderr_of(out)
    assert second.returncode == 1
    assert (
        err.strip()
        .splitlines()[-1]
        .endswith(f"another run (pid {os.getpid()}) is using it; wait for it or choose another folder")
    )
    dead = subprocess.Popen(["true"])
    dead.wait()
    (out / LOCK_NAME).write_text(str(dead.pid))
    with run_lock(out) as lock:
        assert read_lease(lock).pid == os.getpid()
    assert not (out / LOCK_NAME).exists()


def test_another_hosts_lock_holds_until_its_lease_runs_out_and_the_owner_renews_it(tmp_path):
    """A driver on another host cannot be asked whether it runs: its heartbeat says so."""
    out = tmp_path / "run"
    out.mkdir()
    write_lease(out / LOCK_NAME, Lease("node-7", 4242, time.time() - 5, lease_s=60))
    with (
        pytest.raises(SiriusDataError, match=r"another run \(pid 4242 on node-7\) is using it"),
        run_lock(out),
    ):
        pass
    assert locked_by(out) == "pid 4242 on node-7"
    write_lease(out / LOCK_NAME, Lease("node-7", 4242, time.time() - 61, lease_s=60))
    assert locked_by(out) is None
    with run_lock(out, lease_s=0.4) as lock:
        first = read_lease(lock).heartbeat
        time.sleep(0.5)
        renewed = read_lease(lock)
        assert renewed.pid == os.getpid() and renewed.heartbeat > first
    assert not (out / LOCK_NAME).exists()


def one_line_error(capsys, *argv: str) -> str:
    """The command fails with exactly one ``error:`` line, its last, and no traceback."""
    assert main(list(argv)) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    errors = [line for line in err if "error:" in line]
    assert len(errors) == 1 and errors[0] == err[-1], err
    return errors[0]


@pytest.fixture
def small_dataset(tmp_path) -> Path:
    return write_dataset(tmp_path / "ds", [[0] * 12, [1] * 6 + [2] * 6], rounds=[0, 1])


def test_a_parquet_file_cut_in_half_is_named(small_dataset, capsys):
    data = sorted((small_dataset / "data").glob("*/*.parquet"))[0]
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    line = one_line_error(capsys, "stats", f"--dataset.root={small_dataset}")
    assert "parquet file under data/ is damaged" in line and str(small_dataset) in line


def test_an_empty_info_json_is_named(small_dataset, capsys):
    (small_dataset / "meta" / "info.json").write_text("")
    line = one_line_error(capsys, "stats", f"--dataset.root={small_dataset}")
    assert "info.json: damaged" in line


def test_a_half_written_checkpoint_is_named(small_dataset, tmp_path, capsys):
    out = tmp_path / "train"
    args = [f"--dataset.root={small_dataset}", f"--output_dir={out}", "--policy.device=cpu", "--batch_size=4",
            "--policy.rnn_hidden_dim=8", "--save_freq=2", "--policy.push_to_hub=false"]  # fmt: skip
    assert main(["train", "--policy.type=bc_rnn", *args, "--steps=2"]) == 0
    weights = out / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"
    weights.write_bytes(weights.read_bytes()[:100])
    capsys.readouterr()
    line = one_line_error(capsys, "train", f"--output_dir={out}", "--resume=true", "--steps=4")
    assert "checkpoint cannot be loaded" in line and "point" in line


def test_a_stage_marker_without_its_outputs_is_named(tmp_path, capsys):
    out = tmp_path / "run"
    marker = out / "stages" / "record_round_000.json"
    marker.parent.mkdir(parents=True)
    missing = out / "rounds" / "round_000" / "meta" / "info.json"
    marker.write_text(json.dumps({"episodes": 3, "outputs": [str(missing)]}))
    line = one_line_error(capsys, "rounds", f"--config_path={CONFIG}", f"--output_dir={out}")
    assert f"{marker}: the stage's output {missing} is missing; delete the marker" in line


def test_a_round_folder_with_an_episode_file_missing_is_named(tmp_path, capsys):
    rounds = [write_dataset(tmp_path / f"r{i}", [[0] * 8] * 2, rounds=[0, 0]) for i in range(2)]
    (sorted((rounds[1] / "data").glob("*/*.parquet"))[-1]).unlink()
    roots = f"--dataset.roots=[{rounds[0]},{rounds[1]}]"
    line = one_line_error(capsys, "train", roots, "--policy.type=bc_rnn", f"--output_dir={tmp_path / 'out'}",
                          "--steps=1", "--policy.device=cpu")  # fmt: skip
    assert f"{rounds[1]}/data/" in line and "missing" in line
