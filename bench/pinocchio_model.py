"""Model 1 of a 3RUS / 3PUS written again for Pinocchio: a third, independent inverse-dynamics engine.

Built from the robot description alone (nothing of ``delta_core`` but the
numbers of the description): each leg is a kinematic tree hanging from the
base, the platform is a fourth tree, and the three spherical joints at D_i
are cut into loop-closure constraints.

Per leg i (leg frame = base frame turned by α_i about z, origin at A_i =
A_z(α_i)(R, 0, 0)):

* 3RUS: a revolute joint about the leg-frame y axis (θ_i; the arm frame has
  x along the arm, so B = A + L1 R_y(θ) x̂), arm body m1, I1 about its centre
  at L1/2 along x;  3PUS: a prismatic joint along −z (d_i > 0 down), slider
  body m1 without rotational inertia;
* at B_i a universal joint written as two revolute joints, about y then about
  the turned z (the rod frame is R_y(ψ) R_z(γ) in the leg frame, as in the
  core's model 1), rod body m2, I2 about its centre at L2/2 along the rod.
  For the 3RUS the first rod joint sits on the arm, so its Pinocchio
  coordinate is the *relative* angle ψ − θ; the generalized force on θ is
  the same (the universal joint carries no torque either way).

The platform is a translation joint (3 DOF) off the universe, mass mp.
Loop closures: the rod tip (L2 along the rod) coincides with the platform
point P + A_z(α_i)(r, 0, 0): 3 rows per leg, 9 in all, Jacobian
J_c = J_tip − J_platform (translation rows, world-aligned) from Pinocchio's
frame Jacobians.

Constrained inverse dynamics: with τ_free = rnea(q, v, a) (the generalized
forces that would produce a if the tree were free), the actuator forces and
the 9 constraint forces solve the one 12×12 system

    [Sᵀ  J_cᵀ] [τ_a; λ] = τ_free,

S selecting the three actuated joints.  Pinocchio (pip ``pin``) is a
test/bench dependency only; the core never imports it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin


@dataclass(frozen=True)
class PinocchioDelta:
    """A Pinocchio model of one robot with what the constrained inverse dynamics needs."""

    model: pin.Model
    rus: bool
    tips: tuple        # frame ids of the three rod tips
    anchors: tuple     # frame ids of the three platform points D_i
    actuated: tuple    # velocity indices of the three actuated joints


def _inertia(m, com, I):
    return pin.Inertia(float(m), np.asarray(com, float), np.asarray(I, float))


def build(desc) -> PinocchioDelta:
    """The Pinocchio model of model 1 of ``desc`` (family rus or pus)."""
    # an independent engine builds its own joints: a revolute arm or a prismatic slider, by the
    # actuator kind the family declares (delta_core.kinematics.<family>.ACTUATOR_KIND)
    rotary = desc.kinematics.ACTUATOR_KIND == "rotary"
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.0, 0.0, -desc.g]), np.zeros(3))
    I1 = np.array(desc.I1, float) if rotary else np.zeros((3, 3))
    I2 = np.array(desc.I2, float)
    tips, actuated = [], []
    for i, alpha in enumerate(desc.alpha):
        Rz = pin.utils.rotate("z", alpha)
        base = pin.SE3(Rz, Rz @ np.array([desc.R, 0.0, 0.0]))
        if rotary:
            j = model.addJoint(0, pin.JointModelRY(), base, f"theta{i + 1}")
            model.appendBodyToJoint(j, _inertia(desc.m1, (0.5 * desc.L1, 0, 0), I1), pin.SE3.Identity())
            elbow = pin.SE3(np.eye(3), np.array([desc.L1, 0.0, 0.0]))
        else:
            j = model.addJoint(0, pin.JointModelPrismaticUnaligned(np.array([0.0, 0.0, -1.0])), base,
                               f"d{i + 1}")
            model.appendBodyToJoint(j, _inertia(desc.m1, (0, 0, 0), np.zeros((3, 3))), pin.SE3.Identity())
            elbow = pin.SE3.Identity()
        actuated.append(model.joints[j].idx_v)
        ju = model.addJoint(j, pin.JointModelRY(), elbow, f"rod{i + 1}_y")
        jr = model.addJoint(ju, pin.JointModelRZ(), pin.SE3.Identity(), f"rod{i + 1}_z")
        model.appendBodyToJoint(jr, _inertia(desc.m2, (0.5 * desc.L2, 0, 0), I2), pin.SE3.Identity())
        tips.append(model.addFrame(pin.Frame(f"tip{i + 1}", jr, 0,
                                             pin.SE3(np.eye(3), np.array([desc.L2, 0.0, 0.0])),
                                             pin.FrameType.OP_FRAME)))
    jp = model.addJoint(0, pin.JointModelTranslation(), pin.SE3.Identity(), "platform")
    model.appendBodyToJoint(jp, _inertia(desc.mp, (0, 0, 0), np.zeros((3, 3))), pin.SE3.Identity())
    anchors = []
    for i, alpha in enumerate(desc.alpha):
        D = pin.utils.rotate("z", alpha) @ np.array([desc.r, 0.0, 0.0])
        anchors.append(model.addFrame(pin.Frame(f"anchor{i + 1}", jp, 0, pin.SE3(np.eye(3), D),
                                                pin.FrameType.OP_FRAME)))
    return PinocchioDelta(model, rotary, tuple(tips), tuple(anchors), tuple(actuated))


def from_core(robot: PinocchioDelta, s, ds, dds):
    """Pinocchio (q, v, a) from the core's model-1 coordinates s = [q_a | ψ | γ | P] (12,) each.

    Per leg the Pinocchio order is (actuator, rod about y, rod about z); for
    the 3RUS the rod-about-y coordinate is relative to the arm (ψ − θ).
    """
    def one(x):
        x = np.asarray(x, float)
        out = np.empty(12)
        for i in range(3):
            out[3 * i] = x[i]
            out[3 * i + 1] = x[3 + i] - (x[i] if robot.rus else 0.0)
            out[3 * i + 2] = x[6 + i]
        out[9:12] = x[9:12]
        return out
    return one(s), one(ds), one(dds)


def closure_jacobian(robot: PinocchioDelta, data) -> np.ndarray:
    """J_c (9, 12): rod tip minus platform point, translation rows, world-aligned (after computeJointJacobians)."""
    model = robot.model
    rows = []
    for tip, anc in zip(robot.tips, robot.anchors):
        Jt = pin.getFrameJacobian(model, data, tip, pin.LOCAL_WORLD_ALIGNED)[:3]
        Ja = pin.getFrameJacobian(model, data, anc, pin.LOCAL_WORLD_ALIGNED)[:3]
        rows.append(Jt - Ja)
    return np.vstack(rows)


def closure_errors(robot: PinocchioDelta, data, q, v, a):
    """(position, velocity, acceleration) residuals of the loop closures, (9,) each, by Pinocchio alone."""
    model = robot.model
    pin.forwardKinematics(model, data, q, v, a)
    pin.updateFramePlacements(model, data)
    pos, vel, acc = [], [], []
    for tip, anc in zip(robot.tips, robot.anchors):
        pos.append(data.oMf[tip].translation - data.oMf[anc].translation)
        vel.append(pin.getFrameVelocity(model, data, tip, pin.LOCAL_WORLD_ALIGNED).linear
                   - pin.getFrameVelocity(model, data, anc, pin.LOCAL_WORLD_ALIGNED).linear)
        acc.append(pin.getFrameClassicalAcceleration(model, data, tip, pin.LOCAL_WORLD_ALIGNED).linear
                   - pin.getFrameClassicalAcceleration(model, data, anc, pin.LOCAL_WORLD_ALIGNED).linear)
    return np.concatenate(pos), np.concatenate(vel), np.concatenate(acc)


def constrained_inverse_dynamics(robot: PinocchioDelta, data, q, v, a, multipliers: bool = False):
    """τ_a (3,) of the closed chain: rnea, the closure Jacobian, one 12×12 solve (module docstring).

    ``data`` is a ``robot.model.createData()`` reused between calls.
    """
    model = robot.model
    tau_free = pin.rnea(model, data, q, v, a)
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    A = np.empty((12, 12))
    A[:, 3:] = closure_jacobian(robot, data).T
    A[:, :3] = 0.0
    for k, iv in enumerate(robot.actuated):
        A[iv, k] = 1.0
    x = np.linalg.solve(A, tau_free)
    return (x[:3], x[3:]) if multipliers else x[:3]


def check_sizes(robot: PinocchioDelta) -> None:
    """12 coordinates, 12 velocities: the layout ``from_core`` writes."""
    if not (robot.model.nq == robot.model.nv == 12):
        raise ValueError(f"expected nq = nv = 12, got {robot.model.nq}, {robot.model.nv}")

