"""Gain search over a study's plants: scipy's differential evolution on Dask.

Why differential evolution: the objective (the 95th-percentile or worst
platform error over N closed-loop runs) is noisy in the gains, non-smooth
(saturation, divergence, switching) and cheap to evaluate in parallel but
has no gradient; DE is a global, derivative-free, population method that
ships with scipy (no new dependency), takes a ``workers`` map so that a
whole generation is evaluated at once (each candidate one Dask task of
>= 1 s: the training plants in one compiled batch), and is deterministic for
a seed.  Optuna's TPE would add a dependency for no gain on 2–6 bounded
gains.

Constraints (a candidate that breaks one scores worse than any that keeps
both):

* closed-loop stability at the control rate: the sampled (zero-order hold,
  optionally one tick of delay) linearised error dynamics per joint mode,
  ë = −k_D,eff ė − k_P,eff e (− k_I ∫e), for the design model's M̄
  eigenvalues along the path times the study's mass spread, must have a
  spectral radius < 1 (``stable_at_rate``);
* the torque limit: the peak commanded torque over t >= t_from (after the
  start transient) must stay within ``torque_limit``; the plant also
  saturates at it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from .execution import run_chunk
from .sampling import all_rows, run_params
from .spec import StudySpec
from ..atomic import write_text

# log10 bounds of each controller's (scalar, same on the three joints) gains
BOUNDS = {
    "pd": {"kp": (1.0, 6.0), "kd": (0.0, 3.0)},
    "pid": {"kp": (1.0, 6.0), "kd": (0.0, 3.0), "ki": (0.0, 6.0)},
    "smc": {"k_pd": (0.0, 3.5), "k_s": (-1.0, 3.0), "lam": (0.0, 3.0)},
    "rbf-smc": {"k": (0.0, 3.5), "lam": (0.0, 3.0), "gamma": (0.0, 3.0)},
}
INFEASIBLE = 1.0      # m: every infeasible candidate scores above this; feasible ones are far below


def gains_of(controller: str, x, base=None) -> dict:
    """The searched gains (10**x); RBF-SMC keeps η and the network (χ, c) of ``base`` (a gains object)."""
    names = list(BOUNDS[controller])
    g = {n: float(10.0 ** v) for n, v in zip(names, x)}
    if controller == "rbf-smc":
        g.update(eta=float(base.eta), chi=[float(v) for v in base.chi], c=[float(v) for v in base.c])
    return g


def _pd_equivalent(controller, g, m, r):
    """(k_P, k_D, k_I) of the linearised per-mode error loop (effective mass m, model ratio r = m̂/m)."""
    if controller in ("pd", "pid"):
        return r * g["kp"], r * g["kd"], r * g.get("ki", 0.0)
    lam = g["lam"]
    k = g["k_pd"] + 2.0 / math.pi * g["k_s"] if controller == "smc" else g["k"] + 2.0 / math.pi * g["gamma"]
    return k * lam / m, r * lam + k / m, 0.0


def spectral_radius(kp, kd, ki, dt, delay: bool) -> float:
    """Of the ZOH-sampled double integrator under a = −kp e − kd ė − ki Σe dt (one tick late if delay)."""
    A = np.array([[1.0, dt], [0.0, 1.0]])
    B = np.array([0.5 * dt * dt, dt])
    # state [e, ė, I] (+ the previous [e, ė, I] when delayed); I_k = I_{k-1} + e_k dt
    K = np.array([-kp - ki * dt, -kd, -ki])       # a_k in terms of (e_k, ė_k, I_{k-1})
    n = 3 if ki else 2                            # without integral action its marginal mode is not a loop mode
    K = K[:n]
    F = np.zeros((n, n))
    F[:2, :2] = A
    if ki:
        F[2, 0], F[2, 2] = dt, 1.0
    if not delay:
        F[:2, :] += np.outer(B, K)
        return float(np.max(np.abs(np.linalg.eigvals(F))))
    G = np.zeros((2 * n, 2 * n))
    G[:n, :n] = F
    G[:2, n:] += np.outer(B, K)
    G[n:, :n] = np.eye(n)
    return float(np.max(np.abs(np.linalg.eigvals(G))))


def mass_range(spec: StudySpec, design_model: int) -> tuple:
    """(min, max) eigenvalue of the design model's M̄ along the desired path."""
    from ..dynamics.reduced import mixed_matrices
    from ..sim.closed_loop import run_setup
    from .execution import _path

    _, _, _, qd, dqd, _, _, _ = run_setup(spec.desc, _path(spec), spec.duration, 100.0, spec.start)
    M, _, _ = mixed_matrices(spec.desc, design_model, qd, dqd)
    ev = np.linalg.eigvalsh(0.5 * (M + np.swapaxes(M, 1, 2)))
    return float(ev.min()), float(ev.max())


