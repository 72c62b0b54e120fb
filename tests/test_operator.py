"""SimulatedOperator: late takeover, the clock, hand-back past a stable bottleneck, repeated failures,
a jammed expert, the trace, team success, determinism."""

import numpy as np
import pytest

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.envs.robosuite_env import RobosuiteEnv
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.experts import make_expert
from lerobot_sirius.recording.loop import choose_action
from lerobot_sirius.teleop.gated import GatedTeleoperator
from lerobot_sirius.teleop.simulated import SimulatedOperator, SimulatedOperatorConfig

ACTION_NAMES = ["dx", "dy", "dz", "droll", "dpitch", "dyaw", "gripper"]
SUCCESS_HOLD = 5  # record's --episode.success_hold_frames default
NEVER = 10**6  # a threshold that never fires


def operator(env: RobosuiteEnv, **overrides) -> SimulatedOperator:
    op = SimulatedOperator(SimulatedOperatorConfig(task=env.task, **overrides))
    op.attach(env)
    op.connect()
    return op


def run_team(env, op, policy, seed: int) -> list[dict]:
    """A gated episode as ``record`` runs it (ends once the task stays solved SUCCESS_HOLD frames, or at
    the horizon); one record per frame: class, the operator's trouble state, stage, phase, success."""
    obs, _ = env.reset(seed=seed)
    op.reset_episode(seed)
    frames, streak = [], 0
    for frame in range(env.horizon):
        proposal = policy(env, frame)
        command = op.gate(obs, proposal)
        action, data_class = choose_action(command, proposal, op, ACTION_NAMES)
        frames.append(
            {
                "active": command.active,
                "class": data_class,
                "trouble_since": op.watch.trouble_since,
                "stage": op.expert.stage(env),
                "phase": op.expert.phase,
                "success": False,
            }
        )
        obs, _, _, _, info = env.step(action)
        frames[-1]["success"] = info["is_success"]
        streak = streak + 1 if info["is_success"] else 0
        if streak >= SUCCESS_HOLD:
            break
    return frames


