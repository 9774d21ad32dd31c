"""The four robots of theory §1 with their scenarios (theory §4): parameters and data only.

Each preset is the keyword set of a ``RobotDescription``, including its
``scenario`` (``delta_core.scenario``): the reference path of §4 (one period
at the default T0), the closed-loop start point and disturbance of §4.3, and
the gain sets of the four controllers (``text``: thesis §4.3; ``code``: the
appendix Matlab; ``tuned``: ours).  The appendix gives gains for the 3RUS
only; its model-1 and model-2 programs use different SMC values (80/80/Λ 80
vs 400/400/Λ 200).  For the 3PUS the ``code`` set reuses the 3RUS appendix
values (documented, not invented).  The Li & Xu and Staicu sets were not
controlled in the thesis: their scenarios give only the path, and they borrow
the 3RUS gain sets and disturbance (``robot.scenario_of``).

Staicu's path is stored with z mirrored (z_ours = −z_Staicu, see robot.py).
Everything is built on demand (no module state): callers may change their copy.
"""
from __future__ import annotations

import math

PI = math.pi


def _rbf(k, lam, gamma) -> dict:
    # the network of the appendix: widths χ and centres c of the three Gaussians
    return dict(k=k, lam=lam, eta=1.1, gamma=gamma, chi=[1.0, 2.0, 3.0], c=[0.01, 0.02, 0.03])


def _code_gains() -> dict:
    """The appendix Matlab's gains (model-1 and model-2 programs differ for the SMCs)."""
    return {
        "pd": dict(kp=2500, kd=150),
        "pid": dict(kp=2500, kd=150, ki=150),
        "smc": {1: dict(k_pd=80, k_s=80, lam=80), 2: dict(k_pd=400, k_s=400, lam=200)},
        "rbf-smc": {1: _rbf(80, 80, 200), 2: _rbf(400, 200, 200)},
    }


def _gains_3rus() -> dict:
    return {
        "text": {"pd": dict(kp=800, kd=100), "pid": dict(kp=800, kd=100, ki=150),
                 "smc": dict(k_pd=20, k_s=20, lam=10), "rbf-smc": _rbf(20, 10, 200)},
        "code": _code_gains(),
        # ours: moderate gains that respect the 1 kHz sampling (poles well below the
        # Nyquist rate) and reach 1e-4 m on the perturbed plant (docs/control.md)
        "tuned": {"pd": dict(kp=6400, kd=160), "pid": dict(kp=6400, kd=160, ki=40000),
                  "smc": dict(k_pd=60, k_s=60, lam=150), "rbf-smc": _rbf(60, 150, 60)},
    }


def _gains_3pus() -> dict:
    return {
        "text": {"pd": dict(kp=300, kd=50), "pid": dict(kp=300, kd=50, ki=80),
                 "smc": dict(k_pd=15, k_s=80, lam=10), "rbf-smc": _rbf(15, 10, 200)},
        "code": _code_gains(),
        "tuned": {"pd": dict(kp=6400, kd=160), "pid": dict(kp=6400, kd=160, ki=40000),
                  "smc": dict(k_pd=400, k_s=80, lam=150), "rbf-smc": _rbf(400, 150, 80)},
    }


def preset_data() -> dict:
    """name -> RobotDescription keywords (with ``scenario``), built on demand."""
    return {
        "3rus": dict(
            name="3rus", family="rus", L1=0.3, L2=0.8, R=0.266, r=0.04,
            m1=0.42, m2=2 * 0.2, mp=0.75, joint_limits=(-1.2, 1.75),
            home=(0.0, 0.0, -0.7),
            # ~100 rad/s² on one joint within the 17.5 N·m budget (≈ 8e5 steps/s²): 6e5 with margin
            drive=dict(gear_ratio=10.0, motor_torque_Nm=3.5, max_accel_steps_s2=6.0e5),
            notes="3RUS built at the lab (Bảng 1.2)",
            scenario=dict(
                path=dict(kind="circle", center=[0.0, 0.0, -0.7], radius=0.3, period=1.0),
                start=[0.31, -0.01, -0.695], disturbance=1.0, gains=_gains_3rus())),
        "3pus": dict(
            name="3pus", family="pus", L2=0.242, R=0.16, r=0.029,
            m1=0.12, m2=2 * 0.15, mp=0.2, joint_limits=(0.05, 0.6),
            home=(0.0, 0.0, -0.5),
            drive=dict(lead_m=0.005, motor_torque_Nm=1.5),
            notes="3PUS built at the lab (Bảng 1.3); slider travel d downward",
            scenario=dict(
                # (−ρ cos ωt, ρ sin ωt): counter-clockwise about −z from phase π
                path=dict(kind="circle", center=[0.0, 0.0, -0.5], radius=0.05, period=1.0, phase=PI,
                          normal=[0.0, 0.0, -1.0]),
                start=[-0.04, -0.01, -0.495], disturbance=1.0 / 3.0, gains=_gains_3pus())),
        "3rus-li-xu": dict(
            name="3rus-li-xu", family="rus", L1=0.2, L2=0.2, R=0.16, r=0.12,
            alpha=(0.0, PI / 2, PI), m1=0.3, m2=0.1, mp=0.4,
            joint_limits=(-1.5, 1.9), home=(0.0, 0.0, -0.29),
            notes="Li & Xu 2005 validation set (Bảng 3.1)",
            scenario=dict(path=dict(kind="harmonic", offset=[0.0, 0.0, -0.29],
                                    terms=[[0, PI, 0.0, -0.1], [1, PI, 0.1, 0.0], [2, PI / 2, 0.05, 0.0]],
                                    period=4.0))),
        "3rus-staicu": dict(
            name="3rus-staicu", family="rus", L1=0.1, L2=0.35, R=0.35, r=0.175,
            alpha=(PI / 3, PI, -PI / 3), m1=2.5, m2=2 * 5 + 2 * 2,
            mp=15.0, I1=(0.05, 0.1, 0.1), I2=(0.8, 0.4, 0.8),
            joint_limits=(-1.5, 1.9), home=(0.0, 0.0, -0.3331),
            notes="Staicu 2003 (§3.4.1.3); z mirrored: z_ours = -z_Staicu",
            scenario=dict(path=dict(kind="harmonic", offset=[0.0, 0.05, -0.3331],
                                    terms=[[0, PI / 3, 0.0, 0.03], [1, PI / 3, -0.05, 0.0],
                                           [2, PI / 3, -0.07, 0.0]],
                                    period=6.0))),
    }
