"""sim.single_step.SingleStepper: Plant.step of one robot in one compiled call, bit for bit.

The same RK4 function (``dynamics.compiled.rk4``) on the same inputs as the plant's
compiled route, so the states must be equal exactly — also with the end state's terms
reused for the next step, substeps, a torque limit, the perturbed plant's scale and
disturbance, and model 2 — and the model-1 coordinates equal the model-1 backend's.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics.backend import backend
from delta_core.errors import SingularityError
from delta_core.jit import HAVE_NUMBA
from delta_core.sim import Plant, PlantState, default_start
from delta_core.sim.single_step import SingleStepper, eligible

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="needs numba (pip install numba)")


@pytest.mark.parametrize("robot", ["3rus", "3pus"])
@pytest.mark.parametrize("kind", ["plain", "perturbed", "model2"])
def test_steps_equal_plant_step_bit_for_bit(robot, kind):
    desc = load_robot(robot)
    plant = {"plain": lambda: Plant(desc),
             "perturbed": lambda: Plant.perturbed(desc, substeps=2, torque_limit=(4.0, 5.0, 30.0)),
             "model2": lambda: Plant(desc, model=2)}[kind]()
    fast = SingleStepper(plant)
    be1 = backend(desc, 1)
    a = b = plant.initial_state(default_start(desc))
    rng = np.random.default_rng(3)
    g = -2.7 if robot == "3rus" else 10.0
    for k in range(80):
        tau = g + rng.normal(scale=0.3 if robot == "3rus" else 0.05, size=3)
        a = plant.step(PlantState(k * 1e-3, a.q, a.dq), tau, 1e-3)
        b = fast.step(PlantState(k * 1e-3, b.q, b.dq), tau, 1e-3)
        assert a.t == b.t and np.array_equal(a.q, b.q) and np.array_equal(a.dq, b.dq), k
        S, dS = be1.coordinates(a.q, a.dq)
        s, ds = fast.coordinates(b.q, b.dq)
        assert np.array_equal(S[0], s) and np.array_equal(dS[0], ds), k
    S, dS = be1.coordinates(a.q, np.zeros(3))       # a state that was not the last step's
    s, ds = fast.coordinates(b.q, np.zeros(3))
    assert np.array_equal(S[0], s) and np.array_equal(dS[0], ds)


def test_a_singular_run_is_refused_as_the_plant_refuses_it():
    desc = load_robot("3rus")
    plant = Plant(desc)
    fast = SingleStepper(plant)
    st = plant.initial_state(default_start(desc))
    errors = []
    for step in (plant.step, fast.step):
        s = st
        with pytest.raises(SingularityError) as exc:
            for k in range(5000):
                s = step(PlantState(k * 1e-3, s.q, s.dq), np.full(3, 40.0), 1e-3)
        errors.append(str(exc.value))
    assert errors[0] == errors[1]


def test_plants_the_step_cannot_take_are_not_eligible():
    desc = load_robot("3rus")
    assert eligible(Plant(desc)) and not eligible(Plant(desc, damping=0.1))
    assert not eligible(Plant(desc, method="adaptive")) and not eligible(Plant.exact_and_perturbed(desc))
