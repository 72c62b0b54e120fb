"""A fleet in simulation (``--fleet.robots`` / ``--fleet.operators``): robots side by side on one clock,
operators handed to the robots that ask for help, riskiest first; in ``record`` and in ``rounds``."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from test_record import (  # noqa: F401  (weak_policy is a fixture)
    check_clean_stop,
    classes_of,
    constant_risk,
    episode_columns,
    sealed_episodes,
    weak_policy,
)
from test_rounds import CONFIG, rounds_command

from lerobot_sirius.cli import main
from lerobot_sirius.data.round_dataset import read_columns
from lerobot_sirius.envs.robosuite_env import STATE_NAMES
from lerobot_sirius.recording.fleet import RobotState, fleet_metrics
from lerobot_sirius.risk.model import RiskModel, RiskModelConfig
from lerobot_sirius.rounds.layout import RunLayout

HORIZON = 60


def varied_risk(path: Path, seed: int = 0) -> Path:
    """A linear predictor whose risk differs from robot to robot but fires on every frame (> 0.5)."""
    torch.manual_seed(seed)
    config = RiskModelConfig(
        ["observation.state"], [len(STATE_NAMES)], horizon=20, hidden_dims=[], threshold=0.5
    )
    model = RiskModel(config)
    with torch.no_grad():
        model.net[-1].weight.normal_(0.0, 0.01)
        model.net[-1].bias.fill_(3.0)
    return model.save_pretrained(path)


def deploy(capsys, root: Path, policy: Path, risk: Path, episodes: int, *extra: str) -> dict:
    """``lerobot-sirius record`` on Lift with help requests and the on_request operator; its summary."""
    code = main([
        "record", "--env.type=robosuite", "--env.task=Lift", f"--env.episode_length={HORIZON}",
        "--teleop.type=simulated", "--teleop.reaction_frames=3", "--teleop.no_progress_frames=8",
        "--teleop.attention=on_request", f"--policy.path={policy}", f"--risk.path={risk}",
        f"--dataset.root={root}", f"--dataset.num_episodes={episodes}", "--dataset.keep_failed=true",
        "--dataset.video=false", "--seed=7", f"--outcomes_log={root.parent / (root.name + '.jsonl')}", *extra,
    ])  # fmt: skip
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out[captured.out.index("{") :])


def outcomes(root: Path) -> list[dict]:
    return [json.loads(line) for line in (root.parent / (root.name + ".jsonl")).read_text().splitlines()]


def attempt(robot: int, success: bool, frames: int, attended: int, reason: str = "success") -> dict:
    """An ``--outcomes_log`` record of one attempt."""
    counts = {"frames": frames, "attended_frames": attended, "intv_frames": attended // 2, "help_requests": 1}
    return {"robot": robot, "reason": reason, "success": success, **counts, "missed_failure": False,
            "waited_frames": 0}  # fmt: skip


def test_rohe_is_successes_per_frame_of_human_time_scaled_by_operators_per_robot():
    """Worked by hand: 2 successes over 30 + 19 + 50 = 99 attended frames, 1 operator for 2 robots:
    1/2 x 2 / (1 + 99) = 0.01; over the driven frames only, 15 + 9 + 25 = 49: 1/2 x 2 / 50 = 0.02; a
    discarded (re-recorded) attempt counts for nothing."""
    records = [attempt(0, True, 100, 30), attempt(0, False, 80, 19, "failure"), attempt(1, True, 90, 50),
               attempt(1, True, 40, 40, "rerecord")]  # fmt: skip
    metrics = fleet_metrics(records, robots=2, operators=1)
    assert metrics["attempts"] == 3 and metrics["successes"] == 2 and metrics["attended_frames"] == 99
    assert metrics["rohe"] == pytest.approx(0.01)
    assert [r["rohe"] for r in metrics["per_robot"]] == pytest.approx([1 / 50, 1 / 51])
    assert metrics["intv_frames"] == 49 and metrics["rohe_teleop"] == pytest.approx(0.02)
    assert [r["rohe_teleop"] for r in metrics["per_robot"]] == pytest.approx([1 / 25, 1 / 26])
    assert metrics["team_success_rate"] == pytest.approx(2 / 3) and metrics["attention"] == pytest.approx(
        99 / 270
    )
    # Driven on 49 of 270 robot frames: one operator can drive at most 270 / 49 = 5.5 robots; 2 is within.
    assert metrics["capacity"] == pytest.approx(
        {
            "robots_per_operator": 2.0,
            "robots_per_operator_bound": 270 / 49,
            "watched_robots_per_operator_bound": 270 / 99,
            "within_bound": True,
        }
    )


def test_with_an_operator_per_robot_the_fleet_records_what_one_robot_does(tmp_path, weak_policy, capsys):  # noqa: F811
    """Nobody waits, so each attempt is the one a lone robot with an on_request operator makes."""
    fires = constant_risk(tmp_path / "fires", 10.0)
    alone = deploy(capsys, tmp_path / "alone", weak_policy, fires, 5)
    fleet = deploy(
        capsys, tmp_path / "fleet", weak_policy, fires, 5, "--fleet.robots=3", "--fleet.operators=3"
    )
    assert classes_of(tmp_path / "fleet").keys() == classes_of(tmp_path / "alone").keys()
    for e, classes in classes_of(tmp_path / "alone").items():
        np.testing.assert_array_equal(classes_of(tmp_path / "fleet")[e], classes)
    episodes = list(range(5))
    alone_actions, fleet_actions = (episode_columns(tmp_path / n, episodes) for n in ("alone", "fleet"))
    for e in episodes:
        np.testing.assert_array_equal(fleet_actions[e], alone_actions[e])
    fleet_log = outcomes(tmp_path / "fleet")
    assert [e["robot"] for e in fleet_log[:3]] == [0, 1, 2] and {e["waited_frames"] for e in fleet_log} == {0}
    for lone, mate in zip(outcomes(tmp_path / "alone"), fleet_log, strict=True):
        assert {k: mate[k] for k in lone} == lone
    metrics = fleet["fleet"]
    assert metrics["robots"] == metrics["operators"] == 3 and metrics["attempts"] == 5
    assert metrics["attended_frames"] == alone["attempts"]["attended_frames"]


def test_a_robot_judged_while_it_waits_is_often_driven_from_the_frame_its_operator_comes(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
):
    """Three robots ask on every frame and one operator serves them, moving to a riskier robot after 5
    frames. With --fleet.judge_waiting a
    waiting robot's trouble timer runs, so when the operator comes to a robot whose trouble has lasted
    the reaction frames it takes over on the frame it arrives (driven from the next); blind, it watches
    the reaction frames first (only a time-short takeover is immediate)."""
    risk, direct = varied_risk(tmp_path / "risk"), {}
    for judged in (True, False):
        timeline = tmp_path / f"timeline_{judged}.json"
        # A longer horizon than the other tests', so the operator arrives with time to spare (not a
        # time-short takeover), and pre-emption, so it arrives in the middle of attempts.
        deploy(capsys, tmp_path / f"fleet_{judged}", weak_policy, risk, 4, "--fleet.robots=3",
               "--fleet.min_intervention_frames=5", "--env.episode_length=200",
               f"--fleet.judge_waiting={str(judged).lower()}", f"--fleet.timeline={timeline}")  # fmt: skip
        states = np.array(json.loads(timeline.read_text())["frames"])
        came = (states[:-2] == RobotState.WAITING) & (states[1:-1] == RobotState.WATCHED)
        direct[judged] = int((came & (states[2:] == RobotState.DRIVEN)).sum())  # it took over on arrival
    assert direct[True] > direct[False], direct


def test_the_oracle_sends_the_operator_to_robots_in_trouble_with_no_predictor_asking(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
):
    """The predictor never fires. Allocated by risk, nobody is ever called; the oracle judges every
    robot on every frame as the operator would, and sends the operator to one in trouble, which it
    then drives, while robots not in trouble go on alone."""
    silent, states, summaries = constant_risk(tmp_path / "silent", -10.0), {}, {}
    for allocator in ("oracle", "risk"):
        timeline = tmp_path / f"timeline_{allocator}.json"
        flags = ["--fleet.robots=2", f"--fleet.allocator={allocator}", "--env.episode_length=200",
                 f"--fleet.timeline={timeline}"]  # fmt: skip
        summaries[allocator] = deploy(capsys, tmp_path / allocator, weak_policy, silent, 3, *flags)["fleet"]
        states[allocator] = np.array(json.loads(timeline.read_text())["frames"])
    assert not (states["risk"] >= RobotState.WATCHED).any()
    assert (
        summaries["risk"]["missed_failures"] == summaries["risk"]["attempts"] - summaries["risk"]["successes"]
    )
    oracle = states["oracle"]
    assert (oracle == RobotState.DRIVEN).any() and (oracle == RobotState.ALONE).any()
    assert (oracle >= RobotState.WATCHED).sum(axis=1).max() == 1  # one operator
    assert summaries["oracle"]["intv_frames"] > 0 and summaries["oracle"]["help_requests"] == 0


def test_one_operator_watches_one_robot_at_a_time_riskiest_first(tmp_path, weak_policy, capsys):  # noqa: F811
    """Every robot asks for help on every frame: the riskiest gets the operator, the others wait
    unwatched (their failures are missed ones) until it is free again."""
    risk, root, timeline = varied_risk(tmp_path / "risk"), tmp_path / "fleet", tmp_path / "timeline.json"
    summary = deploy(capsys, root, weak_policy, risk, 4, "--fleet.robots=3", "--fleet.operators=1",
                     f"--fleet.timeline={timeline}")  # fmt: skip
    states = np.array(json.loads(timeline.read_text())["frames"])
    attended = states >= RobotState.WATCHED
    assert states.shape[1] == 3 and attended.sum(axis=1).max() == 1
    assert (states == RobotState.WAITING).any() and (states == RobotState.DRIVEN).any()
    first = read_columns(root, ["episode_index", "frame_index", "observation.state"])
    starts = (first["frame_index"].reshape(-1) == 0) & (first["episode_index"].reshape(-1) < 3)
    model = RiskModel.from_pretrained(risk)
    risks = [model.risk({"observation.state": s}) for s in np.asarray(first["observation.state"])[starts]]
    assert len(set(risks)) == 3 and list(states[0]).index(RobotState.WATCHED) == int(np.argmax(risks))
    log = outcomes(root)
    metrics = summary["fleet"]
    assert metrics["attempts"] == len(log) == 4 and metrics["waited_frames"] > 0
    assert metrics["missed_failures"] == sum(e["missed_failure"] for e in log) > 0
    for robot in metrics["per_robot"]:
        mine = [e for e in log if e["robot"] == robot["robot"]]
        assert robot["attempts"] == len(mine) and robot["waited_frames"] == sum(
            e["waited_frames"] for e in mine
        )
        assert robot["attended_frames"] == sum(e["attended_frames"] for e in mine)
    assert metrics["operators_busy"] <= 1.0 and metrics["clock_frames"] == len(states)


def test_fleet_flags_are_refused_where_they_cannot_work(tmp_path, weak_policy, capsys):  # noqa: F811
    fires = constant_risk(tmp_path / "fires", 10.0)
    base = ["record", "--env.type=robosuite", "--env.task=Lift", "--teleop.type=simulated",
            f"--policy.path={weak_policy}", f"--dataset.root={tmp_path / 'x'}"]  # fmt: skip
    cases = {
        "--fleet.operators=3 must be between 1 and --fleet.robots=2": [
            "--fleet.robots=2", "--fleet.operators=3", f"--risk.path={fires}",
            "--teleop.attention=on_request"],
        "--fleet.robots > 1 needs --risk.path=DIR and --teleop.attention=on_request": [
            "--fleet.robots=2", f"--risk.path={fires}"],
        "steps its robots in one process": [
            "--fleet.robots=2", f"--risk.path={fires}", "--teleop.attention=on_request", "--workers=2"],
    }  # fmt: skip
    for message, flags in cases.items():
        assert main([*base, *flags]) == 1
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
    rounds = ["rounds", f"--config_path={CONFIG}", f"--output_dir={tmp_path / 'run'}", "--fleet.robots=2"]
    refit_only = [*rounds, "--teleop.attention=on_request", "--risk.retrain=true"]
    assert main(refit_only) == 1
    assert "round 1's deployment: --fleet.robots > 1 needs --risk.path=DIR" in capsys.readouterr().err
    gated = [*rounds, f"--risk.path={fires}", "--teleop.attention=on_request"]
    assert main([*gated, "--deployment.workers=2"]) == 1
    assert (
        "round 1's deployment: --fleet.robots > 1 steps its robots in one process: use --deployment.workers=1"
        in (capsys.readouterr().err)
    )
    assert main([*rounds, "--risk.threshold=0.5"]) == 1
    assert "--risk.threshold needs --risk.path=DIR or --risk.retrain=true" in capsys.readouterr().err
    assert main([*gated, f"--fleet.timeline={tmp_path / 't.json'}"]) == 1
    assert "--fleet.timeline is record's" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_a_rounds_run_deploys_on_a_fleet_and_reports_it_per_robot(tmp_path, capsys):
    """Demonstrations recorded before any predictor existed (so without ``help_request``) warm-start a
    fleet run whose rounds store it: the common order of work."""
    out, fires, demos = tmp_path / "run", constant_risk(tmp_path / "fires", 10.0), tmp_path / "demos"
    record = ["record", "--env.type=robosuite", "--env.task=Lift", "--env.episode_length=120",
              "--teleop.type=simulated", f"--dataset.root={demos}", "--dataset.num_episodes=3"]  # fmt: skip
    assert main(record) == 0
    capsys.readouterr()
    info = json.loads((demos / "meta" / "info.json").read_text())
    assert "help_request" not in info["features"]
    flags = ["--rounds=1", "--train.steps=20", "--eval.n_episodes=2", "--rerun=false",
             "--deployment.num_episodes=3", "--fleet.robots=2", "--fleet.operators=1", f"--risk.path={fires}",
             "--teleop.attention=on_request", f"--warm_start.dataset={demos}"]  # fmt: skip
    done = subprocess.run(rounds_command(out, *flags), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    layout = RunLayout(out)
    demo_columns = read_columns(layout.round_dataset(0), ["help_request"])
    assert len(demo_columns["help_request"]) == info["total_frames"] and not np.any(
        demo_columns["help_request"]
    )
    assert json.loads(layout.results.read_text())["rounds"][0]["memory_episodes"] == 3
    log = [json.loads(line) for line in layout.outcomes(1).read_text().splitlines()]
    assert {e["robot"] for e in log} == {0, 1}
    fleet = json.loads(layout.results.read_text())["rounds"][1]["fleet"]
    assert fleet["robots"] == 2 and fleet["operators"] == 1 and fleet["attempts"] == len(log)
    assert sum(r["attempts"] for r in fleet["per_robot"]) == len(log)
    states = np.array(json.loads(layout.fleet_timeline(1).read_text())["frames"])
    assert states.shape[1] == 2 and (states >= RobotState.WATCHED).sum(axis=1).max() == 1
    assert "deployment: a fleet of 2 robots with 1 operator(s), attention on_request" in done.stdout
    assert "fleet of 2 robots, 1 operators" in done.stdout and "ROHE x1000" in done.stdout


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_stops_a_fleet_session_keeping_every_saved_attempt_and_it_resumes(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
    sig,
):
    """SIGTERM to the command (``kill``, a study stopping it) or SIGINT to its group (Ctrl-C) after an
    attempt is saved: it exits with the signal's code, the dataset holds every saved attempt, and the
    same command with ``--resume`` goes on from the next attempt's seed."""
    fires, root = constant_risk(tmp_path / "fires", 10.0), tmp_path / "fleet"
    log = tmp_path / "fleet.jsonl"
    flags = ["record", "--env.type=robosuite", "--env.task=Lift", f"--env.episode_length={HORIZON}",
             "--teleop.type=simulated", "--teleop.attention=on_request", f"--policy.path={weak_policy}",
             f"--risk.path={fires}", f"--dataset.root={root}", "--dataset.keep_failed=true",
             "--dataset.video=false", "--fleet.robots=2", f"--outcomes_log={log}"]  # fmt: skip
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "osmesa"}
    proc = subprocess.Popen([sys.executable, "-m", "lerobot_sirius", *flags, "--dataset.num_episodes=50"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
                            start_new_session=True)  # fmt: skip
    deadline = time.monotonic() + 300
    while sealed_episodes(root) < 1 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert proc.poll() is None and sealed_episodes(root) >= 1, "no attempt saved in time"
    sealed = sealed_episodes(root)
    os.killpg(proc.pid, sig) if sig == signal.SIGINT else os.kill(proc.pid, sig)
    stdout = proc.communicate(timeout=120)[0]
    check_clean_stop(root, proc, stdout, sealed, sig.name)
    kept = LeRobotDataset("local/fleet", root=root).num_episodes
    before = [json.loads(line) for line in log.read_text().splitlines()]
    assert sum(e["saved"] for e in before) == kept
    assert main([*flags, "--dataset.num_episodes=2", "--resume=true"]) == 0
    capsys.readouterr()
    after = [json.loads(line) for line in log.read_text().splitlines()]
    assert LeRobotDataset("local/fleet", root=root).num_episodes == kept + 2
    seeds = [e["seed"] for e in after]
    assert len(set(seeds)) == len(seeds) and min(seeds[len(before) :]) > max(seeds[: len(before)])


def test_a_fleet_runs_for_a_fixed_time_and_counts_what_ended_on_its_clock(tmp_path, weak_policy, capsys):  # noqa: F811
    """Fleet-DAgger's fixed time: the session ends when the clock reaches --fleet.horizon_frames, the
    attempt it cut is not saved, and the throughput counts every success that ended on the clock."""
    fires, timeline = constant_risk(tmp_path / "fires", 10.0), tmp_path / "timeline.json"
    summary = deploy(capsys, tmp_path / "fleet", weak_policy, fires, 50, "--fleet.robots=2",
                     "--fleet.horizon_frames=150", f"--fleet.timeline={timeline}")  # fmt: skip
    metrics = summary["fleet"]
    assert summary["stopped_by"] == "fleet.horizon_frames" and summary["discarded"] == 1
    assert metrics["clock_frames"] == metrics["horizon_frames"] == 150
    assert len(json.loads(timeline.read_text())["frames"]) == 150
    log = outcomes(tmp_path / "fleet")
    assert metrics["attempts"] == len(log) == summary["episodes_saved"]
    assert metrics["successes"] <= metrics["throughput"] <= metrics["successes"] + 1
    assert sum(e["frames"] for e in log) <= 2 * 150


def asking_runs(states: np.ndarray) -> np.ndarray:
    """Per frame and robot, the frame since which it has wanted an operator (-1: it does not)."""
    since = np.full(states.shape, -1)
    for t, row in enumerate(states):
        for j, state in enumerate(row):
            if state >= RobotState.WAITING:
                since[t, j] = since[t - 1, j] if t and since[t - 1, j] >= 0 else t
    return since


def test_fifo_gives_a_free_operator_to_the_robot_that_has_waited_longest_and_random_is_seeded(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
):
    risk = varied_risk(tmp_path / "risk")
    timelines = {}
    for name, allocator in (("fifo", "fifo"), ("random", "random"), ("random_again", "random")):
        path = tmp_path / f"{name}.json"
        deploy(capsys, tmp_path / name, weak_policy, risk, 4, "--fleet.robots=3",
               f"--fleet.allocator={allocator}", f"--fleet.timeline={path}")  # fmt: skip
        timelines[name] = np.array(json.loads(path.read_text())["frames"])
    states = timelines["fifo"]
    since, attended = asking_runs(states), states >= RobotState.WATCHED
    handed = 0
    for t in range(1, len(states)):
        for j in np.flatnonzero(attended[t] & ~attended[t - 1]):
            waiting = np.flatnonzero(states[t] == RobotState.WAITING)
            assert all(since[t, k] >= since[t, j] for k in waiting), (t, j, since[t])
            handed += bool(waiting.size)
    assert handed > 0  # some hand-overs had a choice to make
    np.testing.assert_array_equal(timelines["random"], timelines["random_again"])
    assert (timelines["random"] >= RobotState.WATCHED).sum(axis=1).max() == 1


def attempt_starts(log: list[dict], robots: int) -> list[set[int]]:
    """Per robot, the clock frames at which it began a new attempt (its attempts follow each other)."""
    starts = [{0} for _ in range(robots)]
    ends = [0] * robots
    for record in sorted(log, key=lambda e: e["attempt"]):
        ends[record["robot"]] += record["frames"]
        starts[record["robot"]].add(ends[record["robot"]])
    return starts


def preemptions(states: np.ndarray, log: list[dict]) -> list[tuple[int, int, int]]:
    """(frame, robot that lost its operator while it still wanted one, robot that got it): a robot
    beginning a new attempt has not lost its operator, it has let it go."""
    attended, starts = states >= RobotState.WATCHED, attempt_starts(log, states.shape[1])
    found = []
    for t in range(1, len(states)):
        lost = [
            a
            for a in np.flatnonzero(attended[t - 1] & (states[t] == RobotState.WAITING))
            if t not in starts[a]
        ]
        got = np.flatnonzero(attended[t] & ~attended[t - 1])
        found += [(t, int(a), int(b)) for a, b in zip(lost, got, strict=False)]
    return found


def test_with_pre_emption_an_operator_leaves_for_a_riskier_robot_after_the_minimum_time(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
):
    """Two robots that always ask, one operator: without pre-emption the operator stays while its
    robot wants it; with --fleet.min_intervention_frames=10 it moves to the riskier robot, never
    before it has stayed 10 frames, and an operator in control hands control back as it goes."""
    risk = varied_risk(tmp_path / "risk")
    timelines = {}
    for name, extra in (("stay", []), ("preempt", ["--fleet.min_intervention_frames=10"])):
        path = tmp_path / f"{name}.json"
        deploy(capsys, tmp_path / name, weak_policy, risk, 3, "--fleet.robots=2",
               f"--fleet.timeline={path}", *extra)  # fmt: skip
        timelines[name] = np.array(json.loads(path.read_text())["frames"])
    assert preemptions(timelines["stay"], outcomes(tmp_path / "stay")) == []
    states = timelines["preempt"]
    moves = preemptions(states, outcomes(tmp_path / "preempt"))
    assert moves, "no pre-emption happened"
    attended = states >= RobotState.WATCHED
    for t, lost, _ in moves:
        held = 0
        while t - 1 - held >= 0 and attended[t - 1 - held, lost]:
            held += 1
        assert held >= 10, (t, lost, held)
    log = outcomes(tmp_path / "preempt")
    reasons = [e["reason"] for a in log for e in a["operator"]["events"] if e["kind"] == "handback"]
    driven_lost = [1 for t, lost, _ in moves if states[t - 1, lost] == RobotState.DRIVEN]
    assert reasons.count("preempted") >= len(driven_lost)


def test_a_failed_robot_waits_for_an_operator_to_reset_it_before_its_next_attempt(
    tmp_path,
    weak_policy,  # noqa: F811
    capsys,
):
    """Nobody is ever called (the predictor never fires), so every attempt of the weak policy fails
    alone and needs a hard reset of 20 frames by the one operator, one robot at a time."""
    silent, timeline = constant_risk(tmp_path / "silent", -10.0), tmp_path / "timeline.json"
    summary = deploy(capsys, tmp_path / "fleet", weak_policy, silent, 4, "--fleet.robots=2",
                     "--fleet.reset_frames=20", f"--fleet.timeline={timeline}")  # fmt: skip
    metrics = summary["fleet"]
    states = np.array(json.loads(timeline.read_text())["frames"])
    log = outcomes(tmp_path / "fleet")
    assert not any(e["success"] for e in log) and metrics["hard_resets"] >= len(log) - 1
    resetting = states == RobotState.RESETTING
    assert resetting.sum() == metrics["reset_frames"] > 0 and resetting.sum(axis=1).max() == 1
    for robot in range(2):  # its attempts, its resets and its waits for a reset do not overlap
        frames = sum(e["frames"] for e in log if e["robot"] == robot)
        waits = (states[:, robot] == RobotState.WAITING).sum()
        assert frames + resetting[:, robot].sum() + waits <= len(states)
    assert metrics["operators_busy"] == pytest.approx(metrics["reset_frames"] / len(states))
    # Idle: stopped for a reset, waiting for the operator or being reset.
    stopped = resetting.sum() + sum((states[:, r] == RobotState.WAITING).sum() for r in range(2))
    assert metrics["idle_robot_frames"] == stopped and metrics["idle_share"] == pytest.approx(
        stopped / states.size
    )


BENCH_FLEET = Path(__file__).resolve().parents[1] / "scripts" / "bench_fleet.py"


def bench_fleet(tmp_path: Path, policy: Path, risk: Path, *extra: str) -> subprocess.CompletedProcess:
    """``scripts/bench_fleet.py`` on Lift: two robots, one operator, two fleet seeds, a fixed time."""
    return subprocess.run(
        [sys.executable, str(BENCH_FLEET), f"--policy={policy}", f"--risk={risk}", "--task=Lift",
         f"--episode-length={HORIZON}", "--robots", "2", "--operators", "1", "--fleet-seeds", "0", "1",
         "--horizon-frames=150", "--allocators", "risk", "risk_preempt", "--min-intervention-frames=5",
         f"--out={tmp_path / 'out'}", f"--json={tmp_path / 'bench.json'}", *extra],
        capture_output=True, text=True, timeout=900, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )  # fmt: skip


def test_the_fleet_bench_compares_pre_emption_and_hard_resets_paired_by_seed_and_resumes(
    tmp_path,
    weak_policy,  # noqa: F811
):
    """The bench's risk_preempt runs the risk allocator with pre-emption and is compared with it seed
    by seed; --reset-frames gives hard resets; a rerun takes every session from --out, and a rerun
    with other session flags, or with another predictor saved at the same path, is refused in one line
    naming what differs."""
    risk = varied_risk(tmp_path / "risk")
    first = bench_fleet(tmp_path, weak_policy, risk, "--reset-frames=10")
    assert first.returncode == 0, first.stderr[-3000:]
    report = json.loads((tmp_path / "bench.json").read_text())
    sessions = {(s["allocator"], s["fleet_seed"]): s for s in report["fleets"]}
    assert sorted(sessions) == [("risk", 0), ("risk", 1), ("risk_preempt", 0), ("risk_preempt", 1)]
    for seed in (0, 1):
        assert sessions[("risk", seed)]["timeline"] != sessions[("risk_preempt", seed)]["timeline"]
    resetting = str(int(RobotState.RESETTING))
    assert any(resetting in robot for s in sessions.values() for robot in s["timeline"])
    assert all(s["idle_robot_frames"] > 0 for s in sessions.values() if resetting in "".join(s["timeline"]))
    preempt = next(r for r in report["summary"] if r["allocator"] == "risk_preempt")
    assert preempt["seeds"] == [0, 1] and "throughput_minus_risk" in preempt

    again = bench_fleet(tmp_path, weak_policy, risk, "--reset-frames=10")
    assert again.returncode == 0, again.stderr[-3000:]
    # Each session's wall time is kept with it: a session recorded again would not give the same.
    assert json.loads((tmp_path / "bench.json").read_text())["fleets"] == report["fleets"]

    other = bench_fleet(tmp_path, weak_policy, risk, "--reset-frames=0")
    assert other.returncode != 0
    assert other.stderr.strip().splitlines()[-1].endswith("(reset_frames): use another --out")
    varied_risk(risk, seed=1)  # another predictor saved in place, under the same path
    moved = bench_fleet(tmp_path, weak_policy, risk, "--reset-frames=10")
    assert moved.returncode != 0
    assert moved.stderr.strip().splitlines()[-1].endswith("(risk_weights): use another --out")
