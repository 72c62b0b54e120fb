"""Scores of a risk predictor on held-out frames: AUROC, precision and recall, a threshold for a recall."""

from __future__ import annotations

import math

import numpy as np


def auroc(scores: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve: the chance a positive outscores a negative (ties count half)."""
    positive = np.asarray(positive, dtype=bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(scores, kind="mergesort")
    sorted_scores = np.asarray(scores)[order]
    ranks = np.empty(len(order), dtype=np.float64)
    _, first, counts = np.unique(sorted_scores, return_index=True, return_counts=True)
    mean_rank = first + (counts + 1) / 2.0
    ranks[order] = np.repeat(mean_rank, counts)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def threshold_for_recall(scores: np.ndarray, positive: np.ndarray, target: float) -> float:
    """The highest threshold whose recall (share of positives scoring at or above it) is >= ``target``."""
    pos_scores = np.sort(np.asarray(scores)[np.asarray(positive, dtype=bool)])[::-1]
    if pos_scores.size == 0:
        return float("nan")
    k = min(max(math.ceil(target * pos_scores.size), 1), pos_scores.size)
    return float(pos_scores[k - 1])


def threshold_for_alarm_budget(scores: np.ndarray, budget: float) -> float:
    """The lowest threshold that fires (``scores >= threshold``) on at most ``budget`` of the frames."""
    ordered = np.sort(np.asarray(scores, dtype=np.float64))
    if ordered.size == 0:
        return float("nan")
    for candidate in np.unique(ordered):
        if (ordered.size - np.searchsorted(ordered, candidate, "left")) / ordered.size <= budget:
            return float(candidate)
    return float(np.nextafter(ordered[-1], np.inf))


def precision_recall(scores: np.ndarray, positive: np.ndarray, threshold: float) -> tuple[float, float]:
    """Precision and recall of firing at ``scores >= threshold``."""
    fired = np.asarray(scores) >= threshold
    positive = np.asarray(positive, dtype=bool)
    hits = int((fired & positive).sum())
    precision = hits / int(fired.sum()) if fired.any() else float("nan")
    recall = hits / int(positive.sum()) if positive.any() else float("nan")
    return precision, recall
