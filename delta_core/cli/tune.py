"""``delta-core tune``: search a controller's gains over a study's plants (docs/studies.md)."""
from __future__ import annotations

import json
import sys

from .study import check_dask_args, dask_args
from ..atomic import write_text


def register(sub) -> None:
    sp = sub.add_parser("tune", help="search a controller's gains over a study's plants")
    sp.add_argument("--robot", default=None, help="must match the study's robot (a check)")
    sp.add_argument("--controller", required=True, choices=("pd", "pid", "smc", "rbf-smc"))
    sp.add_argument("--design-model", type=int, choices=(1, 2), default=2)
    sp.add_argument("--study", required=True, metavar="SPEC.yaml", help="the training plants")
    sp.add_argument("--objective", choices=("p95", "worst"), default="p95")
    sp.add_argument("--torque-limit", type=float, default=None, help="default: the study's torque_limit")
    sp.add_argument("--train", type=int, default=None, help="training runs (default: all the study's rows)")
    sp.add_argument("--holdout", type=int, default=64, help="held-out plants for the report (default 64)")
    sp.add_argument("--maxiter", type=int, default=8, help="differential-evolution generations (default 8)")
    sp.add_argument("--popsize", type=int, default=6, help="population per gain (default 6)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", required=True, metavar="GAINS.yaml",
                    help="gains file for --gains; a report GAINS.md / GAINS.json is written beside it")
    dask_args(sp)
    sp.set_defaults(func=run)


def _client(args):
    if args.scheduler == "serial":
        return None, None
    from distributed import Client

    from ..study.execution import local_cluster

    if args.scheduler == "local":
        cluster = local_cluster(args.workers)
        return cluster, Client(cluster)
    return None, Client(args.scheduler)


def run(args) -> int:
    from ..errors import InputError
    from ..progress import Progress
    from ..study.spec import load_spec
    from ..study.tune import report_markdown, tune, write_gains

    check_dask_args(args)

    spec = load_spec(args.study)
    if args.robot is not None and args.robot != spec.desc.name:
        raise InputError("--robot", f"'{args.robot}' is not the study's robot '{spec.desc.name}'")
    cluster, client = _client(args)
    try:
        with Progress(f"tune {args.controller}") as bar:
            res = tune(spec, args.controller, args.design_model, args.objective, args.torque_limit, args.train,
                       args.holdout, args.maxiter, args.popsize, args.seed, client, bar.update)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    out = write_gains(res, args.out)
    md = report_markdown(res)
    write_text(out.with_suffix(".md"), md)
    write_text(out.with_suffix(".json"), json.dumps(dict(controller=res.controller, design_model=res.design_model,
                                                        gains=res.gains, train_score=res.train_score,
                                                        evaluations=res.evaluations, holdout=res.holdout,
                                                        stability_radius=res.stability_radius), indent=1) + "\n")
    sys.stdout.write(md)
    print(f"gains written to {out} (use: delta-core simulate ... --gains {out})")
    return 0
