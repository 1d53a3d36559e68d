"""Simulation of a bogie run: time domain (exact recurrence) and closed-form steady state.

Time domain
    The input under each wheel is held as a cubic over each step (Hermite
    interpolation of the irregularity and its rate, both known analytically),
    for which the discretisation is exact.  It is computed once per
    (parameters, damper state, step) directly in modal coordinates, where the
    enlarged matrix exponential of
    :func:`~damperwatch.simulators.state_space.discretise` is diagonal and
    reduces to the exponential-integrator functions ``phi_1 .. phi_4`` of each
    eigenvalue.  The recurrence ``z[n+1] = mu z[n] + f[n]`` of each complex mode
    then runs as a blocked scan: small triangular matrix products for all blocks
    at once, then the same recurrence over the block starts.  No general-purpose
    ODE solver is involved, and the stiff contact modes cost nothing extra.

    By default (``method="superposition"``) the recurrence covers the lead-in
    only.  Once both wheelsets are past the smoothing length the input is a
    pure sum of sinusoids, so the exact response is the closed-form steady
    state plus the free modal transient from the state the recurrence reached.

Closed form
    For the discrete spectrum of eq. (42)-(43) the steady-state response is a
    sum of sinusoids: at each wavenumber the output phasor is the frequency
    response times the rails' complex amplitudes.  Its mean square is
    ``sum_p |Y_p|^2 / 2``: no time series needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from threadpoolctl import ThreadpoolController

from damperwatch import __version__
from damperwatch.exceptions import ParameterError, SamplingRateError
from damperwatch.records import Record
from damperwatch.simulators.checks import check_record_size, check_speed, coerce_simulation_inputs
from damperwatch.simulators.dofs import N_DOF, POINTS
from damperwatch.simulators.frequency_response import track_response
from damperwatch.simulators.matrices import point_vectors
from damperwatch.simulators.parameters import BogieParameters, DamperState
from damperwatch.simulators.sinusoids import cosine_sum
from damperwatch.simulators.state_space import state_space
from damperwatch.simulators.track import TrackProfile, TrackSettings, synthesise

__all__ = [
    "DEFAULT_FS",
    "MIN_SAMPLES_PER_WAVE",
    "excitation_band",
    "expected_rms",
    "kmh_to_ms",
    "lead_in_time",
    "simulate",
    "steady_state",
    "steady_state_rms",
]

#: Default sampling rate of simulated records [Hz].
DEFAULT_FS = 500.0
#: The shortest track wavelength must span at least this many samples.
MIN_SAMPLES_PER_WAVE = 4.0
#: Largest phase advance [rad] of the highest excitation frequency over one
#: internal step; the cubic hold's relative error is about ``step^4 / 384``.
MAX_PHASE_STEP = 0.25
#: The transient left at ``analysis_start`` is below this fraction of its start.
TRANSIENT_DECAY = 1e-4


def kmh_to_ms(speed_kmh: float) -> float:
    """Convert a speed from km/h (the user interface) to m/s (the model).

    Parameters
    ----------
    speed_kmh : float
        Speed [km/h].
    """
    return speed_kmh / 3.6


_check_speed = check_speed


def excitation_band(speed_kmh: float, track: TrackSettings | None = None) -> tuple[float, float]:
    """Frequency band [Hz] excited by the synthesised track at a speed.

    ``f = V / wavelength`` for the longest and the shortest wavelength.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    track : TrackSettings, optional
        Wavelength range; the paper's 3-120 m by default.
    """
    _check_speed(speed_kmh)
    t = track or TrackSettings()
    v = kmh_to_ms(speed_kmh)
    return v / t.wavelength_max, v / t.wavelength_min


@dataclass(frozen=True)
class _ModalRecurrence:
    """Cached discrete model in modal coordinates (one mode per conjugate pair).

    The complex gains are stored as real matrices with interleaved real and
    imaginary parts, so that every product is one real BLAS call.
    """

    dt: float
    mu: np.ndarray  # (n_modes,) discrete eigenvalues exp(lambda dt)
    forcing: np.ndarray  # (16, 2 n_modes): inputs -> interleaved V^-1 [G0 G1 H0 H1]
    forcing_complex: np.ndarray  # (n_modes, 16): the same gains, complex
    output: np.ndarray  # (2 n_modes, 5): interleaved modal state -> accelerations, Re(w C V z)
    feedthrough: np.ndarray  # (5, 4)
    lam: np.ndarray  # (n_modes,) continuous eigenvalues [rad/s]
    modal_B: np.ndarray  # (n_modes, 4) rows of V^-1 B
    modal_C: np.ndarray  # (5, n_modes) columns of C V (no pair weight)
    paired: np.ndarray  # (n_modes,) True where the mode stands for a conjugate pair
    # The points sit on the rigid frame: accelerations = kinematics @ (frame bounce,
    # pitch, roll accelerations).  The closed form synthesises those 3 rows, not 5.
    kinematics: np.ndarray  # (5, 3) rows of point_vectors on the frame coordinates
    frame_C: np.ndarray  # (3, n_modes) modal state -> frame accelerations (no pair weight)
    frame_D: np.ndarray  # (3, 4) feedthrough to the frame accelerations


@lru_cache(maxsize=1)
def _blas_controller() -> ThreadpoolController:
    return ThreadpoolController()


def _phi_functions(a: np.ndarray, order: int = 4) -> np.ndarray:
    """``phi_k(a) = int_0^1 exp(a (1 - s)) s^(k-1) / (k-1)! ds`` for k = 1..order.

    The exponential-integrator functions: ``phi_0 = exp(a)`` and
    ``phi_(k+1) = (phi_k - 1/k!) / a``.  The recursion cancels badly for small
    ``|a|``, where the Taylor series ``sum_j a^j / (j + k)!`` is used instead.

    Returns
    -------
    ndarray, shape (order, n), complex
    """
    a = np.asarray(a, dtype=complex)
    out = np.empty((order, a.size), dtype=complex)
    small = np.abs(a) < 1.0
    phi = np.exp(a)
    for k in range(order):
        with np.errstate(divide="ignore", invalid="ignore"):
            phi = (phi - 1.0 / math.factorial(k)) / a
        out[k] = phi
    if np.any(small):
        s = a[small]
        for k in range(1, order + 1):
            terms = s ** np.arange(25)[:, None] / np.array(
                [math.factorial(j + k) for j in range(25)], dtype=float)[:, None]
            out[k - 1, small] = terms.sum(axis=0)
    return out


@lru_cache(maxsize=256)
def _recurrence(params: BogieParameters, damper: DamperState, dt: float) -> _ModalRecurrence:
    """Exact cubic-hold discretisation, directly in modal coordinates.

    With ``A = V diag(lambda) V^-1``, every block of the enlarged matrix
    exponential of :func:`~damperwatch.simulators.state_space.discretise` is
    diagonal: ``E_k = dt phi_(k+1)(lambda dt) V^-1 B``.  This avoids a 38 x 38
    matrix exponential per damper state (tests compare both).
    """
    model = state_space(params, damper)
    H = point_vectors(params)
    frame = np.flatnonzero(np.any(H != 0, axis=0))  # the coordinates the points move with
    lam, V = np.linalg.eig(model.A)
    cond = np.linalg.cond(V)
    if cond > 1e10:
        raise ParameterError(
            "the model is too close to a defective one for the modal recurrence "
            f"(eigenvector condition number {cond:.1e}); perturb the damper state"
        )
    keep = lam.imag >= 0
    lam, V_keep = lam[keep], V[:, keep]
    modal_B = (np.linalg.inv(V) @ model.B)[keep]
    phi1, phi2, phi3, phi4 = dt * _phi_functions(lam * dt)
    # Hermite cubic: beta = [p0, p1, 2 p2, 6 p3] mapped onto u0, u1, dt du0, dt du1.
    gains = [phi1 - 6 * phi3 + 12 * phi4, 6 * phi3 - 12 * phi4,
             phi2 - 4 * phi3 + 6 * phi4, -2 * phi3 + 6 * phi4]
    forcing = np.hstack([g[:, None] * modal_B for g in gains])  # (n_modes, 16)
    # A conjugate pair contributes twice the real part of one member.
    output = (model.C @ V_keep) * np.where(lam.imag > 0, 2.0, 1.0)
    n_modes = lam.size
    forcing_int = np.empty((forcing.shape[1], 2 * n_modes))
    forcing_int[:, 0::2], forcing_int[:, 1::2] = forcing.real.T, forcing.imag.T
    output_int = np.empty((2 * n_modes, output.shape[0]))
    output_int[0::2], output_int[1::2] = output.real.T, -output.imag.T
    return _ModalRecurrence(
        dt=dt,
        mu=np.exp(lam * dt),
        forcing=forcing_int,
        forcing_complex=np.ascontiguousarray(forcing),
        output=output_int,
        feedthrough=model.D,
        lam=lam,
        modal_B=modal_B,
        modal_C=model.C @ V_keep,
        paired=lam.imag > 0,
        kinematics=H[:, frame],
        frame_C=model.A[N_DOF + frame] @ V_keep,
        frame_D=model.B[N_DOF + frame],
    )


@lru_cache(maxsize=256)
def _slowest_decay_rate(params: BogieParameters, damper: DamperState) -> float:
    """Smallest ``-Re(lambda)`` of the model [1/s]."""
    return float(np.min(-np.linalg.eigvals(state_space(params, damper).A).real))


def lead_in_time(speed_kmh: float, params: BogieParameters | None = None,
                 damper: DamperState | None = None, track: TrackSettings | None = None) -> float:
    """Time [s] after which a record is free of the lead-in.

    The trailing wheelset must have passed the smoothing length ``L0`` and the
    slowest mode's transient must have decayed to ``TRANSIENT_DECAY``.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    params, damper : optional
        Model; the healthy Table 1 bogie by default.
    track : TrackSettings, optional
        Gives the smoothing length ``L0``.
    """
    p, d, t = params or BogieParameters(), damper or DamperState(), track or TrackSettings()
    _check_speed(speed_kmh)
    rate = _slowest_decay_rate(p, d)
    if rate <= 0:
        raise ParameterError("the model has an undamped mode, so its transient never decays")
    return (t.smoothing_length + 2 * p.a_b) / kmh_to_ms(speed_kmh) + math.log(
        1 / TRANSIENT_DECAY) / rate


def _metadata(speed_kmh, params, damper, profile: TrackProfile, fs) -> dict:
    return {
        "speed_kmh": float(speed_kmh),
        "fs": float(fs),
        "seed": profile.seed,
        "damping_fractions": damper.damping_dict(),
        "stiffness_fractions": damper.stiffness_dict(),
        "failed": damper.failed,
        "track": profile.settings.to_dict(),
        "parameters": params.to_dict(),
        "damperwatch_version": __version__,
    }


def simulate(
    speed_kmh: float = 140.0,
    damper: DamperState | None = None,
    params: BogieParameters | None = None,
    track: TrackSettings | TrackProfile | None = None,
    seed: int | None = 0,
    fs: float = DEFAULT_FS,
    method: str = "superposition",
) -> Record:
    """Simulate a run of the bogie over a synthesised track.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    damper : DamperState, optional
        Damping (and spring) fraction of each corner; healthy by default.
    params : BogieParameters, optional
        Physical parameters; Table 1 by default.
    track : TrackSettings or TrackProfile, optional
        Settings to synthesise from (with ``seed``) or a ready profile.
        Default: the paper's QN1 track, 2000 m.
    seed : int or None
        Seed of the track synthesis (ignored when ``track`` is a profile).
    fs : float
        Sampling rate of the record [Hz].  Internally the model may take
        several exact steps per sample to keep the input's cubic hold accurate.
    method : {"superposition", "recurrence"}
        ``"recurrence"`` runs the exact cubic-hold recurrence over the whole
        record.  ``"superposition"`` (default, about three times faster) runs it
        over the lead-in only; once both wheelsets are past the smoothing the
        input is a pure sum of sinusoids, and the response is the closed-form
        steady state plus the modal transient from the state reached.  Both are
        exact solutions of the model; they agree to the cubic hold's accuracy.

    Returns
    -------
    Record
        Accelerations at B, B11, B12, B21, B22 [m/s^2], shape (5, n), from the
        moment the leading wheelset enters the track until it reaches its end.

    Raises
    ------
    SamplingRateError
        If ``fs`` does not resolve the shortest track wavelength at this speed.
    ParameterError
        If the record is shorter than the lead-in, or a parameter is invalid.
    """
    if method not in ("superposition", "recurrence"):
        raise ParameterError(
            f"unknown simulation method {method!r}; choose 'superposition' or 'recurrence'"
        )
    damper, params, track = coerce_simulation_inputs(damper, params, track)
    p, d = params or BogieParameters(), damper or DamperState()
    profile = track if isinstance(track, TrackProfile) else synthesise(track, seed)
    settings = profile.settings
    _, f_max = excitation_band(speed_kmh, settings)
    fs_min = MIN_SAMPLES_PER_WAVE * f_max
    if not (isinstance(fs, (int, float)) and math.isfinite(fs)) or fs < fs_min:
        raise SamplingRateError(
            f"sampling rate {fs!r} Hz does not resolve the track excitation up to {f_max:.2f} Hz "
            f"(wavelength {settings.wavelength_min:g} m at {speed_kmh:g} km/h); use fs >= "
            f"{math.ceil(fs_min)} Hz"
        )
    v = kmh_to_ms(speed_kmh)
    n = check_record_size(settings.length, speed_kmh, fs)
    start = lead_in_time(speed_kmh, p, d, settings)
    if start >= (n - 1) / fs * 0.9:
        raise ParameterError(
            f"track length {settings.length:g} m is too short at {speed_kmh:g} km/h: the lead-in "
            f"alone takes {start * v:.0f} m; use a length of at least "
            f"{math.ceil(start * v * 1.2)} m"
        )
    substeps = max(1, math.ceil(2 * math.pi * f_max / (MAX_PHASE_STEP * fs)))
    rec = _recurrence(p, d, 1.0 / (fs * substeps))
    # Sample from which both wheelsets are past the smoothing: the input is then
    # exactly the sum of sinusoids and the closed form takes over.
    junction = math.ceil((settings.smoothing_length + 2 * p.a_b) / v * fs)
    if method == "recurrence" or junction >= n - 1:
        junction = n - 1
    # The products are thin (n x 16 by 16 x 22): BLAS threads only add overhead.
    with _blas_controller().limit(limits=1, user_api="blas"):
        time = np.arange(junction * substeps + 1) * rec.dt
        u, udot = profile.wheel_inputs(time, v, 2 * p.a_b)
        lead, z_junction = _run(rec, u, udot)
        acc = np.empty((len(POINTS), n))
        acc[:, :junction + 1] = lead[:, ::substeps]
        if junction < n - 1:
            _superpose(rec, profile, v, 2 * p.a_b, junction / fs, fs, z_junction,
                       acc[:, junction:])
    return Record(acc, float(fs), POINTS, float(speed_kmh), float(start),
                  _metadata(speed_kmh, p, d, profile, fs))


def _wheel_phasors(profile: TrackProfile, wheelbase: float) -> np.ndarray:
    """Complex amplitudes (P, 4) of the input under each wheel, trailing delay included.

    ``u_jk(t) = Re sum_p W[p, jk] exp(i omega_p t)`` once the smoothing is over.
    """
    rails = profile.rails.T  # (P, 2)
    delay = np.exp(-1j * profile.wavenumbers * wheelbase)[:, None]
    return np.hstack([rails, rails * delay])


def _superpose(rec: _ModalRecurrence, profile: TrackProfile, speed: float, wheelbase: float,
               t0: float, fs: float, z0: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Exact response from ``t0`` on, written into ``out`` (5, count): steady state
    plus the modal transient.

    For a sum of sinusoids the solution is ``x = x_ss + exp(A (t - t0)) (x(t0) - x_ss(t0))``.
    In modal coordinates, with ``u = Re sum_p W_p exp(i omega_p t)`` and a complex
    mode ``zdot = lambda z + b . u``, the steady state is
    ``z_ss = 1/2 sum_p [b.W_p e^{i omega t} / (i omega - lambda) + b.conj(W_p) e^{-i omega t}
    / (-i omega - lambda)]``.

    The reference points are on the rigid frame, so the sums are taken for the
    frame's bounce, pitch and roll accelerations (3 rows) and mapped onto the
    5 points with the kinematic vectors: 40 % fewer FFTs, the same numbers.
    """
    omega = speed * profile.wavenumbers  # the one spatial -> temporal step of the closed form
    W = _wheel_phasors(profile, wheelbase)
    lam, b, c = rec.lam, rec.modal_B, rec.frame_C
    bw, bw_conj = W @ b.T, W.conj() @ b.T  # (P, n_modes)
    iw = 1j * omega[:, None]
    phase = np.exp(1j * omega * t0)  # (P,)
    # The two mode responses per sinusoid: b.W_p / (i omega - lambda) and
    # b.conj(W_p) / (-i omega - lambda); the conjugate partner's response is the
    # conjugate of the second, since conj(-i omega - lambda) = i omega - conj(lambda).
    modal = bw / (iw - lam)
    mirror = bw_conj / (-iw - lam)
    z_ss = 0.5 * (phase @ modal + (1.0 / phase) @ mirror)
    # Output phasors: each kept mode plus its conjugate partner, plus the feedthrough.
    partner = np.where(rec.paired, 1.0, 0.0) * mirror.conj()
    Y = modal @ c.T + partner @ c.conj().T + W @ rec.frame_D.T  # (P, 3) frame accelerations
    count = out.shape[1]
    frame = cosine_sum(Y.T, omega, t0, 1.0 / fs, count)
    # The transient decays: evaluate each mode only until it is e^-40 of its start,
    # far below round-off.  The slow (suspension) modes need seconds, the stiff
    # ones a few hundred samples: two groups, each as long as its slowest mode.
    decay = -lam.real
    lengths = np.where(decay > 0, np.ceil(40.0 / np.where(decay > 0, decay, 1.0) * fs), count)
    lengths = np.minimum(lengths, count).astype(int)
    weight = np.where(rec.paired, 2.0, 1.0)
    amplitude = c * (weight * (z0 - z_ss))  # (3, n_modes)
    slow = lengths > lengths.max() // 4
    for group in (slow, ~slow):
        if group.any():
            m = int(lengths[group].max())
            frame[:, :m] += (amplitude[:, group] @ _modal_powers(lam[group] / fs, m)).real
    # Straight into the record (a row-strided block BLAS writes in place), no temporary.
    np.matmul(rec.kinematics, frame, out=out)
    return out


