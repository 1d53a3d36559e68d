"""A sequential decision per damper: CUSUMs of per-run log-likelihood ratios.

For each damper the per-run evidence is :func:`~damperwatch.monitoring.evidence.loss_llr`,
the log-likelihood ratio of "its remaining-fraction estimate dropped by
``delta``" against the vehicle's healthy baseline (mean and spread of the
estimate learned by :meth:`SequentialTest.fit` on healthy runs).  Two losses
are tested side by side, each by its own CUSUM

    S[0] = 0,    S[t] = min(max(0, S[t-1] + l[t]), 2 h)

with ``delta`` = ``design_loss`` (a mild loss, tuned to a damper at 0.9 of c_b)
and ``delta`` = ``severe_loss`` (a damper at 0.4 of c_b or less).  A CUSUM tuned
to a small shift is slow on a large one when the estimate is noisy: with the
rear pair's healthy spread (about 0.08 of c_b) the mild test alone needs five
runs for a damper that has failed completely, the severe one two.  An alarm
is raised when either reaches ``h = ln(K arl)``, ``K`` the number of losses
tested.  For a CUSUM of the true log-likelihood ratio the average run length to
a false alarm is at least ``e^h`` (Lorden 1971: each excursion from 0 is a
one-sided sequential probability-ratio test whose false crossing has
probability at most ``e^-h``); with ``K`` of them at ``ln(K arl)`` the
false-alarm rate per run and damper stays at most ``1 / arl``.  Three guards
keep that bound, and the isolation, where the Gaussian model of the estimate is
only approximate:

* each run's ``l`` is clipped above at ``0.55 h``, so no single run, however
  odd, raises an alarm (it takes at least two); clipping only lowers ``S``,
  so the bound still holds;
* the estimate's healthy spread is floored at ``min_scale`` (fraction of c_b);
* a run whose single-run verdict names a failed damper raises no other
  damper's statistics (their increments are clipped above at 0 for that run):
  the bank's hypotheses are single faults, so beside a failed damper the
  others' estimates are not measurements of them (a failed damper 22 reads
  damper 11 at 0.2-0.6 from the rear pair, damper 21 at 0 from the four
  corners, ``docs/monitoring.md``).  Clipping only lowers ``S``: the bound holds.

States: "alarm" from the crossing until both statistics fall back to 0 (the
damper looks healthy again, e.g. replaced); "watch" while the larger is at
least ``h / 2`` (its false-watch run length is at least ``e^(h/2)``); "ok"
otherwise.  The run at which both last stood at 0 estimates the onset of the
change (the maximum-likelihood change point of the CUSUM); ``runs_since_change``
counts the runs after it.  The remaining fraction over time is the mean of
the last ``window`` runs' estimates, or of the runs since the change when
that is fewer, with its standard error.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.monitoring.evidence import DAMPERS, loss_llr

__all__ = ["CLIP", "MIN_SPEED_SPAN", "SCALE_CONFIDENCE_TAIL", "STATES", "V_REF", "DamperTrend",
           "SequentialTest", "cusum"]

#: The states of a damper, in rising order of concern.
STATES: tuple[str, ...] = ("ok", "watch", "alarm")
#: Largest single-run increment, as a fraction of the threshold h.
CLIP = 0.55
#: The healthy spread is taken at its upper (1 - this) confidence bound.
SCALE_CONFIDENCE_TAIL = 0.1
#: Reference speed of the baseline [km/h].
V_REF = 100.0
#: Speed range [km/h] a reference must span for a speed-dependent baseline.
MIN_SPEED_SPAN = 20.0


def cusum(llr: np.ndarray, threshold: float, clip: float = CLIP
          ) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Latched CUSUM of one damper's per-run log-likelihood ratios, one or several losses.

    Parameters
    ----------
    llr : ndarray, shape (n_runs,) or (n_runs, n_losses)
        Per-run log-likelihood ratio of each loss [nats]; each column has its own
        statistic.
    threshold : float
        Alarm threshold ``h`` [nats], the same for every column.
    clip : float
        Each increment is clipped above at ``clip * h``.

    Returns
    -------
    statistic : ndarray, shape (n_runs,)
        The largest column's ``S`` after each run.
    status : ndarray of str, shape (n_runs,)
        "ok", "watch" or "alarm" after each run: "alarm" from the run at which
        any column reaches ``h`` until every column is back at 0.
    alarms : list of int
        Runs (indices) at which an alarm was raised.
    """
    llr = np.minimum(np.asarray(llr, float), clip * threshold)
    llr = llr if llr.ndim == 2 else llr[:, None]
    s = np.zeros(llr.shape[1])
    latched = False
    stat = np.empty(llr.shape[0])
    status = np.empty(llr.shape[0], dtype=object)
    alarms: list[int] = []
    for t, value in enumerate(llr):
        s = np.minimum(np.maximum(0.0, s + value), 2.0 * threshold)
        top = float(s.max())
        if top >= threshold and not latched:
            latched = True
            alarms.append(t)
        elif top == 0.0:
            latched = False
        stat[t] = top
        status[t] = "alarm" if latched else "watch" if top >= threshold / 2 else "ok"
    return stat, status, alarms


