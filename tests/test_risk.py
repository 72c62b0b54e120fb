"""The help-request predictor: targets at a horizon, its metrics, and `lerobot-sirius risk-train`."""

import dataclasses
import json
import subprocess
from itertools import product

import numpy as np
import pytest
from test_record import constant_risk, weak_policy  # noqa: F401  (weak_policy is a fixture)

from lerobot_sirius.cli import main
from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.round_dataset import read_episodes
from lerobot_sirius.errors import SiriusDataError
from lerobot_sirius.hub import check_policy_folder
from lerobot_sirius.risk.context import context_rows
from lerobot_sirius.risk.frames import load_frames
from lerobot_sirius.risk.metrics import (
    auroc,
    precision_recall,
    threshold_for_alarm_budget,
    threshold_for_recall,
)
from lerobot_sirius.risk.model import RiskModel
from lerobot_sirius.risk.targets import risk_targets
from lerobot_sirius.rounds.layout import RunLayout
from lerobot_sirius.rounds.risk_stage import risk_roots
from lerobot_sirius.testing.datasets import Episode, frame_labels, low_dim_features, write_dataset

D, R, I = DataClass.DEMO, DataClass.ROBOT, DataClass.INTV
STATE_DIM = 3
# Frames before the intervention in the synthetic deployments, and its length.
LEAD, INTV_FRAMES, TAIL = 50, 6, 10


def run_inline(capsys, *args: str) -> subprocess.CompletedProcess:
    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)


def test_targets_at_a_horizon():
    # robot x5, intv x2, robot x3, intv x1; horizon 2.
    labels = frame_labels([[R, R, R, R, R, I, I, R, R, R, I], [D, D, R]])
    used, positive = risk_targets(labels, horizon=2)
    assert used.tolist() == [1, 1, 1, 1, 1, 1, 0, 1, 1, 1, 1, 0, 0, 1]
    assert positive.tolist() == [0, 0, 0, 1, 1, 1, 0, 0, 1, 1, 1, 0, 0, 0]
    used, positive = risk_targets(labels, horizon=2, demos_negative=True)
    assert used[11:].tolist() == [1, 1, 1] and not positive[11:].any()


def test_a_failure_nobody_stepped_into_is_positive_in_its_last_frames():
    success = np.zeros(18, dtype=bool)
    success[11] = True  # episode 1 succeeded; episodes 0 and 2 failed, 2 with an intervention
    labels = dataclasses.replace(frame_labels([[R] * 6, [R] * 6, [R, R, I, I, R, R]]), success=success)
    used, positive = risk_targets(labels, horizon=2)
    assert positive.tolist() == [0, 0, 0, 0, 1, 1] + [0] * 6 + [1, 1, 1, 0, 0, 0]
    assert used[:12].all()
    _, unseen_ignored = risk_targets(labels, horizon=2, unseen_failures=False)
    assert not unseen_ignored[:12].any()


