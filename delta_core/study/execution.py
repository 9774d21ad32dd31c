"""Running a study: rows in chunks (tasks of >= ~1 s), serially or on a Dask cluster.

The same function, ``run_chunk(spec, rows)``, does the work in both cases;
on Dask each chunk is one task (``client.map``), so a worker that dies takes
only its chunks with it and the scheduler re-runs them elsewhere (the rows
are deterministic, so the re-run gives the same numbers).  By default the
cluster is a ``LocalCluster`` of this machine's cores on 127.0.0.1 with no
dashboard; ``scheduler="tcp://HOST:8786"`` uses a user's running cluster.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .sampling import RunParams, all_rows

RESULT_COLUMNS = ("max_platform_error", "rms_platform_error", "max_abs_torque", "max_command",
                  "diverged", "t_diverged", "reason")
TICK_COST_S = 15e-6      # measured CPU cost of one robot-tick of sim.batch (bench/study_bench.py), for sizing tasks
TASK_SECONDS = 2.0       # aim per task: well above Dask's ~1 ms per-task overhead, small enough to balance


def _path(spec):
    from ..trajectory import reference
    return reference(spec.desc, spec.period) if spec.period else reference(spec.desc)


def run_chunk(spec, rows) -> list:
    """Run rows (RunParams) and return one result dict per row, in order (rows of one rate run in lock-step)."""
    from ..sim.batch import run_batch
    from .plant import batch_case

    out = [None] * len(rows)
    rates = sorted({r.rate for r in rows})
    for rate in rates:
        idx = [i for i, r in enumerate(rows) if r.rate == rate]
        res = run_batch(spec.desc, [batch_case(spec, rows[i]) for i in idx], _path(spec), spec.duration,
                        rate, spec.t_from, spec.start, spec.diverge_error)
        for j, i in enumerate(idx):
            out[i] = {c: _value(getattr(res, c)[j]) for c in RESULT_COLUMNS}
    return out


def _value(v):
    if isinstance(v, (np.bool_, bool)):
        return int(v)
    return v if isinstance(v, str) else float(v)


def runs_per_task(spec, rows=None, workers: int = 1) -> int:
    """Runs per task: ~TASK_SECONDS of work, but at least 2 tasks per worker while a task stays >= 1 s."""
    rate = max((r.rate for r in rows), default=spec.rate) if rows else spec.rate
    per_run = spec.duration * rate * TICK_COST_S
    n = len(rows) if rows else spec.runs
    lo, hi = math.ceil(1.0 / per_run), math.ceil(TASK_SECONDS / per_run)
    return max(1, min(hi, max(lo, math.ceil(n / (2 * max(workers, 1))))))


def chunks(rows: list, size: int) -> list:
    # rows of one rate together, so that each task runs one lock-step batch
    rows = sorted(rows, key=lambda r: (r.rate, r.row))
    return [rows[i:i + size] for i in range(0, len(rows), size)]


@dataclass(frozen=True)
class StudyResult:
    rows: list               # RunParams, in row order
    results: list            # result dicts, same order
    wall_time: float
    tasks: int


def local_cluster(workers: int | None = None):
    """A LocalCluster of this machine's cores: processes, one thread each, loopback only, no dashboard."""
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=40)


def execute(spec, rows: list | None = None, scheduler: str | None = "local", workers: int | None = None,
            runs_per_chunk: int | None = None, progress=None, client=None) -> StudyResult:
    """Run ``rows`` (default: every row of the spec).

    scheduler: ``"serial"`` (this process), ``"local"`` (a LocalCluster made
    here and closed after), or a Dask scheduler address; ``client``: an
    existing ``distributed.Client`` (wins over ``scheduler``).
    ``progress``: a callable(fraction, note) (e.g. ``delta_core.progress.Progress.update``).
    """
    import time

    rows = all_rows(spec) if rows is None else list(rows)
    if not rows:
        raise InputError("rows", "the study has no runs")
    size = runs_per_chunk or runs_per_task(spec, rows, 1 if scheduler == "serial" else (workers or os.cpu_count() or 1))
    parts = chunks(rows, size)
    t0 = time.perf_counter()
    if client is None and scheduler == "serial":
        done = []
        for k, part in enumerate(parts):
            done.append((part, run_chunk(spec, part)))
            if progress:
                progress((k + 1) / len(parts), f"{sum(len(p) for p, _ in done)}/{len(rows)} runs")
    else:
        done = _on_dask(spec, parts, scheduler, workers, progress, client)
    by_row = {}
    for part, res in done:
        for rp, r in zip(part, res):
            by_row[(rp.stream, rp.row)] = r
    ordered = [by_row[(rp.stream, rp.row)] for rp in rows]
    return StudyResult(rows, ordered, time.perf_counter() - t0, len(parts))


def _on_dask(spec, parts, scheduler, workers, progress, client):
    from distributed import Client, as_completed

    own_cluster = own_client = None
    try:
        if client is None:
            if scheduler in (None, "local"):
                own_cluster = local_cluster(workers)
                own_client = Client(own_cluster)
            else:
                own_client = Client(scheduler)
            client = own_client
        # the spec travels inside each task (a few kB), not scattered once: scattered data lives on
        # the workers it was sent to, and a killed worker took it with it (tasks then "cancelled")
        futs = client.map(run_chunk, [spec] * len(parts), parts, pure=False, retries=3)
        index = {f.key: i for i, f in enumerate(futs)}
        results = [None] * len(parts)
        for n, (fut, res) in enumerate(as_completed(futs, with_results=True, raise_errors=False), 1):
            i = index[fut.key]
            results[i] = _settled(client, spec, parts[i], fut, res)
            if progress:
                progress(n / len(parts), f"{sum(len(parts[i]) for i in range(len(parts)) if results[i] is not None)}"
                                         f"/{sum(len(p) for p in parts)} runs")
        return list(zip(parts, results))
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()


def _settled(client, spec, part, fut, res, attempts: int = 3):
    """A chunk's results; a chunk lost with its worker (cancelled, or an error of the cluster rather
    than of the run) is submitted again, up to ``attempts`` times: nothing accepted is lost."""
    for _ in range(attempts):
        if fut.status == "finished":
            return res
        exc = fut.exception() if fut.status == "error" else None
        if exc is not None and not _is_cluster_error(exc):
            raise exc                                    # the run itself failed: its own typed error
        fut = client.submit(run_chunk, spec, part, pure=False)
        try:
            res = fut.result()
        except Exception as e:                           # noqa: BLE001 — sorted out on the next round
            if not _is_cluster_error(e) and fut.status == "error":
                raise
    if fut.status == "finished":
        return res
    raise InputError("scheduler", f"the chunk of rows {part[0].row}..{part[-1].row} was lost {attempts + 1} times "
                                  "with its workers (is the cluster shutting down?)")


def _is_cluster_error(exc) -> bool:
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker
    return isinstance(exc, (FutureCancelledError, KilledWorker, OSError, TimeoutError))


def rerun_row(spec, row: int, stream: int = 0) -> dict:
    """One row alone (serially): the same numbers as in the study's table."""
    from .sampling import run_params
    return run_chunk(spec, [run_params(spec, row, stream)])[0]


__all__ = ["RunParams", "StudyResult", "execute", "rerun_row", "run_chunk", "local_cluster"]