@dataclass(frozen=True)
class DamperTrend:
    """One damper's sequential test over a vehicle's runs.

    Attributes
    ----------
    damper : str
        Corner name.
    evidence : ndarray, shape (n_runs,)
        Per-run log-likelihood ratio of the mild loss (``design_loss``) against
        healthy [nats] (0 for the reference runs), after the verdict gate.
    statistic : ndarray, shape (n_runs,)
        The larger CUSUM ``S`` (mild or severe loss) after each run [nats].
    status : ndarray of str, shape (n_runs,)
        "ok", "watch" or "alarm" after each run.
    alarms : list of int
        Runs at which an alarm was raised.
    remaining : ndarray, shape (n_runs,)
        Each run's remaining-fraction estimate (fraction of c_b).
    remaining_mean, remaining_se : ndarray, shape (n_runs,)
        Its running mean and standard error (see the module docstring).
    runs_since_change : ndarray of int, shape (n_runs,)
        Runs since ``S`` last stood at 0 (0 while it is at 0).
    """

    damper: str
    evidence: np.ndarray
    statistic: np.ndarray
    status: np.ndarray
    alarms: list
    remaining: np.ndarray
    remaining_mean: np.ndarray
    remaining_se: np.ndarray
    runs_since_change: np.ndarray


class SequentialTest(BaseEstimator):
    """Per-damper CUSUM on the remaining-fraction evidence, calibrated on healthy runs.

    Parameters
    ----------
    arl : float
        Target average run length to a false alarm, per damper [runs]; the
        threshold is ``h = ln(K arl)`` nats, ``K`` the number of losses tested
        (2 with ``severe_loss``).  The default 1e5 bounds the expected false
        alarms of a bogie's four dampers over 1000 healthy runs by 0.04.
    design_loss : float
        Mild loss of the remaining-fraction estimate the first CUSUM is tuned to
        (fraction of c_b).  0.03: the mean drop a damper at 0.9 of c_b causes in the
        Kalman bank's estimate (``docs/monitoring.md``).
    severe_loss : float or None
        Loss the second CUSUM is tuned to (fraction of c_b), or None for the
        mild test alone.  0.3: a damper at 0.4 of c_b or less drops the estimate
        by 0.45 or more, and at 0.3 a run's evidence exceeds the clip from a drop
        of about 0.15 + 0.55 h s^2 / 0.3 (0.3 for the rear pair's s = 0.08).
    min_scale : float
        Floor of the healthy spread of the estimate (fraction of c_b).  0.015:
        on the calibration runs of ``analysis/monitoring_targets.py`` (100
        healthy runs of one bogie) the worst residual of the speed-corrected
        baseline was -0.036 to -0.043, and two such runs in a row must stay
        well below the threshold.
    window : int
        Runs averaged for the remaining fraction over time.
    baseline_bound : bool
        Take each damper's healthy baseline at its lower confidence bound,
        ``z s / sqrt(n)`` below the estimate (``s`` the spread as used, ``n``
        the reference runs, ``z`` the standard normal quantile of
        ``1 - SCALE_CONFIDENCE_TAIL``): an error of the baseline adds to every
        run's evidence, so an overestimate raises false alarms run after run.

    Attributes
    ----------
    baseline_ : ndarray, shape (4,)
        Healthy mean of each damper's estimate at ``V_REF`` (columns ``DAMPERS``),
        less ``baseline_margin()`` with ``baseline_bound``.
    slope_ : ndarray, shape (4,)
        Its change per unit of ``V_REF / v - 1`` (0 without speeds).
    scale_ : ndarray, shape (4,)
        The healthy residual standard deviation at its upper 90 % confidence
        bound, floored at ``min_scale``.
    threshold_ : float
        ``h = ln(K arl)`` [nats].
    n_reference_ : int
        Healthy runs it was fitted on.
    """

    def __init__(self, arl: float = 1e5, design_loss: float = 0.03,
                 severe_loss: float | None = 0.3, min_scale: float = 0.015,
                 window: int = 10, baseline_bound: bool = False) -> None:
        self.arl = arl
        self.design_loss = design_loss
        self.severe_loss = severe_loss
        self.min_scale = min_scale
        self.window = window
        self.baseline_bound = baseline_bound

    def _validate(self) -> None:
        if not (isinstance(self.arl, (int, float)) and math.isfinite(self.arl)
                and self.arl > 1):
            raise ParameterError(f"arl must be a number of runs > 1, got {self.arl!r}")
        for name in ("design_loss", "min_scale"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < 1):
                raise ParameterError(f"{name} must be a fraction of c_b in (0, 1), "
                                     f"got {value!r}")
        if self.severe_loss is not None and not (
                isinstance(self.severe_loss, (int, float)) and self.design_loss
                < self.severe_loss < 1):
            raise ParameterError(f"severe_loss must be None or a fraction of c_b in "
                                 f"(design_loss, 1), got {self.severe_loss!r}")
        if not (isinstance(self.window, (int, np.integer)) and self.window >= 1):
            raise ParameterError(f"window must be an integer >= 1, got {self.window!r}")
        if not isinstance(self.baseline_bound, (bool, np.bool_)):
            raise ParameterError(f"baseline_bound must be True or False, got "
                                 f"{self.baseline_bound!r}")

    def fit(self, remaining: np.ndarray, y=None, speed_kmh: np.ndarray | None = None
            ) -> SequentialTest:
        """Learn each damper's healthy baseline from healthy runs.

        With speeds, the baseline is linear in ``V_REF / v - 1`` (least squares)
        when the reference has at least 4 runs spanning ``MIN_SPEED_SPAN``: the
        estimate is biased low at low speed, where the track excites the frame
        below its pitch mode (``docs/monitoring.md``).

        Parameters
        ----------
        remaining : ndarray, shape (n_runs, 4)
            Remaining-fraction estimates of healthy runs, columns ``DAMPERS``.
        y : None
            Ignored.
        speed_kmh : ndarray, shape (n_runs,), optional
            Their speeds [km/h].

        Returns
        -------
        self
        """
        self._validate()
        r = np.asarray(remaining, float)
        if r.ndim != 2 or r.shape[1] != len(DAMPERS):
            raise InputDataError(f"remaining must have shape (n_runs, {len(DAMPERS)}), got "
                                 f"{r.shape}")
        if r.shape[0] < 3:
            raise InputDataError(f"the healthy reference needs at least 3 runs, got "
                                 f"{r.shape[0]}")
        if not np.all(np.isfinite(r)):
            raise InputDataError("remaining fractions of the reference are not all finite")
        x = _speed_term(speed_kmh, r.shape[0])
        if r.shape[0] >= 4 and speed_kmh is not None and \
                np.ptp(np.asarray(speed_kmh, float)) >= MIN_SPEED_SPAN:
            design = np.column_stack([np.ones(r.shape[0]), x])
            coef, *_ = np.linalg.lstsq(design, r, rcond=None)
            self.baseline_, self.slope_ = coef[0], coef[1]
            dof = r.shape[0] - 2
        else:
            self.baseline_, self.slope_ = r.mean(axis=0), np.zeros(r.shape[1])
            dof = r.shape[0] - 1
        resid = r - self.baseline_ - x[:, None] * self.slope_
        # An upper 90 % confidence bound of the spread (chi-square, dof degrees of freedom):
        # a short reference understates it about as often as not, and the false-alarm rate
        # grows fast when it does.
        from scipy.stats import chi2

        upper = math.sqrt(dof / chi2.ppf(SCALE_CONFIDENCE_TAIL, dof))
        self.scale_ = np.maximum(np.sqrt((resid**2).sum(axis=0) / dof) * upper,
                                 self.min_scale)
        self.threshold_ = math.log(len(self._losses()) * self.arl)
        self.n_reference_ = int(r.shape[0])
        if self.baseline_bound:
            self.baseline_ = self.baseline_ - self.baseline_margin()
        return self

    def baseline_margin(self) -> np.ndarray:
        """How far below its estimate the baseline is taken, shape (4,) [fraction of c_b].

        ``z s / sqrt(n)`` with ``baseline_bound`` (class docstring), else zeros.
        """
        check_is_fitted(self, "scale_")
        if not self.baseline_bound:
            return np.zeros_like(self.scale_)
        from scipy.stats import norm

        z = norm.ppf(1.0 - SCALE_CONFIDENCE_TAIL)
        return z * self.scale_ / math.sqrt(self.n_reference_)

    def _losses(self) -> tuple[float, ...]:
        return (self.design_loss,) if self.severe_loss is None else \
            (self.design_loss, self.severe_loss)

    def evidence(self, remaining: np.ndarray, speed_kmh: np.ndarray | None = None
                 ) -> np.ndarray:
        """Per-run log-likelihood ratio of the mild loss, shape (n_runs, 4) [nats].

        Parameters
        ----------
        remaining : ndarray, shape (n_runs, 4)
            Remaining-fraction estimates, columns ``DAMPERS``.
        speed_kmh : ndarray, shape (n_runs,), optional
            Their speeds [km/h] (the baseline at ``V_REF`` without).
        """
        return self._evidence(remaining, speed_kmh)[..., 0]

    def _evidence(self, remaining: np.ndarray, speed_kmh: np.ndarray | None) -> np.ndarray:
        """Per-run log-likelihood ratio of each loss, shape (n_runs, 4, n_losses)."""
        check_is_fitted(self)
        r = np.atleast_2d(np.asarray(remaining, float))
        mu0 = self.baseline_ + _speed_term(speed_kmh, r.shape[0])[:, None] * self.slope_
        return np.stack([loss_llr(r, mu0, self.scale_, d) for d in self._losses()], axis=-1)

    def run(self, remaining: np.ndarray, start: int = 0,
            speed_kmh: np.ndarray | None = None,
            verdicts: Sequence[str] | None = None) -> list[DamperTrend]:
        """The test over a vehicle's runs in time order.

        Parameters
        ----------
        remaining : ndarray, shape (n_runs, 4)
            Each run's remaining-fraction estimates, columns ``DAMPERS``.
        start : int
            Runs before this index are the healthy reference: no evidence, "ok".
        speed_kmh : ndarray, shape (n_runs,), optional
            Their speeds [km/h].
        verdicts : sequence of str, optional
            Each run's single-run verdict ("none" or a damper): a run that names
            a damper raises no other damper's statistics (module docstring).

        Returns
        -------
        list of DamperTrend
            One per damper, in ``DAMPERS`` order.
        """
        check_is_fitted(self)
        r = np.atleast_2d(np.asarray(remaining, float))
        if r.ndim != 2 or r.shape[1] != len(DAMPERS):
            raise InputDataError(f"remaining must have shape (n_runs, {len(DAMPERS)}), got "
                                 f"{r.shape}")
        ev = self._evidence(r, speed_kmh)
        if verdicts is not None:
            verdicts = [str(v) for v in verdicts]
            if len(verdicts) != r.shape[0]:
                raise InputDataError(f"verdicts must be one per run ({r.shape[0]}), got "
                                     f"{len(verdicts)}")
            v = np.array(verdicts, dtype=object)[:, None]
            named = np.isin(v, DAMPERS) & (v != np.array(DAMPERS, dtype=object))
            ev = np.where(named[..., None], np.minimum(ev, 0.0), ev)
        ev[:start] = 0.0
        out = []
        for j, damper in enumerate(DAMPERS):
            stat, status, alarms = cusum(ev[:, j], self.threshold_)
            since = _runs_since_zero(stat)
            mean, se = _running_mean(r[:, j], since, status, self.window, self.scale_[j])
            out.append(DamperTrend(damper, ev[:, j, 0], stat, status, alarms, r[:, j], mean,
                                   se, since))
        return out


