"""Dynamics of both models: matrices, multiplier elimination, inverse dynamics (theory §2, §4).

``MODELS[1]`` (rigid rods, 12 coordinates) and ``MODELS[2]`` (point masses,
6 coordinates) expose the same functions: ``constraints``, ``constraint_jacobian``,
``constraint_jacobian_dot``, ``bodies`` and ``coordinates``.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import ModuleType

import numpy as np

from ..errors import InputError
from ..kinematics import IKResult, inverse_kinematics
from . import bodies as _b
from . import model1, model2, newton_euler

MODELS: dict[int, ModuleType] = {1: model1, 2: model2}


def get_model(model: int) -> ModuleType:
    try:
        return MODELS[int(model)]
    except (KeyError, ValueError, TypeError):
        raise InputError("model", f"must be 1 (rigid rods) or 2 (point masses), got {model!r}") from None


@dataclass(frozen=True)
class Matrices:
    """M, C, g and Φ_s of one model at a batch of states (leading axis N)."""

    M: np.ndarray
    C: np.ndarray
    g: np.ndarray
    Phi: np.ndarray


def matrices(desc, model: int, s, ds) -> Matrices:
    """M(s) (2.4), C(s, ṡ) (2.5), g(s) and Φ_s(s) of model 1 or 2."""
    mod = get_model(model)
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    b = mod.bodies(desc, s, ds)
    return Matrices(_b.mass_matrix(b), _b.coriolis_matrix(b, ds), _b.gravity_vector(b),
                    mod.constraint_jacobian(desc, s))


def projection(desc, model: int, s, Phi=None):
    """R(s) = [E; −Φ_z⁻¹ Φ_a] (3.24), (N, n, 3); Rᵀ Φ_sᵀ = 0 (3.25)."""
    mod = get_model(model)
    s = np.atleast_2d(s)
    Phi = mod.constraint_jacobian(desc, s) if Phi is None else Phi
    Rz = -np.linalg.solve(Phi[:, :, 3:], Phi[:, :, :3])
    eye = np.broadcast_to(np.eye(3), (s.shape[0], 3, 3))
    return np.concatenate((eye, Rz), axis=1)


def projection_dot(desc, model: int, s, ds, R=None, Phi=None):
    """Ṙ = [0; −Φ_z⁻¹ Φ̇_s R] (from d/dt(Φ_s R) = 0), (N, n, 3)."""
    mod = get_model(model)
    s, ds = np.atleast_2d(s), np.atleast_2d(ds)
    Phi = mod.constraint_jacobian(desc, s) if Phi is None else Phi
    R = projection(desc, model, s, Phi) if R is None else R
    dPhi = mod.constraint_jacobian_dot(desc, s, ds)
    lower = -np.linalg.solve(Phi[:, :, 3:], dPhi @ R)
    return np.concatenate((np.zeros((s.shape[0], 3, 3)), lower), axis=1)


@dataclass(frozen=True)
class InverseDynamicsResult:
    """Actuator torques/forces τ_a (N, 3) along a trajectory, with its kinematics.

    ``lam`` (N, m) are the constraint multipliers λ of (2.20) (the joint
    reaction forces of the cut joints) when asked for, else None.
    """

    model: int
    tau: np.ndarray
    ik: IKResult
    lam: np.ndarray | None = None

    @property
    def max_abs(self) -> np.ndarray:
        """max |τ_i| per joint."""
        return np.abs(self.tau).max(axis=0)

    @property
    def spread(self) -> np.ndarray:
        """dτ_i = max τ_i − min τ_i per joint (the thesis's figure of merit)."""
        return self.tau.max(axis=0) - self.tau.min(axis=0)


def inverse_dynamics_state(desc, model: int, s, ds, dds, multipliers: bool = False,
                           method: str = "legs"):
    """τ_a = Rᵀ (M s̈ + C ṡ + g) (3.29) at given states; optionally λ.

    λ solves Φ_zᵀ λ = −Q_z (the rows of the dependent coordinates carry no
    actuator), so that M s̈ + C ṡ + g + Φ_sᵀ λ = [τ_a; 0] (2.20).
    ``method="legs"`` (default) evaluates this per leg without forming the
    matrices (newton_euler); ``"matrices"`` builds Q from the body Jacobians
    and solves with the dense Φ_z — slower, kept as the reference route.
    """
    mod = get_model(model)
    s, ds, dds = np.atleast_2d(s), np.atleast_2d(ds), np.atleast_2d(dds)
    if method == "legs":
        f = newton_euler.model1_tau if int(model) == 1 else newton_euler.model2_tau
        return f(desc, s, ds, dds, multipliers)
    if method != "matrices":
        raise InputError("method", f"must be 'legs' or 'matrices', got {method!r}")
    Q = _b.generalized_force(mod.bodies(desc, s, ds), ds, dds)
    Phi = mod.constraint_jacobian(desc, s)
    lam = -np.linalg.solve(np.swapaxes(Phi[:, :, 3:], 1, 2), Q[:, 3:, None])[..., 0]
    tau = Q[:, :3] + np.einsum("nki,nk->ni", Phi[:, :, :3], lam)
    return (tau, lam) if multipliers else tau


def inverse_dynamics(desc, P, dP, ddP, model: int = 1, multipliers: bool = False) -> InverseDynamicsResult:
    """Inverse dynamics of a platform trajectory (theory §4): IK → s, ṡ, s̈ → (3.29).

    P, dP, ddP: (N, 3) or (3,).  Unreachable or near-singular samples are
    refused by the IK (typed error naming the sample) before anything else.
    """
    if np.ndim(P) == 2 and len(P) > CHUNK:
        return _chunked(desc, P, dP, ddP, model, multipliers)
    ik = inverse_kinematics(desc, P, dP, ddP)
    single = np.ndim(ik.q) == 1
    ikb = ik if not single else IKResult(*(np.atleast_1d(getattr(ik, f))[None] for f in ik.__dataclass_fields__))
    s, ds, dds = get_model(model).coordinates(desc, ikb)
    tau, lam = inverse_dynamics_state(desc, model, s, ds, dds, multipliers=True)
    if single:
        return InverseDynamicsResult(int(model), tau[0], ik, lam[0] if multipliers else None)
    return InverseDynamicsResult(int(model), tau, ik, lam if multipliers else None)


CHUNK = 8192   # cache-sized temporaries: measured ~1.3x faster than one 1e5-sample batch


def _chunked(desc, P, dP, ddP, model, multipliers):
    """inverse_dynamics over blocks; an error names the sample of the whole trajectory."""
    from ..errors import KinematicsError
    P, dP, ddP = (np.asarray(a, dtype=float) for a in (P, dP, ddP))
    if not (P.shape == np.shape(dP) == np.shape(ddP)):
        raise InputError("trajectory", f"point, velocity and acceleration must have the same shape, "
                         f"got {P.shape}, {np.shape(dP)}, {np.shape(ddP)}")
    parts = []
    for a in range(0, len(P), CHUNK):
        try:
            parts.append(inverse_dynamics(desc, P[a:a + CHUNK], dP[a:a + CHUNK], ddP[a:a + CHUNK],
                                          model, multipliers))
        except KinematicsError as exc:
            if exc.sample is not None:
                exc = type(exc)(exc.reason, exc.sample + a, exc.point, exc.leg)
            raise exc from None
        except InputError as exc:
            if exc.sample is not None:
                exc = InputError(exc.what, exc.reason, exc.sample + a)
            raise exc from None
    ik = IKResult(*(np.concatenate([getattr(r.ik, f) for r in parts]) for f in IKResult.__dataclass_fields__))
    tau = np.concatenate([r.tau for r in parts])
    lam = np.concatenate([r.lam for r in parts]) if multipliers else None
    return InverseDynamicsResult(int(model), tau, ik, lam)


def energies(desc, model: int, s, ds):
    """(kinetic T, potential π) of the model at given states, (N,) each."""
    b = get_model(model).bodies(desc, np.atleast_2d(s), np.atleast_2d(ds))
    return _b.kinetic_energy(b, np.atleast_2d(ds)), _b.potential_energy(b)


def inverse_dynamics_point(desc, P, dP, ddP, model: int = 1) -> np.ndarray:
    """τ_a of ONE platform sample (3,): IK + (3.29) in one compiled call (a few µs).

    Same refusals as ``inverse_dynamics`` (unreachable, joint limits, other
    assembly mode, near-singular, non-finite); the numpy route where numba is missing
    (``dynamics.backend`` chooses).
    """
    from .backend import backend
    from .compiled_id import _model
    return backend(desc, _model(model)).inverse_dynamics_point(P, dP, ddP)
