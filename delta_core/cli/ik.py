"""``delta-core ik``: closed-form inverse kinematics of one platform point."""
from __future__ import annotations

import json

import numpy as np

from .common import coordinate_names, finite, fmt_point, load, robot_arg


def register(sub) -> None:
    sp = sub.add_parser("ik", help="inverse kinematics of one platform point")
    robot_arg(sp)
    sp.add_argument("--point", nargs=3, type=finite, required=True, metavar=("X", "Y", "Z"),
                    help="platform centre in the base frame [m]")
    sp.add_argument("--json", action="store_true",
                    help="JSON with q_a, s (12 model-1 coordinates), residual, cond_active, cond_passive")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..kinematics import inverse_kinematics

    desc = load(args)
    P = np.array(args.point, dtype=float)
    ik = inverse_kinematics(desc, P)
    names = coordinate_names(desc)
    out = dict(robot=desc.name, family=desc.family, point=P.tolist(),
               q_a=ik.q.tolist(), joint_names=list(desc.joint_names), joint_unit=desc.joint_unit,
               s=ik.s.tolist(), s_names=names, residual=float(ik.residual),
               cond_active=ik.cond_active.tolist(), cond_passive=float(ik.cond_passive))
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(f"{desc.name} ({desc.family}): inverse kinematics of P = {fmt_point(P)} m")
    print(f"{'joint':<8} {'q_a [' + desc.joint_unit + ']':>22} {'cond_active':>12}")
    for i, n in enumerate(desc.joint_names):
        print(f"{n:<8} {ik.q[i]:>22.15g} {ik.cond_active[i]:>12.4g}")
    print("passive coordinates [rad]:")
    for n, v in zip(names[3:9], ik.s[3:9]):
        print(f"  {n:<8} {v:>22.15g}")
    print(f"constraint residual max|f| = {ik.residual:.3g}, cond_passive = {ik.cond_passive:.4g} "
          f"(limits: active {desc.max_cond_active:g}, passive {desc.max_cond_passive:g})")
    return 0
