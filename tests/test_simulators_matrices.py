"""M, C, K and the input matrix against an independent Newton derivation.

The reference matrices here are written from the physical description of the
model (MODEL-NOTES and the sign conventions of ``damperwatch.simulators.dofs``),
force by force, without using ``elements`` or ``assemble``:

* suspension jk acts between the frame point ``z_b + s_j a_b theta_b + y_k b phi_b``
  and the wheelset point ``z_wj + y_k b phi_wj`` (``s_1 = +1, s_2 = -1``,
  ``y_1 = -1, y_2 = +1``);
* contact jk is a spring ``k_H`` between the wheel point ``z_wj + y_k e phi_wj``
  and the rail top ``z_rjk + eta_jk``;
* the track under each wheel is a mass ``m_r`` on ``track_factor * k_r`` and
  ``track_factor * c_r``.

A vertical force F at lateral offset y and longitudinal offset x of a body
contributes ``F``, ``x F`` and ``y F`` to its bounce, pitch and roll equations.
"""

from __future__ import annotations

import numpy as np
import pytest

from damperwatch.simulators import DOFS, BogieParameters, DamperState, assemble
from damperwatch.simulators.dofs import CORNERS, SYMMETRIC_DOFS
from damperwatch.simulators.matrices import STANDARD_GRAVITY, symmetric_projection

# Four different dampers and four different springs: nothing cancels by accident.
ASYMMETRIC = DamperState(damping={"11": 0.4, "12": 0.8, "21": 1.0, "22": 0.6},
                         stiffness={"11": 0.9, "12": 1.05, "21": 1.1, "22": 0.95})
# Distinct geometry (a_b != b != e) so that a swapped lever arm shows up.
ODD_PARAMS = BogieParameters(a_b=1.3, b=0.97, e=0.76, J_w=640.0, track_factor=1.5,
                             J_btheta=1800.0, J_bphi=1250.0)
CASES = [
    (BogieParameters(), DamperState()),
    (BogieParameters(), ASYMMETRIC),
    (ODD_PARAMS, ASYMMETRIC),
    (BogieParameters(track_factor=1.0), DamperState({"21": 0.0})),
]
CASE_IDS = ["healthy", "asymmetric", "asymmetric-odd-geometry", "failed21-trackfactor1"]


def _signs(corner: str) -> tuple[int, int]:
    s = 1 if corner[0] == "1" else -1  # leading / trailing wheelset
    y = -1 if corner[1] == "1" else 1  # side 1 at -b / -e, side 2 at +b / +e
    return s, y


def newton_forces(p, c, k, q, v, eta):
    """Generalised forces ``M qddot = F(q, qdot, eta)`` by force balance.

    ``c``, ``k``: per-corner damping [N s/m] and spring [N/m]; ``q``, ``v``:
    dicts of displacement and velocity per DOF name; ``eta``: dict per wheel.
    """
    f = dict.fromkeys(DOFS, 0.0)
    k_t, c_t = p.track_factor * p.k_r, p.track_factor * p.c_r
    for corner in CORNERS:
        j = corner[0]
        s, y = _signs(corner)

        def frame(x, s=s, y=y):
            return x["z_b"] + s * p.a_b * x["theta_b"] + y * p.b * x["phi_b"]

        def wheelset_at_b(x, j=j, y=y):
            return x[f"z_w{j}"] + y * p.b * x[f"phi_w{j}"]

        # Suspension force on the frame (upwards); the wheelset gets the reaction.
        F_s = (-k[corner] * (frame(q) - wheelset_at_b(q))
               - c[corner] * (frame(v) - wheelset_at_b(v)))
        f["z_b"] += F_s
        f["theta_b"] += s * p.a_b * F_s
        f["phi_b"] += y * p.b * F_s
        f[f"z_w{j}"] -= F_s
        f[f"phi_w{j}"] -= y * p.b * F_s
        # Contact force on the wheel (upwards), at lateral y e; the rail gets -Q.
        Q = -p.k_H * (q[f"z_w{j}"] + y * p.e * q[f"phi_w{j}"] - q[f"z_r{corner}"] - eta[corner])
        f[f"z_w{j}"] += Q
        f[f"phi_w{j}"] += y * p.e * Q
        # Track foundation on the rail mass.
        F_r = -k_t * q[f"z_r{corner}"] - c_t * v[f"z_r{corner}"]
        f[f"z_r{corner}"] += F_r - Q
    return np.array([f[name] for name in DOFS])


