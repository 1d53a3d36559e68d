"""Per-record labels: the label table's columns and the random draws behind them.

Every random choice of record ``i`` of a dataset with seed ``s`` comes from
``numpy.random.SeedSequence(s, spawn_key=(0, i, k))`` -- the same as
``SeedSequence(s).spawn(1)[0].spawn(i + 1)[i].spawn(k + 1)[k]`` -- with one
stream per purpose ``k``: 0 speed, sigma, cross-level and track seed; 1
tolerances; 2 parameter perturbation; 3 sensor noise; 4 the later options
(track-factor choice, rails alike, logged-speed error; always three uniform
draws in that order, so enabling one leaves the others and streams 0-3 as they
were: a file made before these options existed regenerates bit for bit).  For
a ``paired`` dataset streams 0-2 and 4 come from ``spawn_key=(1, e, k)``
instead, ``e`` being the record's environment cell, so all damper states of a
cell share them.  Nothing
depends on the order in which records are computed or on the number of workers.
"""

from __future__ import annotations

import numpy as np

from damperwatch.datasets.spec import DatasetSpec, Range
from damperwatch.simulators.dofs import CORNERS
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.simulate import lead_in_time

__all__ = ["LABEL_COLUMNS", "PARAMETER_NAMES", "label_dtype", "labels_for", "noise_rng",
           "record_draws"]

#: Bogie parameter names, in BogieParameters order; label columns ``param_<name>``.
PARAMETER_NAMES: tuple[str, ...] = tuple(BogieParameters().to_dict())

#: Label columns: name -> (numpy dtype, unit, meaning).  Row i describes record i.
LABEL_COLUMNS: dict[str, tuple[str, str, str]] = {
    "failed": ("S16", "-", 'degraded damper(s): "none", "11", "12", "21", "22" or "11+22"'),
    "level": ("f8", "c_b", "remaining damping of the degraded damper(s); 1 for none"),
    **{f"damping_{c}": ("f8", "c_b", f"damping fraction of corner {c}") for c in CORNERS},
    **{f"spring_{c}": ("f8", "k_b", f"spring fraction of corner {c}") for c in CORNERS},
    "speed_kmh": ("f8", "km/h", "logged speed handed to the detectors (true_speed_kmh "
                  "unless the spec has a speed error)"),
    "true_speed_kmh": ("f8", "km/h", "running speed simulated"),
    "sigma": ("f8", "m", "std of the vertical level over 3-25 m"),
    "cross_level": ("f8", "m", "std of the cross-level over 3-25 m"),
    "synthesis": ("S8", "-", '"paper" or "gaussian"'),
    "seed": ("i8", "-", "track seed: synthesise(track settings, seed) gives the track"),
    "noise_abs": ("f8", "m/s^2", "std of the absolute sensor noise"),
    "noise_rel": ("f8", "-", "std of the relative sensor noise, fraction of the RMS"),
    "realisation": ("i4", "-", "realisation index within the grid cell"),
    "n_samples": ("i4", "-", "valid samples per channel (the rest of the row is NaN)"),
    "analysis_start": ("f8", "s", "end of the lead-in; statistics start here"),
    **{f"param_{p}": ("f8", "SI", f"bogie parameter {p} of this record") for p in
       PARAMETER_NAMES},
}


def label_dtype() -> np.dtype:
    """The compound dtype of the label table (one field per :data:`LABEL_COLUMNS` entry)."""
    return np.dtype([(name, kind) for name, (kind, _, _) in LABEL_COLUMNS.items()])


def _streams(spec: DatasetSpec, index: int, environment: int) -> list[np.random.Generator]:
    base = (1, environment) if spec.paired else (0, index)
    return [np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(*base, k)))
            for k in (0, 1, 2, 4)]


def noise_rng(spec: DatasetSpec, index: int) -> np.random.Generator:
    """Generator of record ``index``'s sensor noise (stream 3, never shared).

    Parameters
    ----------
    spec : DatasetSpec
        The dataset's settings.
    index : int
        Record index, ``0 <= index < spec.n_records``.
    """
    return np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(0, index, 3)))


def _pick(axis, position: int, rng: np.random.Generator) -> float:
    return float(rng.uniform(axis.low, axis.high)) if isinstance(axis, Range) \
        else float(axis[position])


