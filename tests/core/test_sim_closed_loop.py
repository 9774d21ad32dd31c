"""Closed-loop runs (theory §6, issue 3): control at 1 kHz with zero-order hold, plant at rest at
the thesis start points P(0), desired circles of §6 (tests/core/conftest_paths.py).

Runs are shared between tests (module-scoped cache).  Each 2 s run drives two
robots in lock-step: row 0 the exact plant (model 1, no disturbance), row 1
the perturbed plant (M, C, g × 1.2 and the §4.3 disturbance), from
``Plant.exact_and_perturbed`` (whose rows are checked against the separate
plants in test_sim_plant.py).

Checked against physics:
* tracking after 1 s (PD text/model 1/exact; SMC and RBF-SMC tuned/model 2/perturbed);
* no chattering: in the last second the torque changes from tick to tick by at
  most 1.25 × the tick-to-tick change of the *ideal* torque, i.e. the inverse
  dynamics of that plant along the desired path (1.2 τ_ID + Rᵀ d for the
  perturbed plant); a switching term would add jumps of order 2 K_S;
* the torque spikes at the start and afterwards stays within 5 % of the ideal
  torque's peak;
* PD's error equation ë + K_D ė + K_P e = 0 against its analytic solution from
  e(0), ė(0) = −q̇ᵈ(0), and the deviation being the ZOH's (first order in the
  control period: halving the period halves it);
* the RBF-SMC Lyapunov function V = ½ vᵀM̄v + ½‖W‖²_F non-increasing on a run
  with the design model equal to the plant;
* constraint drift ≤ 1e-8, also with the thesis's sphere constraints written here.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest_paths import FixedPoint, spec_path

from delta_core import load_robot
from delta_core.control import PD, load_gains, make_controller
from delta_core.dynamics import inverse_dynamics
from delta_core.dynamics.reduced import mixed_matrices, mixed_state
from delta_core.errors import InputError, UnreachableError
from delta_core.sim import Plant, default_start, simulate, spec_disturbance

ROBOTS = ("3rus", "3pus")
DURATION_S = 2.0
CHATTER_FACTOR = 1.25      # max |Δτ| per tick ≤ this × that of the ideal torque (last second)
EXACT, PERTURBED = 0, 1


_CACHE: dict = {}


def run(name, controller, design_model, gains, duration=DURATION_S, rate_hz=1000.0, lockstep=True):
    key = (name, controller, design_model, gains, duration, rate_hz, lockstep)
    if key not in _CACHE:
        d = load_robot(name)
        ctl = make_controller(controller, d, design_model, gains)
        plant = Plant.exact_and_perturbed(d) if lockstep else Plant(d)
        _CACHE[key] = simulate(d, ctl, spec_path(name), duration, rate_hz=rate_hz, plant=plant)
    return _CACHE[key]


@pytest.fixture(scope="module", autouse=True)
def _drop_cache():
    yield
    _CACHE.clear()


def ideal_torque(name, t, perturbed):
    """Torque that makes the plant follow the desired path exactly (inverse dynamics, model 1)."""
    d = load_robot(name)
    P, dP, ddP = spec_path(name).evaluate(t)
    idr = inverse_dynamics(d, P, dP, ddP, model=1)
    if not perturbed:
        return idr.tau
    R = mixed_state(d, 1, idr.ik.q, idr.ik.dq).R
    dist = np.stack([spec_disturbance(d)(tt) for tt in t])
    return 1.2 * idr.tau + np.einsum("nki,nk->ni", R, dist)


def _png(path, panels, title):
    """A PNG of stacked panels [(ylabel, t, {label: y}, log)], for the README."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.6 * len(panels)), sharex=True)
    for ax, (ylabel, t, curves, log) in zip(np.atleast_1d(axes), panels):
        for label, y in curves.items():
            ls = "--" if label.startswith("analytic") else "-"
            ax.plot(t, y, ls, label=label, lw=1.2)
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, ncol=3)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    assert path.exists() and path.stat().st_size > 10_000


def _report(record_property, **figures):
    figures = {k: float(v) for k, v in figures.items()}   # plain floats: xdist serialises them
    for k, v in figures.items():
        record_property(k, v)
    print(" ".join(f"{k}={v:.4g}" for k, v in figures.items()))