def newton_matrices(p: BogieParameters, damper: DamperState):
    """M, C, K, B_u (11x11, 11x4) from :func:`newton_forces` by unit inputs."""
    c = {cr: p.c_b * frac for cr, frac in zip(CORNERS, damper.damping)}
    k = {cr: p.k_b * frac for cr, frac in zip(CORNERS, damper.stiffness)}
    zero = dict.fromkeys(DOFS, 0.0)
    no_eta = dict.fromkeys(CORNERS, 0.0)
    n = len(DOFS)
    K, C = np.zeros((n, n)), np.zeros((n, n))
    for i, name in enumerate(DOFS):
        unit = {**zero, name: 1.0}
        K[:, i] = -newton_forces(p, c, k, unit, zero, no_eta)
        C[:, i] = -newton_forces(p, c, k, zero, unit, no_eta)
    B = np.column_stack([newton_forces(p, c, k, zero, zero, {**no_eta, w: 1.0})
                         for w in CORNERS])
    inertia = {"z_b": p.m_b, "theta_b": p.J_btheta, "phi_b": p.J_bphi,
               "z_w1": p.m_w, "z_w2": p.m_w, "phi_w1": p.J_w, "phi_w2": p.J_w}
    M = np.diag([inertia.get(name, p.m_r) for name in DOFS])
    return M, C, K, B


def paper_symmetric_matrices(p: BogieParameters):
    """The 16-state model, eq. (13)-(18) with the known typos corrected.

    Coordinates ``SYMMETRIC_DOFS`` (z_b, theta_b, z_w1, z_w2, z_r11, z_r12,
    z_r21, z_r22); inputs eta_1, eta_2 (one per wheelset).  Corrections: eq. (15)
    ``2 a_b (c_11 + c_12)`` -> ``2 a_b c_b``; the track under each wheel has
    ``track_factor k_r`` and ``track_factor c_r`` (eq. 17-18 mix 2 c_r with k_r);
    eq. (15)-(16) ``2 k_H z_rj`` becomes ``k_H (z_rj1 + z_rj2)`` with one rail DOF per wheel.
    """
    a, kb, cb, kH = p.a_b, p.k_b, p.c_b, p.k_H
    kt, ct = p.track_factor * p.k_r, p.track_factor * p.c_r
    ix = {n: i for i, n in enumerate(SYMMETRIC_DOFS)}
    M = np.diag([p.m_b, p.J_btheta, p.m_w, p.m_w, p.m_r, p.m_r, p.m_r, p.m_r])
    C = np.zeros((8, 8))
    K = np.zeros((8, 8))
    B = np.zeros((8, 2))

    def put(mat, row, col, value):
        mat[ix[row], ix[col]] += value

    # (13) frame bounce
    put(C, "z_b", "z_b", 4 * cb)
    put(K, "z_b", "z_b", 4 * kb)
    for w in ("z_w1", "z_w2"):
        put(C, "z_b", w, -2 * cb)
        put(K, "z_b", w, -2 * kb)
    # (14) frame pitch
    put(C, "theta_b", "theta_b", 4 * cb * a**2)
    put(K, "theta_b", "theta_b", 4 * a**2 * kb)
    put(C, "theta_b", "z_w1", -2 * a * cb)
    put(C, "theta_b", "z_w2", 2 * a * cb)
    put(K, "theta_b", "z_w1", -2 * a * kb)
    put(K, "theta_b", "z_w2", 2 * a * kb)
    # (15)-(16) wheelset bounce; s = +1 leading, -1 trailing
    for j, s in (("1", 1), ("2", -1)):
        w = f"z_w{j}"
        put(C, w, w, 2 * cb)
        put(K, w, w, 2 * (kb + kH))
        put(C, w, "z_b", -2 * cb)
        put(K, w, "z_b", -2 * kb)
        put(C, w, "theta_b", -2 * s * a * cb)
        put(K, w, "theta_b", -2 * s * a * kb)
        for side in "12":
            put(K, w, f"z_r{j}{side}", -kH)
        B[ix[w], int(j) - 1] = 2 * kH
    # (17)-(18) rail under each wheel
    for corner in CORNERS:
        r = f"z_r{corner}"
        put(C, r, r, ct)
        put(K, r, r, kt + kH)
        put(K, r, f"z_w{corner[0]}", -kH)
        B[ix[r], int(corner[0]) - 1] = -kH
    return M, C, K, B


