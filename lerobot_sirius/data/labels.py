"""Data classes of Sirius frames and the PREINTV relabelling.

The rules are in docs/architecture.md, "Data schema and classes".

Every frame of a Sirius dataset carries a ``class`` code saying who acted:
a warm-start demonstration, the robot policy, a human intervention, or a robot
frame just before an intervention (pre-intervention). PREINTV is never recorded
directly: it is derived from ROBOT frames when an episode is saved, and can be
re-derived at training time with another window length.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from lerobot_sirius.data.keys import CLASS_FEATURE
from lerobot_sirius.errors import SiriusDataError


class DataClass(IntEnum):
    """The ``class`` codes stored in every frame."""

    DEMO = 0
    ROBOT = 1
    INTV = 2
    PREINTV = 3

    @property
    def label(self) -> str:
        """Lower-case name used in JSON output and plots (``demo``, ``robot``, ...)."""
        return self.name.lower()


NUM_CLASSES = len(DataClass)
CLASS_LABELS: tuple[str, ...] = tuple(c.label for c in DataClass)

# The Sirius reference code stored demo -1, robot 0, intv 1, preintv -10.
REFERENCE_CODES: dict[int, DataClass] = {
    -1: DataClass.DEMO,
    0: DataClass.ROBOT,
    1: DataClass.INTV,
    -10: DataClass.PREINTV,
}


def from_reference_codes(codes: np.ndarray) -> np.ndarray:
    """Map the reference implementation's class codes to ours; unknown codes are an error."""
    codes = np.asarray(codes)
    out = np.full(codes.shape, -1, dtype=np.int64)
    for ref, ours in REFERENCE_CODES.items():
        out[codes == ref] = int(ours)
    if (out < 0).any():
        bad = sorted(set(np.unique(codes[out < 0]).tolist()))
        raise SiriusDataError(f"unknown reference class codes {bad}; expected {sorted(REFERENCE_CODES)}")
    return out


def validate_codes(codes: np.ndarray, source: str) -> np.ndarray:
    """Return ``codes`` as int64, raising a one-line error naming ``source`` on unknown codes."""
    codes = np.asarray(codes)
    if codes.dtype.kind not in "iu":
        raise SiriusDataError(f"{source}: feature '{CLASS_FEATURE}' must be integer, got dtype {codes.dtype}")
    bad = (codes < 0) | (codes >= NUM_CLASSES)
    if bad.any():
        values = sorted(set(np.unique(codes[bad]).tolist()))
        raise SiriusDataError(
            f"{source}: feature '{CLASS_FEATURE}' has unknown codes {values}; "
            f"valid codes are {', '.join(f'{c.name}={int(c)}' for c in DataClass)}"
        )
    return codes.astype(np.int64, copy=False)


def preintv_window(frames: int | None = None, seconds: float | None = None, fps: float | None = None) -> int:
    """Pre-intervention length in frames, given either directly or as seconds times fps."""
    if (frames is None) == (seconds is None):
        raise SiriusDataError("give the pre-intervention length either in frames or in seconds, not both")
    if seconds is not None:
        if fps is None or fps <= 0:
            raise SiriusDataError("a pre-intervention length in seconds needs a positive fps")
        frames = round(seconds * fps)
    if frames < 0:
        raise SiriusDataError(f"pre-intervention length must be >= 0 frames, got {frames}")
    return int(frames)


def relabel_preintv(classes: np.ndarray, window: int) -> np.ndarray:
    """Relabel one episode: the up to ``window`` ROBOT frames before each intervention start become PREINTV.

    An intervention starts at frame ``i`` when ``i`` is INTV and ``i - 1`` exists and is not INTV.
    Walking back from ``i - 1``, ROBOT frames become PREINTV; the walk stops after ``window`` frames,
    at the episode start, or at an earlier INTV frame. DEMO frames are never relabelled. Existing
    PREINTV labels are first turned back into ROBOT, so the result depends only on ``window``.
    """
    out = np.asarray(classes, dtype=np.int64).copy()
    out[out == DataClass.PREINTV] = DataClass.ROBOT
    if window <= 0 or out.size < 2:
        return out
    is_intv = out == DataClass.INTV
    starts = np.flatnonzero(is_intv[1:] & ~is_intv[:-1]) + 1
    for start in starts:
        lo = max(0, start - window)
        earlier_intv = np.flatnonzero(is_intv[lo:start])
        if earlier_intv.size:
            lo += int(earlier_intv[-1]) + 1
        segment = out[lo:start]
        segment[segment == DataClass.ROBOT] = DataClass.PREINTV
    return out


def relabel_episodes(classes: np.ndarray, episode_index: np.ndarray, window: int) -> np.ndarray:
    """Apply :func:`relabel_preintv` to every episode of a flat, episode-contiguous class column."""
    classes = np.asarray(classes, dtype=np.int64)
    episode_index = np.asarray(episode_index)
    out = np.empty_like(classes)
    bounds = np.flatnonzero(np.diff(episode_index)) + 1
    for lo, hi in zip(np.r_[0, bounds], np.r_[bounds, classes.size], strict=True):
        out[lo:hi] = relabel_preintv(classes[lo:hi], window)
    return out


def intervention_segments(classes: np.ndarray) -> int:
    """Number of maximal runs of INTV frames in one episode."""
    is_intv = np.asarray(classes) == DataClass.INTV
    if not is_intv.any():
        return 0
    return int(is_intv[0]) + int(np.count_nonzero(is_intv[1:] & ~is_intv[:-1]))