def _speed_term(speed_kmh, n: int) -> np.ndarray:
    """``V_REF / v - 1`` per run (zeros without speeds)."""
    if speed_kmh is None:
        return np.zeros(n)
    v = np.asarray(speed_kmh, float).reshape(-1)
    if v.size != n or not np.all(np.isfinite(v) & (v > 0)):
        raise InputDataError(f"speed_kmh must be {n} positive speeds, got {v.size} values")
    return V_REF / v - 1.0


def _runs_since_zero(stat: np.ndarray) -> np.ndarray:
    t = np.arange(stat.size)
    last_zero = np.maximum.accumulate(np.where(stat == 0, t, -1))
    return t - last_zero


def _running_mean(r: np.ndarray, since: np.ndarray, status: Sequence[str], window: int,
                  scale: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(r.size)
    k = np.minimum(window, t + 1)
    after = (np.asarray(status) != "ok") & (since >= 1)
    k = np.where(after, np.minimum(k, since), k)  # only the runs after the estimated onset
    c1 = np.concatenate([[0.0], np.cumsum(r)])
    c2 = np.concatenate([[0.0], np.cumsum((r - r.mean()) ** 2 if r.size else r)])
    c1c = np.concatenate([[0.0], np.cumsum(r - (r.mean() if r.size else 0.0))])
    mean = (c1[t + 1] - c1[t + 1 - k]) / k
    # Sample variance from centred sums (numerically safe for values near 1).
    s1, s2 = c1c[t + 1] - c1c[t + 1 - k], c2[t + 1] - c2[t + 1 - k]
    var = np.maximum(s2 - s1**2 / k, 0.0) / np.maximum(k - 1, 1)
    spread = np.where(k >= 3, np.sqrt(var), scale)
    return mean, spread / np.sqrt(k)
