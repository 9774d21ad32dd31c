"""``delta-core compare-controllers``: the 16 cases of Bảng 4.1/4.3 with tables and PNGs."""
from __future__ import annotations

from pathlib import Path

from .common import load, robot_arg
from .simulate import check_loop_args, loop_args


def register(sub) -> None:
    sp = sub.add_parser("compare-controllers", help="the 16 cases of Bảng 4.1/4.3")
    robot_arg(sp)
    loop_args(sp)
    sp.add_argument("--out", required=True, metavar="DIR", help="writes table.md, table.csv and PNGs")
    sp.set_defaults(func=run)


def run(args) -> int:
    from ..compare import run_comparison, write_tables
    from ..plots import plot_comparison

    check_loop_args(args)
    desc = load(args)
    cmp = run_comparison(desc, args.gains, args.duration, args.rate, args.t_from)
    csv_path, md_path = write_tables(cmp, args.out)
    figs = plot_comparison(cmp, args.out, desc)
    print(Path(md_path).read_text())
    print(f"tables -> {csv_path}, {md_path}; figures -> " + ", ".join(str(f) for f in figs))
    return 0