# --- 1. symmetry and definiteness --------------------------------------------------------

@pytest.mark.parametrize(("params", "damper"), CASES, ids=CASE_IDS)
def test_matrices_symmetric_and_definite(params, damper):
    m = assemble(params, damper)
    for name, mat in (("M", m.M), ("C", m.C), ("K", m.K)):
        np.testing.assert_array_equal(mat, mat.T, err_msg=f"{name} not symmetric")
    assert np.linalg.eigvalsh(m.M).min() > 0
    eig_k = np.linalg.eigvalsh(m.K)
    # The softest direction is a frame mode (~k_b), far above round-off of ~k_H * 1e-15.
    assert eig_k.min() > 1e-3 * params.k_b
    eig_c = np.linalg.eigvalsh(m.C)
    assert eig_c.min() > -1e-12 * eig_c.max()
    # The contacts have no damping, so C is singular: 4 contact elongations are free.
    assert np.sum(eig_c < 1e-9 * eig_c.max()) >= 1


def test_track_foundation_is_what_makes_k_definite():
    """Without the foundation the whole bogie + rails is free: rigid bounce, pitch, roll."""
    p = BogieParameters()
    m = assemble(p, ASYMMETRIC)
    K_free = m.K.copy()
    for corner in CORNERS:
        i = DOFS.index(f"z_r{corner}")
        K_free[i, i] -= p.track_factor * p.k_r
    eig = np.linalg.eigvalsh(K_free)
    assert np.sum(np.abs(eig) < 1e-9 * eig.max()) == 3
    # The rigid-body motion z = 1 mm, theta = 1 mrad, phi = 2 mrad stretches nothing.
    z, th, ph = 1e-3, 1e-3, 2e-3
    rigid = dict.fromkeys(DOFS, 0.0)
    rigid.update(z_b=z, theta_b=th, phi_b=ph, z_w1=z + p.a_b * th, z_w2=z - p.a_b * th,
                 phi_w1=ph, phi_w2=ph)
    for corner in CORNERS:
        s, y = _signs(corner)
        rigid[f"z_r{corner}"] = z + s * p.a_b * th + y * p.e * ph
    q = np.array([rigid[n] for n in DOFS])
    assert np.abs(K_free @ q).max() < 1e-9 * np.abs(m.K).max() * np.abs(q).max()


# --- 2. entry-by-entry against Newton and against the corrected paper equations ----------

@pytest.mark.parametrize(("params", "damper"), CASES, ids=CASE_IDS)
def test_assemble_equals_newton_derivation(params, damper):
    M, C, K, B = newton_matrices(params, damper)
    m = assemble(params, damper)
    for name, ref, got in (("M", M, m.M), ("C", C, m.C), ("K", K, m.K), ("B_u", B, m.B_u)):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max(),
                                   err_msg=f"{name} differs from the force balance")


def test_hand_expanded_entries():
    """A few entries written out by hand (cf. eq. 26-34 with e -> b where the suspension acts)."""
    p = BogieParameters()
    d = ASYMMETRIC
    c = dict(zip(CORNERS, (p.c_b * f for f in d.damping)))
    k = dict(zip(CORNERS, (p.k_b * f for f in d.stiffness)))
    m = assemble(p, d)
    i = DOFS.index
    c1m, c2m = c["11"] - c["12"], c["21"] - c["22"]
    c1p = c["11"] + c["12"]
    # eq. (26): -b (c1- + c2-) phi_b' in the bounce equation
    assert m.C[i("z_b"), i("phi_b")] == pytest.approx(-p.b * (c1m + c2m), rel=1e-12)
    # eq. (26) prints e c1- phi_w1'; the suspension acts at b, so b c1-
    assert m.C[i("z_b"), i("phi_w1")] == pytest.approx(p.b * c1m, rel=1e-12)
    # eq. (27): -a_b b (c1- - c2-) in the pitch equation
    assert m.C[i("theta_b"), i("phi_b")] == pytest.approx(-p.a_b * p.b * (c1m - c2m), rel=1e-12)
    # roll of the frame against roll of the leading wheelset: -b^2 c1+
    assert m.C[i("phi_b"), i("phi_w1")] == pytest.approx(-p.b**2 * c1p, rel=1e-12)
    # wheelset roll stiffness: suspension at b plus contact at e
    assert m.K[i("phi_w1"), i("phi_w1")] == pytest.approx(
        p.b**2 * (k["11"] + k["12"]) + 2 * p.e**2 * p.k_H, rel=1e-12)
    # frame roll stiffness b^2 sum k_jk (4 b^2 k_b when equal)
    assert m.K[i("phi_b"), i("phi_b")] == pytest.approx(p.b**2 * sum(k.values()), rel=1e-12)
    # eq. (33): the rail under wheel 11 (side 1, lateral -e) sees +e k_H phi_w1
    assert m.K[i("z_r11"), i("phi_w1")] == pytest.approx(p.e * p.k_H, rel=1e-12)
    assert m.K[i("z_r12"), i("phi_w1")] == pytest.approx(-p.e * p.k_H, rel=1e-12)
    # eq. (31): ek_H (z_r11 - z_r12) in the wheelset roll equation
    assert m.K[i("phi_w1"), i("z_r11")] == pytest.approx(p.e * p.k_H, rel=1e-12)
    # the wheelset's roll input from its two rails: -e k_H eta_11 + e k_H eta_12
    assert m.B_u[i("phi_w1"), 0] == pytest.approx(-p.e * p.k_H, rel=1e-12)
    assert m.B_u[i("phi_w1"), 1] == pytest.approx(p.e * p.k_H, rel=1e-12)


