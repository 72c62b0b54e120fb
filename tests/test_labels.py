"""Pre-intervention relabelling and label validation (docs/architecture.md, "Data schema and classes")."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lerobot_sirius.data.labels import (
    DataClass,
    from_reference_codes,
    intervention_segments,
    preintv_window,
    relabel_episodes,
    relabel_preintv,
    validate_codes,
)
from lerobot_sirius.errors import SiriusDataError

D, R, I, P = (int(c) for c in DataClass)


def reference_relabel(classes: list[int], window: int) -> list[int]:
    """Literal transcription of the definition: walk back from each intervention start."""
    out = [R if c == P else c for c in classes]
    for i in range(1, len(out)):
        if out[i] == I and out[i - 1] != I:
            j, steps = i - 1, 0
            while j >= 0 and steps < window and out[j] != I:
                if out[j] == R:
                    out[j] = P
                j -= 1
                steps += 1
    return out


episode = st.lists(st.sampled_from([D, R, I, P]), min_size=0, max_size=80)


@settings(max_examples=300, deadline=None)
@given(episode, st.integers(min_value=0, max_value=30))
def test_relabel_matches_definition(classes, window):
    assert relabel_preintv(np.array(classes, dtype=np.int64), window).tolist() == reference_relabel(
        classes, window
    )


@settings(max_examples=100, deadline=None)
@given(episode, st.integers(min_value=0, max_value=30))
def test_relabel_never_touches_demo_or_intv_and_is_idempotent(classes, window):
    arr = np.array(classes, dtype=np.int64)
    out = relabel_preintv(arr, window)
    assert ((arr == D) == (out == D)).all()
    assert ((arr == I) == (out == I)).all()
    assert (relabel_preintv(out, window) == out).all()


def test_relabel_examples():
    assert relabel_preintv(np.array([R, R, R, R, I, I, R]), 2).tolist() == [R, R, P, P, I, I, R]
    # intervention at frame 0: no PREINTV
    assert relabel_preintv(np.array([I, I, R, R]), 15).tolist() == [I, I, R, R]
    # the walk stops at an earlier intervention
    assert relabel_preintv(np.array([I, R, R, I]), 15).tolist() == [I, P, P, I]
    # stops at the episode start
    assert relabel_preintv(np.array([R, R, I]), 15).tolist() == [P, P, I]
    # DEMO frames are never relabelled
    assert relabel_preintv(np.array([D, D, I]), 15).tolist() == [D, D, I]
    # re-deriving with another length first turns PREINTV back into ROBOT
    assert relabel_preintv(np.array([R, P, P, P, I]), 1).tolist() == [R, R, R, P, I]


def test_relabel_episodes_respects_episode_boundaries():
    classes = np.array([R, R, R, I, R, R, I])
    episodes = np.array([0, 0, 0, 1, 1, 1, 1])
    # frame 3 starts episode 1 with an intervention: nothing in episode 0 becomes PREINTV
    assert relabel_episodes(classes, episodes, 15).tolist() == [R, R, R, I, P, P, I]


def test_preintv_window_frames_or_seconds():
    assert preintv_window(frames=15) == 15
    assert preintv_window(seconds=0.75, fps=20) == 15
    with pytest.raises(SiriusDataError):
        preintv_window(frames=3, seconds=1.0, fps=20)
    with pytest.raises(SiriusDataError):
        preintv_window(seconds=1.0)


def test_validate_codes_names_source_and_codes():
    with pytest.raises(SiriusDataError, match=r"my_ds: feature 'class' has unknown codes \[4, 7\]"):
        validate_codes(np.array([0, 4, 7]), "my_ds")
    with pytest.raises(SiriusDataError, match="must be integer"):
        validate_codes(np.array([0.0, 1.0]), "my_ds")
    assert validate_codes(np.array([0, 1, 2, 3], dtype=np.int32), "x").dtype == np.int64


def test_reference_codes_are_mapped():
    assert from_reference_codes(np.array([-1, 0, 1, -10])).tolist() == [D, R, I, P]
    with pytest.raises(SiriusDataError, match="unknown reference class codes"):
        from_reference_codes(np.array([2]))


def test_intervention_segments():
    assert intervention_segments(np.array([I, I, R, I, R, R, I, I])) == 3
    assert intervention_segments(np.array([R, R])) == 0


def test_labels_of_several_datasets_join_with_their_episodes_renumbered():
    from lerobot_sirius.data.frames import concat_labels
    from lerobot_sirius.testing.datasets import frame_labels

    first = frame_labels([[DataClass.ROBOT] * 3, [DataClass.INTV] * 2], rounds=[1, 1])
    second = frame_labels([[DataClass.ROBOT, DataClass.INTV]], rounds=[2])
    joined = concat_labels([first, second])
    assert joined.episode_index.tolist() == [0, 0, 0, 1, 1, 2, 2]
    assert joined.index.tolist() == list(range(7))
    assert joined.frame_index.tolist() == [0, 1, 2, 0, 1, 0, 1]
    assert joined.round.tolist() == [1] * 5 + [2] * 2 and joined.success is None