# --------------------------------------------------------------------------- tracking
@pytest.mark.parametrize("name", ROBOTS)
def test_pd_text_gains_model_1_tracks_the_exact_plant_within_1e_4_m_after_1_s(record_property, name):
    res = run(name, "pd", 1, "text")
    exact, pert = res.case(EXACT).summary(1.0), res.case(PERTURBED).summary(1.0)
    _report(record_property, max_platform_error_m=exact["max_platform_error"],
            perturbed_max_platform_error_m=pert["max_platform_error"],
            peak_torque=exact["max_abs_torque"])
    assert exact["max_platform_error"] <= 1e-4
    # reaching the circle is not trivial: the start is ~1 cm off the path at rest
    assert np.linalg.norm(res.case(EXACT).x[0] - res.case(EXACT).xd[0]) > 5e-3


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("controller", ("smc", "rbf-smc"))
def test_tuned_sliding_mode_model_2_holds_the_perturbed_plant_within_1e_4_m(record_property, name, controller):
    res = run(name, controller, 2, "tuned")
    exact, pert = res.case(EXACT).summary(1.0), res.case(PERTURBED).summary(1.0)
    _report(record_property, perturbed_max_platform_error_m=pert["max_platform_error"],
            exact_max_platform_error_m=exact["max_platform_error"],
            peak_torque=pert["max_abs_torque"])
    assert pert["max_platform_error"] <= 1e-4
    assert exact["max_platform_error"] <= 1e-4


@pytest.mark.parametrize("name", ROBOTS)
@pytest.mark.parametrize("controller", ("smc", "rbf-smc"))
def test_tuned_sliding_mode_does_not_chatter(record_property, name, controller):
    res = run(name, controller, 2, "tuned")
    sel = res.t >= 1.0 - 1e-12
    for row, perturbed in ((EXACT, False), (PERTURBED, True)):
        tau = res.case(row).tau
        ideal = ideal_torque(name, res.t[sel], perturbed)
        dtau = np.abs(np.diff(tau[sel], axis=0)).max()
        dideal = np.abs(np.diff(ideal, axis=0)).max()
        peak_t = res.t[np.argmax(np.abs(tau).max(axis=1))]
        peak_late = np.abs(tau[sel]).max()
        _report(record_property, **{f"row{row}_max_tick_dtau": dtau, f"row{row}_ideal_tick_dtau": dideal,
                                    f"row{row}_bound": CHATTER_FACTOR * dideal,
                                    f"row{row}_peak_torque": np.abs(tau).max(),
                                    f"row{row}_peak_torque_last_s": peak_late})
        assert dtau <= CHATTER_FACTOR * dideal, f"row {row}: Δτ {dtau:.4g} vs ideal {dideal:.4g} per tick"
        # spike at the start (initial error), smooth afterwards: the ideal torque's size
        assert peak_t < 0.1
        assert abs(peak_late - np.abs(ideal).max()) <= 0.05 * np.abs(ideal).max()


def test_sign_switching_does_chatter_and_the_measure_sees_it(record_property):
    """The thesis's remark (§4.2.2.3): sign(v) chatters; (2/π)arctan(v) does not (test above)."""
    d = load_robot("3rus")
    g = load_gains("smc", d, 2, "tuned")
    ctl = make_controller("smc", d, 2, dict(k_pd=g.k_pd.tolist(), k_s=g.k_s.tolist(), lam=g.lam.tolist(),
                                            switching="sign"))
    res = simulate(d, ctl, spec_path("3rus"), 0.4, plant=Plant(d))
    sel = res.t >= 0.2 - 1e-12
    dtau = np.abs(np.diff(res.tau[sel], axis=0)).max()
    dideal = np.abs(np.diff(ideal_torque("3rus", res.t[sel], False), axis=0)).max()
    _report(record_property, sign_max_tick_dtau=dtau, ideal_tick_dtau=dideal)
    assert dtau > 100 * CHATTER_FACTOR * dideal
    assert dtau > g.k_s.min()          # jumps of the order of 2 K_S


@pytest.mark.parametrize("name", ROBOTS)
def test_constraint_drift_stays_below_1e_8_in_closed_loop(name):
    d = load_robot(name)
    for key in (("pd", 1, "text"), ("smc", 2, "tuned"), ("rbf-smc", 2, "tuned")):
        res = run(name, *key)
        assert res.residual_f.max() <= 1e-8 and res.residual_v.max() <= 1e-8, key
        # the thesis's sphere constraints (2.49)/(2.84) on the recorded joints and platform
        for row in (EXACT, PERTURBED):
            c = res.case(row)
            Rr = d.R - d.r
            for i, al in enumerate(d.alpha):
                ca, sa = np.cos(al), np.sin(al)
                q = c.q[:, i]
                if d.family == "rus":
                    f = (d.L2 ** 2 - (ca * (Rr + d.L1 * np.cos(q)) - c.x[:, 0]) ** 2
                         - (sa * (Rr + d.L1 * np.cos(q)) - c.x[:, 1]) ** 2 - (d.L1 * np.sin(q) + c.x[:, 2]) ** 2)
                else:
                    f = d.L2 ** 2 - (ca * Rr - c.x[:, 0]) ** 2 - (sa * Rr - c.x[:, 1]) ** 2 - (q + c.x[:, 2]) ** 2
                assert np.abs(f).max() <= 1e-8 * d.L2 ** 2, (key, row, i)


