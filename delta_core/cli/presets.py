"""``delta-core presets``: the shipped robot descriptions."""
from __future__ import annotations

import json


def key_dimensions(desc) -> str:
    return desc.kinematics.key_dimensions(desc)


def register(sub) -> None:
    sp = sub.add_parser("presets", help="list the shipped robot descriptions")
    sp.add_argument("--json", action="store_true", help="machine-readable output")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..robot import load_robot, preset_names

    descs = [load_robot(n) for n in preset_names()]
    if args.json:
        out = [dict(name=d.name, family=d.family, key_dimensions=key_dimensions(d), notes=d.notes,
                    L1=d.L1, L2=d.L2, R=d.R, r=d.r, alpha=list(d.alpha), m1=d.m1, m2=d.m2, mp=d.mp,
                    joint_names=list(d.joint_names), joint_unit=d.joint_unit,
                    joint_limits=list(d.joint_limits), home=list(d.home)) for d in descs]
        print(json.dumps(out, indent=2, ensure_ascii=False))
        return 0
    rows = [("name", "family", "key dimensions", "notes")]
    rows += [(d.name, d.family, key_dimensions(d), d.notes) for d in descs]
    w = [max(len(r[i]) for r in rows) for i in range(3)]
    for k, r in enumerate(rows):
        print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:<{w[2]}}  {r[3]}")
        if k == 0:
            print(f"{'-' * w[0]}  {'-' * w[1]}  {'-' * w[2]}  {'-' * 5}")
    return 0