def test_attempts_dropped_as_failed_reach_the_predictors_training_data(tmp_path, weak_policy, capsys):  # noqa: F811
    """Deployed with an operator who waits for calls that never come, the weak policy fails alone: each
    attempt is dropped from the round, kept in the dropped store, and its last frames are positives
    of the next round's predictor."""
    layout = RunLayout(tmp_path / "run")
    silent = constant_risk(tmp_path / "silent", -10.0)
    code = main(["record", "--env.type=robosuite", "--env.task=Lift", "--env.episode_length=40",
                 "--teleop.type=simulated", "--teleop.attention=on_request", f"--policy.path={weak_policy}",
                 f"--risk.path={silent}", f"--dataset.root={layout.round_dataset(1)}",
                 "--dataset.num_episodes=1", "--dataset.keep_failed=false",
                 f"--dataset.dropped_root={layout.dropped(1)}",
                 "--dataset.video=false"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    summary = json.loads(out[out.index("{") :])
    assert summary["stopped_by"] == "too_many_failures" and summary["episodes_saved"] == 0
    episodes = read_episodes(layout.dropped(1))
    assert len(episodes) == summary["dropped_failed"] == 2 and not episodes.success.any()
    layout.memory(1).mkdir(parents=True)
    assert risk_roots(layout, 2) == [layout.memory(1), layout.dropped(1)]
    assert risk_roots(layout, 1) == [layout.memory(0)]
    frames = load_frames([layout.dropped(1)], ["observation.state"])
    used, positive = risk_targets(frames.labels, 20)
    ends = np.r_[np.flatnonzero(np.diff(frames.labels.episode_index)), len(frames.labels) - 1]
    assert positive[ends].all() and positive.sum() == 2 * 20 and used.all()


def test_auroc_matches_pairwise_count():
    rng = np.random.default_rng(0)
    scores = rng.integers(0, 5, 60).astype(float)  # many ties
    positive = rng.random(60) < 0.3
    pairs = [(p > n) + 0.5 * (p == n) for p, n in product(scores[positive], scores[~positive])]
    assert auroc(scores, positive) == pytest.approx(np.mean(pairs))
    threshold = threshold_for_recall(scores, positive, 0.75)
    _, recall = precision_recall(scores, positive, threshold)
    assert recall >= 0.75
    _, below = precision_recall(scores, positive, np.nextafter(threshold, np.inf))
    assert below < 0.75


def deployment(seed: int, intervened: bool = True) -> Episode:
    """A deployment episode whose first state entry rises as its intervention nears (noise elsewhere)."""
    rng = np.random.default_rng(seed)
    start = LEAD + seed % 20
    n = start + INTV_FRAMES + TAIL
    states = rng.normal(0, 1, (n, STATE_DIM)).astype(np.float32)
    if not intervened:
        return Episode([R] * n, round=1, success=True, states=states)
    frames = np.arange(n)
    signal = np.where(frames <= start, 3 * np.exp(-(start - frames) / 15), -1)
    states[:, 0] = signal + rng.normal(0, 0.2, n)
    classes = [R] * start + [I] * INTV_FRAMES + [R] * TAIL
    return Episode(classes, round=1, success=True, states=states)


@pytest.fixture(scope="module")
def learnable(tmp_path_factory):
    root = tmp_path_factory.mktemp("risk") / "round_001"
    features = low_dim_features(state_dim=STATE_DIM)
    episodes = [Episode([D] * 20, round=0, success=True)] + [deployment(s) for s in range(16)]
    return write_dataset(root, episodes, features=features)


def test_risk_train_learns_a_signal_and_saves_a_pushable_folder(learnable, tmp_path, capsys):
    out_dir = tmp_path / "risk"
    out = run_inline(
        capsys, "risk-train", f"--dataset.roots=[{learnable}]", f"--output_dir={out_dir}", "--risk.steps=300",
        "--risk.target_recall=0.9", "--json",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert [r["horizon"] for r in report["horizons"]] == [10, 20, 40]
    assert report["inputs"] == ["observation.state"]
    # A quarter of the 16 deployment episodes each for the test and the threshold (the demo has no
    # frame used), the other half to train on.
    assert report["held_out_episodes"] == report["validation_episodes"] == 4
    assert not set(report["split"]["validation"]) & set(report["split"]["held_out"])
    by_h = {r["horizon"]: r for r in report["horizons"]}
    assert by_h[20]["auroc"] > 0.9
    # Positives at H per episode: the H frames before the start plus the start itself.
    for h, row in by_h.items():
        parts = (row["held_out"], row["validation"], row["train"])
        assert sum(part["positive"] for part in parts) == 16 * (h + 1)
        assert [part["episodes"] for part in parts] == [4, 4, 8]
    saved = out_dir / "pretrained_model"
    check_policy_folder(saved)
    model = RiskModel.from_pretrained(saved)
    assert model.config.horizon == 20 and model.config.threshold == pytest.approx(by_h[20]["threshold"])
    # Its threshold is the one for recall 0.9 on the validation episodes, not on the test episodes.
    frames = load_frames([learnable], None)
    used, positive = risk_targets(frames.labels, 20, False)
    on = {
        name: used & np.isin(frames.labels.episode_index, report["split"][name]) for name in report["split"]
    }
    chosen = {
        name: threshold_for_recall(model.predict(frames.inputs[m]), positive[m], 0.9)
        for name, m in on.items()
    }
    assert model.config.threshold == pytest.approx(chosen["validation"])
    assert model.config.threshold != pytest.approx(chosen["held_out"])
    # On deployments it has never seen, the recall is what the threshold is worth.
    starts = {seed: LEAD + seed % 20 for seed in range(100, 132)}  # the intervention's first frame
    near_start = [deployment(seed).states[start - 20 : start + 1] for seed, start in starts.items()]
    recall = float((model.predict(np.concatenate(near_start)) >= model.config.threshold).mean())
    assert recall >= 0.75, recall
    near = {"observation.state": np.array([3.0, 0.0, 0.0])}
    far = {"observation.state": np.array([0.0, 0.0, 0.0])}
    assert model.risk(near) > model.config.threshold > model.risk(far)
    assert json.loads((out_dir / "risk_report.json").read_text())["horizons"] == report["horizons"]
    table = run_inline(
        capsys, "risk-train", f"--dataset.roots=[{learnable}]", "--risk.steps=20", "--risk.eval_horizons=[20]"
    )
    assert table.returncode == 0 and "AUROC" in table.stdout and "held-out pos" in table.stdout
    assert "threshold chosen on 4 validation episodes (recall 0.8), scored on 4 held-out" in table.stdout
    budget = run_inline(capsys, "risk-train", f"--dataset.roots=[{learnable}]", "--risk.steps=100",
                        "--risk.eval_horizons=[20]", "--risk.alarm_budget=0.1", "--json")  # fmt: skip
    (row,) = json.loads(budget.stdout)["horizons"]
    assert row["threshold_chosen_on"] == "validation episodes, for alarm budget 0.1"
    assert row["validation_scores"]["alarm_rate"] <= 0.1 < row["validation_scores"]["alarm_rate"] + 0.02


def test_the_alarm_budget_threshold_is_the_lowest_that_fires_on_at_most_that_share():
    scores = np.array([0.9, 0.7, 0.7, 0.5, 0.2, 0.1, 0.1, 0.1, 0.0, 0.0])
    assert threshold_for_alarm_budget(scores, 0.1) == 0.9  # one frame of ten
    assert threshold_for_alarm_budget(scores, 0.2) == 0.9  # 0.7 would fire on three
    assert threshold_for_alarm_budget(scores, 0.3) == 0.7
    assert threshold_for_alarm_budget(scores, 0.0) > 0.9
    assert threshold_for_alarm_budget(scores, 1.0) == 0.0


def test_risk_train_refuses_data_without_interventions(tmp_path, capsys):
    root = write_dataset(tmp_path / "robot_only", [deployment(s, intervened=False) for s in range(3)],
                         features=low_dim_features(state_dim=STATE_DIM))  # fmt: skip
    out = run_inline(capsys, "risk-train", f"--dataset.roots=[{root}]", f"--output_dir={tmp_path / 'o'}")
    assert out.returncode == 1
    assert "no INTV frames" in out.stderr and str(root) in out.stderr and "Traceback" not in out.stderr
    missing = run_inline(
        capsys, "risk-train", f"--dataset.roots=[{root}]", "--risk.inputs=[observation.nope]"
    )
    assert missing.returncode == 1 and "--risk.inputs" in missing.stderr
    assert run_inline(capsys, "risk-train", "--dataset.roots=[]").returncode == 1
    short = write_dataset(tmp_path / "short", [[R] * 5 + [I] * 3] * 4, rounds=[1] * 4)
    every = run_inline(capsys, "risk-train", f"--dataset.roots=[{short}]", "--risk.eval_horizons=[10]",
                       "--risk.horizon=10")  # fmt: skip
    assert every.returncode == 1 and "(--risk.horizon=10): every training frame is within 10" in every.stderr
    # A horizon that cannot be scored is reported as such; the saved one must be.
    partly = run_inline(capsys, "risk-train", f"--dataset.roots=[{short}]", "--risk.eval_horizons=[2,10]",
                        "--risk.horizon=2", "--risk.steps=20", "--json")  # fmt: skip
    assert partly.returncode == 0, partly.stderr
    rows = {r["horizon"]: r for r in json.loads(partly.stdout)["horizons"]}
    assert rows[2]["skipped"] is None and rows[2]["auroc"] is not None
    assert "within 10 frames" in rows[10]["skipped"] and rows[10]["auroc"] is None


def slope_deployment(seed: int) -> Episode:
    """A deployment whose first state entry wanders at random; what warns of the intervention is how
    fast it climbs in the frames before it, which no single frame shows."""
    rng = np.random.default_rng(seed)
    start = LEAD + seed % 20
    n = start + INTV_FRAMES + TAIL
    steps = rng.normal(0, 0.05, n)
    steps[start - 10 : start + 1] += 0.5  # the climb: the 10 frames before the intervention, and its first
    states = rng.normal(0, 1, (n, STATE_DIM)).astype(np.float32)
    states[:, 0] = rng.normal(0, 5) + np.cumsum(steps)
    classes = [R] * start + [I] * INTV_FRAMES + [R] * TAIL
    return Episode(classes, round=1, success=True, states=states)


def test_a_predictor_reading_earlier_frames_sees_a_climb_one_frame_cannot(tmp_path, capsys):
    root = write_dataset(tmp_path / "round_001", [slope_deployment(s) for s in range(24)],
                         features=low_dim_features(state_dim=STATE_DIM))  # fmt: skip
    reports = {}
    for history in (1, 3):
        out = run_inline(capsys, "risk-train", f"--dataset.roots=[{root}]", "--risk.eval_horizons=[10]",
                         "--risk.horizon=10", f"--risk.history={history}", "--json")  # fmt: skip
        assert out.returncode == 0, out.stderr
        reports[history] = json.loads(out.stdout)
    assert (reports[1]["history"], reports[3]["history"], reports[3]["elapsed"]) == (1, 3, False)
    assert reports[1]["split"] == reports[3]["split"]  # the same episodes, so the AUROCs compare
    single, stacked = (reports[h]["horizons"][0]["auroc"] for h in (1, 3))
    assert stacked > 0.9 and stacked > single + 0.2, (single, stacked)


def test_a_deployment_scores_the_rows_a_predictor_with_history_was_trained_on(learnable, tmp_path, capsys):
    """The rows risk-train builds for whole episodes are those a deployment builds frame by frame, so
    the saved model scores each frame of an attempt as it was trained to."""
    out = run_inline(capsys, "risk-train", f"--dataset.roots=[{learnable}]", f"--output_dir={tmp_path}",
                     "--risk.eval_horizons=[20]", "--risk.history=4", "--risk.elapsed=true",
                     "--risk.steps=50")  # fmt: skip
    assert out.returncode == 0, out.stderr
    model = RiskModel.from_pretrained(tmp_path / "pretrained_model")
    assert (model.config.history, model.config.elapsed, model.config.width) == (4, True, 4 * STATE_DIM + 1)
    frames = load_frames([learnable], ["observation.state"])
    labels = frames.labels
    rows = context_rows(frames.inputs, labels.episode_index, labels.frame_index, 4, True)
    context = model.context()
    for episode in (1, 2):  # two attempts in a row: the context starts afresh at each
        context.reset()
        at = np.flatnonzero(labels.episode_index == episode)
        online = [
            model.risk({"observation.state": frames.inputs[i]}, context, int(labels.frame_index[i]))
            for i in at
        ]
        np.testing.assert_allclose(online, model.predict(rows[at]), rtol=1e-5)  # float32 batches
    assert rows[at[0], :STATE_DIM].tolist() == rows[at[0], 3 * STATE_DIM : 4 * STATE_DIM].tolist()
    with pytest.raises(SiriusDataError, match="reads earlier frames"):
        model.risk({"observation.state": frames.inputs[0]})