# --------------------------------------------------------------------------- PD error equation
def _pd_analytic(name, res):
    """e(t) of the simulation and of ë + K_D ė + K_P e = 0 from e(0), ė(0) = −q̇ᵈ(0)."""
    g = load_gains("pd", load_robot(name), 1, "text")
    c = res.case(EXACT) if res.q.ndim == 3 else res
    e = c.q - c.qd
    e0, de0 = e[0], c.dq[0] - c.dqd[0]
    assert np.allclose(c.dq[0], 0.0)          # at rest: ė(0) = −q̇ᵈ(0)
    disc = np.sqrt(g.kd ** 2 - 4.0 * g.kp)     # overdamped for both text sets
    r1, r2 = (-g.kd + disc) / 2.0, (-g.kd - disc) / 2.0
    B = (de0 - r1 * e0) / (r2 - r1)
    A = e0 - B
    ea = A * np.exp(np.outer(c.t, r1)) + B * np.exp(np.outer(c.t, r2))
    return e, ea, np.abs(e0).max()


# measured at 1 kHz: max deviation / max|e(0)| = 0.047 (3RUS), 0.0058 (3PUS), at t ≈ 0.04–0.08 s,
# where the fast pole (−91 s⁻¹, −43 s⁻¹) makes q̈ change most within a held tick; after 0.5 s
# the residual is the ZOH's steady forced error (4.7e-5 rad, 8.4e-6 m)
PD_DEV_BOUND = {"3rus": 0.07, "3pus": 0.01}
PD_LATE_BOUND = {"3rus": 3e-3, "3pus": 1e-3}


@pytest.mark.parametrize("name", ROBOTS)
def test_pd_error_follows_the_analytic_solution_of_its_error_equation(record_property, plot_dir, name):
    res = run(name, "pd", 1, "text")
    e, ea, e0 = _pd_analytic(name, res)
    jn = load_robot(name).joint_names
    _png(plot_dir / f"pd_error_equation_{name}.png",
         [("e [rad or m]", res.t, {**{f"sim {jn[j]}": e[:, j] for j in range(3)},
                                   **{f"analytic {jn[j]}": ea[:, j] for j in range(3)}}, False),
          ("|e − e_analytic|", res.t, {jn[j]: np.abs(e - ea)[:, j] + 1e-16 for j in range(3)}, True)],
         f"{name}: PD (text gains, model 1) on the exact plant, 1 kHz ZOH vs ë + K_D ė + K_P e = 0")
    dev = np.abs(e - ea).max() / e0
    late = np.abs(e - ea)[res.t > 0.5].max() / e0
    _report(record_property, relative_deviation=dev, relative_deviation_after_0_5s=late,
            analytic_peak_rel=np.abs(ea).max() / e0)
    assert dev <= PD_DEV_BOUND[name]
    assert late <= PD_LATE_BOUND[name]


@pytest.mark.parametrize("name", ROBOTS)
def test_pd_error_equation_deviation_is_first_order_in_the_control_period(record_property, name):
    """Halving the ZOH period halves the deviation: it is the sampling's, not the model's."""
    window = 0.15
    devs = []
    for rate in (1000.0, 2000.0):
        res = run(name, "pd", 1, "text", duration=window, rate_hz=rate, lockstep=False)
        e, ea, e0 = _pd_analytic(name, res)
        devs.append(np.abs(e - ea).max() / e0)
    ratio = devs[1] / devs[0]
    _report(record_property, deviation_1kHz=devs[0], deviation_2kHz=devs[1], ratio=ratio)
    assert 0.4 <= ratio <= 0.6


# --------------------------------------------------------------------------- RBF-SMC Lyapunov function
V_TOL = 1e-9   # allowed per-tick increase of V, relative to V(0)