def record_draws(spec: DatasetSpec, index: int) -> dict:
    """Everything that produces record ``index``, drawn from ``(spec.seed, index)``.

    Parameters
    ----------
    spec : DatasetSpec
        The dataset's settings.
    index : int
        Record index, ``0 <= index < spec.n_records``.

    Returns
    -------
    dict
        ``labels`` (every label column except ``n_samples`` and
        ``analysis_start``), ``damper`` (DamperState), ``params``
        (BogieParameters), ``track`` (TrackSettings) and ``track_seed`` (int).
    """
    cell = spec.cell(index)
    env, tol, par, extra = _streams(spec, index, cell["environment"])
    speed = _pick(spec.speeds, cell["speed"], env)
    sigma = _pick(spec.sigma, cell["sigma"], env)
    cross = _pick(spec.cross_level, cell["cross_level"], env)
    track_seed = int(env.integers(0, 2**63 - 1))
    synthesis = spec.synthesis[cell["synthesis"]]
    u_factor, u_alike, u_speed = extra.uniform(0.0, 1.0, 3)
    if u_alike < spec.cross_level_zero_share:
        cross = 0.0
    logged = speed * (1.0 + spec.speed_bias + spec.speed_error * (2.0 * u_speed - 1.0))

    state = cell["state"]
    damping_draw = 1.0 + spec.damper_tolerance * tol.uniform(-1.0, 1.0, len(CORNERS))
    spring_draw = 1.0 + spec.spring_tolerance * tol.uniform(-1.0, 1.0, len(CORNERS))
    damping = {c: (state.level if c in state.corners else float(d))
               for c, d in zip(CORNERS, damping_draw)}
    springs = {c: float(s) for c, s in zip(CORNERS, spring_draw)}
    damper = DamperState(damping, springs, allow_above_one=spec.damper_tolerance > 0)

    widths = np.array([spec.perturbation_width(p) for p in spec.perturbed])
    factors = 1.0 + widths * par.uniform(-1.0, 1.0, len(spec.perturbed))
    nominal = spec.params.to_dict()
    changes = {p: nominal[p] * float(f) for p, f in zip(spec.perturbed, factors)}
    if spec.track_factors:
        pick = min(int(u_factor * len(spec.track_factors)), len(spec.track_factors) - 1)
        changes["track_factor"] = spec.track_factors[pick]
    params = spec.params.with_changes(**changes) if changes else spec.params

    labels = {
        "failed": state.failed,
        "level": float(state.level),
        **{f"damping_{c}": damping[c] for c in CORNERS},
        **{f"spring_{c}": springs[c] for c in CORNERS},
        "speed_kmh": float(logged),
        "true_speed_kmh": speed,
        "sigma": sigma,
        "cross_level": cross,
        "synthesis": synthesis,
        "seed": track_seed,
        "noise_abs": spec.noise_abs,
        "noise_rel": spec.noise_rel,
        "realisation": int(cell["realisation"]),
        **{f"param_{p}": float(v) for p, v in params.to_dict().items()},
    }
    return {"labels": labels, "damper": damper, "params": params,
            "track": spec.track_settings(sigma, cross, synthesis), "track_seed": track_seed}


def labels_for(spec: DatasetSpec, index: int) -> dict:
    """The full label row of record ``index`` without simulating it.

    ``analysis_start`` comes from :func:`~damperwatch.simulators.lead_in_time`,
    ``n_samples`` from the simulator's sampling rule: the same values the
    simulated record carries.

    Parameters
    ----------
    spec : DatasetSpec
        The dataset's settings.
    index : int
        Record index, ``0 <= index < spec.n_records``.

    Returns
    -------
    dict
        Column name -> value, in :data:`LABEL_COLUMNS` order.
    """
    draws = record_draws(spec, index)
    labels = dict(draws["labels"])
    speed = labels["true_speed_kmh"]
    labels["n_samples"] = spec.n_samples(speed)
    labels["analysis_start"] = float(lead_in_time(speed, draws["params"], draws["damper"],
                                                  draws["track"]))
    return {name: labels[name] for name in LABEL_COLUMNS}
