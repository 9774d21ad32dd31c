"""The thesis's "improved Newton–Raphson" trajectory IK (§3.1.3, (3.14)–(3.19)).

Unknowns q are the coordinates that depend on the platform point x = P:
all nine (θ, ψ, γ) of model 1, or the three active joints of model 2.  At t_0
a guess is refined by Newton steps Δq = −J_q⁻¹ f until ‖Δq‖ < ε; at each next
sample the solution is predicted with the second-order Taylor step
q̃ = q_k + q̇_k Δt + ½ q̈_k Δt² (3.14), q̇ and q̈ from (3.4) and (3.6), and then
corrected by Newton steps.  The error measure e(t_k) = f(q_k, x_k) (3.18) is
reported for every sample with the iteration count.

This is the literal sample-by-sample algorithm; ``inverse_kinematics`` (closed
form, batched) is the fast route, and the tests check both agree.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError, KinematicsError, SingularityError
from . import inverse_kinematics
from .constraints import LAYOUTS


@dataclass(frozen=True)
class NewtonIKResult:
    """Per-sample solution: s, ṡ, s̈ in the model's layout, ‖f‖, Newton iterations."""

    model: int
    s: np.ndarray
    ds: np.ndarray
    dds: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray


def _layout(model):
    try:
        mod = LAYOUTS[int(model)]
    except (KeyError, ValueError, TypeError):
        raise InputError("model", f"must be 1 (rigid rods) or 2 (point masses), got {model!r}") from None
    n = mod.n_coords
    xcols = np.arange(n - 3, n)
    qcols = np.arange(0, n - 3)
    return mod, qcols, xcols


def trajectory_ik(desc, t, P, dP, ddP, model: int = 1, guess=None, tol: float = 1e-13,
                  max_iter: int = 30, dense_inverse: bool = False) -> NewtonIKResult:
    """Solve f(q, x(t_k)) = 0 along a sampled trajectory (see module docstring).

    ``guess``: the unknowns at t_0 (default: the closed-form solution at the
    robot's home pose, i.e. a different pose that Newton must walk from).
    ``dense_inverse`` forms J_q⁻¹ explicitly as the thesis's Matlab does.
    Raises KinematicsError naming the sample where Newton does not converge.
    """
    mod, qc, xc = _layout(model)
    t = np.asarray(t, dtype=float)
    P, dP, ddP = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (P, dP, ddP))
    N = t.shape[0]
    if not (P.shape == dP.shape == ddP.shape == (N, 3)):
        raise InputError("trajectory", f"t, P, dP, ddP must have N = {N} samples of 3 values")
    for name, a in (("t", t), ("P", P), ("dP", dP), ("ddP", ddP)):
        if not np.all(np.isfinite(a)):
            raise InputError(name, "contains a non-finite value", int(np.argwhere(~np.isfinite(a.reshape(N, -1)))[0, 0]))
    n = mod.n_coords
    if guess is None:
        home = inverse_kinematics(desc, np.asarray(desc.home, dtype=float))
        guess = home.s if model == 1 else home.s[np.r_[0:3, 9:12]]
        guess = np.asarray(guess)[qc]
    s = np.zeros((N, n))
    ds = np.zeros((N, n))
    dds = np.zeros((N, n))
    res = np.zeros(N)
    its = np.zeros(N, dtype=int)
    q = np.array(guess, dtype=float)
    solve = (lambda A, b: np.linalg.inv(A) @ b) if dense_inverse else np.linalg.solve
    for k in range(N):
        sk = np.empty(n)
        sk[xc] = P[k]
        it = 0
        while True:
            sk[qc] = q
            f = mod.constraints(desc, sk)[0]
            J = mod.constraint_jacobian(desc, sk)[0]
            Jq = J[:, qc]
            try:
                dq_step = -solve(Jq, f)
            except np.linalg.LinAlgError:
                raise SingularityError("constraint Jacobian J_q is singular", k, P[k]) from None
            if not np.all(np.isfinite(dq_step)):
                raise SingularityError("constraint Jacobian J_q is singular", k, P[k])
            q = q + dq_step
            it += 1
            if np.linalg.norm(dq_step) < tol or it >= max_iter:
                break
        sk[qc] = q
        f = mod.constraints(desc, sk)[0]
        res[k] = np.linalg.norm(f)
        if not res[k] < 1e-9:
            raise KinematicsError(f"Newton did not converge (|f| = {res[k]:.3g} after {it} steps)", k, P[k])
        J = mod.constraint_jacobian(desc, sk)[0]
        Jq, Jx = J[:, qc], J[:, xc]
        qd = -solve(Jq, Jx @ dP[k])                                   # (3.4)
        sdk = np.empty(n)
        sdk[qc], sdk[xc] = qd, dP[k]
        Jdot = mod.constraint_jacobian_dot(desc, sk, sdk)[0]
        qdd = -solve(Jq, Jdot @ sdk + Jx @ ddP[k])                    # (3.6)
        s[k], ds[k] = sk, sdk
        dds[k, qc], dds[k, xc] = qdd, ddP[k]
        its[k] = it
        if k + 1 < N:
            h = t[k + 1] - t[k]
            q = q + qd * h + 0.5 * qdd * h * h                        # (3.14)
    return NewtonIKResult(int(model), s, ds, dds, res, its)
