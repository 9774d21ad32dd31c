"""The thesis's printed closed-form entries against the library's numeric M, C, g, Φ_s, λ.

Transcribed from the thesis text (seed/000_75fe5c84e1292e73.txt) and its
appendix Matlab (Ms, Cs, Gs, PhiT, hpt, Ms2, Gs2, PhiT2, hpt2):

  3RUS model 1: M (2.30), C (2.32), π (2.33), g (2.34), Φ_sᵀ (2.36), the
                equations of motion (2.39); Matlab Ms, Cs, Gs, PhiT, hpt.
  3RUS model 2: T (2.53), π (2.54), the equations (2.56) and their matrix
                form; Matlab Ms2, Gs2, PhiT2, hpt2.
  3PUS model 1: M (2.74), C (2.75), π (2.76), g (2.77), Φ_sᵀ (2.78), (2.81).
  3PUS model 2: T (2.83), f (2.84), π (2.85), (2.86) and its matrix form.

Every entry is transcribed as printed; where the print is a typo the
corrected form is used and a test shows that the *literal* print disagrees
(a typo claim that is not a typo would make that test fail).  The list of
confirmed typos is in docs/readme/printed-entries.md.

Symbols: K = m2 L1 L2, m2 = the whole rod (both bars; main1's m2 = 2·0.20),
I_y1 = the arm's inertia about its centre (main1's Iy = m1 L1²/12), I2x,
I2y, I2z the rod's principal inertia in the rod frame (x along the rod),
m3 = mp; for model 2 m_b = m2/2 and I_1y the arm about its pivot A
(main2's IAY = m1 a²/3).
"""
from __future__ import annotations

import math
from math import cos, sin

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import energies, get_model, inverse_dynamics, matrices, projection
from delta_core.kinematics import inverse_kinematics


def _par(d):
    I2 = np.array(d.I2)
    assert np.allclose(I2, np.diag(np.diag(I2))), "the printed entries assume principal rod axes"
    return dict(L1=d.L1, L2=d.L2, m1=d.m1, m2=d.m2, m3=d.mp, g=d.g, R=d.R, r=d.r, al=d.alpha,
                Iy1=d.I1[1][1], I2x=I2[0, 0], I2y=I2[1, 1], I2z=I2[2, 2])


# Robots: the presets plus variants whose rod inertia has three different principal values,
# so that every I2x / I2y / I2z term of the prints is exercised (the built robots have I2x = 0).
def _robots(family):
    if family == "rus":
        base = [load_robot("3rus"), load_robot("3rus-li-xu"), load_robot("3rus-staicu")]
        d = load_robot("3rus")
        base.append(d.with_(name="3rus-spin", I2=(0.004, 0.021, 0.027), I1=(0.001, 0.004, 0.005)))
    else:
        d = load_robot("3pus")
        base = [d, d.with_(name="3pus-spin", I2=(0.0005, 0.0016, 0.0021))]
    return base


