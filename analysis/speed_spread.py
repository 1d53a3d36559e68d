"""Candidate of protocol 8: the mild-loss CUSUM with a healthy spread that follows the speed.

Protocol 7's healthy runs show the rear pair's estimates spreading 3-6 times more
at 60-80 km/h than at 140-160 km/h (``analysis/output/monitoring_stress/protocol.md``),
and its one false alarm was the mild test on slow runs.  :class:`SpeedSpreadTest` is
``SequentialTest`` with, for the mild loss only, a per-run spread

    s(v)^2 = m^2 + exp(2 (a + b x)),    x = V_REF / v - 1,

``m`` = ``min_scale`` (the floor, in the model so that runs pinned at the bank's
top level cannot drive ``a`` to minus infinity), ``a`` and ``b`` by maximum
likelihood on the residuals of the baseline, which is refitted by weighted least
squares (three passes).  Outside the reference's speeds ``s`` is extrapolated
only where it grows.  The spread is taken at the same upper 90 % confidence
bound as ``SequentialTest``'s (``n - 3`` degrees of freedom).  The severe-loss
CUSUM keeps the constant spread: on the development runs a speed-dependent
spread there lost 4 of 24 histories at 0.2 of c_b from the rear pair (slow runs
then carry less evidence of a large loss).

Set on the development vehicle 2823 (protocol 7's ``dev2823_*.json``) only.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize
from scipy.stats import chi2

from damperwatch.monitoring.evidence import loss_llr
from damperwatch.monitoring.sequential import (
    MIN_SPEED_SPAN,
    SCALE_CONFIDENCE_TAIL,
    SequentialTest,
    _speed_term,
)

#: Fewest reference runs for a speed-dependent spread.
MIN_RUNS = 10


def _log_spread_fit(e: np.ndarray, x: np.ndarray, floor: float) -> np.ndarray:
    """(a, b) of maximum likelihood for residuals ``e``, s^2 = floor^2 + e^(2 (a + b x))."""
    def nll(p):
        v = floor**2 + np.exp(2 * (p[0] + p[1] * x))
        return float(np.sum(np.log(v) + e**2 / v))

    p0 = np.array([math.log(max(float(e.std()), 1e-6)), 0.0])
    return minimize(nll, p0, method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-8}).x


class SpeedSpreadTest(SequentialTest):
    """``SequentialTest`` whose mild-loss spread depends on the speed (module docstring)."""

    def fit(self, remaining, y=None, speed_kmh=None):
        super().fit(remaining, speed_kmh=speed_kmh)
        self.constant_ = SequentialTest(**self.get_params()).fit(remaining, speed_kmh=speed_kmh)
        r = np.asarray(remaining, float)
        n = r.shape[0]
        self.spread_slope_ = np.zeros(r.shape[1])
        if speed_kmh is None or n < MIN_RUNS or np.ptp(np.asarray(speed_kmh, float)) < \
                MIN_SPEED_SPAN:
            self.log_spread_ = np.log(np.sqrt(np.maximum(
                self.scale_**2 - self.min_scale**2, 1e-12)))
            self.upper_, self.x_range_ = 1.0, (0.0, 0.0)
            return self
        x = _speed_term(speed_kmh, n)
        design = np.column_stack([np.ones(n), x])
        a, b = np.zeros(r.shape[1]), np.zeros(r.shape[1])
        for j in range(r.shape[1]):
            w = np.ones(n)
            for _ in range(3):
                sw = np.sqrt(w)
                coef, *_ = np.linalg.lstsq(design * sw[:, None], r[:, j] * sw, rcond=None)
                a[j], b[j] = _log_spread_fit(r[:, j] - design @ coef, x, self.min_scale)
                w = 1.0 / (self.min_scale**2 + np.exp(2 * (a[j] + b[j] * x)))
            self.baseline_[j], self.slope_[j] = coef
        dof = n - 3
        self.upper_ = math.sqrt(dof / chi2.ppf(SCALE_CONFIDENCE_TAIL, dof))
        self.log_spread_, self.spread_slope_ = a, b
        self.x_range_ = (float(x.min()), float(x.max()))
        self.scale_ = np.sqrt(self.min_scale**2 + np.exp(2 * a)) * self.upper_
        self.baseline_ = self.baseline_ - self.baseline_margin()
        return self

    def spread(self, speed_kmh, n: int) -> np.ndarray:
        """The mild loss's healthy spread per run, shape (n, 4) [fraction of c_b]."""
        x = _speed_term(speed_kmh, n)[:, None]
        z = np.maximum(self.log_spread_ + self.spread_slope_ * x,
                       self.log_spread_ + self.spread_slope_ * np.clip(x, *self.x_range_))
        return np.sqrt(self.min_scale**2 + np.exp(2 * z)) * self.upper_

    def _evidence(self, remaining, speed_kmh):
        r = np.atleast_2d(np.asarray(remaining, float))
        mu0 = self.baseline_ + _speed_term(speed_kmh, r.shape[0])[:, None] * self.slope_
        mild = loss_llr(r, mu0, self.spread(speed_kmh, r.shape[0]), self.design_loss)
        rest = self.constant_._evidence(r, speed_kmh)[..., 1:]
        return np.concatenate([mild[..., None], rest], axis=-1)
