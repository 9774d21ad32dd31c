"""Independent cross-check of the model-1 plant with MuJoCo (issue 3).

The 3RUS model-1 robot is written again as an MJCF, from the description
alone: three arms on hinges, three rods on universal joints (two hinges at
B_i: about the arm's y, then about the rotated z, so the rod frame is
R_z(α) R_y(ψ) R_z(γ) as in theory §1), the platform on three slide joints (model
1 lets it translate only) and the three spherical joints at D_i as ``connect``
equalities — 12 DOF, 9 constraints, 3 DOF, nothing shared with our code but
the numbers of the description.  The same piecewise-constant torque history
(from a PD run of our Plant at 1 kHz) drives both; the platform paths must
agree to 1e-4 m over 0.5 s.

MuJoCo settings (what it takes to make its soft equalities hard enough):
RK4, timestep 1e-4 s (10 steps per control tick), Newton solver with
tolerance 1e-12; every equality with solref = (2e-4 s, 1) — the smallest time
constant MuJoCo accepts at this step (2 × timestep) — and solimp = (0.9999,
0.9999, 0.001, 0.5, 2), the largest impedance it allows.  With MuJoCo's
defaults (solref 0.02 1, solimp 0.9 0.95) the constraints sag and the
platforms part by ~1e-3 m: that case is a test too, so the tolerance is
known to discriminate.  MuJoCo refuses zero principal inertia, so the arm
and rod get 1e-10 kg·m² about their own axis (0 in the model): the arm never
spins about its axis and the rod's axial rate ψ̇ sin γ contributes
< 1e-8 relative to the rod's transverse inertia.
"""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from delta_core.control import make_controller
from delta_core.dynamics import energies, inverse_dynamics
from delta_core.dynamics.reduced import mixed_state
from delta_core.kinematics import inverse_kinematics
from delta_core.robot import load_robot
from delta_core.sim import Plant, simulate