@pytest.mark.parametrize("params", [BogieParameters(), ODD_PARAMS], ids=["table1", "odd"])
def test_symmetric_projection_equals_corrected_paper_16_dof(params):
    M, C, K, B = paper_symmetric_matrices(params)
    m = assemble(params, DamperState())
    T = symmetric_projection()
    assert T.shape == (11, 8)
    for name, ref, got in (("M", M, T.T @ m.M @ T), ("C", C, T.T @ m.C @ T),
                           ("K", K, T.T @ m.K @ T), ("B", B, T.T @ m.B_wheelset)):
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max(),
                                   err_msg=f"T' {name} T differs from eq. (13)-(18)")


# --- 3. per-wheel input and roll decoupling -------------------------------------------------

def test_equal_wheel_inputs_reproduce_per_wheelset_model():
    p = BogieParameters()
    for damper in (DamperState(), ASYMMETRIC):
        m = assemble(p, damper)
        same_rails = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
        np.testing.assert_allclose(m.B_u @ same_rails, m.B_wheelset, rtol=0, atol=0)
        # Independently: per-wheelset forcing from the force balance with eta_j1 = eta_j2.
        c = {cr: p.c_b * f for cr, f in zip(CORNERS, damper.damping)}
        k = {cr: p.k_b * f for cr, f in zip(CORNERS, damper.stiffness)}
        zero = dict.fromkeys(DOFS, 0.0)
        for col, j in enumerate("12"):
            eta = {cr: float(cr[0] == j) for cr in CORNERS}
            ref = newton_forces(p, c, k, zero, zero, eta)
            np.testing.assert_allclose(m.B_wheelset[:, col], ref, rtol=1e-14)
            # Both rails alike push the wheelset up 2 k_H and never roll it.
            assert m.B_wheelset[DOFS.index(f"z_w{j}"), col] == pytest.approx(2 * p.k_H)
            assert m.B_wheelset[DOFS.index(f"phi_w{j}"), col] == 0.0


def _sym_antisym_bases():
    """Orthonormal bases of the bounce/pitch and of the roll subspaces (11-vectors)."""
    def vec(**w):
        v = np.zeros(len(DOFS))
        for name, val in w.items():
            v[DOFS.index(name)] = val
        return v / np.linalg.norm(v)

    sym = [vec(z_b=1), vec(theta_b=1), vec(z_w1=1), vec(z_w2=1),
           vec(z_r11=1, z_r12=1), vec(z_r21=1, z_r22=1)]
    anti = [vec(phi_b=1), vec(phi_w1=1), vec(phi_w2=1),
            vec(z_r11=-1, z_r12=1), vec(z_r21=-1, z_r22=1)]
    S, A = np.column_stack(sym), np.column_stack(anti)
    np.testing.assert_allclose(np.hstack([S, A]).T @ np.hstack([S, A]), np.eye(11), atol=1e-15)
    return S, A