def stable_at_rate(spec, controller, g, design_model, mrange, rate=None) -> float:
    """The worst spectral radius over the mass corners (< 1: stable)."""
    s = spec.uncertainty.mass
    dt = 1.0 / (rate or spec.rate)
    worst = 0.0
    for m in (mrange[0] * (1 - s), mrange[1] * (1 + s)):
        for r in (1.0 / (1 + s), 1.0, 1.0 / (1 - s)):
            kp, kd, ki = _pd_equivalent(controller, g, m, r)
            worst = max(worst, spectral_radius(kp, kd, ki, dt, spec.uncertainty.delay))
    return worst


def score(results, objective: str, torque_limit) -> float:
    """p95 (or worst) max platform error; diverged runs or a breached torque limit make it infeasible."""
    e = np.array([r["max_platform_error"] for r in results])
    div = np.array([r["diverged"] for r in results], dtype=bool)
    cmd = max(r["max_command"] for r in results)
    if div.any():
        return INFEASIBLE * (2.0 + div.mean())
    if torque_limit is not None and cmd > torque_limit:
        return INFEASIBLE * (1.0 + min(cmd / torque_limit - 1.0, 0.99))
    return float(np.percentile(e, 95) if objective == "p95" else e.max())


@dataclass(frozen=True)
class Objective:
    """Picklable objective of one candidate (log10 gains) over the training rows."""

    spec: StudySpec
    rows: tuple
    controller: str
    design_model: int
    objective: str
    torque_limit: float | None
    mrange: tuple
    base: object = None

    def __call__(self, x) -> float:
        g = gains_of(self.controller, x, self.base)
        rho = stable_at_rate(self.spec, self.controller, g, self.design_model, self.mrange)
        if not rho < 1.0:
            return INFEASIBLE * (3.0 + min(rho, 10.0))
        rows = tuple(_with_gains(r, self.controller, self.design_model, g) for r in self.rows)
        return score(run_chunk(self.spec, list(rows)), self.objective, self.torque_limit)


def _with_gains(rp, controller, design_model, gains):
    from dataclasses import replace
    return replace(rp, controller=controller, design_model=design_model, gains=gains)


@dataclass(frozen=True)
class TuneResult:
    controller: str
    design_model: int
    gains: dict
    objective: str
    train_score: float
    evaluations: int
    holdout: list            # dicts: gains label, p95, worst, median, failures, peak command
    stability_radius: float


def _evaluate_many(func, xs):
    return [func(x) for x in xs]


class DaskMap:
    """``workers`` for differential_evolution: map(func, candidates) as Dask tasks of ``group`` candidates
    (so that a task is >= ~1 s of work)."""

    def __init__(self, client, group: int = 1):
        self.client, self.group = client, max(1, int(group))

    def __call__(self, func, iterable):
        xs = list(iterable)
        parts = [xs[i:i + self.group] for i in range(0, len(xs), self.group)]
        futs = self.client.map(_evaluate_many, [func] * len(parts), parts, pure=False, retries=3)
        return [y for part in self.client.gather(futs) for y in part]


def _group(spec, rows) -> int:
    from .execution import TICK_COST_S
    per_candidate = len(rows) * spec.duration * spec.rate * TICK_COST_S
    return max(1, math.ceil(1.0 / per_candidate))


def holdout_rows(spec, count: int) -> list:
    """Plants the search never sees: stream 1 of the same spec (cycling over its grid cells)."""
    return [run_params(spec, i, stream=1) for i in range(count)]


def evaluate(spec, rows, controller, design_model, gains, label, torque_limit, client=None) -> dict:
    rows = [_with_gains(r, controller, design_model, gains) for r in rows]
    if client is None:
        res = run_chunk(spec, rows)
    else:
        parts = [rows[i:i + 32] for i in range(0, len(rows), 32)]
        res = [x for part in client.gather(client.map(run_chunk, [spec] * len(parts), parts, pure=False))
               for x in part]
    e = np.array([r["max_platform_error"] for r in res])
    div = np.array([r["diverged"] for r in res], dtype=bool)
    ok = e[~div]
    cmd = max(r["max_command"] for r in res)
    return dict(gains=label, runs=len(res), failures=int(div.sum()),
                median=float(np.median(ok)) if ok.size else math.nan,
                p95=float(np.percentile(ok, 95)) if ok.size else math.nan,
                worst=float(ok.max()) if ok.size else math.nan,
                peak_command_after_t_from=float(cmd),
                within_torque_limit=bool(torque_limit is None or cmd <= torque_limit))


