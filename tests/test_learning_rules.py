"""The rules that read a learning curve, on hand-made curves: the still-learning flag of an evaluation
over the last checkpoints (``--eval.checkpoints=last_k``), and the plateau rule of
``scripts/bench_convergence.py`` that chose the converged preset."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

from lerobot_sirius.rounds.stages import last_k_summary

TRIALS = 100
BENCH = runpy.run_path(str(Path(__file__).resolve().parents[1] / "scripts" / "bench_convergence.py"))


def outcomes(successes: int, trials: int = TRIALS, first: int = 0) -> list[bool]:
    """``successes`` wins on consecutive trials from ``first`` (wrapping), the rest losses."""
    wins = {(first + i) % trials for i in range(successes)}
    return [t in wins for t in range(trials)]


def report(won: list[bool]) -> dict:
    """One checkpoint's evaluation as the rounds' evaluation stage keeps it."""
    return {
        "success_rate": sum(won) / len(won),
        "episodes": [{"seed": s, "success": w} for s, w in enumerate(won)],
    }


def test_a_resolved_climb_is_still_learning_and_a_flat_curve_is_not():
    climb = last_k_summary([report(outcomes(20)), report(outcomes(30)), report(outcomes(45))])
    assert climb["still_learning"] is True
    assert climb["learning_gain"]["mean"] == pytest.approx(0.25) and climb["learning_gain"]["low"] > 0
    assert climb["checkpoint_success"] == [0.2, 0.3, 0.45]
    assert climb["success_rate"] == pytest.approx((0.2 + 0.3 + 0.45) / 3)
    # The same rate on other trials at every checkpoint: nothing gained, pairs or no pairs.
    flat = last_k_summary(
        [report(outcomes(40, first=0)), report(outcomes(40, first=30)), report(outcomes(40))]
    )
    assert flat["still_learning"] is False and flat["learning_gain"]["mean"] == 0.0
    # A small gain the interval cannot tell from none (2 trials of 100) is not a climb.
    slight = last_k_summary([report(outcomes(40)), report(outcomes(42))])
    assert slight["still_learning"] is False and slight["learning_gain"]["low"] < 0
    assert last_k_summary([report(outcomes(40))])["still_learning"] is None


def curve(*successes: int) -> list[dict]:
    """A learning curve at 100k, 200k, ... samples; each point's training time 10 min per 100k."""
    return [
        {
            "samples": 100_000 * (i + 1),
            "success": s / TRIALS,
            "outcomes": outcomes(s),
            "train_s": 600.0 * (i + 1),
        }
        for i, s in enumerate(successes)
    ]


def test_the_plateau_is_the_first_point_no_larger_budget_moves():
    plateau = BENCH["plateau"]
    # 0.25 -> 0.50 is beyond the detectable difference (about 0.19 there); 0.50, 0.52, 0.50 are not.
    found = plateau([curve(10, 25, 50, 52, 50)], TRIALS)
    assert found == {"samples": 300_000, "success": 0.5, "train_min": 30.0, "minutes_from": "train logs"}
    # Every seed must have levelled off: the later seed's plateau is the setting's.
    found = plateau([curve(10, 25, 50, 52, 50), curve(10, 25, 27, 50, 50)], TRIALS)
    assert found["samples"] == 400_000 and found["success"] == pytest.approx(0.51)
    # A jump at the last point leaves no plateau on the grid.
    assert plateau([curve(50, 50, 50, 90)], TRIALS) is None
    # 0.40 -> 0.55 is within the detectable difference of two rates, but the same 15 trials are won on
    # top of the earlier ones: the paired test sees the climb.
    assert plateau([curve(40, 55, 55)], TRIALS)["samples"] == 200_000


def test_the_steady_test_takes_both_the_rate_difference_and_the_paired_one():
    steady = BENCH["steady"]
    low, high = curve(40, 55)
    assert abs(high["success"] - low["success"]) < BENCH["detectable_difference"](0.475, TRIALS)
    assert not steady(low, high, TRIALS)
    # The same rate won on other trials (40 gained, 40 lost): no change either way.
    assert steady(low, {**low, "outcomes": outcomes(40, first=50)}, TRIALS)
    far = curve(25, 50)
    assert not steady(*far, TRIALS)
