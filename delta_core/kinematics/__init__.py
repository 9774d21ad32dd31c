"""Kinematics shared by every Delta family (theory §1, §3).

A family module (``rus``, ``pus``; found by name in ``FAMILIES``, as Klipper
finds its kinematics) supplies only the actuated point ``B_i(q_i)`` of each leg
(``elbow``), the closed-form joint of one leg (``leg_ik``) and the actuator's
body (``actuator_body``).  The rod from B_i to D_i = P + A_z(α_i)(r, 0, 0), the
platform, the constraint equations of both formulations, their Jacobians and
every velocity/acceleration map are common and live here.

All functions take one sample (shape (3,)) or a batch (shape (N, 3)) and
return arrays with the same leading shape.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, SingularityError, UnreachableError
from .constraints import rod_constraints
from .frames import FAMILIES, family, leg_rotations, rod_direction  # noqa: F401  (re-exported)
from .vectors import cross, vec3  # noqa: F401  (re-exported)



def _batch(x, name, width=3):
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(name, f"must be numbers of shape ({width},) or (N, {width}), got {type(x).__name__} "
                         f"{str(x)[:60]}") from None
    single = a.ndim == 1
    a = np.atleast_2d(a)
    if a.ndim != 2 or a.shape[1] != width:
        raise InputError(name, f"must have shape ({width},) or (N, {width}), got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        bad = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise InputError(name, "contains a non-finite value", None if single else bad)
    return a, single


def platform_ends(desc, P):
    """D'_i: the rod's platform end in each leg frame, shape (N, 3, 3)."""
    Rz = leg_rotations(desc)
    return np.einsum("lji,nj->nli", Rz, P) + np.array([desc.r, 0.0, 0.0])


def rod_vectors(desc, q, P):
    """w_i = D_i - B_i in the base frame (the minimal constraint is |w_i| = L2), (N, 3, 3)."""
    Rz = leg_rotations(desc)
    B, _, _ = family(desc).elbow(desc, q)
    return P[:, None, :] + np.einsum("lij,nlj->nli", Rz, np.array([desc.r, 0, 0]) - B)


@dataclass(frozen=True)
class IKResult:
    """Joint-space solution of a platform trajectory (batched, leading axis N).

    ``q, dq, ddq``: active joints and their rates (3.4), (3.6); ``s, ds, dds``:
    the 12 model-1 coordinates [q | a1..3 | b1..3 | x y z] (thesis order) and
    their rates; ``residual``: max |f| of the 9 model-1 constraints per sample;
    ``cond_active`` (N, 3) and ``cond_passive`` (N,): conditioning measures.
    """

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    s: np.ndarray
    ds: np.ndarray
    dds: np.ndarray
    residual: np.ndarray
    cond_active: np.ndarray
    cond_passive: np.ndarray

    def single(self) -> "IKResult":
        """The first sample with the batch axis removed."""
        return IKResult(*(getattr(self, f)[0] for f in self.__dataclass_fields__))


def _leg_joints(desc, P):
    fam = family(desc)
    e = platform_ends(desc, P) - np.array([desc.R, 0.0, 0.0])
    return fam.leg_ik(desc, e)


def conditioning(desc, q, P):
    """Conditioning measures of a pose (theory §3; thresholds in the description).

    active  (N, 3): per leg 1/|cos∠(w_i, ∂B_i/∂q_i)| = |w||B'| / |w·B'|: the
            inverse (type-1) singularity where the rod is perpendicular to the
            actuator's motion; ∞ there.
    passive (N,):   the larger of cond([w_1; w_2; w_3] with unit rows) — the
            forward (type-2) singularity of the platform, rods coplanar — and
            max_i 1/cos b_i, the rod-angle representation singularity of the
            12-coordinate model (rod along the leg-frame y axis).
    """
    Rz = leg_rotations(desc)
    _, dB, _ = family(desc).elbow(desc, q)
    w = rod_vectors(desc, q, P)
    dBb = np.einsum("lij,nlj->nli", Rz, dB)
    num = np.linalg.norm(w, axis=-1) * np.linalg.norm(dBb, axis=-1)
    den = np.abs(np.einsum("nli,nli->nl", w, dBb))
    with np.errstate(divide="ignore"):
        act = np.where(den > 0, num / np.where(den > 0, den, 1.0), np.inf)
    U = w / np.linalg.norm(w, axis=-1, keepdims=True)
    lo, hi = _sym3_eig_extremes(np.einsum("nli,nki->nlk", U, U))
    with np.errstate(divide="ignore", invalid="ignore"):
        cu = np.where(lo > 0, np.sqrt(hi / np.where(lo > 0, lo, 1.0)), np.inf)
        u_leg = np.einsum("lji,nlj->nli", Rz, w) / desc.L2
        cosb = np.sqrt(np.clip(1.0 - u_leg[..., 1] ** 2, 0.0, 1.0))
        rep = np.where(cosb > 0, 1.0 / np.where(cosb > 0, cosb, 1.0), np.inf).max(axis=-1)
    return act, np.maximum(cu, rep)


def _sym3_eig_extremes(G):
    """Smallest and largest eigenvalue of symmetric 3×3 matrices (closed form, batched).

    The trigonometric solution of the characteristic cubic; about 10× faster
    than a batched LAPACK SVD for these tiny matrices.
    """
    p1 = G[:, 0, 1] ** 2 + G[:, 0, 2] ** 2 + G[:, 1, 2] ** 2
    qm = np.trace(G, axis1=1, axis2=2) / 3.0
    d0, d1, d2 = G[:, 0, 0] - qm, G[:, 1, 1] - qm, G[:, 2, 2] - qm
    p2 = d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(p > 0, 1.0 / np.where(p > 0, p, 1.0), 0.0)
    b00, b11, b22 = d0 * inv, d1 * inv, d2 * inv
    b01, b02, b12 = G[:, 0, 1] * inv, G[:, 0, 2] * inv, G[:, 1, 2] * inv
    detB = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(detB / 2.0, -1.0, 1.0)) / 3.0
    hi = qm + 2.0 * p * np.cos(phi)
    lo = qm + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)
    return np.maximum(lo, 0.0), hi


def _check(desc, P, q, margin, act, pas, offset=0):
    """Refuse the first bad sample with a typed error naming sample, point, leg."""
    lo, hi = desc.joint_limits
    single = P.shape[0] == 1 and offset is None

    def where(n):
        return None if single else n + (offset or 0)

    bad = np.argwhere(margin < 0)
    if bad.size:
        n, leg = map(int, bad[0])
        raise UnreachableError("target is outside the workspace (the rod cannot reach)",
                               where(n), P[n], leg)
    bad = np.argwhere((q < lo) | (q > hi))
    if bad.size:
        n, leg = map(int, bad[0])
        raise UnreachableError(f"joint {q[n, leg]:.6g} {desc.joint_unit if hasattr(desc, 'joint_unit') else ''} "
                               f"is outside the joint limits [{lo:.6g}, {hi:.6g}]", where(n), P[n], leg)
    side = assembly_side(desc, q, P)
    bad = np.argwhere(side >= 0)
    if bad.size:
        n = int(bad[0, 0])
        raise UnreachableError("pose is in the other assembly mode (platform above the plane of the "
                               "rods' elbow ends); forward kinematics would not return it", where(n), P[n])
    bad = np.argwhere(~(act <= desc.max_cond_active))
    if bad.size:
        n, leg = map(int, bad[0])
        raise SingularityError(f"near an inverse (active-joint) singularity: conditioning "
                               f"{act[n, leg]:.4g} > {desc.max_cond_active:.4g}", where(n), P[n], leg)
    bad = np.argwhere(~(pas <= desc.max_cond_passive))
    if bad.size:
        n = int(bad[0, 0])
        raise SingularityError(f"near a forward (passive) singularity: conditioning "
                               f"{pas[n]:.4g} > {desc.max_cond_passive:.4g}", where(n), P[n])


def _sphere_centres(desc, q):
    """C_i = A_z(α_i)(B_i(q_i) − (r, 0, 0)): P lies on the spheres |P − C_i| = L2."""
    B, _, _ = family(desc).elbow(desc, q)
    return np.einsum("lij,nlj->nli", leg_rotations(desc), B - np.array([desc.r, 0.0, 0.0]))


def assembly_side(desc, q, P):
    """Signed side of P w.r.t. the plane of the sphere centres (normal oriented up), (N,).

    Negative: the working mode (platform below the elbows), the branch that
    ``forward_kinematics`` returns; zero: the forward singularity (rods
    coplanar); positive: the other assembly mode, refused.
    """
    C = _sphere_centres(desc, q)
    n = cross(C[:, 1] - C[:, 0], C[:, 2] - C[:, 0])
    n = n * np.where(n[:, 2:3] < 0, -1.0, 1.0)
    return ((P - C[:, 0]) * n).sum(-1)


def check_pose(desc, P, sample_offset: int | None = None):
    """Raise UnreachableError / SingularityError if any platform point is unusable."""
    Pb, single = _batch(P, "point")
    q, margin = _leg_joints(desc, Pb)
    act, pas = conditioning(desc, q, Pb)
    _check(desc, Pb, q, margin, act, pas, None if single and sample_offset is None else (sample_offset or 0))
    return q[0] if single else q


def passive_angles(desc, q, P, dq=None, dP=None, ddq=None, ddP=None):
    """Rod angles (a, b) = (ψ, γ) [3RUS] or (θ, γ) [3PUS] from u = (D' - B)/L2.

    a = atan2(-u_z, u_x), b = asin(u_y) (b ∈ [-π/2, π/2]); with rates when the
    joint and platform rates are given (exact differentiation of u, no solve).
    Returns (a, b, da, db, dda, ddb) with None where rates were not asked for.
    """
    fam = family(desc)
    Rz = leg_rotations(desc)
    B, dB, ddB = fam.elbow(desc, q)
    L = desc.L2
    u = (platform_ends(desc, P) - B) / L
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    a = np.arctan2(-uz, ux)
    b = np.arcsin(np.clip(uy, -1.0, 1.0))
    if dq is None:
        return a, b, None, None, None, None
    rho2 = ux * ux + uz * uz
    cb = np.sqrt(rho2)
    du = (np.einsum("lji,nj->nli", Rz, dP) - dB * dq[..., None]) / L
    da = (uz * du[..., 0] - ux * du[..., 2]) / rho2
    db = du[..., 1] / cb
    if ddq is None:
        return a, b, da, db, None, None
    ddu = (np.einsum("lji,nj->nli", Rz, ddP) - ddB * (dq * dq)[..., None] - dB * ddq[..., None]) / L
    dda = ((uz * ddu[..., 0] - ux * ddu[..., 2]) - 2.0 * da * (ux * du[..., 0] + uz * du[..., 2])) / rho2
    ddb = (ddu[..., 1] + uy * db * db) / cb
    return a, b, da, db, dda, ddb


def joint_rates(desc, q, P, dP, ddP=None):
    """q̇ = -J_q⁻¹ J_x ẋ (3.4) and q̈ = -J_q⁻¹(J̇_q q̇ + J̇_x ẋ + J_x ẍ) (3.6).

    Written for the minimal constraints |w_i|² = L2², whose J_q is diagonal:
    q̇_i = (w_i·Ṗ)/(w_i·B'_i), q̈_i = (w_i·P̈ + |ẇ_i|² - w_i·B''_i q̇_i²)/(w_i·B'_i),
    ẇ_i = Ṗ - B'_i q̇_i (base frame).
    """
    Rz = leg_rotations(desc)
    _, dB, ddB = family(desc).elbow(desc, q)
    w = rod_vectors(desc, q, P)
    dBb = np.einsum("lij,nlj->nli", Rz, dB)
    den = np.einsum("nli,nli->nl", w, dBb)
    dq = np.einsum("nli,ni->nl", w, dP) / den
    if ddP is None:
        return dq, None
    dw = dP[:, None, :] - dBb * dq[..., None]
    ddBb = np.einsum("lij,nlj->nli", Rz, ddB)
    ddq = (np.einsum("nli,ni->nl", w, ddP) + np.einsum("nli,nli->nl", dw, dw)
           - np.einsum("nli,nli->nl", w, ddBb) * dq * dq) / den
    return dq, ddq


def _check_rates(ds, dds, offset) -> None:
    """Finite platform rates can still overflow the joint rates (a velocity of 1e300 m/s): refuse them."""
    for name, a in (("velocity", ds), ("acceleration", dds)):
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            raise InputError(f"inverse kinematics: joint {name}", "is not finite (the platform's velocities or "
                             "accelerations are too large to give a usable result)",
                             None if offset is None else int(np.argmax(bad)))


def inverse_kinematics(desc, P, dP=None, ddP=None, check: bool = True) -> IKResult:
    """Closed-form IK of a platform point or trajectory, with rates (theory §3).

    Raises UnreachableError / SingularityError naming the first bad sample,
    its point and leg (``check=False`` skips the refusal, e.g. for plotting a
    workspace map; unreachable samples then hold clipped values).
    """
    Pb, single = _batch(P, "point")
    N = Pb.shape[0]
    dPb = np.zeros_like(Pb) if dP is None else _batch(dP, "velocity")[0]
    ddPb = np.zeros_like(Pb) if ddP is None else _batch(ddP, "acceleration")[0]
    if dPb.shape != Pb.shape or ddPb.shape != Pb.shape:
        raise InputError("trajectory", f"point, velocity and acceleration must have the same shape, "
                         f"got {Pb.shape}, {dPb.shape}, {ddPb.shape}")
    q, margin = _leg_joints(desc, Pb)
    act, pas = conditioning(desc, q, Pb)
    if check:
        _check(desc, Pb, q, margin, act, pas, None if single else 0)
    with np.errstate(over="ignore", invalid="ignore"):     # huge finite rates: refused below, not warned
        dq, ddq = joint_rates(desc, q, Pb, dPb, ddPb)
        a, b, da, db, dda, ddb = passive_angles(desc, q, Pb, dq, dPb, ddq, ddPb)
    s = np.concatenate((q, a, b, Pb), axis=1)
    ds = np.concatenate((dq, da, db, dPb), axis=1)
    dds = np.concatenate((ddq, dda, ddb, ddPb), axis=1)
    if check:
        _check_rates(ds, dds, None if single else 0)
    res = np.abs(rod_constraints(desc, s)).max(axis=-1)
    out = IKResult(q, dq, ddq, s, ds, dds, res, act, pas)
    return out.single() if single else out


def forward_kinematics(desc, q, check: bool = True):
    """Platform centre from the active joints: closed-form three-sphere intersection.

    P satisfies |P - C_i| = L2 with C_i = A_z(α_i)(B_i(q_i) - (r, 0, 0)).
    Of the two intersections we keep the one *below* the sphere centres'
    plane (smaller z: the platform hangs under the elbows/sliders).  Where
    the centres are nearly collinear the closed form is ill-conditioned and a
    Newton iteration on the minimal constraints (2.49)/(2.84), started at the
    home pose, is used instead.
    """
    qb, single = _batch(q, "joints")
    lo, hi = desc.joint_limits
    if check:
        bad = np.argwhere((qb < lo) | (qb > hi))
        if bad.size:
            n, leg = map(int, bad[0])
            raise UnreachableError(f"joint value {qb[n, leg]:.6g} is outside the joint limits "
                                   f"[{lo:.6g}, {hi:.6g}]", None if single else n, None, leg)
    C = _sphere_centres(desc, qb)
    L = desc.L2
    c1, c2, c3 = C[:, 0], C[:, 1], C[:, 2]
    ex = c2 - c1
    d = np.linalg.norm(ex, axis=-1)
    ex = ex / d[:, None]
    t3 = c3 - c1
    i = np.einsum("ni,ni->n", ex, t3)
    ey = t3 - i[:, None] * ex
    j = np.linalg.norm(ey, axis=-1)
    ey = ey / j[:, None]
    ez = cross(ex, ey)
    x = d / 2.0  # equal radii
    y = (i * i + j * j - 2.0 * i * x) / (2.0 * j)
    h2 = L * L - x * x - y * y
    if check:
        bad = np.argwhere(h2 < 0)
        if bad.size:
            n = int(bad[0, 0])
            raise UnreachableError("joint values admit no platform position (rods cannot meet)",
                                   None if single else n)
    h = np.sqrt(np.maximum(h2, 0.0))
    base = c1 + x[:, None] * ex + y[:, None] * ey
    P1, P2 = base + h[:, None] * ez, base - h[:, None] * ez
    # the working mode: below the centres' plane (normal oriented up), as assembly_side
    up = np.where(ez[:, 2:3] < 0, -1.0, 1.0)
    P = np.where(up > 0, P2, P1)
    ill = (j / np.maximum(d, 1e-300) < 1e-6) | (h < 1e-9 * L)
    if np.any(ill):
        for n in np.flatnonzero(ill):
            P[n] = _fk_newton(desc, qb[n], np.asarray(desc.home, float))
    return P[0] if single else P


def _fk_newton(desc, q, P0, tol=1e-14, max_iter=50):
    """Newton on |w_i|² - L2² = 0 for P (3 unknowns), the FK fallback."""
    P = P0.copy()
    for _ in range(max_iter):
        w = rod_vectors(desc, q[None], P[None])[0]
        f = np.einsum("li,li->l", w, w) - desc.L2 ** 2
        step = np.linalg.lstsq(2.0 * w, -f, rcond=None)[0]
        P = P + step
        if np.linalg.norm(step) < tol:
            break
    return P


def velocity_product_rates(desc, q, dq):
    """(P, Ṗ, P̈₀): platform position, velocity and the acceleration at q̈ = 0.

    Used by forward dynamics (s̈ = R q̈ + Ṙ q̇, (4.9)): Ṗ = J_P q̇ with
    J_P = -(∂f/∂P)⁻¹ ∂f/∂q and P̈₀ from differentiating w_i·w_i = L2² twice.
    """
    qb = np.atleast_2d(q)
    dqb = np.atleast_2d(dq)
    P = forward_kinematics(desc, qb, check=False)
    Rz = leg_rotations(desc)
    _, dB, ddB = family(desc).elbow(desc, qb)
    w = rod_vectors(desc, qb, P)
    dBb = np.einsum("lij,nlj->nli", Rz, dB)
    ddBb = np.einsum("lij,nlj->nli", Rz, ddB)
    # w_i·Ṗ = (w_i·B'_i) q̇_i
    rhs = np.einsum("nli,nli->nl", w, dBb) * dqb
    dP = np.linalg.solve(w, rhs[..., None])[..., 0]
    return P, dP, platform_acceleration0(w, dBb, ddBb, dqb, dP)


def platform_acceleration0(w, dBb, ddBb, dq, dP):
    """P̈₀: the platform acceleration at q̈ = 0 (the Ṙq̇ part of (4.9) for P), (N, 3).

    From differentiating w_i·w_i = L2² twice with q̈ = 0:
    w_i·P̈₀ = (w_i·B''_i) q̇_i² − |ẇ_i|², ẇ_i = Ṗ − B'_i q̇_i (base frame).
    """
    dw = dP[:, None, :] - dBb * dq[..., None]
    rhs = np.einsum("nli,nli->nl", w, ddBb) * dq * dq - np.einsum("nli,nli->nl", dw, dw)
    return np.linalg.solve(w, rhs[..., None])[..., 0]