def tune(spec: StudySpec, controller: str = "smc", design_model: int = 2, objective: str = "p95",
         torque_limit: float | None = None, train: int | None = None, holdout: int = 64,
         maxiter: int = 8, popsize: int = 6, seed: int = 0, client=None, progress=None) -> TuneResult:
    """Search ``controller``'s gains (designed on ``design_model``) on the study's plants.

    ``train`` rows of the study (default: all) are the training plants; the
    report compares the result with the ``text`` and ``tuned`` sets on
    ``holdout`` plants of another seed stream.  ``torque_limit`` defaults to
    the spec's.
    """
    from scipy.optimize import differential_evolution

    if controller not in BOUNDS:
        raise InputError("controller", f"must be one of {tuple(BOUNDS)}, got {controller!r}")
    if objective not in ("p95", "worst"):
        raise InputError("objective", f"must be 'p95' or 'worst', got {objective!r}")
    lim = spec.torque_limit if torque_limit is None else float(torque_limit)
    if lim is not None and spec.torque_limit is None:
        spec = spec.with_(torque_limit=lim)
    rows = all_rows(spec)[: train or spec.runs]
    mr = mass_range(spec, design_model)
    from ..control import load_gains
    base = load_gains(controller, spec.desc, design_model, "tuned")
    obj = Objective(spec, tuple(rows), controller, int(design_model), objective, lim, mr, base)
    bounds = list(BOUNDS[controller].values())
    gen = [0]

    def cb(*_a, **_k):
        gen[0] += 1
        if progress:
            progress(min(gen[0] / maxiter, 1.0), f"generation {gen[0]}/{maxiter}")

    res = differential_evolution(obj, bounds, maxiter=maxiter, popsize=popsize, seed=seed, polish=False,
                                 updating="deferred", workers=DaskMap(client, _group(spec, rows)) if client else 1,
                                 init="sobol", tol=0.0, callback=cb)
    g = gains_of(controller, res.x, base)
    hold = holdout_rows(spec, holdout)
    report = [evaluate(spec, hold, controller, design_model, g, "study-tuned", lim, client)]
    for name in ("text", "tuned"):
        report.append(evaluate(spec, hold, controller, design_model, name, name, lim, client))
    return TuneResult(controller, int(design_model), g, objective, float(res.fun), int(res.nfev), report,
                      stable_at_rate(spec, controller, g, design_model, mr))


def write_gains(result: TuneResult, path) -> Path:
    """A gains file ``--gains FILE`` takes: ``{controller: {gain: [j1, j2, j3], ...}}``."""
    import yaml

    g = {k: ([float(v)] * 3 if isinstance(v, float) and k not in ("eta", "gamma") else v)
         for k, v in result.gains.items()}
    if result.controller == "smc":
        g["switching"] = "arctan"
    text = (f"# {result.controller} gains designed on model {result.design_model}, tuned by `delta-core tune` "
            f"({result.objective} platform error {result.train_score:.4g} m on the training plants)\n")
    path = Path(path)
    write_text(path, text + yaml.safe_dump({result.controller: g}, sort_keys=False))
    return path


def report_markdown(result: TuneResult) -> str:
    lines = [f"# Tuned {result.controller} (design model {result.design_model})", "",
             f"gains: {', '.join(f'{k} = {v:.5g}' for k, v in result.gains.items() if isinstance(v, float))}",
             f"training {result.objective}: {result.train_score:.4g} m over {result.evaluations} evaluations; "
             f"sampled-loop spectral radius {result.stability_radius:.4f}", "",
             "| gains | held-out runs | failures | median [mm] | p95 [mm] | worst [mm] | peak command after t_from |",
             "|---|---|---|---|---|---|---|"]
    for r in result.holdout:
        lines.append(f"| {r['gains']} | {r['runs']} | {r['failures']} | {1e3 * r['median']:.4g} | "
                     f"{1e3 * r['p95']:.4g} | {1e3 * r['worst']:.4g} | {r['peak_command_after_t_from']:.4g}"
                     f"{'' if r['within_torque_limit'] else ' (over the limit)'} |")
    return "\n".join(lines) + "\n"
