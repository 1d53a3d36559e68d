"""The hypothesis grid shared by the model-based detectors.

A hypothesis is "damper jk keeps a fraction L of c_b", every other corner
nominal, or the nominal bogie (class "none").  The model-based detectors (RMS
references, Kalman bank) compare a record with the model under each
hypothesis.  A real bogie is never exactly one of them (tolerances, a test
bogie off the model): the RMS detector carries that as scatter in its noise
model, the Kalman bank profiles it out of each hypothesis
(:func:`damperwatch.detectors.kalman.nuisance_design`).  Class scores gather
the hypotheses of one label, and the severity is read from the levels of the
best damper.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from damperwatch.detectors.base import FAULT_LABELS, LABELS
from damperwatch.exceptions import ParameterError
from damperwatch.simulators import DamperState

__all__ = [
    "Hypothesis",
    "check_levels",
    "class_posterior",
    "hypothesis_grid",
    "parabola_vertex",
    "severity",
]


@dataclass(frozen=True)
class Hypothesis:
    """One state of the four dampers under test.

    Attributes
    ----------
    label : str
        Class: "none" or the failed damper "11", "12", "21", "22".
    corner : str
        The corner whose damping differs from nominal ("" for the nominal bogie).
    level : float
        Damping fraction of that corner (1.0 for the nominal bogie).
    """

    label: str
    corner: str
    level: float

    @property
    def damper(self) -> DamperState:
        """The :class:`~damperwatch.simulators.DamperState` of this hypothesis."""
        if not self.corner:
            return DamperState()
        return DamperState({self.corner: self.level}, allow_above_one=True)


def check_levels(levels: Sequence[float], name: str = "levels") -> np.ndarray:
    """Validate a grid of remaining fractions: distinct values in [0, 1).

    Returns
    -------
    ndarray, shape (n_levels,)
        Sorted ascending.

    Raises
    ------
    ParameterError
    """
    try:
        arr = np.asarray(levels, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a sequence of fractions, got {levels!r}") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)) or arr.min() < 0 or arr.max() >= 1:
        raise ParameterError(
            f"{name} must be fractions of c_b in [0, 1) (1 is the healthy hypothesis), "
            f"got {levels!r}"
        )
    arr = np.unique(arr)
    return arr


def hypothesis_grid(levels: Sequence[float]) -> list[Hypothesis]:
    """The nominal bogie first, then each damper at each level.

    Parameters
    ----------
    levels : sequence of float
        Remaining damping fractions of the failed damper, in [0, 1).

    Returns
    -------
    list of Hypothesis
        ``1 + 4 * len(levels)`` hypotheses.

    Raises
    ------
    ParameterError
    """
    lv = check_levels(levels)
    return [Hypothesis("none", "", 1.0)] + [Hypothesis(c, c, float(level))
                                            for c in FAULT_LABELS for level in lv]


def _prior(hypotheses: Sequence[Hypothesis], prior_none: float) -> np.ndarray:
    """``prior_none`` on "none", the rest shared by the four dampers; uniform within a class."""
    labels = np.array([h.label for h in hypotheses])
    counts = {lab: int(np.sum(labels == lab)) for lab in LABELS}
    mass = {lab: (prior_none if lab == "none" else (1 - prior_none) / 4) for lab in LABELS}
    return np.array([mass[h.label] / counts[h.label] for h in hypotheses])


def class_posterior(log_likelihood: np.ndarray, hypotheses: Sequence[Hypothesis],
                    prior_none: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Posterior over hypotheses and over the five classes.

    The prior gives ``prior_none`` to "none" and shares the rest equally
    between the four dampers (0.2: uniform over the five classes); within a
    class it is uniform over the levels, so a finer level grid does not tilt
    the answer towards "faulty".

    Parameters
    ----------
    log_likelihood : ndarray, shape (n_records, n_hypotheses)
    hypotheses : sequence of Hypothesis
    prior_none : float
        Prior probability of "none", in (0, 1).

    Returns
    -------
    posterior : ndarray, shape (n_records, n_hypotheses)
    classes : ndarray, shape (n_records, 5)
        Over ``LABELS``; rows sum to 1.
    """
    if not 0.0 < prior_none < 1.0:
        raise ParameterError(f"prior_none must be in (0, 1), got {prior_none!r}")
    ll = np.atleast_2d(np.asarray(log_likelihood, dtype=float))
    logp = ll + np.log(_prior(hypotheses, prior_none))[None]
    logp -= logp.max(axis=1, keepdims=True)
    post = np.exp(logp)
    post /= post.sum(axis=1, keepdims=True)
    labels = np.array([h.label for h in hypotheses])
    classes = np.column_stack([post[:, labels == lab].sum(axis=1) for lab in LABELS])
    return post, classes


def severity(posterior: np.ndarray, hypotheses: Sequence[Hypothesis],
             labels: Sequence[str]) -> np.ndarray:
    """Remaining fraction of the damper in ``labels``: posterior mean over its levels.

    The mean over the grid interpolates between levels (a record between 0.2
    and 0.4 shares its posterior between them).  1.0 for "none".

    Parameters
    ----------
    posterior : ndarray, shape (n_records, n_hypotheses)
    hypotheses : sequence of Hypothesis
    labels : sequence of str, length n_records

    Returns
    -------
    ndarray, shape (n_records,)
    """
    post = np.atleast_2d(posterior)
    hyp_labels = np.array([h.label for h in hypotheses])
    levels = np.array([h.level for h in hypotheses])
    out = np.ones(post.shape[0])
    for i, lab in enumerate(labels):
        if lab == "none":
            continue
        if lab not in FAULT_LABELS:
            raise ParameterError(f"unknown damper label {lab!r}; valid: {list(LABELS)}")
        mask = hyp_labels == lab
        w = post[i, mask]
        total = w.sum()
        # All posterior on other labels (a forced label): fall back to the best level.
        out[i] = (w @ levels[mask] / total if total > 1e-300
                  else levels[mask][np.argmax(w)])
    return out


def parabola_vertex(x: np.ndarray, y: np.ndarray) -> float:
    """Where a parabola through the best point of a sampled curve and its neighbours peaks.

    Used to read a level between grid points from a sharp log-likelihood
    curve ``y(x)`` (a posterior mean would snap to the grid).  At an end of the
    grid, or where the three points do not bend down, the best grid point.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Grid (any order).
    y : ndarray, shape (n,)
        Values (e.g. log-likelihoods) at ``x``.

    Returns
    -------
    float
        Within the neighbours of the best point.
    """
    order = np.argsort(x)
    x, y = np.asarray(x, dtype=float)[order], np.asarray(y, dtype=float)[order]
    k = int(np.argmax(y))
    if x.size < 3:
        return float(x[k])
    j = min(max(k, 1), x.size - 2)
    a, b, _ = np.polyfit(x[j - 1:j + 2], y[j - 1:j + 2], 2)
    return float(np.clip(-b / (2 * a), x[j - 1], x[j + 1])) if a < 0 else float(x[k])
