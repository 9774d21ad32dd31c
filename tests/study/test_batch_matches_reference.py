"""The compiled N-robot closed loop (sim.batch) equals the reference route (sim.simulate on the
numpy Plant, controller objects) to ~1e-12 m on perturbed plants: masses/inertias/payload,
friction, disturbance, M/C/g scale, saturation, all four controllers, both design models, and
measurement noise with a one-tick delay (against a loop of the reference objects)."""
import numpy as np
import pytest

from delta_core.control import JointMeasurement, JointTarget, make_controller
from delta_core.sim import simulate
from delta_core.sim.batch import BatchCase, noise_stream, run_batch
from delta_core.sim.closed_loop import run_setup
from delta_core.study import spec_from_mapping
from delta_core.study.execution import _path
from delta_core.study.plant import batch_case, reference_plant
from delta_core.study.sampling import run_params

DUR = 0.25


def _spec(**unc):
    return spec_from_mapping(dict(robot="3rus", duration=DUR, t_from=0.0, seed=7, torque_limit=17.5,
                                  diverge_error=1.0, design_model=2,
                                  uncertainty=dict(mass=0.2, payload=[0.0, 0.3], viscous=[0.0, 0.05],
                                                   coulomb=[0.0, 0.1], disturbance=[0.5, 1.0],
                                                   scale=[0.9, 1.2], **unc)))


@pytest.mark.parametrize("controller", ["pd", "pid", "smc", "rbf-smc"])
def test_trajectories_equal_reference(controller):
    spec = _spec()
    rps = [run_params(spec, 0).__class__(**{**run_params(spec, 0).__dict__, "controller": controller,
                                             "design_model": dm, "gains": "tuned"}) for dm in (1, 2)]
    res = run_batch(spec.desc, [batch_case(spec, rp) for rp in rps], _path(spec), DUR, t_from=0.0,
                    record=True, diverge_error=1.0)
    for i, rp in enumerate(rps):
        ref = simulate(spec.desc, make_controller(controller, spec.desc, rp.design_model, "tuned"), _path(spec),
                       DUR, plant=reference_plant(spec, rp))
        assert not res.diverged[i]
        assert np.abs(res.x[i] - ref.x).max() < 1e-12
        assert np.abs(res.q[i] - ref.q).max() < 1e-12
        assert np.abs(res.tau[i] - ref.tau).max() < 1e-8 * max(1.0, np.abs(ref.tau).max())
        s = ref.summary(0.0)
        assert res.max_platform_error[i] == pytest.approx(s["max_platform_error"], rel=1e-9, abs=1e-14)
        assert res.max_abs_torque[i] == pytest.approx(s["max_abs_torque"], rel=1e-9)


def test_noise_and_delay_equal_reference_loop():
    spec = _spec(noise_q=1e-4, noise_dq=1e-2, delay=True)
    rp = run_params(spec, 0)
    case = batch_case(spec, rp)
    res = run_batch(spec.desc, [case], _path(spec), DUR, t_from=0.0, record=True, diverge_error=1.0)
    # the reference: controller object + numpy Plant, the measurement noisy and one tick late
    dt, n, t, qd, dqd, ddqd, _, P0 = run_setup(spec.desc, _path(spec), DUR, 1000.0, None)
    plant = reference_plant(spec, rp)
    ctrl = make_controller(rp.controller, spec.desc, rp.design_model, rp.gains)
    noise = noise_stream(case, n)
    st = plant.initial_state(P0)
    prev = st
    X = []
    for k in range(n):
        X.append(plant.platform(st))
        seen, z = (prev, noise[k - 1]) if k > 0 else (st, noise[0])
        tau = ctrl.update(t[k], JointTarget(qd[k], dqd[k], ddqd[k]), JointMeasurement(seen.q + z[:3], seen.dq + z[3:]))
        prev = st
        if k + 1 < n:
            st = plant.step(st.__class__(t[k], st.q, st.dq), tau, dt)
    assert np.abs(res.x[0] - np.array(X)).max() < 1e-12
    assert np.any(noise != 0)


def test_divergence_is_recorded_and_the_others_go_on(tmp_path):
    spec = _spec().with_(torque_limit=None)    # unsaturated: the wild gains' loop blows up
    rp = run_params(spec, 0)
    wild = rp.__class__(**{**rp.__dict__, "controller": "pd", "gains": {"kp": 4e6, "kd": 3000}})
    res = run_batch(spec.desc, [batch_case(spec, wild), batch_case(spec, rp)], _path(spec), DUR,
                    t_from=0.0, diverge_error=0.2)
    assert res.diverged.tolist() == [True, False]
    assert 0 < res.t_diverged[0] < DUR and np.isnan(res.t_diverged[1])
    assert res.reason[0] and not res.reason[1]
    assert res.max_platform_error[1] < 0.2