def _modal_powers(lam_dt: np.ndarray, m: int) -> np.ndarray:
    """``exp(lam_dt[k] j)`` for j < m, shape (n_modes, m), from two short tables.

    ``exp(l (a B + b)) = exp(l a B) exp(l b)``: ``2 sqrt(m)`` exponentials and
    one product per entry instead of an exponential per entry (relative error
    about 2 eps).
    """
    block = max(1, math.isqrt(max(m - 1, 0)) + 1)
    coarse = np.exp(np.outer(lam_dt, block * np.arange(-(-m // block))))  # (n_modes, A)
    fine = np.exp(np.outer(lam_dt, np.arange(block)))  # (n_modes, B)
    return (coarse[:, :, None] * fine[:, None, :]).reshape(lam_dt.size, -1)[:, :m]


def _run(rec: _ModalRecurrence, u: np.ndarray, udot: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray]:
    """Recurrence from rest for inputs u, udot of shape (4, n).

    Returns the outputs (5, n) and the complex modal state (n_modes,) at the last step.
    Each complex mode runs ``z[n+1] = mu z[n] + f[n]`` (:func:`_modal_scan`).
    """
    n = u.shape[1]
    hud = rec.dt * udot
    stacked = np.vstack([u[:, :-1], u[:, 1:], hud[:, :-1], hud[:, 1:]])  # (16, n-1)
    # The complex forcing goes straight into the scan's zero-padded blocks: one
    # product, no interleaved real intermediate, no padded copy.
    F = _scan_buffer(rec.mu.size, n - 1)
    np.matmul(rec.forcing_complex, stacked, out=F[:, :n - 1])
    local = _modal_scan_blocks(np.log(rec.mu), F)  # (n_modes, nb, block); z[1:] from rest
    z = local.reshape(rec.mu.size, -1)
    weighted = rec.output[0::2].T + 1j * -rec.output[1::2].T  # (5, n_modes): w C V
    out = rec.feedthrough @ u
    out[:, 1:] += (weighted @ z[:, :n - 1]).real  # z[0] = 0: the first sample is D u alone
    return out, z[:, n - 2].copy() if n > 1 else np.zeros(rec.mu.size, dtype=complex)


#: Samples per block of :func:`_modal_scan`.
SCAN_BLOCK = 8


def _modal_scan(lam_dt: np.ndarray, f: np.ndarray) -> np.ndarray:
    """``z[:, m+1] = exp(lam_dt) z[:, m] + f[:, m]`` from ``z[:, 0] = 0``, shape (K, N+1).

    Exact up to round-off, in blocks of ``SCAN_BLOCK`` samples: inside a block
    ``z = T f`` with the lower-triangular ``T[j, i] = mu^(j-i)`` (one batched
    matrix product for all blocks), and the states at the block starts obey the
    same recurrence with ``mu^SCAN_BLOCK`` over the block-end values, solved the
    same way.  Plain numpy (no per-sample Python loop, no scipy.signal).

    Parameters
    ----------
    lam_dt : ndarray, shape (K,), complex
        ``lambda dt`` of each mode (``mu = exp(lambda dt)``).
    f : ndarray, shape (K, N), complex
        Forcing of each step.
    """
    K, N = f.shape
    F = _scan_buffer(K, N)
    F[:, :N] = f
    local = _modal_scan_blocks(lam_dt, F)
    z = np.empty((K, N + 1), dtype=complex)
    z[:, 0] = 0.0
    z[:, 1:] = local.reshape(K, -1)[:, :N]
    return z


def _scan_buffer(K: int, N: int) -> np.ndarray:
    """Forcing buffer (K, whole blocks) for :func:`_modal_scan_blocks`: columns from N zeroed."""
    nb = -(-N // SCAN_BLOCK)
    F = np.empty((K, nb * SCAN_BLOCK), dtype=complex)
    F[:, N:] = 0.0
    return F


def _modal_scan_blocks(lam_dt: np.ndarray, F: np.ndarray) -> np.ndarray:
    """:func:`_modal_scan` on a zero-padded forcing ``F`` (K, nb SCAN_BLOCK).

    Returns ``z[:, 1:]`` as blocks, shape (K, nb, SCAN_BLOCK) (the padding's
    entries past the forcing are the free decay, not part of the answer).
    """
    K = F.shape[0]
    block = SCAN_BLOCK
    nb = F.shape[1] // block
    F = F.reshape(K, nb, block)
    Tt, carry = _scan_tables(np.ascontiguousarray(lam_dt, dtype=complex).tobytes())
    local = F @ Tt  # (K, nb, block): the block's own forcing, from a zero start
    if nb > 1:
        starts = _modal_scan(lam_dt * block, local[:, :-1, -1])  # (K, nb)
        local += carry[:, None, :] * starts[:, :, None]
    return local


@lru_cache(maxsize=1024)
def _scan_tables(lam_dt: bytes) -> tuple[np.ndarray, np.ndarray]:
    """The block matrices of :func:`_modal_scan_blocks` for ``lambda dt`` (its bytes).

    ``Tt[k, i, j] = mu_k^(j - i)`` (upper triangle) and ``carry[k, j] = mu_k^(j + 1)``:
    they depend on the model only, so a record reuses them (about 7000 complex
    exponentials a record otherwise).
    """
    lam = np.frombuffer(lam_dt, dtype=complex)
    j = np.arange(SCAN_BLOCK)
    lag = j[None, :] - j[:, None]  # [i, j] -> j - i
    Tt = np.where(lag >= 0, np.exp(lam[:, None, None] * np.maximum(lag, 0)), 0.0)
    carry = np.exp(lam[:, None] * (j + 1))
    for array in (Tt, carry):
        array.flags.writeable = False
    return Tt, carry


def _phasors(profile: TrackProfile, speed_kmh: float, params: BogieParameters,
             damper: DamperState) -> np.ndarray:
    vertical, cross = track_response(profile.wavenumbers, kmh_to_ms(speed_kmh), params, damper)
    return vertical * profile.vertical[:, None] + cross * profile.cross_level[:, None]


def steady_state(
    time: np.ndarray,
    profile: TrackProfile,
    speed_kmh: float,
    damper: DamperState | None = None,
    params: BogieParameters | None = None,
) -> np.ndarray:
    """Closed-form steady-state accelerations (no smoothing, no transient).

    Parameters
    ----------
    time : ndarray, shape (n,)
        Instants [s] (t = 0 when the leading wheelset is at x = 0).
    profile : TrackProfile
    speed_kmh : float
    damper, params : optional

    Returns
    -------
    ndarray, shape (5, n)
        ``Re sum_p Y_p exp(i V Omega_p t)`` at B, B11, B12, B21, B22 [m/s^2].
    """
    _check_speed(speed_kmh)
    p, d = params or BogieParameters(), damper or DamperState()
    Y = _phasors(profile, speed_kmh, p, d)
    omega = kmh_to_ms(speed_kmh) * profile.wavenumbers
    return (Y.T @ np.exp(1j * np.outer(omega, np.asarray(time, dtype=float)))).real


def steady_state_rms(
    profile: TrackProfile,
    speed_kmh: float,
    damper: DamperState | None = None,
    params: BogieParameters | None = None,
) -> dict[str, float]:
    """Steady-state RMS [m/s^2] per point of one track realisation, in closed form.

    The infinite-time mean square of a sum of sinusoids at distinct
    frequencies, ``sum_p |Y_p|^2 / 2``.

    Parameters
    ----------
    profile : TrackProfile
        The track realisation.
    speed_kmh : float
        Running speed [km/h].
    damper, params : optional
        Model; the healthy Table 1 bogie by default.
    """
    _check_speed(speed_kmh)
    Y = _phasors(profile, speed_kmh, params or BogieParameters(), damper or DamperState())
    return dict(zip(POINTS, np.sqrt(0.5 * np.sum(np.abs(Y) ** 2, axis=0)).tolist()))


def expected_rms(
    speed_kmh: float,
    damper: DamperState | None = None,
    params: BogieParameters | None = None,
    track: TrackSettings | None = None,
) -> dict[str, float]:
    """Ensemble RMS [m/s^2] per point over track realisations, in closed form.

    ``sqrt(sum_p (|H_v|^2 U_p^2 + |H_c|^2 U_cp^2) / 2)``.  For the paper's
    synthesis with both rails alike this equals :func:`steady_state_rms` for
    every seed; otherwise it is the mean square over seeds.  Proportional to
    the track's ``sigma`` when there is no cross-level.

    Parameters
    ----------
    speed_kmh : float
        Running speed [km/h].
    damper, params : optional
        Model; the healthy Table 1 bogie by default.
    track : TrackSettings, optional
        Spectrum and quality; the paper's QN1 track by default.
    """
    _check_speed(speed_kmh)
    t = track or TrackSettings()
    vertical, cross = track_response(t.wavenumbers, kmh_to_ms(speed_kmh),
                                     params or BogieParameters(), damper or DamperState())
    ms = 0.5 * (np.abs(vertical) ** 2 * (t.amplitudes**2)[:, None]
                + np.abs(cross) ** 2 * (t.cross_level_amplitudes**2)[:, None]).sum(axis=0)
    return dict(zip(POINTS, np.sqrt(ms).tolist()))
