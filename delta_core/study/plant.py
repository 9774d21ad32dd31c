"""The uncertain plant of one row: a perturbed robot description plus its loop extras.

Masses and inertias are those of a perturbed *description* (the plant then
integrates exactly that robot, model 1): arm m1, I1 × its factors, the
parallelogram m2, I2 × theirs, the platform mp × its factor + the payload
(a point mass at the platform centre).  The controller is designed on the
nominal description.  Friction, disturbance amplitude, M/C/g scale, noise and
delay go to the batch kernel (``sim.batch.BatchCase``) or, for the reference
route, to ``sim.Plant`` (``friction``, ``disturbance``, ``scale``).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from ..sim.batch import FRICTION_SPEED, BatchCase
from .sampling import RunParams
from .spec import GainFile, StudySpec


def perturbed_description(desc, rp: RunParams):
    """The robot the plant of row ``rp`` integrates."""
    fa, fr, fp = rp.mass_factor
    ia, ir = rp.inertia_factor
    scale = lambda I, f: tuple(tuple(f * x for x in row) for row in I)  # noqa: E731
    return desc.with_(m1=desc.m1 * fa, m2=desc.m2 * fr, mp=desc.mp * fp + rp.payload,
                      I1=scale(desc.I1, ia), I2=scale(desc.I2, ir))


def resolve_gains(gains, controller: str):
    """What ``control.load_gains`` takes: a set name, a gains object or a mapping for ``controller``."""
    if isinstance(gains, GainFile):
        return gains.for_controller(controller)
    if isinstance(gains, Mapping) and isinstance(gains.get(controller), Mapping):
        return gains[controller]
    return gains


def batch_case(spec: StudySpec, rp: RunParams) -> BatchCase:
    lim = math.inf if spec.torque_limit is None else float(spec.torque_limit)
    return BatchCase(perturbed_description(spec.desc, rp), rp.controller, resolve_gains(rp.gains, rp.controller),
                     rp.design_model, rp.scale, rp.viscous, rp.coulomb, rp.disturbance, lim,
                     rp.noise_q, rp.noise_dq, rp.delay, rp.noise_seed)


def reference_plant(spec: StudySpec, rp: RunParams):
    """The same plant on the numpy reference route (``sim.Plant``), for the tests."""
    from ..sim import Plant
    from ..sim.plant import spec_disturbance

    d = spec_disturbance(spec.desc)
    amp = rp.disturbance
    b, fc = np.asarray(rp.viscous), np.asarray(rp.coulomb)
    return Plant(perturbed_description(spec.desc, rp), scale=rp.scale,
                 disturbance=(lambda t: amp * d(t)) if amp else None,
                 torque_limit=spec.torque_limit, use_compiled=False,
                 friction=lambda v: b * v + fc * np.tanh(v / FRICTION_SPEED))
