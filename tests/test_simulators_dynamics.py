"""Dynamics of the model: modes, energy balance, outputs, the 16-state reduction.

References are hand formulas (frame on rigid wheelsets, springs in series),
the energy equation ``d(T + V)/dt = -2 R`` and a 16-state model built here from
the corrected paper equations (13)-(18).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from test_simulators_matrices import ASYMMETRIC, newton_matrices, paper_symmetric_matrices

from damperwatch.simulators import (
    DOFS,
    BogieParameters,
    DamperState,
    assemble,
    discretise,
    modes,
    state_space,
    track_response,
    wheel_response,
)
from damperwatch.simulators.dofs import CORNERS

TABLE1 = BogieParameters()
#: Contact and track 1000 times stiffer: the wheelsets are practically rigid supports.
RIGID = TABLE1.with_changes(k_H=TABLE1.k_H * 1e3, k_r=TABLE1.k_r * 1e3)


def hand_frame_frequencies(p: BogieParameters) -> dict[str, float]:
    """Frame on rigid wheelsets [rad/s] (MODEL-NOTES)."""
    return {
        "frame bounce": math.sqrt(4 * p.k_b / p.m_b),
        "frame pitch": math.sqrt(4 * p.a_b**2 * p.k_b / p.J_btheta),
        "frame roll": math.sqrt(4 * p.b**2 * p.k_b / p.J_bphi),
    }


def series_frame_frequencies(p: BogieParameters) -> dict[str, float]:
    """Frame on massless flexible wheelsets [rad/s]: suspension in series with the support.

    Each wheel rests on the contact ``k_H`` in series with the track
    ``track_factor k_r``; bounce and pitch see one such support under each corner,
    roll sees the wheelset's roll stiffness ``2 e^2 k_wheel`` in series with the
    suspension's ``2 b^2 k_b`` per wheelset.
    """
    k_wheel = 1.0 / (1.0 / p.k_H + 1.0 / (p.track_factor * p.k_r))
    k_corner = 1.0 / (1.0 / p.k_b + 1.0 / k_wheel)
    k_roll = 1.0 / (1.0 / (2 * p.b**2 * p.k_b) + 1.0 / (2 * p.e**2 * k_wheel))
    return {
        "frame bounce": math.sqrt(4 * k_corner / p.m_b),
        "frame pitch": math.sqrt(4 * p.a_b**2 * k_corner / p.J_btheta),
        "frame roll": math.sqrt(2 * k_roll / p.J_bphi),
    }


def _frame_modes(params, damper=None) -> dict:
    found = {m.label: m for m in modes(params, damper) if m.label.startswith("frame")}
    assert set(found) == {"frame bounce", "frame pitch", "frame roll"}
    return found


# --- 4. frame modes ---------------------------------------------------------------------------

def test_frame_modes_close_to_rigid_wheelset_formulas_and_below_them():
    hand = hand_frame_frequencies(TABLE1)
    found = _frame_modes(TABLE1)
    for label, omega in hand.items():
        ratio = found[label].natural_frequency * 2 * math.pi / omega
        # Series contact/track flexibility softens every frame mode: slightly lower.
        assert 0.99 < ratio < 1.0, (label, ratio)


def test_undamped_frame_modes_equal_series_spring_estimate():
    """The whole deviation from the hand formulas is the support flexibility in series."""
    m = assemble(TABLE1)
    omega = np.sqrt(scipy.linalg.eigh(m.K, m.M, eigvals_only=True)[:3])
    series = series_frame_frequencies(TABLE1)
    ref = sorted(series.values())  # bounce < roll < pitch for Table 1
    np.testing.assert_allclose(omega, ref, rtol=1e-4)
    hand = hand_frame_frequencies(TABLE1)
    for label in hand:
        assert series[label] < hand[label]


def test_frame_modes_converge_to_hand_formulas_on_rigid_supports():
    hand = hand_frame_frequencies(RIGID)
    found = _frame_modes(RIGID)
    for label, omega in hand.items():
        assert found[label].natural_frequency * 2 * math.pi == pytest.approx(omega, rel=2e-5)
        # and the default model's deviation is 100x larger than this one
        default = _frame_modes(TABLE1)[label].natural_frequency * 2 * math.pi
        assert abs(default / hand[label] - 1) > 100 * abs(
            found[label].natural_frequency * 2 * math.pi / omega - 1)


@pytest.mark.parametrize("fraction", [1.0, 0.75, 0.5])
def test_frame_bounce_damping_ratio_equals_eq45_on_rigid_supports(fraction):
    """Equal dampers at a fraction of c_b; eq. (45) zeta = sum c / (2 sqrt(4 k_b m_b))."""
    damper = DamperState({c: fraction for c in CORNERS})
    zeta_45 = 4 * fraction * RIGID.c_b / (2 * math.sqrt(4 * RIGID.k_b * RIGID.m_b))
    assert RIGID.damping_ratio(damper) == pytest.approx(zeta_45, rel=1e-12)
    bounce = _frame_modes(RIGID, damper)["frame bounce"]
    assert bounce.damping_ratio == pytest.approx(zeta_45, rel=1e-4)
    assert bounce.damped_frequency == pytest.approx(
        bounce.natural_frequency * math.sqrt(1 - zeta_45**2), rel=1e-4)
    # On the real track it is close (within 2 %) but not equal.
    assert _frame_modes(TABLE1, damper)["frame bounce"].damping_ratio == pytest.approx(
        zeta_45, rel=0.02)


def test_every_mode_labelled_and_damped():
    found = modes(TABLE1, ASYMMETRIC)
    assert len(found) == 11
    labels = [m.label for m in found]
    assert labels.count("wheelset bounce") == 2 and labels.count("wheelset roll") == 2
    assert labels.count("rail") == 4
    for m in found:
        assert m.damping_ratio > 0 and m.natural_frequency > 0
        assert sum(m.energy.values()) == pytest.approx(1.0)


# --- 6. energy ---------------------------------------------------------------------------------

@pytest.mark.parametrize("damper", [DamperState(), ASYMMETRIC, DamperState({"12": 0.0})],
                         ids=["healthy", "asymmetric", "failed12"])
def test_free_response_loses_exactly_the_rayleigh_dissipation(damper):
    """From a random state, T + V never grows and E(0) - E(t) = integral of 2 R."""
    model = state_space(TABLE1, damper)
    m = model.matrices
    rng = np.random.default_rng(11)
    x = np.concatenate([1e-3 * rng.standard_normal(11), 1e-2 * rng.standard_normal(11)])
    dt, n = 2e-5, 20_000  # 0.4 s; the 540 Hz rail modes get ~90 samples per period
    step = scipy.linalg.expm(model.A * dt)
    states = np.empty((n + 1, 22))
    states[0] = x
    for i in range(n):
        states[i + 1] = step @ states[i]
    q, v = states[:, :11], states[:, 11:]
    energy = 0.5 * (np.einsum("ni,ij,nj->n", v, m.M, v) + np.einsum("ni,ij,nj->n", q, m.K, q))
    rayleigh = 0.5 * np.einsum("ni,ij,nj->n", v, m.C, v)
    assert np.all(np.diff(energy) <= 1e-12 * energy[0])
    assert energy[-1] < 0.01 * energy[0]  # it does dissipate
    lost = energy[0] - energy
    dissipated = scipy.integrate.cumulative_trapezoid(2 * rayleigh, dx=dt, initial=0.0)
    # trapezoid error ~ (omega dt)^2 / 12 ~ 4e-4 of the fast modes' share (measured 6e-5)
    np.testing.assert_allclose(lost[1:], dissipated[1:], rtol=3e-4, atol=3e-4 * energy[0])


# --- 3. the 16-state symmetric model against the 22-state one ---------------------------------

def _first_order(M, C, K, B):
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    Bs = np.vstack([np.zeros(B.shape), Minv @ B])
    return A, Bs


def _acceleration_response(A, B, H_acc, omegas):
    """Acceleration outputs per input: H_acc picks qddot = (A x + B u)[n:] rows."""
    n = A.shape[0] // 2
    out = []
    for w in omegas:
        X = np.linalg.solve(1j * w * np.eye(2 * n) - A, B)
        out.append(H_acc @ (A[n:] @ X + B[n:]))
    return np.array(out)


def test_16_state_model_gives_the_22_state_frame_accelerations():
    p = TABLE1
    M, C, K, B = paper_symmetric_matrices(p)
    A16, B16 = _first_order(M, C, K, B)
    # Points B, B11 (= B12), B21 (= B22) in the 16-state coordinates
    H16 = np.zeros((3, 8))
    H16[:, 0] = 1.0
    H16[1, 1], H16[2, 1] = p.a_b, -p.a_b
    omegas = 2 * np.pi * np.geomspace(0.2, 120.0, 60)
    ref = _acceleration_response(A16, B16, H16, omegas)  # (f, 3 points, 2 wheelsets)
    ss = state_space(p, DamperState())
    got = []
    for w in omegas:
        X = np.linalg.solve(1j * w * np.eye(22) - ss.A, ss.B)
        got.append(ss.C @ X + ss.D)
    got = np.array(got)  # (f, 5 points, 4 wheels)
    per_wheelset = np.stack([got[..., 0] + got[..., 1], got[..., 2] + got[..., 3]], axis=-1)
    for col, point in ((0, 0), (1, 1), (1, 2), (2, 3), (2, 4)):
        np.testing.assert_allclose(per_wheelset[:, point], ref[:, col], rtol=1e-8,
                                   atol=1e-12 * np.abs(ref).max())


def test_22_state_outputs_equal_newton_second_order_response():
    """C, D of the state space and wheel_response against the force balance, asymmetric."""
    p, d = TABLE1, ASYMMETRIC
    M, C, K, B = newton_matrices(p, d)
    H = np.zeros((5, 11))
    H[:, DOFS.index("z_b")] = 1.0
    for row, corner in enumerate(CORNERS, start=1):
        H[row, DOFS.index("theta_b")] = p.a_b if corner[0] == "1" else -p.a_b
        H[row, DOFS.index("phi_b")] = -p.b if corner[1] == "1" else p.b
    omegas = 2 * np.pi * np.array([0.3, 1.0, 4.8, 7.0, 12.0, 40.0, 62.0, 200.0, 535.0])
    ref = np.array([-(w**2) * H @ np.linalg.solve(K + 1j * w * C - w**2 * M, B)
                    for w in omegas])
    np.testing.assert_allclose(wheel_response(omegas, p, d), ref, rtol=1e-9)
    ss = state_space(p, d)
    got = np.array([ss.C @ np.linalg.solve(1j * w * np.eye(22) - ss.A, ss.B) + ss.D
                    for w in omegas])
    np.testing.assert_allclose(got, ref, rtol=1e-8)


def test_track_response_includes_rear_delay_and_cross_level_split():
    p, d = TABLE1, DamperState({"21": 0.2})
    V = 140 / 3.6
    wavenumbers = np.array([0.06, 0.3, 1.0, 2.0])
    vertical, cross = track_response(wavenumbers, V, p, d)
    H = wheel_response(V * wavenumbers, p, d)
    # The trailing wheelset meets x - 2 a_b: phase lag Omega * 2 a_b.
    lag = np.exp(-1j * wavenumbers * 2 * p.a_b)[:, None]
    np.testing.assert_allclose(vertical, H[..., 0] + H[..., 1] + lag * (H[..., 2] + H[..., 3]),
                               rtol=1e-12)
    # Cross-level c: rail 2 up c/2, rail 1 down c/2.
    np.testing.assert_allclose(cross, 0.5 * (H[..., 1] - H[..., 0]
                                             + lag * (H[..., 3] - H[..., 2])), rtol=1e-12)


# --- the cubic-hold discretisation ---------------------------------------------------------------

@pytest.mark.parametrize("dt", [2e-3, 5e-4])
def test_discretise_is_exact_for_a_cubic_input(dt):
    """One step of the discrete model against a tight ODE solution for u(t) cubic in t."""
    model = state_space(TABLE1, ASYMMETRIC)
    disc = discretise(model, dt)
    rng = np.random.default_rng(3)
    x0 = np.concatenate([1e-3 * rng.standard_normal(11), 1e-2 * rng.standard_normal(11)])
    coeffs = 1e-3 * rng.standard_normal((4, 4)) / np.array([1.0, dt, dt**2, dt**3])[:, None]

    def u(t):
        return coeffs.T @ np.array([1.0, t, t**2, t**3])

    def udot(t):
        return coeffs.T @ np.array([0.0, 1.0, 2 * t, 3 * t**2])

    exact = scipy.integrate.solve_ivp(lambda t, x: model.A @ x + model.B @ u(t), (0.0, dt), x0,
                                      method="DOP853", rtol=1e-12, atol=1e-16).y[:, -1]
    step = (disc.Phi @ x0 + disc.G0 @ u(0.0) + disc.G1 @ u(dt)
            + disc.H0 @ (dt * udot(0.0)) + disc.H1 @ (dt * udot(dt)))
    np.testing.assert_allclose(step, exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    Phi = scipy.linalg.expm(model.A * dt)
    np.testing.assert_allclose(disc.Phi, Phi, rtol=0, atol=1e-12 * np.abs(Phi).max())