def _states(d, n=6, seed=0, T=1.0):
    """Consistent (s, ṡ, s̈) of model 1 from the IK of a fast circle around home, plus random rates."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, T, n, endpoint=False) + rng.uniform(0, T / n)
    w = 2 * math.pi / T
    rad = 0.1 * (d.L1 + d.L2) if d.family == "rus" else 0.15 * d.L2
    home = np.array(d.home)
    P = home + np.stack((rad * np.cos(w * t), rad * np.sin(w * t), 0.3 * rad * np.sin(2 * w * t)), 1)
    dP = np.stack((-rad * w * np.sin(w * t), rad * w * np.cos(w * t), 0.6 * rad * w * np.cos(2 * w * t)), 1)
    ddP = np.stack((-rad * w * w * np.cos(w * t), -rad * w * w * np.sin(w * t),
                    -1.2 * rad * w * w * np.sin(2 * w * t)), 1)
    return inverse_kinematics(d, P, dP, ddP)


def _random_s(d, model, n=5, seed=1):
    """Arbitrary coordinates near valid poses (M, g, Φ are functions on the whole space)."""
    rng = np.random.default_rng(seed)
    ik = _states(d, n, seed)
    s = get_model(model).coordinates(d, ik)[0]
    return s + rng.normal(0, 0.05, s.shape), rng.normal(0, 2.0, s.shape)


def _kronecker_C(M_of_s, s, ds, h=1e-5):
    """The thesis's C of (2.5)/(2.31): C = Ṁ − ½ Aᵀ, A_ij = Σ_k ∂M_ik/∂s_j ṡ_k (∂M by differences)."""
    n = s.size
    dM = np.zeros((n, n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = h
        dM[:, :, k] = (M_of_s(s + e) - M_of_s(s - e)) / (2 * h)
    Mdot = np.einsum("ijk,k->ij", dM, ds)
    A = np.einsum("ikj,k->ij", dM, ds)
    return Mdot - 0.5 * A.T, Mdot


def _lib_M(d, model):
    return lambda s: matrices(d, model, s, np.zeros_like(s)).M[0]


# ============================================================================ 3RUS model 1

def matlab_Ms(p, q):
    """Appendix ``Ms(q)``, literally (1-based q(k) -> q[k-1])."""
    L1, L2, m1, m2, m3, Iy, I2x, I2y, I2z = (p[k] for k in ("L1", "L2", "m1", "m2", "m3", "Iy1", "I2x", "I2y", "I2z"))
    F = np.zeros((12, 12))
    for i in range(3):
        th, ps, ga = q[i], q[3 + i], q[6 + i]
        F[i, i] = 0.25 * m1 * L1 ** 2 + m2 * L1 ** 2 + Iy
        F[i, 3 + i] = F[3 + i, i] = 0.5 * m2 * L1 * L2 * cos(ga) * cos(th - ps)
        F[i, 6 + i] = F[6 + i, i] = 0.5 * m2 * L1 * L2 * sin(ga) * sin(th - ps)
        F[3 + i, 3 + i] = (0.25 * m2 * L2 ** 2 + I2y - I2x) * cos(ga) ** 2 + I2x
        F[6 + i, 6 + i] = 0.25 * m2 * L2 ** 2 + I2z
    F[9, 9] = F[10, 10] = F[11, 11] = m3
    return F


def printed_M_2_30(p, s):
    """(2.30) entry by entry (m_21 of m_{4,4} read as m2)."""
    L1, L2, m1, m2, m3 = p["L1"], p["L2"], p["m1"], p["m2"], p["m3"]
    M = np.zeros((12, 12))
    for i in range(3):
        th, ps, ga = s[i], s[3 + i], s[6 + i]
        M[i, i] = (0.25 * m1 + m2) * L1 ** 2 + p["Iy1"]                      # m_{1,1}
        M[i, 3 + i] = 0.5 * m2 * L1 * L2 * cos(ga) * cos(th - ps)            # m_{1,4}
        M[i, 6 + i] = 0.5 * m2 * L1 * L2 * sin(ga) * sin(th - ps)            # m_{1,7}
        M[3 + i, i] = 0.5 * m2 * L1 * L2 * cos(ga) * cos(th - ps)            # m_{4,1}
        M[3 + i, 3 + i] = (0.25 * m2 * L2 ** 2 - p["I2x"] + p["I2y"]) * cos(ga) ** 2 + p["I2x"]  # m_{4,4}
        M[6 + i, i] = 0.5 * m2 * L1 * L2 * sin(ga) * sin(th - ps)            # m_{7,1}
        M[6 + i, 6 + i] = 0.25 * m2 * L2 ** 2 + p["I2z"]                     # m_{7,7}
    M[9, 9] = M[10, 10] = M[11, 11] = m3
    return M


def matlab_Cs(p, q, dq):
    """Appendix ``Cs(q, dq)``, literally."""
    L1, L2, m2, I2x, I2y = p["L1"], p["L2"], p["m2"], p["I2x"], p["I2y"]
    F = np.zeros((12, 12))
    K = 0.25 * m2 * L1 * L2
    for i in range(3):
        a, b, c = i, 3 + i, 6 + i  # θ, ψ, γ
        th, ps, ga, dth, dps, dga = q[a], q[b], q[c], dq[a], dq[b], dq[c]
        F[a, a] = -K * (sin(ga) * cos(th - ps) * dga + cos(ga) * sin(ps - th) * dps)
        F[a, b] = -K * (2 * sin(ga) * cos(th - ps) * dga + 2 * cos(ga) * sin(ps - th) * dps
                        - cos(ga) * sin(ps - th) * dth)
        F[a, c] = -K * (2 * sin(ga) * cos(th - ps) * dps - sin(ga) * cos(th - ps) * dth
                        + 2 * cos(ga) * sin(ps - th) * dga)
        F[b, a] = -K * (sin(ga) * cos(th - ps) * dga + cos(ga) * sin(ps - th) * dps
                        - 2 * cos(ga) * sin(ps - th) * dth)
        F[b, b] = -0.25 * cos(ga) * (2 * sin(ga) * dga * m2 * L2 * L2 - m2 * L1 * L2 * sin(ps - th) * dth
                                     - 8 * sin(ga) * dga * I2x + 8 * sin(ga) * dga * I2y)
        F[b, c] = 0.25 * m2 * L1 * L2 * sin(ga) * cos(th - ps) * dth
        F[c, a] = -K * (sin(ga) * cos(th - ps) * dps - 2 * sin(ga) * cos(th - ps) * dth
                        + cos(ga) * sin(ps - th) * dga)
        F[c, b] = 0.25 * sin(ga) * (m2 * L1 * L2 * cos(th - ps) * dth + cos(ga) * dps * m2 * L2 ** 2
                                    - 4 * cos(ga) * dps * I2x + 4 * cos(ga) * dps * I2y)
        F[c, c] = 0.25 * m2 * L1 * L2 * cos(ga) * sin(ps - th) * dth
    return F


def printed_C_2_32(p, s, ds, literal=False):
    """(2.32) with the leg-1 entries as the pattern of every leg.

    Corrected: c_{1,4} "L1 L1" -> L1 L2; c_{4,1} "2γ̇1" -> γ̇1; c_{4,4} "m_21 L_b" -> m2 L2
    (and c_{6,6} m_23, c_{9,3} L_3, c_{9,6} m_23 L_b, which are printed for legs 2/3 only).
    ``literal=True`` evaluates c_{1,4} ("L1 L1") and c_{4,1}, c_{5,2}, c_{6,3} ("2γ̇_i") as printed.
    """
    L1, L2, m2, Ix, Iy = p["L1"], p["L2"], p["m2"], p["I2x"], p["I2y"]
    C = np.zeros((12, 12))
    for i in range(3):
        a, b, c = i, 3 + i, 6 + i
        th, ps, ga, dth, dps, dga = s[a], s[b], s[c], ds[a], ds[b], ds[c]
        S, Co = sin(th - ps), cos(th - ps)
        K = 0.25 * m2 * L1 * L2
        K14 = 0.25 * m2 * L1 * (L1 if literal and i == 0 else L2)   # "L1 L1" is printed in c_{1,4} only
        C[a, a] = K * (dps * cos(ga) * S - dga * sin(ga) * Co)
        C[a, b] = K14 * ((2 * dps - dth) * cos(ga) * S - 2 * dga * sin(ga) * Co)
        C[a, c] = K * (2 * dga * cos(ga) * S - (2 * dps - dth) * sin(ga) * Co)
        C[b, a] = K * ((dps - 2 * dth) * cos(ga) * S - (2 if literal else 1) * dga * sin(ga) * Co)
        C[b, b] = 0.25 * cos(ga) * (dga * sin(ga) * (8 * Ix - 8 * Iy - 2 * m2 * L2 ** 2) - m2 * L1 * L2 * dth * S)
        C[b, c] = K * dth * sin(ga) * Co
        C[c, a] = K * (dga * cos(ga) * S + (2 * dth - dps) * sin(ga) * Co)
        C[c, b] = 0.25 * sin(ga) * (dps * cos(ga) * (m2 * L2 ** 2 - 4 * Ix + 4 * Iy) + m2 * L1 * L2 * dth * Co)
        C[c, c] = -K * dth * cos(ga) * S
    return C


def matlab_Gs(p, q):
    L1, L2, g, m1, m2, m3 = p["L1"], p["L2"], p["g"], p["m1"], p["m2"], p["m3"]
    return np.array([-0.5 * cos(q[i]) * L1 * g * m1 - cos(q[i]) * L1 * g * m2 for i in range(3)]
                    + [-0.5 * cos(q[3 + i]) * cos(q[6 + i]) * L2 * g * m2 for i in range(3)]
                    + [0.5 * sin(q[3 + i]) * sin(q[6 + i]) * L2 * g * m2 for i in range(3)]
                    + [0.0, 0.0, m3 * g])


def printed_g_2_34(p, s):
    L1, L2, g, m1, m2, m3 = p["L1"], p["L2"], p["g"], p["m1"], p["m2"], p["m3"]
    th, ps, ga = s[0:3], s[3:6], s[6:9]
    return np.concatenate((-(0.5 * m1 + m2) * g * L1 * np.cos(th), -0.5 * m2 * g * L2 * np.cos(ga) * np.cos(ps),
                           0.5 * m2 * g * L2 * np.sin(ga) * np.sin(ps), [0.0, 0.0, m3 * g]))


def printed_pi_2_33(p, s):
    """(2.33) with its "½ m_i g L_i" read as ½ m1 g L1."""
    L1, L2, g, m1, m2, m3 = p["L1"], p["L2"], p["g"], p["m1"], p["m2"], p["m3"]
    th, ps, ga = s[0:3], s[3:6], s[6:9]
    return float(np.sum(-0.5 * m1 * g * L1 * np.sin(th) - m2 * g * (L1 * np.sin(th) + 0.5 * L2 * np.cos(ga) * np.sin(ps)))
                 + m3 * g * s[11])


def matlab_PhiT(p, q):
    L1, L2, al = p["L1"], p["L2"], p["al"]
    F = np.zeros((12, 9))
    for i in range(3):
        a, th, ps, ga = al[i], q[i], q[3 + i], q[6 + i]
        F[i, 3 * i:3 * i + 3] = [L1 * sin(th) * cos(a), L1 * sin(th) * sin(a), L1 * cos(th)]
        F[3 + i, 3 * i:3 * i + 3] = [L2 * cos(ga) * sin(ps) * cos(a), L2 * cos(ga) * sin(ps) * sin(a),
                                     L2 * cos(ga) * cos(ps)]
        F[6 + i, 3 * i:3 * i + 3] = [L2 * sin(ga) * cos(ps) * cos(a) + L2 * cos(ga) * sin(a),
                                     L2 * sin(ga) * cos(ps) * sin(a) - L2 * cos(ga) * cos(a), -L2 * sin(ga) * sin(ps)]
        F[9:12, 3 * i:3 * i + 3] = np.eye(3)
    return F


def printed_PhiT_2_36(p, s, literal=False):
    """(2.36); as printed, the rows of θ2 and θ3 carry α1 and θ1 (``literal=True``)."""
    F = matlab_PhiT(p, s)
    if literal:
        L1, a1, th1 = p["L1"], p["al"][0], s[0]
        for i in (1, 2):
            F[i, 3 * i:3 * i + 3] = [L1 * cos(a1) * sin(th1), L1 * sin(a1) * sin(th1), L1 * cos(th1)]
    return F


def matlab_hpt(p, q, x, y, z):
    R, r, L1, L2, al = p["R"], p["r"], p["L1"], p["L2"], p["al"]
    F = []
    for i in range(3):
        a, th, ps, ga = al[i], q[i], q[3 + i], q[6 + i]
        k = R - r + L1 * cos(th) + L2 * cos(ps) * cos(ga)
        F += [x - cos(a) * k + sin(a) * sin(ga) * L2, y - sin(a) * k - cos(a) * sin(ga) * L2,
              z + L1 * sin(th) + sin(ps) * cos(ga) * L2]
    return np.array(F)


def printed_eom_2_39(p, s, ds, dds, lam, literal=False):
    """The 12 differential rows of (2.39) minus [τ; 0]: returns (τ (3,), residual of the 9 other rows).

    ``literal=True`` uses the γ1 row as printed, with I_x21 where the γ2, γ3 rows have I_z.
    """
    L1, L2, m1, m2, m3, g = p["L1"], p["L2"], p["m1"], p["m2"], p["m3"], p["g"]
    Ix, Iy, Iz = p["I2x"], p["I2y"], p["I2z"]
    K = m2 * L1 * L2
    tau = np.zeros(3)
    res = np.zeros(9)
    for i in range(3):
        a = p["al"][i]
        th, ps, ga = s[i], s[3 + i], s[6 + i]
        dth, dps, dga = ds[i], ds[3 + i], ds[6 + i]
        ddth, ddps, ddga = dds[i], dds[3 + i], dds[6 + i]
        l1, l2, l3 = lam[3 * i:3 * i + 3]
        S, Co = sin(th - ps), cos(th - ps)
        tau[i] = (0.5 * K * ddps * cos(ga) * Co + 0.5 * K * ddga * sin(ga) * S + 0.5 * K * dps ** 2 * cos(ga) * S
                  + 0.5 * K * dga ** 2 * cos(ga) * S - K * dga * dps * sin(ga) * Co
                  + ((0.25 * m1 + m2) * L1 ** 2 + p["Iy1"]) * ddth - (0.5 * m1 + m2) * g * L1 * cos(th)
                  + l1 * L1 * cos(a) * sin(th) + l2 * L1 * sin(a) * sin(th) + l3 * L1 * cos(th))
        res[i] = (0.5 * K * ddth * cos(ga) * Co - 0.5 * K * dth ** 2 * cos(ga) * S
                  - (0.5 * m2 * L2 ** 2 - 2 * Ix + 2 * Iy) * dps * dga * sin(ga) * cos(ga)
                  + (cos(ga) ** 2 * (0.25 * m2 * L2 ** 2 - Ix + Iy) + Ix) * ddps
                  - 0.5 * m2 * g * L2 * cos(ps) * cos(ga)
                  + (l1 * cos(a) + l2 * sin(a)) * L2 * sin(ps) * cos(ga) + l3 * L2 * cos(ps) * cos(ga))
        Ig = Ix if (literal and i == 0) else Iz
        res[3 + i] = (0.5 * K * ddth * sin(ga) * S + 0.5 * K * dth ** 2 * sin(ga) * Co
                      + dps ** 2 * sin(ga) * cos(ga) * (0.25 * m2 * L2 ** 2 - Ix + Iy)
                      + (0.25 * m2 * L2 ** 2 + Ig) * ddga + 0.5 * m2 * g * L2 * sin(ps) * sin(ga)
                      + (l1 * cos(a) + l2 * sin(a)) * L2 * cos(ps) * sin(ga)
                      + (l1 * sin(a) - l2 * cos(a)) * L2 * cos(ga) - l3 * L2 * sin(ps) * sin(ga))
    res[6] = m3 * dds[9] + lam[0] + lam[3] + lam[6]
    res[7] = m3 * dds[10] + lam[1] + lam[4] + lam[7]
    res[8] = m3 * dds[11] + m3 * g + lam[2] + lam[5] + lam[8]
    return tau, res


@pytest.fixture(scope="module", params=[r.name for r in _robots("rus")])
def rus(request):
    return {r.name: r for r in _robots("rus")}[request.param]


@pytest.fixture(scope="module", params=[r.name for r in _robots("pus")])
def pus(request):
    return {r.name: r for r in _robots("pus")}[request.param]


def test_3rus_m1_mass_matrix_2_30_and_Ms(rus):
    p = _par(rus)
    s, _ = _random_s(rus, 1)
    for sk in s:
        M = matrices(rus, 1, sk, np.zeros(12)).M[0]
        tol = 1e-14 * np.abs(M).max()
        np.testing.assert_allclose(printed_M_2_30(p, sk), M, atol=tol, rtol=0)
        np.testing.assert_allclose(matlab_Ms(p, sk), M, atol=tol, rtol=0)


def test_3rus_m1_coriolis_2_32_and_Cs(rus):
    """The printed C is the Kronecker form (2.31) — equal to it entry by entry — and its C ṡ
    equals the library's velocity-product forces (the library's C matrix is a different,
    skew-compatible factorisation; only C ṡ is unique)."""
    p = _par(rus)
    s, ds = _random_s(rus, 1, n=3)
    for sk, dsk in zip(s, ds):
        Ck, _ = _kronecker_C(_lib_M(rus, 1), sk, dsk)
        tol = 1e-8 * np.abs(Ck).max()
        np.testing.assert_allclose(matlab_Cs(p, sk, dsk), Ck, atol=tol, rtol=0)
        np.testing.assert_allclose(printed_C_2_32(p, sk, dsk), Ck, atol=tol, rtol=0)
        Clib = matrices(rus, 1, sk, dsk).C[0]
        np.testing.assert_allclose(matlab_Cs(p, sk, dsk) @ dsk, Clib @ dsk, atol=1e-12 * np.abs(Clib @ dsk).max() + 1e-15,
                                   rtol=0)


def test_3rus_m1_coriolis_typos_c14_c41():
    """As printed, c_{1,4} ("L1 L1") and c_{4,1}, c_{5,2}, c_{6,3} ("2 γ̇_i") are not the Kronecker C."""
    d = load_robot("3rus")
    p = _par(d)
    s, ds = _random_s(d, 1, n=2)
    for sk, dsk in zip(s, ds):
        Ck, _ = _kronecker_C(_lib_M(d, 1), sk, dsk)
        lit = printed_C_2_32(p, sk, dsk, literal=True)
        bad = np.abs(lit - Ck) > 1e-6 * np.abs(Ck).max()
        rows, cols = np.nonzero(bad)
        # exactly the θ_i–ψ_i entries: (i, 3+i) and (3+i, i)
        assert {(int(a), int(b)) for a, b in zip(rows, cols)} <= {(i, 3 + i) for i in range(3)} | {(3 + i, i) for i in range(3)}
        assert bad[0, 3] and not bad[1, 4] and not bad[2, 5]          # c_{1,4} only
        assert bad[3, 0] and bad[4, 1] and bad[5, 2]                  # all three legs


def test_thesis_kronecker_C_is_not_skew_compatible():
    """Observation: with the thesis's own C (2.31) (printed, Matlab Cs), Ṁ − 2C is not skew
    (e.g. Ṁ_11 = 0 but c_11 ≠ 0); the skew property of theory §2 holds for the library's C."""
    d = load_robot("3rus")
    p = _par(d)
    s, ds = _random_s(d, 1, n=1)
    Ck, Mdot = _kronecker_C(_lib_M(d, 1), s[0], ds[0])
    N = Mdot - 2 * matlab_Cs(p, s[0], ds[0])
    assert np.abs(N + N.T).max() > 1e-3 * np.abs(Mdot).max()
    Clib = matrices(d, 1, s[0], ds[0]).C[0]
    N = Mdot - 2 * Clib
    assert np.abs(N + N.T).max() < 1e-9 * np.abs(Mdot).max()


def test_3rus_m1_gravity_2_33_2_34_and_Gs(rus):
    p = _par(rus)
    s, _ = _random_s(rus, 1)
    for sk in s:
        g = matrices(rus, 1, sk, np.zeros(12)).g[0]
        np.testing.assert_allclose(printed_g_2_34(p, sk), g, atol=1e-13 * np.abs(g).max(), rtol=0)
        np.testing.assert_allclose(matlab_Gs(p, sk), g, atol=1e-13 * np.abs(g).max(), rtol=0)
        pi = energies(rus, 1, sk, np.zeros(12))[1][0]
        assert printed_pi_2_33(p, sk) == pytest.approx(pi, rel=1e-13, abs=1e-13)


def test_3rus_m1_constraints_hpt_and_jacobian_2_36_PhiT(rus):
    p = _par(rus)
    s, _ = _random_s(rus, 1)
    mod = get_model(1)
    for sk in s:
        np.testing.assert_allclose(matlab_hpt(p, sk[:9], *sk[9:]), mod.constraints(rus, sk)[0], atol=1e-14)
        PhiT = mod.constraint_jacobian(rus, sk)[0].T
        np.testing.assert_allclose(matlab_PhiT(p, sk), PhiT, atol=1e-14)
        np.testing.assert_allclose(printed_PhiT_2_36(p, sk), PhiT, atol=1e-14)
        lit = printed_PhiT_2_36(p, sk, literal=True)
        assert np.abs(lit[1, 3:6] - PhiT[1, 3:6]).max() > 1e-3   # θ2 row printed with α1, θ1
        assert np.abs(lit[2, 6:9] - PhiT[2, 6:9]).max() > 1e-3   # θ3 row printed with α1, θ1


def test_3rus_m1_equations_of_motion_2_39(rus):
    """(2.39) with the library's τ and λ: the τ rows reproduce τ, the other nine rows vanish."""
    p = _par(rus)
    ik = _states(rus, n=8, seed=3)
    for k in range(8):
        P, dP, ddP = ik.s[k, 9:], ik.ds[k, 9:], ik.dds[k, 9:]
        r = inverse_dynamics(rus, P, dP, ddP, model=1, multipliers=True)
        tau, res = printed_eom_2_39(p, ik.s[k], ik.ds[k], ik.dds[k], r.lam)
        scale = np.abs(r.tau).max() + np.abs(r.lam).max() * rus.L2
        np.testing.assert_allclose(tau, r.tau, atol=1e-11 * scale, rtol=0)
        np.testing.assert_allclose(res, 0.0, atol=1e-11 * scale)


def test_3rus_m1_gamma1_row_typo_Ix_for_Iz():
    """As printed, the γ1 row of (2.39) has (¼ m2 L2² + I_x21) γ̈1; with I_x ≠ I_z it does not close."""
    d = [r for r in _robots("rus") if r.name == "3rus-spin"][0]
    p = _par(d)
    ik = _states(d, n=4, seed=5)
    worst = 0.0
    for k in range(4):
        r = inverse_dynamics(d, ik.s[k, 9:], ik.ds[k, 9:], ik.dds[k, 9:], model=1, multipliers=True)
        _, res = printed_eom_2_39(p, ik.s[k], ik.ds[k], ik.dds[k], r.lam, literal=True)
        assert np.abs(res[[0, 1, 2, 4, 5, 6, 7, 8]]).max() < 1e-10
        assert abs(res[3] - (p["I2x"] - p["I2z"]) * ik.dds[k, 6]) < 1e-12
        worst = max(worst, abs(res[3]))
    assert worst > 1e-4


# ============================================================================ 3RUS model 2

def _rus_m2_par(d):
    p = _par(d)
    p["mb"] = 0.5 * d.m2
    p["I1y_pivot"] = d.I1[1][1] + d.m1 * (0.5 * d.L1) ** 2
    return p


def matlab_Ms2(p):
    a, m2, m3, IAy = p["L1"], p["mb"], p["m3"], p["I1y_pivot"]   # main2: m2 = one bar = m_b
    return np.diag([IAy + m2 * a ** 2] * 3 + [m3 + 3 * m2] * 3)


def matlab_Gs2(p, q):
    a, g, m1, m2, m3 = p["L1"], p["g"], p["m1"], p["mb"], p["m3"]
    return np.array([-a * g * (0.5 * m1 + m2) * cos(q[i]) for i in range(3)] + [0.0, 0.0, (m3 + 3 * m2) * g])


def matlab_PhiT2(p, q, x, y, z):
    a, R, r, al = p["L1"], p["R"], p["r"], p["al"]
    F = np.zeros((6, 3))
    for i in range(3):
        F[i, i] = 2 * a * (sin(q[i]) * (R - r) - cos(al[i]) * sin(q[i]) * x - sin(al[i]) * sin(q[i]) * y
                           - cos(q[i]) * z)
        F[3, i] = 2 * (cos(al[i]) * (R - r) + a * cos(al[i]) * cos(q[i]) - x)
        F[4, i] = 2 * (sin(al[i]) * (R - r) + a * sin(al[i]) * cos(q[i]) - y)
        F[5, i] = -2 * (a * sin(q[i]) + z)
    return F


def matlab_hpt2(p, q, x, y, z, literal_2_56=False):
    """hpt2 = (2.49); ``literal_2_56``: the constraints as printed in (2.56), with l_1², l_2², l_3²."""
    a, b, R, r, al = p["L1"], p["L2"], p["R"], p["r"], p["al"]
    # (2.56) prints l_1², l_2², l_3²: l_1 is the arm; l_3 is no symbol of the 3RUS (left as l_2 here)
    lead = [a, b, b] if literal_2_56 else [b, b, b]
    return np.array([lead[i] ** 2 - (cos(al[i]) * (R - r) + a * cos(al[i]) * cos(q[i]) - x) ** 2
                     - (sin(al[i]) * (R - r) + a * sin(al[i]) * cos(q[i]) - y) ** 2 - (a * sin(q[i]) + z) ** 2
                     for i in range(3)])


def printed_eom_2_56(p, s, dds, tau, lam):
    """(2.56) written as residuals (lhs − rhs) of its six differential rows."""
    l1, R, r, al, g, m1, mb, mp, I1y = (p[k] for k in ("L1", "R", "r", "al", "g", "m1", "mb", "m3", "I1y_pivot"))
    th, (x, y, z) = s[:3], s[3:]
    res = np.zeros(6)
    for i in range(3):
        res[i] = (I1y + mb * l1 ** 2) * dds[i] - (g * l1 * (0.5 * m1 + mb) * cos(th[i]) + tau[i]
                                                  - 2 * lam[i] * l1 * (sin(th[i]) * (R - r) - cos(al[i]) * sin(th[i]) * x
                                                                       - sin(al[i]) * sin(th[i]) * y - cos(th[i]) * z))
    res[3] = (mp + 3 * mb) * dds[3] + 2 * sum(lam[i] * (cos(al[i]) * (R - r) + l1 * cos(al[i]) * cos(th[i]) - x)
                                              for i in range(3))
    res[4] = (mp + 3 * mb) * dds[4] + 2 * sum(lam[i] * (sin(al[i]) * (R - r) + l1 * sin(al[i]) * cos(th[i]) - y)
                                              for i in range(3))
    res[5] = (mp + 3 * mb) * dds[5] - (-(3 * mb + mp) * g + 2 * sum(lam[i] * (z + l1 * sin(th[i])) for i in range(3)))
    return res


def test_3rus_m2_matrices_2_56_Ms2_Gs2_PhiT2(rus):
    p = _rus_m2_par(rus)
    s, _ = _random_s(rus, 2)
    mod = get_model(2)
    for sk in s:
        mats = matrices(rus, 2, sk, np.zeros(6))
        np.testing.assert_allclose(matlab_Ms2(p), mats.M[0], rtol=1e-14, atol=1e-16)
        np.testing.assert_allclose(matlab_Gs2(p, sk), mats.g[0], rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(matlab_PhiT2(p, sk[:3], *sk[3:]), mats.Phi[0].T, atol=1e-13)
        np.testing.assert_allclose(matlab_hpt2(p, sk[:3], *sk[3:]), mod.constraints(rus, sk)[0], atol=1e-14)


def test_3rus_m2_constraint_typo_2_56():
    """(2.56) prints its first and third constraints with l_1², l_3² (only l_2 = L2 is the rod)."""
    d = load_robot("3rus")
    p = _rus_m2_par(d)
    s = get_model(2).coordinates(d, _states(d, n=1))[0][0]
    f = matlab_hpt2(p, s[:3], *s[3:])
    lit = matlab_hpt2(p, s[:3], *s[3:], literal_2_56=True)
    assert np.abs(f).max() < 1e-14
    assert abs(lit[0]) > 0.1 and abs(lit[1]) < 1e-14


def test_3rus_m2_equations_2_56_and_energy_2_53(rus):
    p = _rus_m2_par(rus)
    ik = _states(rus, n=6, seed=7)
    s, ds, dds = get_model(2).coordinates(rus, ik)
    for k in range(6):
        r = inverse_dynamics(rus, s[k, 3:], ds[k, 3:], dds[k, 3:], model=2, multipliers=True)
        res = printed_eom_2_56(p, s[k], dds[k], r.tau, r.lam)
        np.testing.assert_allclose(res, 0.0, atol=1e-11 * (np.abs(r.tau).max() + np.abs(r.lam).max()))
        # (2.53), with its "m_b I_1²" read as m_b l_1²; (2.54)
        T = 0.5 * (p["I1y_pivot"] + p["mb"] * p["L1"] ** 2) * ds[k, :3] @ ds[k, :3] \
            + 0.5 * (p["m3"] + 3 * p["mb"]) * ds[k, 3:] @ ds[k, 3:]
        pi = -p["g"] * p["L1"] * (0.5 * p["m1"] + p["mb"]) * np.sin(s[k, :3]).sum() + p["g"] * (3 * p["mb"] + p["m3"]) * s[k, 5]
        Tl, pil = energies(rus, 2, s[k], ds[k])
        assert T == pytest.approx(Tl[0], rel=1e-13) and pi == pytest.approx(pil[0], rel=1e-13, abs=1e-13)


# ============================================================================ 3PUS model 1

def printed_M_2_74(p, s):
    l, m1, m2 = p["L2"], p["m1"], p["m2"]
    M = np.zeros((12, 12))
    for i in range(3):
        th, ga = s[3 + i], s[6 + i]
        M[i, i] = m1 + m2
        M[i, 3 + i] = M[3 + i, i] = 0.5 * m2 * l * cos(th) * cos(ga)
        M[i, 6 + i] = M[6 + i, i] = -0.5 * m2 * l * sin(th) * sin(ga)
        M[3 + i, 3 + i] = (0.25 * m2 * l ** 2 - p["I2x"] + p["I2y"]) * cos(ga) ** 2 + p["I2x"]
        M[6 + i, 6 + i] = 0.25 * m2 * l ** 2 + p["I2z"]
    M[9, 9] = M[10, 10] = M[11, 11] = p["m3"]
    return M


def printed_C_2_75(p, s, ds):
    l, m2, Ix, Iy = p["L2"], p["m2"], p["I2x"], p["I2y"]
    C = np.zeros((12, 12))
    for i in range(3):
        a, b, c = i, 3 + i, 6 + i  # d, θ, γ
        th, ga, dd, dth, dga = s[b], s[c], ds[a], ds[b], ds[c]
        C[a, b] = -0.5 * m2 * l * (cos(th) * sin(ga) * dga + sin(th) * cos(ga) * dth)
        C[a, c] = -0.5 * m2 * l * (cos(th) * sin(ga) * dth + sin(th) * cos(ga) * dga)
        C[b, a] = -0.25 * m2 * l * (cos(th) * sin(ga) * dga + sin(th) * cos(ga) * dth)
        C[b, c] = 0.25 * m2 * l * cos(th) * sin(ga) * dd
        C[b, b] = 0.25 * cos(ga) * (-2 * m2 * l ** 2 * sin(ga) * dga + m2 * l * sin(th) * dd
                                    + 8 * Ix * sin(ga) * dga - 8 * Iy * sin(ga) * dga)
        C[c, a] = -0.25 * m2 * l * (cos(th) * sin(ga) * dth + sin(th) * cos(ga) * dga)
        C[c, c] = 0.25 * m2 * l * sin(th) * cos(ga) * dd
        C[c, b] = -0.25 * sin(ga) * (-m2 * l ** 2 * cos(ga) * dth - m2 * l * cos(th) * dd
                                     + 4 * Ix * cos(ga) * dth - 4 * Iy * cos(ga) * dth)
    return C


def printed_g_2_77(p, s, literal=False):
    """(2.77); as printed g4–g9 have the wrong sign (``literal=True``)."""
    l, g, m1, m2 = p["L2"], p["g"], p["m1"], p["m2"]
    th, ga = s[3:6], s[6:9]
    sg = 1.0 if literal else -1.0
    return np.concatenate(([-(m1 + m2) * g] * 3, sg * 0.5 * m2 * g * l * np.cos(th) * np.cos(ga),
                           -sg * 0.5 * m2 * g * l * np.sin(th) * np.sin(ga), [0.0, 0.0, p["m3"] * g]))


def printed_pi_2_76(p, s, literal=False):
    """(2.76); as printed the slider term reads −½ m_i g d_i (``literal``) for −m1 g d_i."""
    l, g, m1, m2 = p["L2"], p["g"], p["m1"], p["m2"]
    d, th, ga = s[0:3], s[3:6], s[6:9]
    k = 0.5 if literal else 1.0
    return float(np.sum(-k * m1 * g * d + m2 * g * (-d - 0.5 * l * np.sin(th) * np.cos(ga))) + p["m3"] * g * s[11])


def printed_PhiT_2_78(p, s):
    l, al = p["L2"], p["al"]
    F = np.zeros((12, 9))
    for i in range(3):
        a, th, ga = al[i], s[3 + i], s[6 + i]
        F[i, 3 * i + 2] = 1.0
        F[3 + i, 3 * i:3 * i + 3] = [l * cos(a) * sin(th) * cos(ga), l * sin(a) * sin(th) * cos(ga), l * cos(th) * cos(ga)]
        F[6 + i, 3 * i:3 * i + 3] = [l * cos(a) * cos(th) * sin(ga) + l * sin(a) * cos(ga),
                                     l * sin(a) * cos(th) * sin(ga) - l * cos(a) * cos(ga), -l * sin(th) * sin(ga)]
        F[9:12, 3 * i:3 * i + 3] = np.eye(3)
    return F


def printed_f_2_67(p, s):
    R, r, l, al = p["R"], p["r"], p["L2"], p["al"]
    x, y, z = s[9:12]
    f = []
    for i in range(3):
        a, d, th, ga = al[i], s[i], s[3 + i], s[6 + i]
        f += [x - (R - r) * cos(a) - l * cos(a) * cos(th) * cos(ga) + l * sin(a) * sin(ga),
              y - (R - r) * sin(a) - l * sin(a) * cos(th) * cos(ga) - l * cos(a) * sin(ga),
              z + d + l * sin(th) * cos(ga)]
    return np.array(f)


def printed_eom_2_81(p, s, ds, dds, F, lam):
    """Residuals of the 12 differential rows of (2.81)."""
    l, m1, m2, m3, g, Ix, Iy, Iz = (p[k] for k in ("L2", "m1", "m2", "m3", "g", "I2x", "I2y", "I2z"))
    res = np.zeros(12)
    for i in range(3):
        a = p["al"][i]
        th, ga = s[3 + i], s[6 + i]
        dth, dga = ds[3 + i], ds[6 + i]
        ddd, ddth, ddga = dds[i], dds[3 + i], dds[6 + i]
        l1, l2, l3 = lam[3 * i:3 * i + 3]
        res[i] = ((m1 + m2) * ddd + 0.5 * m2 * l * cos(th) * cos(ga) * ddth - 0.5 * m2 * l * sin(th) * sin(ga) * ddga
                  - 0.5 * m2 * l * sin(th) * cos(ga) * dth ** 2 - m2 * l * cos(th) * sin(ga) * dga * dth
                  - 0.5 * m2 * l * sin(th) * cos(ga) * dga ** 2 - (m1 + m2) * g + l3 - F[i])
        res[3 + i] = (0.5 * m2 * l * cos(th) * cos(ga) * ddd + ((0.25 * m2 * l ** 2 - Ix + Iy) * cos(ga) ** 2 + Ix) * ddth
                      + (-0.25 * m2 * l ** 2 + Ix - Iy) * sin(2 * ga) * dga * dth - 0.5 * m2 * g * l * cos(th) * cos(ga)
                      + l * cos(a) * sin(th) * cos(ga) * l1 + l * sin(a) * sin(th) * cos(ga) * l2
                      + l * cos(th) * cos(ga) * l3)
        res[6 + i] = (-0.5 * m2 * l * sin(th) * sin(ga) * ddd + (0.25 * m2 * l ** 2 + Iz) * ddga
                      + (m2 * l ** 2 / 8 - 0.5 * Ix + 0.5 * Iy) * sin(2 * ga) * dth ** 2
                      + 0.5 * m2 * g * l * sin(th) * sin(ga)
                      + l * (cos(a) * cos(th) * sin(ga) + sin(a) * cos(ga)) * l1
                      + l * (sin(a) * cos(th) * sin(ga) - cos(a) * cos(ga)) * l2 - l * sin(th) * sin(ga) * l3)
    res[9] = m3 * dds[9] + lam[0] + lam[3] + lam[6]
    res[10] = m3 * dds[10] + lam[1] + lam[4] + lam[7]
    res[11] = m3 * dds[11] + lam[2] + lam[5] + lam[8] + m3 * g
    return res


def test_3pus_m1_mass_matrix_2_74(pus):
    p = _par(pus)
    s, _ = _random_s(pus, 1)
    for sk in s:
        M = matrices(pus, 1, sk, np.zeros(12)).M[0]
        np.testing.assert_allclose(printed_M_2_74(p, sk), M, atol=1e-14 * np.abs(M).max(), rtol=0)


def test_3pus_m1_coriolis_2_75(pus):
    p = _par(pus)
    s, ds = _random_s(pus, 1, n=3)
    for sk, dsk in zip(s, ds):
        Ck, _ = _kronecker_C(_lib_M(pus, 1), sk, dsk)
        np.testing.assert_allclose(printed_C_2_75(p, sk, dsk), Ck, atol=1e-8 * np.abs(Ck).max(), rtol=0)
        Clib = matrices(pus, 1, sk, dsk).C[0]
        np.testing.assert_allclose(printed_C_2_75(p, sk, dsk) @ dsk, Clib @ dsk,
                                   atol=1e-12 * np.abs(Clib @ dsk).max(), rtol=0)


def test_3pus_m1_gravity_2_76_2_77_signs(pus):
    p = _par(pus)
    s, _ = _random_s(pus, 1)
    for sk in s:
        g = matrices(pus, 1, sk, np.zeros(12)).g[0]
        np.testing.assert_allclose(printed_g_2_77(p, sk), g, atol=1e-13 * np.abs(g).max(), rtol=0)
        lit = printed_g_2_77(p, sk, literal=True)
        np.testing.assert_allclose(lit[3:9], -g[3:9], atol=1e-13 * np.abs(g).max())   # g4–g9: sign flipped
        np.testing.assert_allclose(lit[[0, 1, 2, 9, 10, 11]], g[[0, 1, 2, 9, 10, 11]], atol=1e-13)
        pi = energies(pus, 1, sk, np.zeros(12))[1][0]
        assert printed_pi_2_76(p, sk) == pytest.approx(pi, rel=1e-13, abs=1e-14)
        assert abs(printed_pi_2_76(p, sk, literal=True) - pi) == pytest.approx(0.5 * p["m1"] * p["g"] * sk[:3].sum(),
                                                                               rel=1e-10)


def test_3pus_m1_constraints_2_67_and_jacobian_2_78(pus):
    p = _par(pus)
    s, _ = _random_s(pus, 1)
    mod = get_model(1)
    for sk in s:
        np.testing.assert_allclose(printed_f_2_67(p, sk), mod.constraints(pus, sk)[0], atol=1e-14)
        np.testing.assert_allclose(printed_PhiT_2_78(p, sk), mod.constraint_jacobian(pus, sk)[0].T, atol=1e-14)


def test_3pus_m1_equations_of_motion_2_81(pus):
    """(2.81) (whose gravity terms have the right signs, unlike (2.77)) closes with τ and λ."""
    p = _par(pus)
    ik = _states(pus, n=8, seed=9)
    for k in range(8):
        r = inverse_dynamics(pus, ik.s[k, 9:], ik.ds[k, 9:], ik.dds[k, 9:], model=1, multipliers=True)
        res = printed_eom_2_81(p, ik.s[k], ik.ds[k], ik.dds[k], r.tau, r.lam)
        np.testing.assert_allclose(res, 0.0, atol=1e-11 * (np.abs(r.tau).max() + np.abs(r.lam).max()))


def test_3pus_literal_gravity_errors_on_reference_circle(paths):
    """Size of the sign typos when used literally: ΔF = Rᵀ(g_printed − g) along the reference circle."""
    d = load_robot("3pus")
    p = _par(d)
    t, P, dP, ddP = paths.reference("3pus", T=10.0, n=401)
    ik = inverse_kinematics(d, P, dP, ddP)
    R1 = projection(d, 1, ik.s)
    dg1 = np.array([printed_g_2_77(p, sk, literal=True) - printed_g_2_77(p, sk) for sk in ik.s])
    err1 = np.abs(np.einsum("nji,nj->ni", R1, dg1)).max()
    s2 = get_model(2).coordinates(d, ik)[0]
    R2 = projection(d, 2, s2)
    dg2 = np.zeros((len(s2), 6))
    dg2[:, 5] = -2 * (d.mp + 1.5 * d.m2) * d.g   # (2.86): −(mp + 3/2 m2) g for +(mp + 3/2 m2) g
    err2 = np.abs(np.einsum("nji,nj->ni", R2, dg2)).max()
    print(f"\n[printed] 3pus: (2.77) literal g4–g9 shift F by up to {err1:.3f} N; "
          f"(2.86) literal z-gravity by up to {err2:.3f} N (reference circle)")
    assert err1 > 1.0 and err2 > 1.0


# ============================================================================ 3PUS model 2

def printed_eom_2_86(p, s, dds, F, lam, literal=False):
    """Residuals of the six differential rows of (2.86); ``literal``: its z row with +(mp + 3/2 m2) g."""
    R, r, al, g, m1, m2, mp = (p[k] for k in ("R", "r", "al", "g", "m1", "m2", "m3"))
    d, (x, y, z) = s[:3], s[3:]
    ms, mpl = m1 + 0.5 * m2, mp + 1.5 * m2
    res = np.zeros(6)
    for i in range(3):
        res[i] = ms * dds[i] - (ms * g + F[i] + 2 * lam[i] * (d[i] + z))
    res[3] = mpl * dds[3] + 2 * sum(lam[i] * (cos(al[i]) * (R - r) - x) for i in range(3))
    res[4] = mpl * dds[4] + 2 * sum(lam[i] * (sin(al[i]) * (R - r) - y) for i in range(3))
    res[5] = mpl * dds[5] - ((1.0 if literal else -1.0) * mpl * g + 2 * sum(lam[i] * (d[i] + z) for i in range(3)))
    return res


def test_3pus_m2_matrices_and_constraints_2_83_to_2_86(pus):
    p = _par(pus)
    s, ds = _random_s(pus, 2)
    ms, mpl = p["m1"] + 0.5 * p["m2"], p["m3"] + 1.5 * p["m2"]
    for sk, dsk in zip(s, ds):
        mats = matrices(pus, 2, sk, dsk)
        np.testing.assert_allclose(mats.M[0], np.diag([ms] * 3 + [mpl] * 3), rtol=1e-14, atol=1e-16)
        g_printed = -np.array([ms * p["g"]] * 3 + [0.0, 0.0, mpl * p["g"]])       # (2.86), literally
        g_fixed = g_printed.copy()
        g_fixed[5] *= -1
        np.testing.assert_allclose(mats.g[0], g_fixed, rtol=1e-14, atol=1e-15)
        assert abs(mats.g[0][5] - g_printed[5]) > 1.0
        R_, r_, al, l = p["R"], p["r"], p["al"], p["L2"]
        f = [l ** 2 - (cos(al[i]) * (R_ - r_) - sk[3]) ** 2 - (sin(al[i]) * (R_ - r_) - sk[4]) ** 2 - (sk[i] + sk[5]) ** 2
             for i in range(3)]                                                  # (2.84)
        np.testing.assert_allclose(get_model(2).constraints(pus, sk)[0], f, atol=1e-15)
        T = 0.5 * ms * dsk[:3] @ dsk[:3] + 0.5 * mpl * dsk[3:] @ dsk[3:]          # (2.83)
        pi = -p["g"] * ms * sk[:3].sum() + mpl * p["g"] * sk[5]                   # (2.85)
        Tl, pil = energies(pus, 2, sk, dsk)
        assert T == pytest.approx(Tl[0], rel=1e-13) and pi == pytest.approx(pil[0], rel=1e-13, abs=1e-14)


def test_3pus_m2_equations_2_86(pus):
    p = _par(pus)
    ik = _states(pus, n=6, seed=11)
    s, ds, dds = get_model(2).coordinates(pus, ik)
    for k in range(6):
        r = inverse_dynamics(pus, s[k, 3:], ds[k, 3:], dds[k, 3:], model=2, multipliers=True)
        scale = np.abs(r.tau).max() + np.abs(r.lam).max()
        np.testing.assert_allclose(printed_eom_2_86(p, s[k], dds[k], r.tau, r.lam), 0.0, atol=1e-11 * scale)
        lit = printed_eom_2_86(p, s[k], dds[k], r.tau, r.lam, literal=True)
        assert lit[5] == pytest.approx(-2 * (p["m3"] + 1.5 * p["m2"]) * p["g"], rel=1e-10)   # the sign typo