CONTROL_DT = 1e-3
DURATION = 0.5
TOL_M = 1e-4
STIFF = dict(timestep=1e-4, solref=(2e-4, 1.0), solimp=(0.9999, 0.9999, 0.001, 0.5, 2.0))
MUJOCO_DEFAULTS = dict(timestep=1e-4, solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
AXIAL_INERTIA = 1e-10   # MuJoCo needs positive principal inertia; 0 in model 1


class CirclePath:
    """Horizontal circle P = c + ρ(cos 2πt/T, sin 2πt/T, 0) with exact derivatives."""

    def __init__(self, center, radius, period):
        self.c, self.rho, self.w = np.asarray(center, float), float(radius), 2.0 * math.pi / period

    def evaluate(self, t):
        t = np.asarray(t, float)
        c, s, z = np.cos(self.w * t), np.sin(self.w * t), np.zeros_like(t)
        rho, w = self.rho, self.w
        P = self.c + np.stack((rho * c, rho * s, z), -1)
        dP = np.stack((-rho * w * s, rho * w * c, z), -1)
        ddP = np.stack((-rho * w * w * c, -rho * w * w * s, z), -1)
        return P, dP, ddP


# preset -> (path, start point): the 3RUS reference circle from the thesis start point,
# and circles about home for the other two rotary presets (they have their own
# inertia tensors, Staicu's with a non-zero axial rod inertia and rotated legs)
CASES = {
    "3rus": (CirclePath((0.0, 0.0, -0.7), 0.3, 1.0), (0.31, -0.01, -0.695)),
    "3rus-li-xu": (CirclePath((0.0, 0.0, -0.29), 0.05, 1.0), None),
    "3rus-staicu": (CirclePath((0.0, 0.0, -0.3331), 0.03, 1.0), None),
}


def _num(v):
    return " ".join(repr(float(x)) for x in np.ravel(v))


def _inertia(I):
    I = np.array(I, float)
    I = I + AXIAL_INERTIA * np.diag((np.diag(I) < AXIAL_INERTIA).astype(float))
    return _num([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])


def model1_mjcf(desc, timestep, solref, solimp) -> str:
    """The 3RUS model-1 robot as MJCF, built from the description only."""
    legs, sites, eqs, acts = [], [], [], []
    for i, a in enumerate(desc.alpha):
        legs.append(f"""
    <body name="arm{i}" pos="{_num([desc.R * math.cos(a), desc.R * math.sin(a), 0])}"
          quat="{_num([math.cos(a / 2), 0, 0, math.sin(a / 2)])}">
      <joint name="theta{i}" type="hinge" axis="0 1 0"/>
      <inertial pos="{_num([desc.L1 / 2, 0, 0])}" mass="{desc.m1!r}" fullinertia="{_inertia(desc.I1)}"/>
      <body name="rod{i}" pos="{_num([desc.L1, 0, 0])}">
        <joint name="psi_rel{i}" type="hinge" axis="0 1 0"/>
        <joint name="gamma{i}" type="hinge" axis="0 0 1"/>
        <inertial pos="{_num([desc.L2 / 2, 0, 0])}" mass="{desc.m2!r}" fullinertia="{_inertia(desc.I2)}"/>
        <site name="D{i}" pos="{_num([desc.L2, 0, 0])}"/>
      </body>
    </body>""")
        sites.append(f'<site name="P{i}" pos="{_num([desc.r * math.cos(a), desc.r * math.sin(a), 0])}"/>')
        eqs.append(f'<connect site1="D{i}" site2="P{i}" solref="{_num(solref)}" solimp="{_num(solimp)}"/>')
        acts.append(f'<motor joint="theta{i}" gear="1"/>')
    return f"""<mujoco model="{desc.name}-model1">
  <compiler angle="radian" inertiafromgeom="false" balanceinertia="false"/>
  <option timestep="{timestep!r}" gravity="0 0 {-desc.g!r}" integrator="RK4" solver="Newton"
          tolerance="1e-12" iterations="200">
    <flag contact="disable" energy="enable"/>
  </option>
  <worldbody>{''.join(legs)}
    <body name="platform">
      <joint name="px" type="slide" axis="1 0 0"/>
      <joint name="py" type="slide" axis="0 1 0"/>
      <joint name="pz" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{desc.mp!r}" diaginertia="1e-6 1e-6 1e-6"/>
      {' '.join(sites)}
    </body>
  </worldbody>
  <equality>{''.join(eqs)}</equality>
  <actuator>{''.join(acts)}</actuator>
</mujoco>"""


def to_mujoco(s, ds):
    """Model-1 coordinates [θ | ψ | γ | P] → MuJoCo qpos/qvel (the second hinge angle is ψ − θ)."""
    out = []
    for v in (s, ds):
        x = []
        for i in range(3):
            x += [v[i], v[3 + i] - v[i], v[6 + i]]
        out.append(np.array(x + list(v[9:12])))
    return out


def replay(desc, s0, tau, timestep, solref, solimp, control_dt=CONTROL_DT):
    """Platform path, arm angles and the largest equality violation under a ZOH torque history."""
    m = mujoco.MjModel.from_xml_string(model1_mjcf(desc, timestep, solref, solimp))
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = to_mujoco(s0, np.zeros_like(s0))
    mujoco.mj_forward(m, d)
    n_sub = int(round(control_dt / timestep))
    X, Q, viol = [d.qpos[9:12].copy()], [d.qpos[[0, 3, 6]].copy()], 0.0
    for k in range(len(tau) - 1):
        d.ctrl[:] = tau[k]
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
        X.append(d.qpos[9:12].copy())
        Q.append(d.qpos[[0, 3, 6]].copy())
        viol = max(viol, float(np.abs(d.efc_pos[:d.ne]).max()))
    return np.array(X), np.array(Q), viol


@pytest.fixture(scope="module")
def pd_runs():
    """PD (model 1, text gains) on the exact Plant, 0.5 s at 1 kHz, per preset."""
    out = {}
    for name, (path, P0) in CASES.items():
        desc = load_robot(name)
        res = simulate(desc, make_controller("pd", desc, 1, "text"), path, DURATION, 1.0 / CONTROL_DT,
                       P0=P0, plant=Plant(desc))
        s0 = inverse_kinematics(desc, res.x[:1]).s[0]
        out[name] = (desc, res, s0)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_mujoco_model_has_the_energies_of_model_1(name):
    """Same masses and inertia: T and π of MuJoCo and of model 1 at a moving state agree."""
    desc = load_robot(name)
    path, _ = CASES[name]
    P, dP, _ = path.evaluate(np.array([0.1]))
    q = inverse_kinematics(desc, P, dP).q
    dq = np.array([[1.3, -0.7, 2.1]])                    # any joint rates: ṡ = R q̇ keeps Φṡ = 0
    st = mixed_state(desc, 1, q, dq)
    T, V = energies(desc, 1, st.s, st.ds)
    m = mujoco.MjModel.from_xml_string(model1_mjcf(desc, **STIFF))
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = to_mujoco(st.s[0], st.ds[0])
    mujoco.mj_forward(m, d)
    assert abs(d.energy[1] - T[0]) <= 1e-8 * max(1.0, T[0])
    assert abs(d.energy[0] - V[0]) <= 1e-9 * max(1.0, abs(V[0]))
    assert np.abs(d.efc_pos[:d.ne]).max() < 1e-12         # the state is assembled in MuJoCo too


def test_gravity_holding_torque_of_our_inverse_dynamics_holds_the_mujoco_robot():
    desc = load_robot("3rus")
    P0 = np.array([0.31, -0.01, -0.695])
    tau = np.tile(inverse_dynamics(desc, P0, np.zeros(3), np.zeros(3)).tau, (201, 1))
    s0 = inverse_kinematics(desc, P0[None]).s[0]
    X, _, _ = replay(desc, s0, tau, **STIFF)
    assert np.abs(X - P0).max() < 1e-8
    Xfall, _, _ = replay(desc, s0, 0.9 * tau, **STIFF)   # 10 % less torque: it sags visibly
    assert np.abs(Xfall - P0).max() > 1e-3


@pytest.mark.parametrize("name", list(CASES))
def test_platform_paths_of_mujoco_and_the_plant_agree_within_1e_4_m_over_half_a_second(pd_runs, name):
    desc, res, s0 = pd_runs[name]
    X, Q, viol = replay(desc, s0, res.tau, **STIFF)
    dev = np.linalg.norm(X - res.x, axis=1)
    travel = np.linalg.norm(res.x - res.x[0], axis=1).max()
    print(f"{name}: max platform deviation {dev.max():.3e} m over {DURATION} s "
          f"(travel {travel:.3f} m), max joint deviation {np.abs(Q - res.q).max():.3e} rad, "
          f"MuJoCo equality violation {viol:.2e} m")
    assert travel > 0.05                                 # a real motion, not a robot at rest
    assert dev.max() <= TOL_M
    assert np.abs(Q - res.q).max() <= 1e-4                 # rad; ~TOL_M / L1


def test_the_tolerance_discriminates_model_and_solver_differences(pd_runs):
    """1e-4 m is not loose: halving the rod inertia, or MuJoCo's default soft equalities, exceed it."""
    desc, res, s0 = pd_runs["3rus"]
    lighter = desc.with_(I2=tuple(tuple(0.5 * x for x in row) for row in desc.I2))
    X_i, _, _ = replay(lighter, s0, res.tau, **STIFF)
    X_soft, _, viol_soft = replay(desc, s0, res.tau, **MUJOCO_DEFAULTS)
    dev_i = np.linalg.norm(X_i - res.x, axis=1).max()
    dev_soft = np.linalg.norm(X_soft - res.x, axis=1).max()
    print(f"rod inertia ×0.5: {dev_i:.3e} m; MuJoCo default solref/solimp: {dev_soft:.3e} m "
          f"(equality violation {viol_soft:.2e} m)")
    assert dev_i > 10 * TOL_M
    assert dev_soft > TOL_M
