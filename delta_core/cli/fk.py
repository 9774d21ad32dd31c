"""``delta-core fk``: forward kinematics of one joint vector."""
from __future__ import annotations

import json

import numpy as np

from .common import finite, load, robot_arg


def register(sub) -> None:
    sp = sub.add_parser("fk", help="forward kinematics of one joint vector")
    robot_arg(sp)
    sp.add_argument("--joints", nargs=3, type=finite, required=True, metavar=("Q1", "Q2", "Q3"),
                    help="active joints: θ [rad] (3RUS) or slider travel d [m] (3PUS)")
    sp.add_argument("--json", action="store_true", help="JSON with point, residual, conditioning")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..kinematics import conditioning, forward_kinematics, rod_vectors

    desc = load(args)
    q = np.array(args.joints, dtype=float)
    P = forward_kinematics(desc, q)
    w = rod_vectors(desc, q[None], P[None])[0]
    residual = float(np.abs(np.linalg.norm(w, axis=-1) - desc.L2).max())
    act, pas = conditioning(desc, q[None], P[None])
    out = dict(robot=desc.name, family=desc.family, joints=q.tolist(), joint_names=list(desc.joint_names),
               joint_unit=desc.joint_unit, point=P.tolist(), residual=residual,
               cond_active=act[0].tolist(), cond_passive=float(pas[0]))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{desc.name} ({desc.family}): forward kinematics of "
          f"{', '.join(f'{n} = {v:.6g}' for n, v in zip(desc.joint_names, q))} [{desc.joint_unit}]")
    for n, v in zip("xyz", P):
        print(f"  {n} = {v:>22.15g} m")
    print(f"rod-length residual max||D-B| - L2| = {residual:.3g} m, cond_active max = {act[0].max():.4g}, "
          f"cond_passive = {pas[0]:.4g}")
    return 0
