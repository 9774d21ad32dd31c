"""Trajectory CSV files (theory §9).

Columns (lower-case, any order, extra columns ignored):

    t            s      required, strictly increasing
    x, y, z      m      required
    dx, dy, dz   m/s    optional, all three or none
    ddx, ddy, ddz m/s²  optional, all three or none

Missing derivative groups are computed from the positions by the quintic
smoothing spline of ``smoothing`` (at least ``smoothing.MIN_SAMPLES`` rows
are then needed).  ``write_csv`` writes all ten columns with ``repr`` floats
(the shortest text that reads back to the same double), so a round trip is
exact to the bit.  Every defect of a file raises ``TrajectoryFileError``
(an ``InputError``) naming the file, the line, the sample and the column.
"""
from __future__ import annotations

import csv
import io
import operator
from pathlib import Path

import numpy as np

from ..atomic import atomic_open
from ..errors import InputError
from ..loading import read_text
from .sampled import MAX_SAMPLES, Trajectory
from .smoothing import MIN_SAMPLES, spline_derivatives

POSITION = ("x", "y", "z")
VELOCITY = ("dx", "dy", "dz")
ACCELERATION = ("ddx", "ddy", "ddz")
COLUMNS = ("t",) + POSITION + VELOCITY + ACCELERATION
MAX_FILE_BYTES = 1 << 30       # ~5 million rows of ten full-precision columns
WRITE_BLOCK_ROWS = 20_000


class TrajectoryFileError(InputError):
    """A trajectory file is unusable; names the file, line (1-based), sample (0-based) and column."""

    def __init__(self, path, reason: str, line: int | None = None, sample: int | None = None,
                 column: str | None = None):
        self.path = str(path)
        self.line = line
        self.column = column
        self.reason = reason
        where = [self.path]
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(f"column '{column}'")
        InputError.__init__(self, ", ".join(where), reason, sample)


def write_csv(traj: Trajectory, path) -> Path:
    """Write t, x, y, z, dx, dy, dz, ddx, ddy, ddz at full precision; returns the path."""
    if not isinstance(traj, Trajectory):
        raise InputError("trajectory", f"must be a Trajectory, got {type(traj).__name__}")
    path = Path(path)
    data = np.column_stack((traj.t, traj.P, traj.dP, traj.ddP))
    # atomic (the old file survives a failure) and streamed in blocks (bounded memory)
    with atomic_open(path, "w", newline="") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        for a in range(0, len(data), WRITE_BLOCK_ROWS):
            fh.write("".join(",".join(map(repr, row)) + "\n" for row in data[a:a + WRITE_BLOCK_ROWS].tolist()))
    return path


def _shown_header(names) -> str:
    """The header for a message: column names only, never other text (the file may not be a CSV)."""
    shown = [n if n in COLUMNS or (len(n) <= 16 and n.isidentifier()) else "?" for n in names[:12]]
    return ",".join(shown) + (f",... ({len(names)} fields)" if len(names) > 12 else "")


def _header(path, row, line):
    names = [c.strip().lower() for c in row]
    index = {}
    for i, name in enumerate(names):
        if name == "":
            raise TrajectoryFileError(path, f"header field {i + 1} is empty", line)
        if name in index:
            raise TrajectoryFileError(path, "appears twice in the header", line,
                                      column=name if name.isidentifier() and len(name) <= 16 else "?")
        index[name] = i
    for name in ("t",) + POSITION:
        if name not in index:
            raise TrajectoryFileError(path, f"required column is missing (header: {_shown_header(names)})",
                                      line, column=name)
    for group in (VELOCITY, ACCELERATION):
        present = [g for g in group if g in index]
        if present and len(present) < 3:
            missing = [g for g in group if g not in index]
            raise TrajectoryFileError(path, f"is missing: derivative columns come in threes "
                                      f"({', '.join(group)}); found only {', '.join(present)}",
                                      line, column=missing[0])
    return names, index


def read_csv(path, noise_m: float | None = None) -> Trajectory:
    """Read a trajectory file (see the module docstring).

    ``noise_m``: the noise σ (m) of the positions for the smoothing spline
    when derivatives must be computed; None estimates it from the data.
    """
    path = Path(path)
    try:
        text = read_text(path, MAX_FILE_BYTES)   # regular files only, bounded, strict UTF-8
    except InputError as exc:
        raise TrajectoryFileError(path, exc.reason) from None
    reader = csv.reader(io.StringIO(text))
    names = index = None
    rows, lines = [], []
    try:
        for row in reader:
            if not "".join(row).strip():
                continue  # blank lines carry nothing
            if names is None:
                names, index = _header(path, row, reader.line_num)
                continue
            rows.append(row)
            lines.append(reader.line_num)
            if len(rows) > MAX_SAMPLES:
                raise TrajectoryFileError(path, f"has more than {MAX_SAMPLES} data rows (the limit)",
                                          reader.line_num)
    except csv.Error as exc:
        raise TrajectoryFileError(path, f"is not valid CSV: {exc}", reader.line_num) from None
    if names is None:
        raise TrajectoryFileError(path, "is empty (no header line)")
    for k, row in enumerate(rows):
        if len(row) != len(names):
            raise TrajectoryFileError(path, f"has {len(row)} fields, the header has {len(names)}", lines[k], k)
    wanted = [c for c in COLUMNS if c in index]          # other columns are never parsed
    pick = operator.itemgetter(*[index[c] for c in wanted])
    cells = [pick(row) for row in rows]
    try:
        data = np.array(cells, dtype=float).reshape(len(rows), len(wanted))
    except ValueError:  # find the first offending cell for the message (Python's float() rules, as numpy's)
        for k, values in enumerate(cells):
            for name, cell in zip(wanted, values):
                try:
                    float(cell)
                except ValueError:
                    raise TrajectoryFileError(path, f"{cell.strip()!r} is not a number", lines[k], k,
                                              name) from None
        raise
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        k, j = map(int, bad[0])
        raise TrajectoryFileError(path, f"value {cells[k][j].strip()!r} is not finite", lines[k], k, wanted[j])
    index = {c: j for j, c in enumerate(wanted)}
    have_v = VELOCITY[0] in index
    have_a = ACCELERATION[0] in index
    need = 2 if (have_v and have_a) else MIN_SAMPLES
    if len(rows) < need:
        why = "" if need == 2 else " to compute the missing derivatives"
        raise TrajectoryFileError(path, f"has {len(rows)} data rows; at least {need} are needed{why}")

    def cols(group):
        return data[:, [index[c] for c in group]]

    t = data[:, index["t"]]
    steps = np.diff(t) <= 0.0
    if steps.any():
        k = int(np.argmax(steps)) + 1
        raise TrajectoryFileError(path, f"time must increase strictly: t = {float(t[k])!r} follows "
                                  f"{float(t[k - 1])!r}",
                                  lines[k], k, "t")
    P = cols(POSITION)
    fit = None
    if not (have_v and have_a):
        try:
            fit = spline_derivatives(t, P, noise_m)
        except InputError as exc:
            raise TrajectoryFileError(path, str(exc)) from None
    dP = cols(VELOCITY) if have_v else fit.d1
    ddP = cols(ACCELERATION) if have_a else fit.d2
    return Trajectory(t, P, dP, ddP)