@pytest.mark.parametrize("name", ROBOTS)
def test_rbf_lyapunov_function_does_not_increase(record_property, plot_dir, name):
    """V = ½ vᵀM̄v + ½‖W‖²_F with design model 1 on the exact plant (the theorem's setting).

    V at tick k pairs the state at t_k with the weights recorded at t_k (after
    that tick's update, i.e. W integrated up to t_k).
    """
    d = load_robot(name)
    res = run(name, "rbf-smc", 1, "text", duration=1.0, lockstep=False)
    g = load_gains("rbf-smc", d, 1, "text")
    v = (res.dq - res.dqd) + g.lam * (res.q - res.qd)
    M = mixed_matrices(d, 1, res.q, res.dq)[0]
    W = res.weights
    V = 0.5 * np.einsum("ni,nij,nj->n", v, M, v) + 0.5 * (W ** 2).sum(axis=(1, 2))
    dV = np.diff(V)
    _png(plot_dir / f"rbf_lyapunov_{name}.png",
         [("V", res.t, {"V = ½vᵀM̄v + ½‖W‖²": V, "½vᵀM̄v": V - 0.5 * (W ** 2).sum(axis=(1, 2)),
                        "½‖W‖²": np.where(W.any(axis=(1, 2)), 0.5 * (W ** 2).sum(axis=(1, 2)), np.nan)}, True)],
         f"{name}: RBF-SMC (text gains, model 1) on the exact plant")
    _report(record_property, V0=V[0], V_end=V[-1], max_dV_rel=dV.max() / V[0], max_abs_W=np.abs(W).max())
    assert dV.max() <= V_TOL * V[0], f"V increased by {dV.max():.3g} (V0 = {V[0]:.3g}) at t = {res.t[np.argmax(dV)]}"
    assert V[-1] < 1e-3 * V[0]               # it did go down
    assert np.abs(W).max() > 1e-4            # and the network did learn something


@pytest.mark.parametrize("name", ROBOTS)
def test_recorded_weights_follow_the_weight_law_along_a_run(name):
    """ΔW per tick = −η dt v σᵀ (column i moves along −η σ_i v), from the recorded states."""
    d = load_robot(name)
    res = run(name, "rbf-smc", 2, "tuned")
    g = load_gains("rbf-smc", d, 2, "tuned")
    for row in (EXACT, PERTURBED):
        c = res.case(row)
        v = (c.dq - c.dqd) + g.lam * (c.q - c.qd)
        sig = np.exp(-((v - g.c) ** 2) / g.chi ** 2)
        dt = np.diff(c.t)
        dW = np.diff(c.weights, axis=0)
        expected = -g.eta * dt[:, None, None] * v[1:, :, None] * sig[1:, None, :]
        np.testing.assert_allclose(dW, expected, rtol=0, atol=1e-12 * np.abs(expected).max())
        np.testing.assert_array_equal(c.weights[0], 0.0)


# --------------------------------------------------------------------------- refusals
class CountingPD(PD):
    """A real PD controller that counts its updates (to see that nothing ran)."""

    calls = 0

    def update(self, t, desired, measured):
        CountingPD.calls += 1
        return super().update(t, desired, measured)


class LeavesTheWorkspace:
    """The 3RUS circle until t = 0.5 s, then a point 5 m below the base."""

    def evaluate(self, t):
        P, dP, ddP = spec_path("3rus").evaluate(t)
        late = np.atleast_1d(t) >= 0.5 - 1e-12
        P[late] = (0.0, 0.0, -5.0)
        dP[late] = 0.0
        ddP[late] = 0.0
        return P, dP, ddP


def test_unreachable_desired_path_is_refused_before_anything_runs():
    d = load_robot("3rus")
    CountingPD.calls = 0
    with pytest.raises(UnreachableError) as exc:
        simulate(d, CountingPD(d), LeavesTheWorkspace(), 1.0)
    assert CountingPD.calls == 0
    assert exc.value.sample == 500          # t = 0.5 s at 1 kHz
    assert exc.value.point[2] == pytest.approx(-5.0)


def test_simulate_refuses_bad_arguments():
    d = load_robot("3rus")
    ctl = make_controller("pd", d)
    hold = FixedPoint((0.0, 0.0, -0.7))
    for dur, rate in ((0.0, 1000.0), (-1.0, 1000.0), (1.0, 0.0), (float("nan"), 1000.0), (1.0, float("inf"))):
        with pytest.raises(InputError):
            simulate(d, ctl, hold, dur, rate_hz=rate)
    with pytest.raises(UnreachableError):
        simulate(d, ctl, hold, 0.01, P0=(0.0, 0.0, -3.0))
    assert default_start(d) == (0.31, -0.01, -0.695)


def test_saturated_plant_records_and_applies_the_clipped_torque():
    """With torque_limit the run records the torque actually applied (theory §9), clipped per joint."""
    d = load_robot("3rus")
    free = simulate(d, make_controller("pd", d), spec_path("3rus"), 0.03, plant=Plant(d))
    clipped = simulate(d, make_controller("pd", d), spec_path("3rus"), 0.03, plant=Plant(d, torque_limit=20.0))
    assert np.abs(free.tau).max() > 40.0                     # the start spike exceeds the limit
    assert np.abs(clipped.tau).max() == pytest.approx(20.0)
    np.testing.assert_array_equal(clipped.tau[0], np.clip(free.tau[0], -20.0, 20.0))
    assert np.abs(clipped.q[-1] - free.q[-1]).max() > 1e-4  # and the clipped torque is what moved it
