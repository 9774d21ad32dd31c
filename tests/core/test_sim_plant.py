"""The simulated robot (theory §5): energy, work, constraints, perturbation, disturbance, saturation.

Physics checks, with quantities computed independently of the plant's own code
where it matters: the energy is also evaluated with the reference bodies of
conftest.Ref, the constraints with the thesis's printed equations (velocity constraint by the complex step) (2.18)/(2.49)/
(2.67)/(2.84) written again here, the gravity torque as ∂π/∂q of the reference
potential and the generalized disturbance by virtual work with ∂s/∂q from
finite differences.

Intervals (stated because they matter):
* no gravity (desc.with_(g=0.0)), initial velocity, no torque: 2 s, both robots;
* with gravity the free 3RUS falls through its joint range and reaches a
  near-singular pose after ≈ 0.34 s from rest at home (≈ 0.46 s with the
  initial velocities used here), so that run is 0.25 s; the free 3PUS only
  falls as a whole (sliders and platform together) and is run for 2 s.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics.reduced import mixed_state
from delta_core.errors import InputError
from delta_core.sim import Plant, PlantState, spec_disturbance

HOME = {"3rus": (0.0, 0.0, -0.7), "3pus": (0.0, 0.0, -0.5)}
START = {"3rus": (0.31, -0.01, -0.695), "3pus": (-0.04, -0.01, -0.495)}
# initial joint velocities of the free runs (rad/s or m/s), three robots in lock-step
V0 = {"3rus": np.array([[0.3, -0.2, 0.1], [-0.3, 0.2, -0.1], [0.1, -0.2, 0.3]]),
      "3pus": np.array([[0.05, -0.03, 0.02], [-0.05, 0.03, -0.02], [0.02, -0.03, 0.05]])}


# --------------------------------------------------------------------------- helpers
def spec_constraints(desc, model, s):
    """f(s) of the thesis (2.18)/(2.67) (model 1, 9 rows) or (2.49)/(2.84) (model 2, 3 rows)."""
    s = np.asarray(s)          # float, or complex for the complex-step derivative
    Rr = desc.R - desc.r
    out = []
    for i, al in enumerate(desc.alpha):
        ca, sa = np.cos(al), np.sin(al)
        q = s[i]
        if model == 1:
            a, b = s[3 + i], s[6 + i]
            x, y, z = s[9:12]
            l2 = desc.L2
            if desc.family == "rus":
                rad = Rr + desc.L1 * np.cos(q) + l2 * np.cos(a) * np.cos(b)
                out += [x - rad * ca + l2 * np.sin(b) * sa,
                        y - rad * sa - l2 * np.sin(b) * ca,
                        z + desc.L1 * np.sin(q) + l2 * np.sin(a) * np.cos(b)]
            else:
                out += [x - Rr * ca - l2 * ca * np.cos(a) * np.cos(b) + l2 * sa * np.sin(b),
                        y - Rr * sa - l2 * sa * np.cos(a) * np.cos(b) - l2 * ca * np.sin(b),
                        z + q + l2 * np.sin(a) * np.cos(b)]
        else:
            x, y, z = s[3:6]
            if desc.family == "rus":
                L1 = desc.L1
                out.append(desc.L2 ** 2 - (ca * Rr + L1 * ca * np.cos(q) - x) ** 2
                           - (sa * Rr + L1 * sa * np.cos(q) - y) ** 2 - (L1 * np.sin(q) + z) ** 2)
            else:
                out.append(desc.L2 ** 2 - (ca * Rr - x) ** 2 - (sa * Rr - y) ** 2 - (q + z) ** 2)
    return np.array(out)


def independent_drift(desc, model, s, ds, h=1e-20):
    """(max |f(s)|, max |Φ_s ṡ|), Φ_s ṡ = d f(s + ε ṡ)/dε by the complex step (exact to rounding)."""
    f = spec_constraints(desc, model, s)
    fd = spec_constraints(desc, model, np.asarray(s, complex) + 1j * h * np.asarray(ds)).imag / h
    return np.abs(f).max(), np.abs(fd).max()


def ref_energy(ref, desc, model, s, ds):
    return ref.kinetic(desc, model, s, ds) + ref.potential(desc, model, s)


def ref_gravity_torque(ref, desc, model, q, h=1e-6):
    """ḡ = ∂π(s(q))/∂q of the reference potential."""
    g = np.zeros(3)
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        sp = mixed_state(desc, model, q + e, np.zeros(3)).s[0]
        sm = mixed_state(desc, model, q - e, np.zeros(3)).s[0]
        g[j] = (ref.potential(desc, model, sp) - ref.potential(desc, model, sm)) / (2 * h)
    return g


def ds_dq(desc, model, q, h=1e-6):
    """∂s/∂q (n, 3) by central differences of the closed-form coordinates."""
    cols = []
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        cols.append((mixed_state(desc, model, q + e, np.zeros(3)).s[0]
                     - mixed_state(desc, model, q - e, np.zeros(3)).s[0]) / (2 * h))
    return np.stack(cols, 1)


def free_run(plant, q0, v0, duration, dt, tau=None, check_pose=True):
    """Step a batch from (q0, v0) with a constant torque; returns the list of states."""
    st = PlantState(0.0, np.tile(q0, (v0.shape[0], 1)), v0.astype(float))
    tau = np.zeros_like(st.q) if tau is None else np.broadcast_to(tau, st.q.shape)
    states = [st]
    for _ in range(int(round(duration / dt))):
        st = plant.step(st, tau, dt)
        if check_pose:
            plant.check_configuration(st)   # the run must stay clear of singular poses
        states.append(st)
    return states


def _row(st, k):
    return PlantState(st.t, st.q[k], st.dq[k])


# --------------------------------------------------------------------------- energy
@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("method,dt", (("rk4", 0.005), ("adaptive", 0.25)))
def test_energy_conserved_without_gravity_over_2s(ref, name, method, dt):
    d = load_robot(name).with_(g=0.0)
    plant = Plant(d, method=method)
    q0 = plant.initial_state(HOME[name]).q
    states = free_run(plant, q0, V0[name], 2.0, dt)
    E = np.array([plant.energy(s) for s in states])          # (n, 3)
    rel = np.abs(E - E[0]).max(0) / E[0]
    assert np.all(rel < 1e-6), f"relative energy change {rel}"
    # the motion is not trivial: the joints moved
    assert np.abs(states[-1].q - states[0].q).max() > 0.05 * (1.0 if name == "3rus" else 0.1)
    # the same energy from the independent reference bodies at a few checkpoints
    for st in states[:: max(1, len(states) // 4)]:
        s, ds = plant.coordinates(_row(st, 0))
        assert ref_energy(ref, d, 1, s, ds) == pytest.approx(E[0, 0], rel=1e-6)


@pytest.mark.parametrize("name,duration", (("3rus", 0.25), ("3pus", 2.0)))
def test_energy_conserved_with_gravity(ref, name, duration):
    """T + π constant to 1e-6 of the kinetic energy gained (stricter than of |E|)."""
    d = load_robot(name)
    plant = Plant(d)
    q0 = plant.initial_state(HOME[name]).q
    states = free_run(plant, q0, V0[name], duration, 0.002)
    E = np.array([plant.energy(s) for s in states])
    T = np.array([[ref.kinetic(d, 1, *plant.coordinates(_row(s, k))) for k in range(3)]
                  for s in states[:: max(1, len(states) // 10)]])
    scale = T.max(0)
    rel = np.abs(E - E[0]).max(0) / scale
    assert np.all(rel < 1e-6), f"energy change relative to the kinetic energy {rel}"
    # gravity did work: kinetic energy grew well beyond the initial one
    assert np.all(scale > 2.0 * T[0])
    s, ds = plant.coordinates(_row(states[-1], 1))
    assert ref_energy(ref, d, 1, s, ds) == pytest.approx(E[-1, 1], abs=1e-6 * scale[1])


@pytest.mark.parametrize("name,offset,duration", (("3rus", (0.8, -0.5, 0.3), 0.5), ("3pus", (1.0, -2.0, 0.5), 0.35)))  # 3PUS: a rod nears horizontal (conditioning > 1e3) at 0.42 s
def test_work_of_a_constant_torque_equals_the_energy_change(ref, name, offset, duration):
    """∫ τ·q̇ dt = τ·(q(t) − q(0)) for constant τ, = ΔE (gravity included).

    τ = the static torque at the start (ḡ of the reference potential) plus an
    offset, so the robot is driven by the offset, not in free fall; the error
    is compared with the kinetic energy and the work, whichever is larger.
    """
    d = load_robot(name)
    plant = Plant(d)
    q0 = plant.initial_state(START[name]).q
    tau = ref_gravity_torque(ref, d, 1, q0) + np.array(offset, float)
    states = free_run(plant, q0, np.zeros((1, 3)), duration, 0.002, tau=tau)
    E = np.array([plant.energy(s)[0] for s in states])
    W = np.array([tau @ (s.q[0] - q0) for s in states])
    T = np.array([ref.kinetic(d, 1, *plant.coordinates(_row(s, 0))) for s in states[::25]])
    scale = max(np.abs(W).max(), T.max())
    err = np.abs(E - E[0] - W).max() / scale
    assert err < 1e-6, f"work-energy mismatch {err:.3g} (relative)"
    assert T.max() > 1e-3   # the torque did measurable work


# --------------------------------------------------------------------------- constraints
@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("model", (1, 2))
def test_constraint_drift_stays_below_1e_8(name, model):
    d = load_robot(name).with_(g=0.0)
    plant = Plant(d, model=model)
    q0 = plant.initial_state(HOME[name]).q
    states = free_run(plant, q0, V0[name][:1], 1.0, 0.005)
    worst_f = worst_v = 0.0
    for st in states[::10]:
        f, v = plant.constraint_residual(st)
        s, ds = plant.coordinates(_row(st, 0))
        fi, vi = independent_drift(d, model, s, ds)
        worst_f, worst_v = max(worst_f, f, fi), max(worst_v, v, vi)
    assert worst_f <= 1e-8 and worst_v <= 1e-8, (worst_f, worst_v)


def test_independent_constraints_do_detect_a_violation():
    """The independent check above can fail: a shifted platform violates (2.18)."""
    d = load_robot("3rus")
    plant = Plant(d)
    st = plant.initial_state(HOME["3rus"])
    s, ds = plant.coordinates(st)
    assert independent_drift(d, 1, s, ds)[0] < 1e-12
    s2 = s.copy()
    s2[11] += 1e-6
    assert independent_drift(d, 1, s2, ds)[0] > 5e-7


# --------------------------------------------------------------------------- perturbed plant
@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("model", (1, 2))
def test_perturbed_plant_needs_1_2_times_the_static_torque(ref, name, model):
    d = load_robot(name)
    nominal, scaled = Plant(d, model=model), Plant(d, model=model, scale=1.2)
    for P in (HOME[name], START[name]):
        q = nominal.initial_state(P).q[None]
        z = np.zeros_like(q)
        g = ref_gravity_torque(ref, d, model, q[0])
        free = np.abs(nominal.acceleration(0.0, q, z, np.zeros(3))).max()   # free-fall acceleration
        assert free > 1.0
        assert np.abs(nominal.acceleration(0.0, q, z, g)).max() < 1e-6 * free
        assert np.abs(scaled.acceleration(0.0, q, z, 1.2 * g)).max() < 1e-6 * free
        # the nominal holding torque no longer holds the heavier robot
        assert np.abs(scaled.acceleration(0.0, q, z, g)).max() > 0.1 * free


@pytest.mark.parametrize("name", ("3rus", "3pus"))
def test_scaled_plant_under_scaled_torque_moves_like_the_nominal_one(name):
    d = load_robot(name)
    rng = np.random.default_rng(3)
    nominal, scaled = Plant(d), Plant(d, scale=1.2)
    q = np.stack([nominal.initial_state(P).q for P in (HOME[name], START[name])])
    dq = rng.normal(scale=0.5 if name == "3rus" else 0.05, size=q.shape)
    tau = rng.normal(scale=2.0, size=q.shape)
    np.testing.assert_allclose(scaled.acceleration(0.0, q, dq, 1.2 * tau), nominal.acceleration(0.0, q, dq, tau),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("model", (1, 2))
def test_disturbance_enters_as_virtual_work(ref, name, model):
    """Plant.perturbed at rest is held by 1.2 ḡ + (∂s/∂q)ᵀ d(t) (d̄ = Rᵀ d, (4.11))."""
    d = load_robot(name)
    plant = Plant.perturbed(d, model=model)
    t = 0.3   # sin 20t, cos 20t both well away from 0
    dist = spec_disturbance(d)(t)
    assert dist.shape == (12,)
    amp = 1.0 / 3.0 if name == "3pus" else 1.0
    np.testing.assert_allclose(dist[:2], amp * np.array([np.sin(20 * t), np.cos(20 * t)]))
    d_model = dist if model == 1 else dist[np.r_[0:3, 9:12]]
    q = plant.initial_state(START[name]).q
    hold = 1.2 * ref_gravity_torque(ref, d, model, q) + ds_dq(d, model, q).T @ d_model
    z = np.zeros((1, 3))
    free = np.abs(plant.acceleration(t, q[None], z, np.zeros(3))).max()
    assert np.abs(plant.acceleration(t, q[None], z, hold)).max() < 1e-6 * free
    no_dist = 1.2 * ref_gravity_torque(ref, d, model, q)
    assert np.abs(plant.acceleration(t, q[None], z, no_dist)).max() > 1e-3 * free


def _lockstep_vs_separate(name, steps=20, dt=1e-3):
    d = load_robot(name)
    both = Plant.exact_and_perturbed(d)
    exact, pert = Plant(d), Plant.perturbed(d)
    q0 = exact.initial_state(START[name]).q
    tau = np.array([0.5, -0.2, 0.1])
    sb = PlantState(0.0, np.stack([q0, q0]), np.zeros((2, 3)))
    se = sp = PlantState(0.0, q0, np.zeros(3))
    for _ in range(steps):
        sb, se, sp = both.step(sb, tau, dt), exact.step(se, tau, dt), pert.step(sp, tau, dt)
    return sb, se, sp


@pytest.mark.parametrize("name", ("3rus", "3pus"))
def test_exact_row_of_the_lockstep_plant_matches_the_exact_plant(name):
    sb, se, _ = _lockstep_vs_separate(name)
    np.testing.assert_allclose(sb.q[0], se.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sb.dq[0], se.dq, rtol=0, atol=1e-11)
    assert np.abs(sb.q[0] - sb.q[1]).max() > 1e-6   # the two rows really differ


@pytest.mark.parametrize("name", ("3rus", "3pus"))
def test_perturbed_row_of_the_lockstep_plant_matches_the_perturbed_plant(name):
    sb, _, sp = _lockstep_vs_separate(name)
    np.testing.assert_allclose(sb.q[1], sp.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(sb.dq[1], sp.dq, rtol=0, atol=1e-11)


# --------------------------------------------------------------------------- saturation, bad input
def test_torque_saturation_clips_each_joint():
    d = load_robot("3rus")
    lim = Plant(d, torque_limit=2.0)
    free = Plant(d)
    st = free.initial_state(START["3rus"])
    big = np.array([5.0, -5.0, 1.0])
    a = lim.step(st, big, 1e-3)
    b = free.step(st, np.array([2.0, -2.0, 1.0]), 1e-3)
    c = free.step(st, big, 1e-3)
    np.testing.assert_allclose(a.dq, b.dq, rtol=0, atol=1e-14)
    assert np.abs(a.dq - c.dq).max() > 1e-4
    per_joint = Plant(d, torque_limit=(1.0, 10.0, 0.5))
    np.testing.assert_allclose(per_joint.step(st, big, 1e-3).dq,
                               free.step(st, np.array([1.0, -5.0, 0.5]), 1e-3).dq, rtol=0, atol=1e-14)


def test_plant_refuses_bad_parameters_and_inputs():
    d = load_robot("3rus")
    for kw in (dict(torque_limit=-1.0), dict(scale=0.0), dict(scale=float("nan")), dict(substeps=0),
               dict(method="euler"), dict(model=3)):
        with pytest.raises(InputError):
            Plant(d, **kw)
    p = Plant(d)
    st = p.initial_state(START["3rus"])
    with pytest.raises(InputError, match="torque"):
        p.step(st, np.array([0.0, np.nan, 0.0]), 1e-3)
    with pytest.raises(InputError, match="dt"):
        p.step(st, np.zeros(3), 0.0)
    with pytest.raises(InputError, match="disturbance"):
        Plant(d, disturbance=lambda t: np.zeros(5)).acceleration(0.0, st.q[None], st.dq[None], np.zeros(3))


# --------------------------------------------------------------------------- singular configurations
# A state of the free 3RUS (gravity, no torque) reached from rest-at-home-plus-velocity by the
# adaptive plant (t = 0.5 s of such a run): well conditioned here (active 107, passive 25), it
# runs into a forward (type-2) singularity ~50 ms later (passive conditioning → ∞ at ≈ 0.57 s).
INTO_SINGULARITY = PlantState(0.0, np.array([1.9304183075821653, 2.382032626814294, 2.1437024604143224]),
                              np.array([2.953835920059123, 0.33588035218881546, 7.074096596893269]))


def _refused_or_energy_kept(plant, steps, dt):
    """Step the free robot; a typed refusal is fine, otherwise T + π must be conserved."""
    from delta_core.errors import SingularityError

    st = INTO_SINGULARITY
    plant.check_configuration(st)
    E0 = plant.energy(st)
    worst = 0.0
    try:
        for _ in range(steps):
            st = plant.step(st, np.zeros(3), dt)
            worst = max(worst, abs(plant.energy(st) - E0))
    except SingularityError:
        return None
    return worst


def test_rk4_plant_refuses_a_forward_singularity_or_conserves_energy():
    worst = _refused_or_energy_kept(Plant(load_robot("3rus")), 80, 1e-3)
    assert worst is None or worst < 1e-3, f"energy changed by {worst:.4g} J without an error"


def test_adaptive_plant_refuses_a_forward_singularity_promptly():
    import signal

    class Hung(Exception):
        pass

    def alarm(*_):
        raise Hung()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, 5.0)      # a correct refusal takes well under a second
    try:
        worst = _refused_or_energy_kept(Plant(load_robot("3rus"), method="adaptive"), 1, 0.1)
    except Hung:
        pytest.fail("Plant.step(method='adaptive') still running after 5 s for 0.1 s of motion")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, old)
    assert worst is None or worst < 1e-3, f"energy changed by {worst:.4g} J without an error"
