"""Kinematics of both families checked against the thesis and against independent routes.

* the appendix check value (theory §1);
* the closed-form IK against a Newton solve of the nine model-1 constraints
  written here (not the library's Newton);
* FK ∘ IK = identity on random reachable points of every preset;
* Φ_s, Φ̇_s against finite differences, the IK rates against the constraint
  rate equations and against finite differences of the IK along a path, the
  velocity / acceleration maps (3.4), (3.6) formed here from Φ_s;
* the projection R (3.24): Rᵀ Φ_sᵀ = 0 and R q̇_a = ṡ;
* the thesis's trajectory Newton IK (3.14)–(3.19): residual ≤ 1e-12;
* every bad-input path: typed errors naming sample, point and leg, never NaN.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from delta_core import load_robot, preset_names
from delta_core.dynamics import get_model, model1, model2, projection, projection_dot
from delta_core.errors import InputError, KinematicsError, SingularityError, UnreachableError
from delta_core.kinematics import check_pose, forward_kinematics, inverse_kinematics

PRESETS = ("3rus", "3pus", "3rus-li-xu", "3rus-staicu")
# half-widths (xy, z) of a box around home that contains the workspace we sample
BOX = {"3rus": (0.5, 0.35), "3pus": (0.15, 0.3), "3rus-li-xu": (0.18, 0.3), "3rus-staicu": (0.15, 0.16)}


def reachable_points(desc, n, seed):
    """n random points around home that the IK accepts (rejection sampling)."""
    rng = np.random.default_rng(seed)
    hx, hz = BOX[desc.name]
    home = np.array(desc.home)
    out = []
    while len(out) < n:
        P = home + rng.uniform(-1, 1, 3) * np.array([hx, hx, hz])
        try:
            check_pose(desc, P)
        except KinematicsError:
            continue
        out.append(P)
    return np.array(out)


@pytest.fixture(scope="module")
def robots():
    return {name: load_robot(name) for name in PRESETS}


def test_presets_listed():
    assert set(PRESETS) <= set(preset_names())


# ----------------------------------------------------------------------------- thesis value

def test_thesis_check_value_3rus():
    """Appendix check value at P = (0.3, 0, -0.7) with the Bảng 1.2 parameters (theory §1)."""
    ik = inverse_kinematics(load_robot("3rus"), np.array([0.3, 0.0, -0.7]))
    np.testing.assert_allclose(ik.q, [-0.2348, 0.8105, 0.8105], atol=1e-4)
    np.testing.assert_allclose(ik.s[3:6], [1.8465, 2.4499, 2.4499], atol=1e-4)
    np.testing.assert_allclose(ik.s[6:9], [0.0, -0.3308, 0.3308], atol=1e-4)
    np.testing.assert_allclose(ik.s[9:12], [0.3, 0.0, -0.7], atol=0)
    assert ik.residual <= 1e-14


def test_thesis_check_value_satisfies_printed_constraints():
    """The printed constraints (2.18), typed in here, vanish at the thesis value."""
    d = load_robot("3rus")
    s = inverse_kinematics(d, np.array([0.3, 0.0, -0.7])).s
    th, ps, ga, (x, y, z) = s[0:3], s[3:6], s[6:9], s[9:12]
    f = []
    for i, a in enumerate(d.alpha):
        k = d.R - d.r + d.L1 * math.cos(th[i]) + d.L2 * math.cos(ps[i]) * math.cos(ga[i])
        f += [x - k * math.cos(a) + d.L2 * math.sin(ga[i]) * math.sin(a),
              y - k * math.sin(a) - d.L2 * math.sin(ga[i]) * math.cos(a),
              z + d.L1 * math.sin(th[i]) + d.L2 * math.sin(ps[i]) * math.cos(ga[i])]
    assert np.abs(f).max() < 1e-14


# ----------------------------------------------------------------------------- closed form vs Newton

def _newton_model1(desc, P, z0, tol=1e-14, max_iter=50):
    """Newton on the 9 model-1 constraints for the 9 joint coordinates z = (q, a, b), P fixed."""
    z = z0.copy()
    for it in range(max_iter):
        s = np.concatenate((z, P))
        f = model1.constraints(desc, s)[0]
        J = model1.constraint_jacobian(desc, s)[0][:, :9]
        step = np.linalg.solve(J, -f)
        z = z + step
        if np.linalg.norm(step) < tol * (1.0 + np.linalg.norm(z)):
            break
    return z, it + 1


@pytest.mark.parametrize("name", PRESETS)
def test_closed_form_equals_newton_on_model1_constraints(robots, name):
    d = robots[name]
    rng = np.random.default_rng(11)
    for P in reachable_points(d, 12, seed=PRESETS.index(name)):
        ik = inverse_kinematics(d, P)
        guess = ik.s[:9] + rng.normal(0.0, 0.03, 9)
        z, its = _newton_model1(d, P, guess)
        assert its < 50
        np.testing.assert_allclose(ik.s[:9], z, atol=1e-10, rtol=0)
        assert ik.residual <= 1e-12
        assert np.abs(model1.constraints(d, np.concatenate((z, P)))).max() < 1e-13


@pytest.mark.parametrize("name", PRESETS)
def test_model2_constraints_vanish_at_closed_form(robots, name):
    """The minimal constraint |D_i - B_i| = L2 ((2.49)/(2.84)) holds at the IK solution."""
    d = robots[name]
    P = reachable_points(d, 50, seed=5)
    ik = inverse_kinematics(d, P)
    s2 = np.concatenate((ik.q, P), axis=1)
    assert np.abs(model2.constraints(d, s2)).max() < 1e-13 * d.L2 ** 2 * 10


# ----------------------------------------------------------------------------- FK

@pytest.mark.parametrize("name", PRESETS)
def test_fk_inverts_ik(robots, name):
    d = robots[name]
    P = reachable_points(d, 200, seed=3)
    q = inverse_kinematics(d, P).q
    P2 = forward_kinematics(d, q)
    np.testing.assert_allclose(P2, P, atol=1e-10, rtol=0)
    # and back: IK(FK(q)) = q
    np.testing.assert_allclose(inverse_kinematics(d, P2).q, q, atol=1e-9, rtol=0)


_DESCS = {}


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(PRESETS), u=st.tuples(*[st.floats(-1.0, 1.0)] * 3))
def test_fk_ik_round_trip_property(name, u):
    """Hypothesis: any accepted point of any preset comes back through IK then FK."""
    d = _DESCS.setdefault(name, load_robot(name))
    hx, hz = BOX[name]
    P = np.array(d.home) + np.array(u) * np.array([hx, hx, hz])
    try:
        q = inverse_kinematics(d, P).q
    except KinematicsError:
        assume(False)
    np.testing.assert_allclose(forward_kinematics(d, q), P, atol=1e-10, rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_fk_single_and_batch_agree(robots, name):
    d = robots[name]
    P = reachable_points(d, 5, seed=8)
    q = inverse_kinematics(d, P).q
    batch = forward_kinematics(d, q)
    for k in range(5):
        single = forward_kinematics(d, q[k])
        assert single.shape == (3,)
        np.testing.assert_allclose(single, batch[k], atol=1e-14, rtol=0)


# ----------------------------------------------------------------------------- Jacobians

def _random_states(d, model, n, seed, ds_scale=1.0):
    """States near valid poses (slightly off the manifold: Φ is defined everywhere)."""
    rng = np.random.default_rng(seed)
    P = reachable_points(d, n, seed)
    ik = inverse_kinematics(d, P)
    s = ik.s if model == 1 else np.concatenate((ik.q, P), axis=1)
    s = s + rng.normal(0, 0.01, s.shape)
    ds = rng.normal(0, ds_scale, s.shape)
    return s, ds


@pytest.mark.parametrize("name", ["3rus", "3pus", "3rus-staicu"])
@pytest.mark.parametrize("model", [1, 2])
def test_constraint_jacobian_matches_finite_differences(robots, name, model):
    d = robots[name]
    mod = get_model(model)
    s, _ = _random_states(d, model, 6, seed=21)
    n = s.shape[1]
    h = 1e-6
    for sk in s:
        J = mod.constraint_jacobian(d, sk)[0]
        Jfd = np.stack([(mod.constraints(d, sk + h * e)[0] - mod.constraints(d, sk - h * e)[0]) / (2 * h)
                        for e in np.eye(n)], axis=1)
        assert J.shape == (mod.N_CONSTRAINTS, n)
        np.testing.assert_allclose(J, Jfd, atol=1e-8, rtol=0)


@pytest.mark.parametrize("name", ["3rus", "3pus", "3rus-li-xu"])
@pytest.mark.parametrize("model", [1, 2])
def test_constraint_jacobian_dot_matches_finite_differences(robots, name, model):
    d = robots[name]
    mod = get_model(model)
    s, ds = _random_states(d, model, 6, seed=22)
    h = 1e-6
    for sk, dsk in zip(s, ds):
        Jd = mod.constraint_jacobian_dot(d, sk, dsk)[0]
        Jfd = (mod.constraint_jacobian(d, sk + h * dsk)[0] - mod.constraint_jacobian(d, sk - h * dsk)[0]) / (2 * h)
        np.testing.assert_allclose(Jd, Jfd, atol=1e-8, rtol=0)


def _path(paths, name, n=201):
    return paths.reference(name, T=1.0, n=n) if name in ("3rus", "3pus") else paths.reference(name, n=n)


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_ik_rates_satisfy_constraint_rate_equations(robots, paths, name, model):
    """Φ_s ṡ = 0 and Φ_s s̈ + Φ̇_s ṡ = 0 along the reference path (fast version)."""
    d = robots[name]
    mod = get_model(model)
    _, P, dP, ddP = _path(paths, name)
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, dds = mod.coordinates(d, ik)
    Phi = mod.constraint_jacobian(d, s)
    dPhi = mod.constraint_jacobian_dot(d, s, ds)
    scale_v = np.abs(ds).max()
    scale_a = np.abs(dds).max() + scale_v ** 2
    assert np.abs(np.einsum("nij,nj->ni", Phi, ds)).max() < 1e-12 * scale_v
    assert np.abs(np.einsum("nij,nj->ni", Phi, dds) + np.einsum("nij,nj->ni", dPhi, ds)).max() < 1e-12 * scale_a


@pytest.mark.parametrize("name", PRESETS)
def test_rate_maps_match_finite_differences_of_ik(robots, paths, name):
    """ṡ and s̈ of the IK equal 5-point finite differences of the IK positions along the path."""
    d = robots[name]
    T = 1.0 if name in ("3rus", "3pus") else None
    t, P, dP, ddP = _path(paths, name, n=9)
    h = 1e-3

    def pos(tt):
        return inverse_kinematics(d, paths.at(name, tt, T)[0]).s

    ik = inverse_kinematics(d, P, dP, ddP)
    sm2, sm1, sp1, sp2 = (pos(t + k * h) for k in (-2, -1, 1, 2))
    v = (sm2 - 8 * sm1 + 8 * sp1 - sp2) / (12 * h)
    a = (-sm2 + 16 * sm1 - 30 * ik.s + 16 * sp1 - sp2) / (12 * h * h)
    np.testing.assert_allclose(ik.ds, v, atol=1e-7 * np.abs(v).max(), rtol=0)
    np.testing.assert_allclose(ik.dds, a, atol=1e-6 * np.abs(a).max(), rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_velocity_and_acceleration_maps_3_4_and_3_6(robots, paths, name):
    """(3.4) q̇ = −J_q⁻¹ J_x ẋ and (3.6) q̈ = −J_q⁻¹ (J̇_q q̇ + J̇_x ẋ + J_x ẍ), formed here from Φ_s."""
    d = robots[name]
    _, P, dP, ddP = _path(paths, name, n=41)
    ik = inverse_kinematics(d, P, dP, ddP)
    Phi = model1.constraint_jacobian(d, ik.s)
    Jq, Jx = Phi[:, :, :9], Phi[:, :, 9:]
    qd = -np.linalg.solve(Jq, np.einsum("nij,nj->ni", Jx, dP)[..., None])[..., 0]
    np.testing.assert_allclose(ik.ds[:, :9], qd, atol=1e-10 * np.abs(qd).max(), rtol=0)
    dPhi = model1.constraint_jacobian_dot(d, ik.s, np.concatenate((qd, dP), axis=1))
    rhs = np.einsum("nij,nj->ni", dPhi[:, :, :9], qd) + np.einsum("nij,nj->ni", dPhi[:, :, 9:], dP) \
        + np.einsum("nij,nj->ni", Jx, ddP)
    qdd = -np.linalg.solve(Jq, rhs[..., None])[..., 0]
    np.testing.assert_allclose(ik.dds[:, :9], qdd, atol=1e-9 * np.abs(qdd).max(), rtol=0)


# ----------------------------------------------------------------------------- projection R

@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("model", [1, 2])
def test_projection_annihilates_constraints_and_maps_rates(robots, paths, name, model):
    d = robots[name]
    mod = get_model(model)
    _, P, dP, ddP = _path(paths, name, n=41)
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, dds = mod.coordinates(d, ik)
    R = projection(d, model, s)
    Phi = mod.constraint_jacobian(d, s)
    assert R.shape == (len(P), mod.N_COORDS, 3)
    np.testing.assert_allclose(R[:, :3, :], np.broadcast_to(np.eye(3), (len(P), 3, 3)), atol=0)
    # (3.25) Rᵀ Φ_sᵀ = 0, relative to the sizes of the factors
    assert np.abs(np.swapaxes(R, 1, 2) @ np.swapaxes(Phi, 1, 2)).max() < 1e-12 * np.abs(R).max() * np.abs(Phi).max()
    # (4.8) ṡ = R q̇_a and (4.9) s̈ = R q̈_a + Ṙ q̇_a
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, ik.dq), ds, atol=1e-11 * np.abs(ds).max(), rtol=0)
    Rd = projection_dot(d, model, s, ds)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", R, ik.ddq) + np.einsum("nij,nj->ni", Rd, ik.dq), dds,
                               atol=1e-10 * np.abs(dds).max(), rtol=0)


@pytest.mark.parametrize("name", ["3rus", "3pus"])
@pytest.mark.parametrize("model", [1, 2])
def test_projection_dot_matches_finite_differences(robots, paths, name, model):
    d = robots[name]
    mod = get_model(model)
    _, P, dP, ddP = _path(paths, name, n=7)
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, _ = mod.coordinates(d, ik)
    h = 1e-6
    Rd = projection_dot(d, model, s, ds)
    fd = (projection(d, model, s + h * ds) - projection(d, model, s - h * ds)) / (2 * h)
    np.testing.assert_allclose(Rd, fd, atol=1e-7 * np.abs(fd).max(), rtol=0)


# ----------------------------------------------------------------------------- thesis Newton IK

@pytest.mark.parametrize("name", ["3rus", "3pus"])
@pytest.mark.parametrize("model", [1, 2])
def test_trajectory_newton_ik_on_thesis_circles(robots, paths, name, model):
    """(3.14)–(3.19) on the IK scenarios of §3.3 (period 1 s, 1 ms steps): ‖f‖ ≤ 1e-12, = closed form."""
    from delta_core.kinematics.newton import trajectory_ik

    d = robots[name]
    t, P, dP, ddP = paths.reference(name, T=1.0, n=1001)
    res = trajectory_ik(d, t, P, dP, ddP, model=model)
    assert res.residual.shape == (1001,) and res.iterations.shape == (1001,)
    assert res.residual.max() <= 1e-12
    assert res.iterations.min() >= 1
    # the Taylor predictor keeps the corrector short after the first sample
    assert np.median(res.iterations[1:]) <= 3
    ik = inverse_kinematics(d, P, dP, ddP)
    s, ds, dds = get_model(model).coordinates(d, ik)
    np.testing.assert_allclose(res.s, s, atol=1e-10, rtol=0)
    np.testing.assert_allclose(res.ds, ds, atol=1e-9 * np.abs(ds).max(), rtol=0)
    np.testing.assert_allclose(res.dds, dds, atol=1e-8 * np.abs(dds).max(), rtol=0)


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_closed_form_residual_on_thesis_circles(robots, paths, name):
    d = robots[name]
    _, P, dP, ddP = paths.reference(name, T=1.0, n=1001)
    assert inverse_kinematics(d, P, dP, ddP).residual.max() <= 1e-12


# ----------------------------------------------------------------------------- bad inputs

def _bisect_boundary(d, direction):
    """Last accepted and first refused point on the ray home + r·direction."""
    u = np.asarray(direction, float) / np.linalg.norm(direction)
    home = np.array(d.home)
    lo, hi = 0.0, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        try:
            check_pose(d, home + mid * u)
            lo = mid
        except KinematicsError:
            hi = mid
    return home + lo * u, home + hi * u


def test_unreachable_point_names_sample_point_and_leg(robots):
    d = robots["3rus"]
    P = reachable_points(d, 10, seed=1)
    P[7] = (0.0, 0.0, -2.0)  # farther than L1 + L2 from every actuator
    with pytest.raises(UnreachableError) as ei:
        inverse_kinematics(d, P)
    e = ei.value
    assert e.sample == 7 and e.point == (0.0, 0.0, -2.0) and e.leg in (0, 1, 2)
    assert "sample 7" in str(e) and "leg" in str(e)
    with pytest.raises(UnreachableError) as ei:
        inverse_kinematics(d, np.array([0.0, 0.0, -2.0]))
    assert ei.value.point == (0.0, 0.0, -2.0) and ei.value.leg is not None
    # the same through the inverse dynamics
    with pytest.raises(UnreachableError) as ei:
        from delta_core.dynamics import inverse_dynamics
        inverse_dynamics(d, P, np.zeros_like(P), np.zeros_like(P))
    assert ei.value.sample == 7


def test_near_singular_point_3rus_rod_folded_on_arm(robots):
    """Going up from home the 3RUS reaches |D_i − A_i| = L2 − L1 (rod folded onto the arm)."""
    d = robots["3rus"]
    ok, bad = _bisect_boundary(d, (0, 0, 1))
    with pytest.raises(SingularityError) as ei:
        check_pose(d, bad)
    assert ei.value.leg in (0, 1, 2) and ei.value.point is not None
    # independent geometry: at the refused point the rod is (anti)parallel to the arm
    q = inverse_kinematics(d, bad, check=False).q
    for i, a in enumerate(d.alpha):
        leg = np.array([[math.cos(a), math.sin(a), 0], [-math.sin(a), math.cos(a), 0], [0, 0, 1]])
        Dl = leg @ bad + np.array([d.r, 0, 0])
        B = np.array([d.R + d.L1 * math.cos(q[i]), 0, -d.L1 * math.sin(q[i])])
        arm = (B - np.array([d.R, 0, 0])) / d.L1
        rod = (Dl - B) / np.linalg.norm(Dl - B)
        assert abs(abs(arm @ rod) - 1.0) < 1e-5
    ik = inverse_kinematics(d, ok)
    assert np.all(np.isfinite(ik.s)) and ik.cond_active.max() > 100


def test_near_singular_point_3pus_rod_horizontal(robots):
    """Sideways the 3PUS rod of one leg turns horizontal: the slider cannot push it."""
    d = robots["3pus"]
    _, bad = _bisect_boundary(d, (1, 0, 0))
    with pytest.raises(SingularityError) as ei:
        inverse_kinematics(d, np.stack([np.array(d.home), bad]))
    assert ei.value.sample == 1 and ei.value.leg is not None
    q = inverse_kinematics(d, bad, check=False).q
    leg = ei.value.leg
    a = d.alpha[leg]
    Dl = np.array([[math.cos(a), math.sin(a), 0], [-math.sin(a), math.cos(a), 0], [0, 0, 1]]) @ bad
    rod = Dl + np.array([d.r, 0, 0]) - np.array([d.R, 0, -q[leg]])
    assert abs(rod[2]) / np.linalg.norm(rod) < 2e-3  # rod ⟂ slider axis (z)


def test_ik_refuses_the_other_assembly_mode_li_xu():
    """One joint vector, two platform poses: IK must not accept the one FK does not return."""
    d = load_robot("3rus-li-xu")
    upper = np.array([0.04452938211821462, 0.03847816368360531, -0.007664742120425727])
    q = inverse_kinematics(d, upper, check=False).q
    lower = forward_kinematics(d, q)
    # both are exact solutions of the minimal constraints for the same q ...
    for P in (upper, lower):
        assert np.abs(model2.constraints(d, np.concatenate((q, P)))).max() < 1e-14
        np.testing.assert_allclose(inverse_kinematics(d, P, check=False).q, q, atol=1e-12)
    assert np.linalg.norm(upper - lower) > 0.1
    # ... so exactly one of them may be in the accepted workspace, the one FK returns
    with pytest.raises(KinematicsError):
        check_pose(d, upper)


def test_joint_outside_limits(robots):
    d = robots["3rus"]
    P = np.array([0.6, 0.0, -0.7])  # geometrically reachable, but θ_2 > 1.75 rad
    q = inverse_kinematics(d, P, check=False).q
    assert q.max() > d.joint_limits[1] and np.all(np.isfinite(q))
    with pytest.raises(UnreachableError) as ei:
        inverse_kinematics(d, P)
    assert "limit" in str(ei.value) and ei.value.leg is not None
    # FK refuses joint values outside the limits, naming the leg
    with pytest.raises(UnreachableError) as ei:
        forward_kinematics(d, np.array([0.3, 2.0, 0.3]))
    assert ei.value.leg == 1
    with pytest.raises(UnreachableError) as ei:
        forward_kinematics(d, np.array([[0.3, 0.3, 0.3], [0.3, 0.3, -1.3]]))
    assert ei.value.leg == 2 and ei.value.sample == 1


def test_fk_joints_without_platform_position(robots):
    d = robots["3pus"]
    # sliders far apart in height: the rods cannot meet
    with pytest.raises(UnreachableError):
        forward_kinematics(d, np.array([0.06, 0.59, 0.06]))


@pytest.mark.parametrize("which", ["P", "dP", "ddP"])
def test_nan_input_names_the_sample(robots, which):
    d = robots["3pus"]
    P = reachable_points(d, 6, seed=4)
    args = {"P": P.copy(), "dP": np.zeros_like(P), "ddP": np.zeros_like(P)}
    args[which][4, 1] = np.nan
    with pytest.raises(InputError) as ei:
        inverse_kinematics(d, args["P"], args["dP"], args["ddP"])
    assert ei.value.sample == 4
    with pytest.raises(InputError):
        inverse_kinematics(d, np.array([np.inf, 0.0, -0.5]))
    with pytest.raises(InputError) as ei:
        forward_kinematics(d, np.array([[0.3, 0.3, 0.3], [0.3, np.nan, 0.3]]))
    assert ei.value.sample == 1


@pytest.mark.parametrize("bad", [np.zeros(4), np.zeros((5, 2)), np.zeros((2, 3, 3)), np.zeros((0,)), 1.0])
def test_wrong_shapes_raise_input_error(robots, bad):
    d = robots["3rus"]
    with pytest.raises(InputError):
        inverse_kinematics(d, bad)
    with pytest.raises(InputError):
        forward_kinematics(d, bad)


@pytest.mark.parametrize("bad", ["abc", [[0.0, 0.0, -0.7], [0.0, 0.0]], {"x": 0.0}])
def test_non_numeric_input_raises_input_error(robots, bad):
    d = robots["3rus"]
    with pytest.raises(InputError) as ei:
        inverse_kinematics(d, bad)
    assert ei.value.what == "point"


def test_mismatched_rate_shapes(robots):
    d = robots["3rus"]
    P = reachable_points(d, 4, seed=2)
    with pytest.raises(InputError):
        inverse_kinematics(d, P, np.zeros((3, 3)))
    with pytest.raises(InputError):
        inverse_kinematics(d, P, np.zeros_like(P), np.zeros((4, 2)))


@pytest.mark.parametrize("name", PRESETS)
def test_never_nan_outputs(robots, name):
    """Random points in a box larger than the workspace: a typed error or finite values, never NaN."""
    d = robots[name]
    rng = np.random.default_rng(99)
    hx, hz = BOX[name]
    home = np.array(d.home)
    accepted = 0
    for _ in range(300):
        P = home + rng.uniform(-1.3, 1.3, 3) * np.array([hx, hx, hz])
        dP, ddP = rng.normal(0, 0.3, 3), rng.normal(0, 3.0, 3)
        try:
            ik = inverse_kinematics(d, P, dP, ddP)
        except KinematicsError as e:
            assert e.point is not None
            continue
        accepted += 1
        for f in ("q", "dq", "ddq", "s", "ds", "dds", "residual", "cond_active", "cond_passive"):
            assert np.all(np.isfinite(getattr(ik, f))), f
    assert 30 < accepted < 300


@pytest.mark.parametrize("name", PRESETS)
def test_batch_and_single_samples_agree(robots, paths, name):
    d = robots[name]
    _, P, dP, ddP = _path(paths, name, n=7)
    batch = inverse_kinematics(d, P, dP, ddP)
    for k in range(len(P)):
        single = inverse_kinematics(d, P[k], dP[k], ddP[k])
        for f in ("q", "dq", "ddq", "s", "ds", "dds"):
            a, b = getattr(single, f), getattr(batch, f)[k]
            assert np.shape(a) == np.shape(b)
            np.testing.assert_allclose(a, b, atol=1e-14, rtol=1e-13)


@pytest.mark.parametrize("name", PRESETS)
def test_conditioning_is_finite_and_at_least_one_at_accepted_poses(robots, name):
    d = robots[name]
    ik = inverse_kinematics(d, reachable_points(d, 100, seed=6))
    assert np.all(ik.cond_active >= 1.0 - 1e-12) and np.all(ik.cond_active <= d.max_cond_active)
    assert np.all(ik.cond_passive >= 1.0 - 1e-12) and np.all(ik.cond_passive <= d.max_cond_passive)


def test_check_pose_sample_offset(robots):
    """Chunked callers pass the chunk's first index: the error names the sample of the whole run."""
    d = robots["3rus"]
    P = np.array([[0.0, 0.0, -0.7], [0.0, 0.0, -2.0]])
    for offset, expected in ((None, 1), (0, 1), (100, 101)):
        with pytest.raises(UnreachableError) as ei:
            check_pose(d, P, offset)
        assert ei.value.sample == expected
    with pytest.raises(UnreachableError) as ei:
        check_pose(d, P[1])
    assert ei.value.sample is None
    with pytest.raises(UnreachableError) as ei:
        check_pose(d, P[1], 5)
    assert ei.value.sample == 5


@pytest.mark.parametrize("name", ["3rus", "3pus"])
def test_finite_but_huge_platform_rates_are_refused_naming_the_sample(name):
    """1e160 m/s is finite, its square is not: the joint rates must be refused, not returned as NaN."""
    desc = load_robot(name)
    P = np.tile(desc.home, (3, 1))
    dP = np.zeros((3, 3))
    dP[2, 0] = 1e160
    with pytest.raises(InputError, match="not finite") as ei:
        inverse_kinematics(desc, P, dP)
    assert ei.value.sample == 2
    ok = inverse_kinematics(desc, P[:2], dP[:2])            # the same poses at rest are fine
    assert np.isfinite(ok.ddq).all()
