"""Class weights w(c) = P*(c)/P(c) and their edge cases (docs/architecture.md, "Weighting" and "Sampling")."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_sirius.data.labels import DataClass
from lerobot_sirius.data.weighting import WeightingConfig, compute_weights
from lerobot_sirius.errors import SiriusDataError

D, R, I, P = (int(c) for c in DataClass)
counts_st = st.lists(st.integers(min_value=0, max_value=1000), min_size=4, max_size=4).filter(
    lambda c: sum(c) > 0
)
probs = st.floats(min_value=0.0, max_value=0.6)


def weights(counts, **kw):
    return compute_weights(np.array(counts), WeightingConfig(**kw), counts=True)


@settings(max_examples=300, deadline=None)
@given(
    counts_st, probs, st.floats(min_value=0.0, max_value=0.3), st.sampled_from(["sirius", "iwr", "uniform"])
)
def test_targets_are_a_distribution_over_present_classes(counts, p_intv, p_preintv, scheme):
    cw = weights(counts, scheme=scheme, p_intv=p_intv, p_preintv=p_preintv)
    present = np.array(counts) > 0
    assert cw.target.sum() == pytest.approx(1.0)
    assert (cw.target >= 0).all()
    assert (cw.target[~present] == 0).all()
    assert (cw.weight[~present] == 0).all()
    # importance sampling identity: w * P = P*
    np.testing.assert_allclose(cw.weight * cw.share, cw.target, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(counts_st, probs, st.floats(min_value=0.0, max_value=0.3))
def test_sirius_targets_follow_the_definition(counts, p_intv, p_preintv):
    n = np.array(counts, dtype=float)
    share = n / n.sum()
    cw = weights(counts, p_intv=p_intv, p_preintv=p_preintv)
    fixed = np.array([share[D], 0.0, p_intv, p_preintv]) * (n > 0)
    robot = max(0.0, 1.0 - fixed.sum()) if n[R] > 0 else 0.0
    expected = fixed + np.array([0, robot, 0, 0])
    expected = expected / expected.sum() if expected.sum() > 0 else share
    np.testing.assert_allclose(cw.target, expected, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(counts_st, probs)
def test_iwr_treats_non_interventions_as_one_class(counts, p_intv):
    cw = weights(counts, scheme="iwr", p_intv=p_intv)
    others = [c for c in (D, R, P) if counts[c] > 0]
    if counts[I] > 0 and others:
        assert cw.target[I] == pytest.approx(p_intv)
    if len(others) > 1:
        assert np.ptp(cw.weight[others]) == pytest.approx(0.0, abs=1e-9)


def test_paper_example():
    # 10 % demo, 70 % robot, 15 % intv, 5 % preintv
    cw = weights([100, 700, 150, 50])
    np.testing.assert_allclose(cw.target, [0.1, 0.4, 0.5, 0.0])
    np.testing.assert_allclose(cw.weight, [1.0, 0.4 / 0.7, 0.5 / 0.15, 0.0])


def test_only_demos_gives_unit_weight():
    cw = weights([500, 0, 0, 0])
    assert cw.weight[D] == 1.0
    assert cw.target.tolist() == [1.0, 0.0, 0.0, 0.0]


def test_absent_intervention_class_gets_no_mass():
    cw = weights([100, 900, 0, 0])
    np.testing.assert_allclose(cw.target, [0.1, 0.9, 0.0, 0.0])
    np.testing.assert_allclose(cw.weight, [1.0, 1.0, 0.0, 0.0])


def test_negative_robot_target_is_clamped_and_renormalised():
    # DEMO share 0.8 > 1 - 0.5: P*(ROBOT) would be -0.3
    cw = weights([800, 100, 100, 0])
    np.testing.assert_allclose(cw.target, [0.8 / 1.3, 0.0, 0.5 / 1.3, 0.0])
    assert cw.weight[R] == 0.0
    assert cw.unlearned_classes() == [R]
    assert len(cw.warnings()) == 1 and "class robot: 100 frames" in cw.warnings()[0]


def test_no_warning_when_every_class_is_learned_or_preintv_is_off_by_flag():
    assert weights([100, 500, 100, 50]).warnings() == []


def test_uniform_is_all_ones():
    cw = weights([10, 20, 30, 40], scheme="uniform")
    np.testing.assert_allclose(cw.weight, 1.0)


def test_reference_preintv_target():
    cw = weights([0, 800, 150, 50], p_preintv=0.002)
    assert cw.target[P] == pytest.approx(0.002)
    assert cw.target[R] == pytest.approx(0.498)


@pytest.mark.parametrize(
    ("kwargs", "flag"),
    [
        ({"scheme": "nope"}, "scheme"),
        ({"mode": "x"}, "mode"),
        ({"p_intv": 1.5}, "p_intv"),
        ({"p_intv": 0.9, "p_preintv": 0.2}, "p_preintv"),
        ({"preintv_frames": -1}, "preintv_frames"),
    ],
)
def test_bad_config_names_the_flag(kwargs, flag):
    with pytest.raises(SiriusDataError, match=f"--weighting.{flag}"):
        WeightingConfig(**kwargs)
