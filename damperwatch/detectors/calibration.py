"""Calibration on healthy runs: a bogie judged against itself.

From recordings of one bogie known to be healthy (after maintenance, say), at
any speeds and on any track:

1. **Identify the bogie.**  A model-based detector with a ``nuisance_estimates``
   method (the Kalman bank) profiles each record's likelihood over the bogie's
   departure from its model: relative changes of c_b, k_b, m_b and J_btheta
   (``REDUCED_NUISANCE`` of the detector's module), within ``mismatch``.  The
   healthy hypothesis' estimates, averaged over the records, move the model's
   parameters; the detector is rebuilt at the new bogie and the step repeated
   (a Gauss-Newton iteration on linearised sensitivities) until the mean change
   is below ``tolerance`` -- so a bogie further off than ``mismatch`` is reached
   in a few steps.  Parameters the records cannot tell (the detector's
   likelihood moves by less than 0.01 per sample for them) keep the vehicle
   file's values, and so do all four with fewer than ``MIN_IDENTIFY_POINTS``
   points: from one axle's two points the iteration runs off, and from three the
   four terms' common scale walks step after step.
2. **Set the decision margin** for the false-alarm target.  With the margin at
   zero, each healthy record's fault evidence ``e = log(sum_f P_f / P_none)``
   is computed from the detector's class scores; a damper is declared failed
   when ``e >= 0`` (fault score >= 0.5), and the margin shifts ``e`` by
   ``margin / temperature``.  The default rule (``"prior"``) keeps the
   detector's own margin, the 99 % point of a large healthy population (200
   hard-condition records for the Kalman bank), unless the bogie's own healthy
   runs demand more: then their largest evidence.  The bogie's 30 runs cannot
   set a 1 % point by themselves; they check the population's.  The healthy
   evidence is far from normal (its spread over records is set by how much each
   record tells), and the two rules that estimate the point from the bogie's
   runs alone, :func:`noise_margin` (the records' own noise, measured from their
   halves) and :func:`tail_margin` (an exponential upper tail), set it far too
   high (``docs/evaluation.md``).  All need ``required_records(rate)`` =
   ``max(30, ceil(0.3 / rate))`` records (30 for 1 %) of at least
   ``MIN_RECORD_LENGTH`` each; an empirical quantile would need about
   ``1 / rate`` (100 for 1 %).

Only the detectors' public API is used (``make_detector``, ``fit``,
``nuisance_estimates``, ``class_scores``, ``get_params``/``set_params``).
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from damperwatch.detectors.base import check_records
from damperwatch.detectors.registry import make_detector
from damperwatch.exceptions import InputDataError, ParameterError
from damperwatch.records import Record
from damperwatch.simulators.parameters import BogieParameters

__all__ = ["IDENTIFIED", "MIN_IDENTIFY_POINTS", "MIN_RECORD_LENGTH", "Calibration", "calibrate",
           "fault_evidence", "halves", "identify_bogie", "noise_margin", "required_records",
           "tail_margin"]

#: Margin rules of :func:`calibrate`.
MARGIN_RULES = ("prior", "halves", "tail")

#: Bogie parameters identified from healthy records: name in the detector's
#: ``REDUCED_NUISANCE`` -> ``BogieParameters`` field.
IDENTIFIED: dict[str, str] = {"c_b": "c_b", "k_b": "k_b", "m_b": "m_b", "J_btheta": "J_btheta"}
#: Shortest healthy record that counts for calibration [m] (analysed distance).
MIN_RECORD_LENGTH = 500.0
#: Fewest points with which :func:`calibrate` identifies the bogie unless told to.  With
#: the two rear-axle points the healthy profile puts k_b and m_b at the edges of its box
#: (-10 %, +10 %) on every record, whatever the bogie, and the iteration runs off: k_b
#: -51 % and -49 %, m_b +63 % and +64 %, J_btheta +60 % and +34 % after six steps on the
#: two bogies of protocol 6 (``docs/evaluation.md``).  With three points (B,B21,B22 and
#: B11,B21,B22 on the same bogies) the four terms keep their ratios within 2.5 % but
#: their common scale walks 4.4 % and 1.4-1.7 % a step and has not stopped after six
#: (24-26 % and 12-15 % low); from the four corners 0.7 % a step on one bogie (10 % low
#: after six) and converged on the other (5 % low).
MIN_IDENTIFY_POINTS = 4


def required_records(false_alarm_rate: float) -> int:
    """Healthy records needed for a false-alarm target: ``max(30, ceil(0.3 / rate))``.

    Parameters
    ----------
    false_alarm_rate : float
        Target rate, in (0, 1).
    """
    if not (isinstance(false_alarm_rate, (int, float)) and 0 < false_alarm_rate < 1):
        raise ParameterError(f"false_alarm_rate must be in (0, 1), got {false_alarm_rate!r}")
    return max(30, math.ceil(0.3 / false_alarm_rate - 1e-9))


def _analysed_distance(record: Record) -> float:
    """Distance [m] run after the lead-in."""
    d = record.distance
    start = min(math.ceil(record.analysis_start * record.fs - 1e-9), d.size - 1)
    return float(d[-1] - d[start])


def check_calibration_records(records: Sequence[Record], false_alarm_rate: float,
                              points: Sequence[str] = ()) -> list[Record]:
    """Enough healthy records, each long enough, for the false-alarm target.

    Raises
    ------
    InputDataError
        Naming how many records of at least ``MIN_RECORD_LENGTH`` are needed.
    """
    records = check_records(records, points)
    need = required_records(false_alarm_rate)
    lengths = np.array([_analysed_distance(r) for r in records])
    long_enough = int(np.sum(lengths >= MIN_RECORD_LENGTH))
    if long_enough < need:
        short = len(records) - long_enough
        raise InputDataError(
            f"calibration for a false-alarm rate of {false_alarm_rate:.3g} needs at least "
            f"{need} healthy records of >= {MIN_RECORD_LENGTH:.0f} m each (after the lead-in); "
            f"got {long_enough}" + (f" ({short} more are shorter)" if short else "")
            + f": record {need - long_enough} more runs or accept a higher false-alarm rate")
    return [r for r, d in zip(records, lengths) if d >= MIN_RECORD_LENGTH]


def _reduced_names(detector) -> tuple[str, ...]:
    module = importlib.import_module(type(detector).__module__)
    names = getattr(module, "REDUCED_NUISANCE", None)
    if names is None:
        raise ParameterError(f"the {detector.name} detector cannot identify bogie parameters")
    return tuple(names)


def identify_bogie(records: Sequence[Record], make: Callable[[BogieParameters], object],
                   params: BogieParameters, max_iterations: int = 6,
                   tolerance: float = 0.002) -> tuple[BogieParameters, list[dict]]:
    """The bogie's parameters from healthy records (step 1 of the module docstring).

    Parameters
    ----------
    records : sequence of Record
        Healthy records of the bogie.
    make : callable
        ``make(params)`` -> an unfitted detector with a ``nuisance_estimates`` method.
    params : BogieParameters
        Starting point (the vehicle file, or Table 1).
    max_iterations : int
        Most refits.
    tolerance : float
        Stop when every mean relative change is below this.

    Returns
    -------
    params : BogieParameters
        The identified bogie.
    history : list of dict
        Per iteration: the mean and the standard deviation over records of each
        relative change, and the parameters after it.
    """
    history = []
    for _ in range(max_iterations):
        det = make(params).fit(None)
        names = _reduced_names(det)
        healthy = int(np.flatnonzero(np.asarray(det.hypothesis_labels_) == "none")[0])
        theta = np.asarray(det.nuisance_estimates(records))[:, healthy, :]
        mean, sd = theta.mean(axis=0), theta.std(axis=0, ddof=1) if len(records) > 1 \
            else np.zeros(theta.shape[1])
        changes = {IDENTIFIED[n]: float(mean[names.index(n)]) for n in IDENTIFIED if n in names}
        params = params.with_changes(**{k: getattr(params, k) * (1.0 + v)
                                        for k, v in changes.items()})
        history.append({"mean": dict(zip(names, mean.tolist())),
                        "sd": dict(zip(names, np.asarray(sd).tolist())),
                        "params": params.to_dict()})
        if max(abs(v) for v in changes.values()) < tolerance:
            break
    return params, history


def fault_evidence(detector, records: Sequence[Record]) -> np.ndarray:
    """``log(sum_f P_f / P_none)`` per record, shape (n_records,): >= 0 means "failed".

    Parameters
    ----------
    detector : DamperDetector
        A fitted detector.
    records : sequence of Record
        Records to score.
    """
    scores = np.clip(np.asarray(detector.class_scores(records), dtype=float), 1e-300, None)
    return np.log(scores[:, 1:].sum(axis=1)) - np.log(scores[:, 0])


def halves(record: Record) -> tuple[Record, Record]:
    """The analysed part of a record cut in two equal halves (each a record of its own).

    Parameters
    ----------
    record : Record
        A record with its lead-in marked.
    """
    start = min(math.ceil(record.analysis_start * record.fs - 1e-9), record.n_samples - 2)
    mid = (start + record.n_samples) // 2
    return record.window(start, mid), record.window(mid, record.n_samples)


def _exceedance(m: float, e: np.ndarray, sd: np.ndarray) -> float:
    from scipy.stats import norm

    return float(np.mean(norm.sf((m - e) / sd)))


def noise_margin(evidence: np.ndarray, half_evidence: np.ndarray, n_samples: np.ndarray,
                 false_alarm_rate: float) -> float:
    """The margin at which new healthy records like these exceed it at ``rate``.

    Each record's evidence is taken as its condition's mean plus a normal
    noise whose spread the record's two halves measure: their evidence (per
    sample, like the whole's) differs by ``d`` with variance ``4 s^2``, ``s^2`` the
    whole record's noise variance.  Pooled over the records in per-sample units
    (``s_i^2 = mean_j(d_j^2 n_j) / (4 n_i)``), the expected exceedance of ``m`` is
    ``mean_i P(N(e_i, s_i^2) > m)`` -- a smoothed empirical distribution whose
    kernels are the records' own noise (conservative: ``e_i`` carries that
    noise once more).  The margin solves ``mean_i P(...) = rate``; never below 0.

    Parameters
    ----------
    evidence : ndarray, shape (n,)
        Healthy records' fault evidence at margin 0.
    half_evidence : ndarray, shape (n, 2)
        The same for each record's two halves.
    n_samples : ndarray, shape (n,)
        Analysed samples of each record.
    false_alarm_rate : float
        Target exceedance rate.
    """
    e = np.asarray(evidence, dtype=float)
    h = np.asarray(half_evidence, dtype=float)
    n = np.asarray(n_samples, dtype=float)
    if h.shape != (e.size, 2) or n.shape != e.shape:
        raise InputDataError(f"half_evidence must have shape ({e.size}, 2) and n_samples "
                             f"({e.size},), got {h.shape} and {n.shape}")
    d = h[:, 0] - h[:, 1]
    per_sample = float(np.mean(d**2 * n)) / 4.0
    sd = np.sqrt(per_sample / n)
    lo, hi = float(e.min() - 10 * sd.max()), float(e.max() + 10 * sd.max())
    if _exceedance(0.0, e, sd) <= false_alarm_rate:
        return 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if _exceedance(mid, e, sd) > false_alarm_rate:
            lo = mid
        else:
            hi = mid
    return float(max(hi, 0.0))


def tail_margin(evidence: np.ndarray, false_alarm_rate: float) -> float:
    """The ``1 - rate`` point of the evidence from its upper third, as exponential exceedances.

    ``u + mean(top k - u) * ln((k / n) / rate)``, with ``k = n // 3`` and ``u`` the
    (k+1)-th largest value; never below 0.

    Parameters
    ----------
    evidence : ndarray, shape (n,)
        Healthy records' fault evidence (at margin 0), n >= 6.
    false_alarm_rate : float
        Probability that a new healthy record exceeds the point.
    """
    e = np.sort(np.asarray(evidence, dtype=float))[::-1]
    n = e.size
    k = n // 3
    if k < 2:
        raise InputDataError(f"a tail fit needs at least 6 records, got {n}")
    u = e[k]
    excess = float(np.mean(e[:k] - u))
    point = u + excess * math.log(max(k / n / false_alarm_rate, 1.0))
    return float(max(point, 0.0))


@dataclass
class Calibration:
    """What :func:`calibrate` found.

    Attributes
    ----------
    detector : DamperDetector
        The fitted detector for this bogie (its ``params`` the identified bogie).
    params : BogieParameters
        The identified bogie.
    start : BogieParameters
        The bogie it started from.
    margin : float
        The decision margin set (in the detector's ``margin`` units).
    evidence : ndarray, shape (n_records,)
        The healthy records' fault evidence at margin 0.
    n_records : int
        Healthy records used.
    distance_m : float
        Their analysed distance [m].
    history : list of dict
        The identification's iterations (:func:`identify_bogie`).
    """

    detector: object
    params: BogieParameters
    start: BogieParameters
    margin: float
    evidence: np.ndarray
    n_records: int
    distance_m: float
    history: list = field(default_factory=list)


def calibrate(records: Sequence[Record], detector: str = "kalman",
              points: Sequence[str] | None = None, params: BogieParameters | None = None,
              false_alarm_rate: float = 0.01, identify: bool | None = None,
              rule: str = "prior", **detector_params) -> Calibration:
    """Calibrate a detector on healthy records of one bogie (see the module docstring).

    Parameters
    ----------
    records : sequence of Record
        Healthy records of the bogie, with their speeds; each of at least
        ``MIN_RECORD_LENGTH`` after the lead-in, ``required_records`` of them.
    detector : str
        Registered model-based detector ("kalman" or "rms").
    points : sequence of str, optional
        Points the detector uses (its default otherwise).
    params : BogieParameters, optional
        The bogie's vehicle file; Table 1 by default.
    false_alarm_rate : float
        Target false-alarm rate on healthy records as long as these.
    identify : bool, optional
        Identify bogie parameters.  Default: when the detector can and uses at least
        ``MIN_IDENTIFY_POINTS`` points (with fewer the identification was measured to
        run off; the margin is still set, at the vehicle file's bogie).
    rule : {"prior", "halves", "tail"}
        How the margin is set: ``"prior"`` (default) keeps the detector's own
        ``margin`` (set on a large healthy population) unless the bogie's
        healthy runs demand more (their largest evidence); :func:`noise_margin`
        (the records' own noise, measured from their halves); or
        :func:`tail_margin` (an exponential upper tail).  See ``docs/detectors.md``.
    **detector_params
        Other parameters of the detector.

    Returns
    -------
    Calibration

    Raises
    ------
    InputDataError
        Too few or too short records (naming how many are needed), records
        without a speed or without the detector's points.
    ParameterError
        A detector that has no decision margin (the classifier).
    """
    if rule not in MARGIN_RULES:
        raise ParameterError(f"unknown margin rule {rule!r}; choose one of {list(MARGIN_RULES)}")
    if detector == "classifier":
        raise ParameterError("the classifier is trained on labelled datasets "
                             "(damperwatch train); calibrate a model-based detector")
    start = params or BogieParameters()
    kwargs = dict(detector_params)
    if points is not None:
        kwargs["points"] = tuple(points)

    def make(p: BogieParameters):
        return make_detector(detector, params=p, **kwargs)

    probe = make(start)
    if "margin" not in probe.get_params():
        raise ParameterError(f"the {detector} detector has no decision margin to calibrate")
    used = tuple(probe.get_params().get("points", ()))
    records = check_calibration_records(records, false_alarm_rate, used)
    can_identify = hasattr(probe, "nuisance_estimates")
    if identify and not can_identify:
        raise ParameterError(f"the {detector} detector cannot identify bogie parameters")
    if identify is None:
        identify = can_identify and len(used) >= MIN_IDENTIFY_POINTS
    history: list = []
    found = start
    if identify:
        found, history = identify_bogie(records, make, start)
    det = make(found).fit(None)
    # The fitted margin: a Kalman bank's ``margin=None`` means its point set's tabled one.
    default_margin = float(det.margin_)
    det = det.set_params(margin=0.0).fit(None)
    scale = float(det.get_params().get("temperature", 1.0))
    if rule == "prior":
        evidence = fault_evidence(det, records)
        # Strictly above the largest: a run at exactly the margin is called failed.
        point = max(default_margin / scale, float(evidence.max()) + 1e-6)
    elif rule == "halves":
        parts = [h for r in records for h in halves(r)]
        both = fault_evidence(det, [*records, *parts])
        evidence, half = both[:len(records)], both[len(records):].reshape(-1, 2)
        n = np.array([r.analysed().shape[1] for r in records])
        point = noise_margin(evidence, half, n, false_alarm_rate)
    else:
        evidence = fault_evidence(det, records)
        point = tail_margin(evidence, false_alarm_rate)
    # The margin shifts the evidence by margin / temperature (log-odds per unit margin).
    margin = point * scale
    det = make(found).set_params(margin=margin, false_alarm_rate=false_alarm_rate).fit(None)
    return Calibration(det, found, start, margin, evidence, len(records),
                       float(sum(_analysed_distance(r) for r in records)), history)