def intv_runs(frames: list[dict]) -> list[tuple[int, int]]:
    """[start, end) of each run of INTV frames."""
    mask = np.array([f["class"] == DataClass.INTV for f in frames], dtype=np.int8)
    edges = np.diff(np.concatenate([[0], mask, [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def zeros(env, frame):
    return np.zeros(7, dtype=np.float32)


def open_gripper(env, frame):
    """Does nothing but hold the gripper open: drops whatever it is handed."""
    return np.array([0, 0, 0, 0, 0, 0, -1], dtype=np.float32)


@pytest.fixture(scope="module")
def lift() -> RobosuiteEnv:
    return RobosuiteEnv(task="Lift", terminate_on_success=False)


@pytest.fixture(scope="module")
def nut() -> RobosuiteEnv:
    return RobosuiteEnv(task="NutAssemblySquare", terminate_on_success=False)


def test_is_a_gated_teleoperator_that_always_acts_without_a_policy(lift):
    op = operator(lift)
    assert isinstance(op, GatedTeleoperator)
    assert list(op.action_features) == ACTION_NAMES
    obs, _ = lift.reset(seed=0)
    op.reset_episode(0)
    for _ in range(3):
        command = op.gate(obs, None)
        assert command.active and command.action.shape == (7,)
        obs, *_ = lift.step(command.action)
    assert set(op.get_action()) == set(op.action_features)


@pytest.mark.parametrize("reaction_frames", [15, 4])
def test_takes_over_exactly_reaction_frames_after_trouble_starts(lift, reaction_frames):
    op = operator(lift, reaction_frames=reaction_frames, no_progress_frames=10)
    frames = run_team(lift, op, zeros, seed=2)
    takeover = next(i for i, f in enumerate(frames) if f["active"])
    trouble_start = frames[takeover - 1]["trouble_since"]
    assert takeover - trouble_start == reaction_frames
    assert all(f["trouble_since"] is not None for f in frames[trouble_start:takeover])
    assert op.reason == "no_progress"
    assert frames[-1]["success"]


def scripted_trouble(op: SimulatedOperator, reasons: list[str | None]) -> int | None:
    """Gate frames with ``trouble`` replaced by ``reasons``; the frame the operator takes over at."""
    script = iter(reasons)
    op.trouble = lambda *args: next(script)
    for frame in range(len(reasons)):
        if op.gate({}, np.zeros(7, dtype=np.float32)).active:
            return frame
    return None


def test_one_clean_frame_does_not_restart_the_reaction(lift):
    op = operator(lift, reaction_frames=15, clear_frames=5)
    lift.reset(seed=0)
    op.reset_episode(0)
    trouble = ["no_progress"] * 6 + [None] + ["no_progress"] * 20
    assert scripted_trouble(op, trouble) == 15  # counted from the first frame of trouble
    op.reset_episode(0)
    trouble = ["no_progress"] * 6 + [None] * 5 + ["no_progress"] * 20
    assert scripted_trouble(op, trouble) == 11 + 15  # five clean frames end the spell


@pytest.mark.parametrize(("judging", "after"), [(True, 0), (False, 15)])
def test_a_waiting_robot_judged_meanwhile_is_taken_over_as_soon_as_its_operator_comes(lift, judging, after):
    """Twenty frames of trouble while no operator is free, then one comes: judged while it waited, the
    spell began at frame 0 and has lasted the 15 reaction frames, so it takes over at once; blind, it
    starts judging only when it comes and takes over 15 frames later."""
    op = operator(lift, reaction_frames=15)
    lift.reset(seed=0)
    op.reset_episode(0)
    script = iter(["no_progress"] * 60)
    op.trouble = lambda *args: next(script)
    op.assign(False, judging=judging)
    assert not any(op.gate({}, np.zeros(7, dtype=np.float32)).active for _ in range(20))
    op.assign(True)
    assert scripted_frames(op, 30).index(True) == after
    assert op.watch.trouble_since == (0 if judging else 20)


def scripted_frames(op: SimulatedOperator, frames: int) -> list[bool]:
    return [op.gate({}, np.zeros(7, dtype=np.float32)).active for _ in range(frames)]


def test_stage_falls_are_debounced(lift):
    op = operator(lift, stage_debounce_frames=5)
    op.reset_episode(0)
    seen = []
    for raw in [1, 1, 0, 1, 0, 0, 0, 0, 0, 0]:  # a grasp contact that flickers, then is really lost
        seen.append(op._debounced_stage(raw))
        op.watch.frame += 1
    assert seen == [1, 1, 1, 1, 1, 1, 1, 1, 0, 0]


def test_a_competent_robot_is_left_alone(lift):
    robot_expert = make_expert("Lift")
    robot_expert.reset(11)
    op = operator(lift)
    frames = run_team(lift, op, lambda env, frame: robot_expert.act(env), seed=6)
    assert frames[-1]["success"] and not any(f["active"] for f in frames)
    assert op.trace().events == []


def test_dropped_object_triggers_a_late_takeover(lift):
    robot_expert = make_expert("Lift")
    robot_expert.reset(3)

    def drops_after_grasp(env, frame):
        action = robot_expert.act(env)
        if robot_expert.stage(env) >= 1 or getattr(drops_after_grasp, "released", False):
            drops_after_grasp.released = True
            action = np.zeros(7, dtype=np.float32)
            action[6] = -1.0
        return action

    op = operator(lift, no_progress_frames=1000, stall_factor=100.0, divergence_threshold=100.0)
    frames = run_team(lift, op, drops_after_grasp, seed=3)
    takeover = next(i for i, f in enumerate(frames) if f["active"])
    assert op.reason == "dropped"
    assert takeover - frames[takeover - 1]["trouble_since"] == op.config.reaction_frames
    assert frames[-1]["success"]


def test_short_time_means_an_immediate_takeover_kept_to_the_end(lift):
    # The robot idles and nothing else counts as trouble: only the clock makes the operator step in.
    op = operator(lift, no_progress_frames=NEVER, stall_factor=NEVER)
    frames = run_team(lift, op, zeros, seed=1)
    threshold = op.config.time_margin * op.expert.config.finish_frames[0] + op.config.time_reserve_frames
    (takeover,) = op.trace().takeovers
    assert takeover.frame == lift.horizon - int(threshold)  # at once, no reaction delay
    assert takeover.reason == "time_short" and takeover.hold == "time_short"
    assert not op.trace().handbacks
    assert intv_runs(frames) == [(takeover.frame, len(frames))]
    assert frames[-1]["success"]


def test_hands_back_past_the_grasp_only_once_it_is_stable_and_never_at_success(nut):
    op = operator(nut)
    frames = run_team(nut, op, zeros, seed=0)
    trace = op.trace()
    assert frames[-1]["success"]
    assert trace.handbacks, "the operator should hand control back once the nut is held"
    for handback in trace.handbacks:
        start = handback.frame
        assert frames[start]["active"] is False and frames[start - 1]["active"] is True
        assert handback.stage == 1 and handback.phase not in op.expert.critical_phases
        held = [f["stage"] >= 1 for f in frames[start - op.config.stable_frames : start]]
        assert all(held), "the grasp must hold for stable_frames before the hand-back"
        assert handback.time_left > op.clock_threshold() + op.config.handback_slack_frames
    assert len(trace.takeovers) == len(trace.handbacks) + 1
    assert trace.takeovers[-1].hold == "final_bottleneck"
    first_success = next(i for i, f in enumerate(frames) if f["success"])
    assert all(f["active"] for f in frames[first_success:]), "the operator holds the success itself"
    assert intv_runs(frames) == [(i.frame, i.end) for i in trace.interventions()]
    assert trace.horizon_holder is None and trace.frames == len(frames)


def test_no_hand_back_when_little_time_is_left():
    # 300 frames: time enough to take over for trouble at the reach, not to hand back after the grasp
    env = RobosuiteEnv(task="NutAssemblySquare", horizon=300, terminate_on_success=False)
    op = operator(env)
    frames = run_team(env, op, zeros, seed=0)
    trace = op.trace()
    assert frames[-1]["success"]
    (takeover,) = trace.takeovers  # with 400 frames it hands back after the grasp; here it may not
    assert takeover.hold is None and not trace.handbacks
    (keep,) = trace.keeps  # the dropped hand-back is logged, with why
    assert keep.reason == keep.hold == "time_short" and keep.stage == 1 and keep.frame > takeover.frame
    assert intv_runs(frames) == [(takeover.frame, len(frames))]
    assert [i.hold for i in trace.interventions()] == ["time_short"]


def test_a_second_failure_at_the_same_bottleneck_keeps_control(nut):
    op = operator(nut)
    frames = run_team(nut, op, open_gripper, seed=1)
    trace = op.trace()
    assert frames[-1]["success"]
    first, second = trace.takeovers
    assert first.bottleneck == second.bottleneck == 0 and first.hold is None
    assert second.reason in ("dropped", "divergence") and second.hold == "repeat_failure"
    assert len(trace.handbacks) == 1 and intv_runs(frames)[-1] == (second.frame, len(frames))


def overreach(env, frame):
    """Pushes the arm out to the edge of its reach, where the elbow locks straight and the arm jams."""
    return np.array([1, 0, 0.3, 0, 0, 0, -1], dtype=np.float32)


def test_a_robot_that_overreaches_is_stopped_before_the_arm_locks(nut):
    op = operator(nut, no_progress_frames=NEVER, stall_factor=NEVER)  # only the stretched arm is trouble
    frames = run_team(nut, op, overreach, seed=0)
    takeover = op.trace().takeovers[0]
    assert takeover.reason == "overreach"
    assert frames[-1]["success"]


def test_an_expert_left_with_a_locked_arm_recovers(nut):
    # The robot locks the arm straight, then idles; the operator ignores the stretched arm and steps in
    # only when the clock says so. From there the expert's own moves jam unless it unfolds the arm.
    def lock_then_idle(env, frame):
        return overreach(env, frame) if frame < 40 else np.array([0, 0, 0, 0, 0, 0, -1], dtype=np.float32)

    op = operator(nut, no_progress_frames=NEVER, stall_factor=NEVER, overreach_margin=-1.0)
    frames = run_team(nut, op, lock_then_idle, seed=0)
    trace = op.trace()
    takeover, recovery = trace.takeovers[0], trace.recoveries[0]
    assert takeover.reason == "time_short"
    assert recovery.reason == "outstretched" and recovery.frame - takeover.frame <= 1
    assert frames[-1]["success"] and trace.horizon_holder is None


def test_an_arm_left_with_the_wrist_against_its_stop_is_taken_home_first(nut):
    # The robot tips the gripper back until the wrist flexion joint is against its stop, then idles;
    # the operator, stepping in when nothing moves, first takes the arm home along its joints.
    def pin_then_idle(env, frame):
        tipping = np.array([0, 0, 0, 0, -1, 0, -1], dtype=np.float32)
        return tipping if frame < 40 else np.array([0, 0, 0, 0, 0, 0, -1], dtype=np.float32)

    op = operator(nut, overreach_margin=-1.0, no_progress_frames=60)  # not before the joint is pinned
    frames = run_team(nut, op, pin_then_idle, seed=0)
    trace = op.trace()
    takeover, recovery = trace.takeovers[0], trace.recoveries[0]
    assert recovery.reason == "pinned" and recovery.frame == takeover.frame
    assert frames[-1]["success"] and trace.horizon_holder is None


def test_a_badly_held_nut_is_taken_over_grasped_again_and_handed_back():
    # 500 frames: at 400 the regrasp ends with too little time left to hand back (a keep)
    nut = RobosuiteEnv(task="NutAssemblySquare", horizon=500, terminate_on_success=False)
    robot = make_expert("NutAssemblySquare")
    robot.reset(0)
    held = []

    def grasps_then_tilts(env, frame):
        """Grasps and lifts the nut like the expert, then tips the gripper over and holds still."""
        if len(held) < 15:
            held.extend([frame] if robot.stage(env) >= 1 else [])
            return robot.act(env)
        tipping = frame - held[-1] <= 12
        return np.array([0, 0, 0, 0, 1.0 if tipping else 0.0, 0, 1], dtype=np.float32)

    op = operator(nut)
    frames = run_team(nut, op, grasps_then_tilts, seed=0)
    trace = op.trace()
    first, handback = trace.takeovers[0], trace.handbacks[0]
    # a bad grasp is a failure of the grasp (bottleneck 0), though the nut was held (stage 1)
    assert first.reason == "bad_grasp" and first.stage == 1 and first.bottleneck == 0 and first.hold is None
    during = frames[first.frame : handback.frame]
    assert "set_down" in {f["phase"] for f in during} and op.expert.regrasps == 1
    # handed back only once the new grasp has held stable_frames, not while the nut was let go
    last_backtrack = max(i for i, f in enumerate(during) if f["phase"] in op.expert.alarm_phases)
    assert handback.frame - (first.frame + last_backtrack) > op.config.stable_frames
    assert all(f["stage"] >= 1 for f in frames[handback.frame - op.config.stable_frames : handback.frame])
    # the robot then idles with the nut: the next takeover is at the insertion, held to the end
    second = trace.takeovers[1]
    assert second.frame > handback.frame and second.bottleneck == 1 and second.hold == "final_bottleneck"
    assert len(trace.takeovers) == 2 and frames[-1]["success"] and trace.horizon_holder is None


def test_the_trace_says_who_held_control_when_the_horizon_hit():
    env = RobosuiteEnv(task="Lift", horizon=30, terminate_on_success=False)
    op = operator(env, no_progress_frames=NEVER, stall_factor=NEVER, time_margin=0.0, time_reserve_frames=0)
    frames = run_team(env, op, zeros, seed=0)
    assert len(frames) == 30 and not any(f["active"] for f in frames)
    assert op.trace().horizon_holder == "robot" and op.trace().to_dict()["interventions"] == []
    op = operator(env)  # 30 frames are less than the expert needs: it takes over at once
    frames = run_team(env, op, zeros, seed=0)
    trace = op.trace().to_dict()
    assert trace["horizon_holder"] == "operator" and trace["frames"] == len(frames)
    assert [(i["frame"], i["end"]) for i in trace["interventions"]] == intv_runs(frames) == [(0, len(frames))]


def test_deterministic_for_a_seed(lift):
    first_op, second_op = operator(lift, seed=5), operator(lift, seed=5)
    first = run_team(lift, first_op, zeros, seed=4)
    second = run_team(lift, second_op, zeros, seed=4)
    assert [f["active"] for f in first] == [f["active"] for f in second]
    assert first_op.trace().to_dict() == second_op.trace().to_dict()


def test_gate_needs_an_attached_env():
    op = SimulatedOperator(SimulatedOperatorConfig(task="Lift"))
    with pytest.raises(SiriusDataError, match="attach"):
        op.gate({}, np.zeros(7))


@pytest.mark.slow
def test_zero_policy_team_success_rate_nut_assembly(nut):
    op = operator(nut)
    outcomes = [run_team(nut, op, zeros, seed)[-1]["success"] for seed in range(20)]
    assert all(outcomes)
