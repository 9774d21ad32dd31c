"""The thesis's literal Baumgarte plant (delta_core.sim.baumgarte) against the minimal-coordinate Plant.

Both integrate the same mechanics: the minimal plant the 3-coordinate ODE
(4.12) with closed-form dependent coordinates, the literal one the
24-state DAE with D⁻¹ and Baumgarte's 2α, β² terms.  Fed the same ZOH torque
history from the same start, their platform paths must agree to the
integration accuracy (stated bounds below); the drift of each is printed and
bounded: ~1e-16 for the minimal plant (by construction), the integration
error level for the literal one.  The stabilisation itself is checked
against its analytic law: every f_k obeys f̈ + 2α ḟ + β² f = 0 exactly
(f̈ = Φ_s s̈ + Φ̇_s ṡ), so an initial violation must decay like
e^{−αt}(f₀ cos ωt + (α f₀/ω) sin ωt), ω = √(β² − α²).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from delta_core.control import make_controller
from delta_core.dynamics import get_model, inverse_dynamics
from delta_core.errors import InputError, SingularityError, UnreachableError
from delta_core.robot import load_robot
from delta_core.sim import Plant, simulate
from delta_core.sim.baumgarte import (ALPHA_EXACT, ALPHA_PERTURBED, BETA_EXACT, BETA_PERTURBED,
                                      BaumgartePlant, BaumgarteState)
from delta_core.sim.baumgarte import simulate as simulate_literal

DT = 1e-3
DURATION = 0.1
P0 = (0.31, -0.01, -0.695)          # theory §4.3 start point of the 3RUS
AGREE_M = 1e-8                      # platform, literal (rtol 1e-7) vs Plant (RK4 at 1 kHz, ~1e-10 itself)
AGREE_RAD = 1e-8


class Circle:
    """The 3RUS reference circle P = (0.3 cos 2πt, 0.3 sin 2πt, −0.7), T = 1 s."""

    def evaluate(self, t):
        t = np.asarray(t, float)
        w = 2.0 * math.pi
        c, s, z = np.cos(w * t), np.sin(w * t), np.zeros_like(t)
        return (np.stack((0.3 * c, 0.3 * s, z - 0.7), -1), np.stack((-0.3 * w * s, 0.3 * w * c, z), -1),
                np.stack((-0.3 * w * w * c, -0.3 * w * w * s, z), -1))


@pytest.fixture(scope="module")
def desc():
    return load_robot("3rus")


def _run(desc, plant, duration=DURATION):
    return simulate(desc, make_controller("pd", desc, 1, "text"), Circle(), duration, 1.0 / DT,
                    P0=P0, plant=plant)


def _replay(literal, res):
    st = literal.initial_state(res.x[0])
    X, Q, F, V = [literal.platform(st)], [st.q.copy()], [], []
    for k in range(len(res.t) - 1):
        st = literal.step(st, res.tau[k], DT)
        X.append(literal.platform(st))
        Q.append(st.q.copy())
        f, v = literal.constraint_residual(st)
        F.append(f)
        V.append(v)
    return np.array(X), np.array(Q), max(F), max(V), st


CASES = {
    "exact model 1": (lambda d: Plant(d), lambda d: BaumgartePlant(d, rtol=1e-7, atol=1e-9)),
    "perturbed model 1": (lambda d: Plant.perturbed(d), lambda d: BaumgartePlant.perturbed(d, rtol=1e-7, atol=1e-9)),
    "exact model 2": (lambda d: Plant(d, model=2), lambda d: BaumgartePlant(d, model=2, rtol=1e-7, atol=1e-9)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_literal_and_minimal_plants_agree_on_the_same_torque_history(desc, case):
    make_plant, make_literal = CASES[case]
    res = _run(desc, make_plant(desc))
    literal = make_literal(desc)
    X, Q, f_max, v_max, st = _replay(literal, res)
    dev = np.linalg.norm(X - res.x, axis=1).max()
    travel = np.linalg.norm(res.x - res.x[0], axis=1).max()
    print(f"{case}: max platform deviation {dev:.2e} m, joints {np.abs(Q - res.q).max():.2e} rad "
          f"(travel {travel:.3f} m, {st.nfev} RHS evaluations); drift literal |f| ≤ {f_max:.1e}, "
          f"|Φṡ| ≤ {v_max:.1e}; minimal |f| ≤ {res.residual_f.max():.1e}, |Φṡ| ≤ {res.residual_v.max():.1e}")
    assert travel > 1e-3
    assert dev <= AGREE_M
    assert np.abs(Q - res.q).max() <= AGREE_RAD
    # drift: the minimal plant holds f = 0, Φṡ = 0 to rounding; the literal one to its integration error
    assert res.residual_f.max() <= 1e-13 and res.residual_v.max() <= 1e-12
    assert f_max <= 1e-9 and v_max <= 1e-6


@pytest.mark.parametrize("alpha,beta,t_end,n", [(ALPHA_EXACT, BETA_EXACT, 0.008, 16),
                                               (ALPHA_PERTURBED, BETA_PERTURBED, 0.1, 20)])
def test_constraint_violation_decays_by_baumgartes_law(desc, alpha, beta, t_end, n):
    """f̈ + 2αḟ + β²f = 0 for every row: compare f(t) with the analytic solution."""
    literal = BaumgartePlant(desc, alpha=alpha, beta=beta, rtol=1e-9, atol=1e-12)
    st = literal.initial_state(P0)
    s0 = st.s.copy()
    s0[9] += 1e-4                    # shift the platform: every leg's f_x row is violated
    st = BaumgarteState(0.0, s0, np.zeros_like(s0))
    mod = get_model(1)
    f0 = mod.constraints(desc, s0)[0]
    assert np.abs(f0).max() > 5e-5
    tau = inverse_dynamics(desc, np.array(P0), np.zeros(3), np.zeros(3)).tau
    w = math.sqrt(beta ** 2 - alpha ** 2)
    h = t_end / n
    worst = 0.0
    for k in range(1, n + 1):
        st = literal.step(st, tau, h)
        t = k * h
        f_exact = math.exp(-alpha * t) * (f0 * math.cos(w * t) + alpha * f0 / w * math.sin(w * t))
        f = mod.constraints(desc, st.s)[0]
        worst = max(worst, np.abs(f - f_exact).max())
    print(f"α = {alpha:g}: max |f − f_analytic| = {worst:.2e} (|f0| = {np.abs(f0).max():.1e}); "
          f"f(t_end) = {np.abs(f).max():.2e}")
    assert worst <= 1e-6 * np.abs(f0).max()
    assert np.abs(f).max() < 0.05 * np.abs(f0).max()          # and it did decay


def test_literal_closed_loop_harness_matches_the_lead_harness(desc):
    res = _run(desc, Plant(desc), 0.03)
    lit = simulate_literal(desc, make_controller("pd", desc, 1, "text"), Circle(), 0.03, 1.0 / DT,
                           P0=P0, plant=BaumgartePlant(desc, rtol=1e-7, atol=1e-9))
    assert lit.t.shape == res.t.shape and lit.x.shape == res.x.shape and lit.tau.shape == res.tau.shape
    assert np.abs(lit.x - res.x).max() <= AGREE_M
    assert np.abs(lit.tau - res.tau).max() <= 1e-5          # N·m: torques from states 1e-8 apart
    s = lit.summary(0.0)
    assert s["max_constraint_residual"] <= 1e-6
    assert np.all(lit.residual_f[1:] > 0)                   # the literal plant really drifts (not 0 by construction)


def test_bad_inputs_get_clear_errors(desc):
    lit = BaumgartePlant(desc)
    st = lit.initial_state(P0)
    with pytest.raises(InputError, match="torque"):
        lit.step(st, [np.nan, 0.0, 0.0], DT)
    with pytest.raises(InputError, match="dt"):
        lit.step(st, [0.0, 0.0, 0.0], 0.0)
    with pytest.raises(InputError, match="state"):
        lit.step(BaumgarteState(0.0, np.full(12, np.inf), np.zeros(12)), [0.0, 0.0, 0.0], DT)
    with pytest.raises(InputError, match="method"):
        BaumgartePlant(desc, method="euler")
    with pytest.raises(InputError, match="alpha"):
        BaumgartePlant(desc, alpha=-1.0)
    with pytest.raises(InputError, match="model"):
        BaumgartePlant(desc, model=3)
    with pytest.raises(InputError, match="max_evaluations"):
        BaumgartePlant(desc, max_evaluations=0)
    with pytest.raises(SingularityError, match="more than 5 evaluations"):
        BaumgartePlant(desc, max_evaluations=5).step(st, [0.0, 0.0, 0.0], DT)
    with pytest.raises(UnreachableError):
        lit.initial_state((0.0, 0.0, -5.0))
    # a rod along the leg-frame y axis (γ = π/2): Φ_z is singular, the literal D⁻¹ cannot be formed
    s = st.s.copy()
    s[6] = math.pi / 2
    with pytest.raises(SingularityError, match="singular configuration"):
        lit.step(BaumgarteState(0.0, s, np.zeros(12)), [0.0, 0.0, 0.0], DT)