def test_roll_decouples_exactly_for_equal_dampers():
    S, A = _sym_antisym_bases()
    roll = [DOFS.index(n) for n in ("phi_b", "phi_w1", "phi_w2")]
    vertical = [DOFS.index(n) for n in ("z_b", "theta_b", "z_w1", "z_w2")]
    for damper in (DamperState(), DamperState(damping={n: 0.6 for n in CORNERS})):
        m = assemble(BogieParameters(), damper)
        for name, mat in (("M", m.M), ("C", m.C), ("K", m.K)):
            # zero to round-off: the four corners' contributions cancel
            assert np.abs(mat[np.ix_(roll, vertical)]).max() <= 1e-15 * np.abs(mat).max(), name
            assert np.abs(S.T @ mat @ A).max() <= 1e-15 * np.abs(mat).max(), name
        assert np.abs(A.T @ m.B_wheelset).max() <= 1e-15 * np.abs(m.B_wheelset).max()


@pytest.mark.parametrize(("damper", "coupled"), [
    (DamperState({"11": 0.4}), ("C",)),
    (DamperState({"22": 0.0}), ("C",)),
    (DamperState(stiffness={"12": 0.9}), ("K",)),
])
def test_one_different_corner_couples_roll(damper, coupled):
    S, A = _sym_antisym_bases()
    p = BogieParameters()
    m = assemble(p, damper)
    for name, mat in (("C", m.C), ("K", m.K)):
        block = np.abs(S.T @ mat @ A).max()
        if name in coupled:
            # the coupling is of the size of the missing corner's element, not round-off
            scale = p.c_b if name == "C" else p.k_b
            assert block > 0.01 * scale, name
        else:
            assert block <= 1e-15 * np.abs(mat).max(), name
    assert np.abs(S.T @ m.M @ A).max() <= 1e-15 * np.abs(m.M).max()
    # The input still only drives bounce/pitch: coupling is inside the bogie, not the track.
    assert np.abs(A.T @ m.B_wheelset).max() <= 1e-15 * np.abs(m.B_wheelset).max()


# --- 5. statics ------------------------------------------------------------------------------

@pytest.mark.parametrize("params", [BogieParameters(), ODD_PARAMS], ids=["table1", "odd"])
def test_static_deflections_match_hand_formulas(params):
    p, g = params, STANDARD_GRAVITY
    m = assemble(p, DamperState({"11": 0.3, "22": 0.7}))  # damping plays no part in statics
    weight = -g * np.array([{"z_b": p.m_b, "z_w1": p.m_w, "z_w2": p.m_w}.get(n, 0.0)
                            if not n.startswith("z_r") else p.m_r for n in DOFS])
    np.testing.assert_allclose(m.gravity, weight, rtol=1e-15)
    q = dict(zip(DOFS, np.linalg.solve(m.K, m.gravity)))
    for corner in CORNERS:
        j = corner[0]
        s, y = _signs(corner)
        frame = q["z_b"] + s * p.a_b * q["theta_b"] + y * p.b * q["phi_b"]
        susp = frame - (q[f"z_w{j}"] + y * p.b * q[f"phi_w{j}"])
        contact = q[f"z_w{j}"] + y * p.e * q[f"phi_w{j}"] - q[f"z_r{corner}"]
        track = q[f"z_r{corner}"]
        assert susp == pytest.approx(-p.m_b * g / 4 / p.k_b, rel=1e-9)
        assert contact == pytest.approx(-(p.m_b / 4 + p.m_w / 2) * g / p.k_H, rel=1e-9)
        assert track == pytest.approx(-(p.m_b / 4 + p.m_w / 2 + p.m_r) * g
                                      / (p.track_factor * p.k_r), rel=1e-9)
    # A level bogie: no pitch or roll of any body.
    for name in ("theta_b", "phi_b", "phi_w1", "phi_w2"):
        assert abs(q[name]) < 1e-12


def test_static_contact_forces_carry_the_weight_with_unequal_springs():
    """With four different springs the split is indeterminate, the total is not."""
    p, g = BogieParameters(), STANDARD_GRAVITY
    m = assemble(p, ASYMMETRIC)
    q = dict(zip(DOFS, np.linalg.solve(m.K, m.gravity)))
    contact_total = sum(
        -p.k_H * (q[f"z_w{c[0]}"] + _signs(c)[1] * p.e * q[f"phi_w{c[0]}"] - q[f"z_r{c}"])
        for c in CORNERS)
    assert contact_total == pytest.approx((p.m_b + 2 * p.m_w) * g, rel=1e-9)
    track_total = sum(-p.track_factor * p.k_r * q[f"z_r{c}"] for c in CORNERS)
    assert track_total == pytest.approx((p.m_b + 2 * p.m_w + 4 * p.m_r) * g, rel=1e-9)
