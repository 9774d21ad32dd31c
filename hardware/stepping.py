"""Joint path -> ideal step times -> timed segments (Klipper-style interval/count/add).

Ideal steps, with carried fractions
    The continuous step position of an axis is x(t) = q(t)·steps_per_unit.
    The commanded integer position is round(x(t)) = floor(x + 1/2) at every
    instant, so a step happens exactly when x crosses a half-integer level.
    Fractions are never dropped: the net step count of any stretch is
    round(x_end) - round(x_start), and successive stretches compose.
    Crossings are solved on the monotone pieces of the interpolant (split at
    the roots of dx/dt) by a safeguarded Newton iteration, vectorised over
    every step of the trajectory.

Segments
    A segment is (count, interval, add) in Q12 clock ticks (protocol.py):
    step m of a segment (m = 1..count) falls on tick
    (anchor·2^12 + m·interval + add·m(m-1)/2) >> 12, where ``anchor`` is the
    tick of the axis's previous step (or the move's start tick).  Each step k
    has the window [ceil(T_k - E), floor(T_k)] (T_k ideal tick, E the
    early bound in ticks): never late, at most E early.  The last step of
    every segment is placed on the tick c_k = middle of its window — always
    possible because count <= 2^12 — so every segment starts from a known
    anchor and all segments can be fitted and verified independently, in
    bulk.  The quadratic (``add``) is a least-squares fit to the window
    centres; a segment is accepted only when the exact board integers put
    every step inside its window and keep every spacing above the pulse limit.
    Segments are found by bisection from long chunks, then neighbours are
    merged while the merged fit still passes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from . import stepping_kernels as _kernels
from .protocol import FRAC_BITS, HEAD_DIR_NEG, HEAD_FINAL, MAX_ADD, MAX_COUNT, MAX_INTERVAL
from .stepping_buffers import POOL

_NO_TIMES, _NO_DIRS = np.zeros(0), np.zeros(0, np.int8)   # no pooled pair: the kernel allocates

# ----------------------------------------------------------------- ideal steps

_BERN = _kernels.BERN        # Bernstein coefficients of a quartic from its power-basis ones (row k)


@dataclass(frozen=True)
class IdealSteps:
    """Ideal steps of one axis: times (s, absolute trajectory time), directions (+1/-1).

    ``x_min``/``x_max`` are the extremes of the continuous step position and
    ``t_min``/``t_max`` where they happen (for limit checks).
    """

    times: np.ndarray
    dirs: np.ndarray
    x_start: float
    x_end: float
    x_min: float
    x_max: float
    t_min: float
    t_max: float

    @property
    def net_steps(self) -> int:
        return int(self.dirs.sum())


def _polyval(c, s):
    out = c[..., -1]
    for j in range(c.shape[-1] - 2, -1, -1):
        out = out * s + c[..., j]
    return out


def _horner2(cr, s):
    """p(s) and p'(s) of coefficient rows cr (deg+1, M) at s (M,)."""
    p = cr[-1].copy()
    dp = np.zeros_like(s)
    for j in range(cr.shape[0] - 2, -1, -1):
        dp = dp * s + p
        p = p * s + cr[j]
    return p, dp


def _newton(cr, s, lo, hi, sgn, tol=1e-9, max_iter=100):
    """Roots of monotone polynomials in brackets [lo, hi]: Newton, bisection when it leaves the bracket."""
    idx = None                                            # None: all samples still active
    for it in range(max_iter):
        cc = cr if idx is None else cr[:, idx]
        ss = s if idx is None else s[idx]
        la = lo if idx is None else lo[idx]
        ha = hi if idx is None else hi[idx]
        f, fp = _horner2(cc, ss)
        below = (sgn if idx is None else sgn[idx]) * f < 0   # the root lies later in s
        la = np.where(below, ss, la)
        ha = np.where(below, ha, ss)
        step = f / np.where(fp != 0, fp, np.inf)
        new = ss - step
        done = ((np.abs(step) <= tol) & (fp != 0)) | (ha - la <= 1e-15)
        bad = (fp == 0) | (new < la) | (new > ha)
        new = np.where(bad & ~done, 0.5 * (la + ha), new)
        if idx is None:
            s, lo, hi = new, la, ha
            if it >= 2 and done.mean() > 0.5:
                idx = np.flatnonzero(~done)
        else:
            s[idx], lo[idx], hi[idx] = new, la, ha
            idx = idx[~done]
        if (idx is not None and idx.size == 0) or (idx is None and done.all()):
            break
    return s


def ideal_steps(t_knots: np.ndarray, coeffs: np.ndarray, steps_per_unit: float,
                q_knots: np.ndarray | None = None, *, compiled: bool = True) -> IdealSteps:
    """Half-integer crossings of x(t) = steps_per_unit · q(t) for one axis.

    ``coeffs`` (N-1, 6): power-basis coefficients of q on each piece in s in [0, 1].
    ``q_knots`` (N,): the sample values; at the knots they are used as given, so
    that the step count is exactly round(q_end·spu) - round(q_start·spu) even
    when the polynomial's end value differs in the last bit.
    ``compiled``: solve the crossings in one compiled pass (stepping_kernels) where
    numba is present; False: the numpy route, the reference (equal bit for bit).
    """
    split = _monotone(t_knots, coeffs, steps_per_unit, compiled)
    if compiled and _kernels.HAVE_NUMBA:
        return _ideal_compiled(t_knots, split, steps_per_unit, q_knots)
    pc = _pieces(t_knots, split, steps_per_unit, q_knots)
    ext = (float(pc.ext_x[pc.kmin]), float(pc.ext_x[pc.kmax]), float(pc.ext_t[pc.kmin]),
           float(pc.ext_t[pc.kmax]))
    x_start, x_end = float(pc.xa[0]), float(pc.xb[-1])
    if pc.total == 0:
        return IdealSteps(np.zeros(0), np.zeros(0, np.int8), x_start, x_end, *ext)
    times, dirs = _crossings(pc)
    return IdealSteps(times, dirs, x_start, x_end, *ext)


def _ideal_compiled(t_knots, split, steps_per_unit, q_knots):
    """`ideal_steps` after the split: piece values and crossings by the compiled kernel."""
    cx, h, d, piece, sa, sb = split
    use_xk = q_knots is not None
    xk = np.asarray(q_knots, dtype=float) * steps_per_unit if use_xk else h
    free = POOL.take()                                  # memory of an earlier plan, no fresh pages
    tb, db = free if free is not None else (_NO_TIMES, _NO_DIRS)
    times, dirs, *ext, code = _kernels.ideal(np.ascontiguousarray(cx), np.ascontiguousarray(d), piece, sa, sb,
                                             np.ascontiguousarray(t_knots, dtype=float), h, xk, use_xk, tb, db)
    if code < 0:                                        # would be a solver bug: never send it
        raise ArithmeticError("step times out of order: crossing solver failed")
    if times.size <= tb.size:                           # in the pool's pair: numpy views of it (counted)
        times, dirs = tb[:times.size], db[:times.size]
    else:
        POOL.adopt(times, dirs)
    return IdealSteps(times, dirs, *(float(v) for v in ext))


@dataclass(frozen=True)
class _Pieces:
    """Monotone pieces of x(s) (split at the roots of dx/ds) and what the crossing solvers need of them."""

    t_knots: np.ndarray
    h: np.ndarray
    piece: np.ndarray        # knot interval of each monotone piece
    sa: np.ndarray           # its span [sa, sb] in s
    sb: np.ndarray
    c: np.ndarray            # (M, 6) coefficients of x in s
    xa: np.ndarray           # x at sa, sb
    xb: np.ndarray
    na: np.ndarray           # round(x) at sa
    cnt: np.ndarray          # signed steps on the piece
    m0: np.ndarray           # Hermite end slopes of s(x), minus one
    m1: np.ndarray
    ext_t: np.ndarray
    ext_x: np.ndarray
    kmin: int
    kmax: int

    @property
    def total(self) -> int:
        return int(np.abs(self.cnt).sum())


def _monotone(t_knots, coeffs, steps_per_unit, compiled=True):
    """(cx, h, d, piece, sa, sb): x's coefficients, dx/ds's, and the pieces on which x is monotone.

    A knot interval is monotone when the Bernstein coefficients of dx/ds share one sign (or
    vanish); the others are split at the real roots of dx/ds in (0, 1) (rare: near reversals).
    """
    cx = coeffs * steps_per_unit
    h = np.diff(t_knots)
    P = cx.shape[0]
    if compiled and _kernels.HAVE_NUMBA:
        d, mono = np.empty((P, 5)), np.empty(P, np.bool_)
        _kernels.monotone(np.ascontiguousarray(cx), d, mono)
    else:
        d, mono = _classify(cx)
    if mono.all():
        return cx, h, d, np.arange(P), np.zeros(P), np.ones(P)
    split = np.flatnonzero(~mono)
    knots = []
    for i in split:
        r = np.roots(d[i, ::-1]) if np.any(d[i] != 0) else np.array([])
        r = np.sort(r.real[(np.abs(r.imag) < 1e-12) & (r.real > 0) & (r.real < 1)])
        knots.append(np.concatenate(([0.0], r, [1.0])))
    counts = np.ones(P, np.int64)
    counts[split] = [k.size - 1 for k in knots]
    piece = np.repeat(np.arange(P), counts)
    sa, sb = np.zeros(piece.size), np.ones(piece.size)
    at = np.cumsum(counts) - counts
    for i, k in zip(split, knots):                      # in knot order, each split piece's parts in s order
        sa[at[i]:at[i] + k.size - 1] = k[:-1]
        sb[at[i]:at[i] + k.size - 1] = k[1:]
    return cx, h, d, piece, sa, sb


def _classify(cx):
    """(d, mono): dx/ds's coefficients (P, 5) and whether each knot interval is monotone (the reference).

    Written as explicit sums in a fixed order (not d @ B: BLAS may sum otherwise), so that the
    kernel's `stepping_kernels.monotone` gives the same classification bit for bit.
    """
    d = cx[:, 1:] * np.arange(1, cx.shape[1])            # dx/ds, degree 4
    scale = np.abs(cx).max(axis=1) + 1.0
    pos = np.ones(cx.shape[0], bool)
    neg = np.ones(cx.shape[0], bool)
    big = np.zeros(cx.shape[0])
    for k in range(5):                                  # Bernstein coefficient k of dx/ds
        b = d[:, 0] * _BERN[k, 0]
        for j in range(1, k + 1):
            b = b + d[:, j] * _BERN[k, j]
        pos &= b > 0
        neg &= b < 0
        big = np.maximum(big, np.abs(b))
    flat = big <= 1e-13 * scale                         # constant piece
    return d, flat | pos | neg


def _pieces(t_knots, split, steps_per_unit, q_knots) -> _Pieces:
    cx, h, d, piece, sa, sb = split
    c = cx[piece]
    xa, xb = _polyval(c, sa), _polyval(c, sb)
    if q_knots is not None:
        xk = np.asarray(q_knots, dtype=float) * steps_per_unit
        xa = np.where(sa == 0.0, xk[piece], xa)
        xb = np.where(sb == 1.0, xk[piece + 1], xb)
    na, nb = np.floor(xa + 0.5), np.floor(xb + 0.5)
    cnt = (nb - na).astype(np.int64)
    ext_t = np.concatenate((t_knots[piece] + sa * h[piece], [t_knots[-1]]))
    ext_x = np.concatenate((xa, xb[-1:]))
    kmin, kmax = int(np.argmin(ext_x)), int(np.argmax(ext_x))
    if not np.any(cnt):
        return _Pieces(t_knots, h, piece, sa, sb, c, xa, xb, na, cnt, None, None, ext_t, ext_x, kmin, kmax)
    # first guess: cubic Hermite interpolation of the inverse s(x) on the piece
    dc = d[piece]
    dxa, dxb = _polyval(dc, sa), _polyval(dc, sb)
    span_x, span_s = xb - xa, sb - sa
    # end slopes of s(x) in units of the piece, clipped to [0, 3] (a monotone cubic)
    m0 = np.clip(np.where(dxa != 0, span_x / np.where(dxa != 0, dxa, 1.0), 3.0) / span_s, 0.0, 3.0) - 1.0
    m1 = np.clip(np.where(dxb != 0, span_x / np.where(dxb != 0, dxb, 1.0), 3.0) / span_s, 0.0, 3.0) - 1.0
    return _Pieces(t_knots, h, piece, sa, sb, c, xa, xb, na, cnt, m0, m1, ext_t, ext_x, kmin, kmax)


def _crossings(pc: _Pieces):
    """(times, dirs) of every half-integer crossing, vectorised over all steps (the reference route)."""
    t_knots, h, piece, sa, sb, c, xa, xb, na = (pc.t_knots, pc.h, pc.piece, pc.sa, pc.sb, pc.c, pc.xa,
                                                 pc.xb, pc.na)
    cnt = pc.cnt
    n = np.abs(cnt)
    total = int(n.sum())
    rep = np.repeat(np.arange(piece.size), n)
    k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)   # 0.. within the piece
    sgn_p = np.sign(cnt)
    sgn = sgn_p[rep]
    level = na[rep] + sgn * (k + 0.5)
    cr = np.ascontiguousarray(c.T)[:, rep]               # (6, total): one row per power
    cr[0] -= level                                        # solve p(s) = 0
    span_x, span_s = xb - xa, sb - sa
    ok_p = span_x != 0
    safe = np.where(ok_p, span_x, 1.0)
    u = (level - xa[rep]) / safe[rep]
    v = 1.0 - u
    H = u + u * v * (pc.m0[rep] * v - pc.m1[rep] * u)      # = 3u² - 2u³ + μ0 u v² - μ1 u² v
    lo, hi = sa[rep], sb[rep]
    s = lo + span_s[rep] * H
    # one Newton step: its error is ~ (h ẍ / 2ẋ) · step², negligible once the step is < 1e-7
    f, fp = _horner2(cr, s)
    step = f / np.where(fp != 0, fp, np.inf)
    s = s - step
    good = (np.abs(step) <= 1e-7) & (s >= lo) & (s <= hi) & (fp != 0)
    if not good.all():
        # a second Newton step from inside the bracket settles all but a few (~6 % of the steps miss
        # 1e-7 after one, ~0.02 % after two); only those take the bracketed iteration
        bad = np.flatnonzero(~good)
        lb, hb = lo[bad], hi[bad]
        s1 = np.clip(s[bad], lb, hb)
        f, fp = _horner2(cr[:, bad], s1)
        step = f / np.where(fp != 0, fp, np.inf)
        s2 = s1 - step
        ok2 = (np.abs(step) <= 1e-7) & (s2 >= lb) & (s2 <= hb) & (fp != 0)
        s[bad[ok2]] = s2[ok2]
        bad = bad[~ok2]
        if bad.size:                                      # near reversals: bracketed Newton
            s[bad] = _newton(cr[:, bad], np.clip(s[bad], lo[bad], hi[bad]), lo[bad].copy(),
                             hi[bad].copy(), sgn[bad])
    times = t_knots[piece[rep]] + s * h[piece[rep]]
    if times.size > 1 and np.diff(times).min() < 0:   # would be a solver bug: never send it
        raise ArithmeticError("step times out of order: crossing solver failed")
    return times, sgn.astype(np.int8)


# ----------------------------------------------------------------- segments

@dataclass(frozen=True, eq=False)
class AxisSegments:
    """The segments of one axis and the exact ticks the board will step on.

    Ticks are relative to the tick of trajectory time ``t0``; the move's
    start tick (the first anchor) is ``start_anchor`` = -ceil(E), so that no
    step window is clipped by the start.
    ``anchors[j]`` is the tick segment j starts from (when the board begins
    executing it: the host must have delivered it by then).
    ``exec_ticks`` (the board's tick of every step, a function of the segments)
    and ``ideal_ticks`` are made on first use: streaming needs neither.
    """

    heads: np.ndarray
    counts: np.ndarray
    intervals: np.ndarray
    adds: np.ndarray
    anchors: np.ndarray
    start_anchor: int
    dirs: np.ndarray
    ideal_source: tuple      # (values, t0, scale): ideal ticks = (values - t0) · scale
    frac_bits: int = FRAC_BITS

    @property
    def n_segments(self) -> int:
        return int(self.counts.size)

    def items(self) -> list:
        return list(zip(self.heads.tolist(), self.counts.tolist(), self.intervals.tolist(),
                        self.adds.tolist()))

    @cached_property
    def ideal_ticks(self) -> np.ndarray:
        v, t0, scale = self.ideal_source
        return v if (t0, scale) == (0.0, 1.0) else (v - t0) * scale

    @cached_property
    def exec_ticks(self) -> np.ndarray:
        F, n = self.frac_bits, self.counts
        if _kernels.HAVE_NUMBA:
            ex = np.empty(int(n.sum()), np.int64)
            _kernels.step_ticks(self.anchors, n, self.intervals, self.adds, F, ex)
            return ex
        seg = np.repeat(np.arange(n.size), n)
        m = np.arange(1, int(n.sum()) + 1) - np.repeat(np.cumsum(n) - n, n)
        return ((self.anchors << F)[seg] + m * self.intervals[seg] + self.adds[seg] * ((m * (m - 1)) >> 1)) >> F


def _fit(b, e, W, min_spacing, F, start_anchor, fit="ls"):
    """Fit and verify candidate segments [b, e) (index arrays, ascending, disjoint).

    W = (lo, hi, c, mid): per-step window bounds, pinned ticks and window
    centres.  Returns (ok per segment, interval, add, exact step ticks).
    """
    lo, hi, c, mid = W
    n = e - b
    S = n.size
    ends = np.cumsum(n)
    starts = ends - n
    total = int(ends[-1])
    seg = np.repeat(np.arange(S), n)
    if b[0] + total == e[-1]:                     # contiguous candidates: no gather
        sl = slice(int(b[0]), int(e[-1]))
        lo_s, hi_s, mid_s = lo[sl], hi[sl], mid[sl]
    else:
        idx = np.arange(total) + np.repeat(b - starts, n)
        lo_s, hi_s, mid_s = lo[idx], hi[idx], mid[idx]
    m = np.arange(1, total + 1) - np.repeat(starts, n)
    anchor = np.where(b > 0, c[np.maximum(b - 1, 0)], start_anchor)
    one = float(1 << F)
    nf = n.astype(np.float64)
    Yn = (c[e - 1] - anchor + 0.5) * one
    if fit == "ls":
        # least squares for add with the last step pinned: y(m) = Yn m/n + A m(m-n)/2
        mf = m.astype(np.float64)
        g = mf * (mf - nf[seg]) * 0.5
        r = (mid_s - anchor[seg]) * one - (Yn / nf)[seg] * mf
        gr = np.add.reduceat(g * r, starts)
        s2 = nf * (nf + 1) * (2 * nf + 1) / 6
        s3 = (nf * (nf + 1) / 2) ** 2
        s4 = s2 * (3 * nf * nf + 3 * nf - 1) / 5
        gg = (s4 - 2 * nf * s3 + nf * nf * s2) / 4
        A = np.rint(gr / np.where(gg > 0, gg, np.inf))
    else:
        # through the window centre of the middle step
        mm = (n + 1) // 2
        mmf = mm.astype(np.float64)
        den = mmf * (mmf - nf) * 0.5
        ym = (mid[b + mm - 1] - anchor) * one - Yn * mmf / nf
        A = np.rint(ym / np.where(den != 0, den, np.inf))
    I = np.rint((Yn - A * nf * (nf - 1) * 0.5) / nf).astype(np.int64)
    A = A.astype(np.int64)
    ex = ((anchor << F)[seg] + m * I[seg] + A[seg] * ((m * (m - 1)) >> 1)) >> F
    bad = (ex < lo_s) | (ex > hi_s)
    d = np.empty_like(ex)
    d[1:] = ex[1:] - ex[:-1]
    d[starts] = ex[starts] - anchor
    sp = d < min_spacing
    if b[0] == 0:
        sp[0] = False                             # the move's first step follows the start tick
    bad |= sp
    seg_ok = np.add.reduceat(bad.astype(np.int8), starts) == 0
    last = I + (n - 1) * A
    seg_ok &= (I > 0) & (I < MAX_INTERVAL) & (last > 0) & (last < MAX_INTERVAL) & (np.abs(A) < MAX_ADD)
    seg_ok &= ex[ends - 1] == c[e - 1]
    return seg_ok, I, A, ex


def _initial_chunks(T, early_ticks, run_start, run_end, gain):
    """Chunk starts sized from the local third difference of the ideal ticks.

    A quadratic in the step index misses a cubic term d3·m³/6 by about
    d3·n³/(6·40) over n steps when both ends are pinned, so n ~ gain·(E/d3)^(1/3)
    keeps most chunks inside the window; the ones that fail are bisected.
    """
    K = T.size
    if K < 4:
        d3 = np.full(K, np.inf)
    else:
        d3 = np.abs(T[3:] - 3 * T[2:-1] + 3 * T[1:-2] - T[:-3])
        d3 = np.r_[d3, np.repeat(d3[-1], 3)]
        from scipy.ndimage import maximum_filter1d
        d3 = maximum_filter1d(d3, size=33)
    with np.errstate(divide="ignore"):
        n_est = np.clip(gain * cube_root(early_ticks / np.maximum(d3, 1e-300)), 1.0, MAX_COUNT)
    W = np.cumsum(1.0 / n_est)
    cut = np.flatnonzero(np.diff(np.floor(W))) + 1
    starts = np.zeros(K + 1, bool)
    starts[cut] = True
    starts[run_start] = True
    starts[K] = False
    b = np.flatnonzero(starts[:K])
    # no chunk may exceed MAX_COUNT steps
    e = np.r_[b[1:], K]
    long = np.flatnonzero(e - b > MAX_COUNT)
    if long.size:
        extra = [np.arange(b[j] + MAX_COUNT, e[j], MAX_COUNT) for j in long]
        b = np.sort(np.concatenate([b] + extra))
    return b


def cube_root(x: np.ndarray) -> np.ndarray:
    """x^(1/3) of x >= 0 by IEEE arithmetic alone (the chunk estimate; `stepping_kernels.cube_roots`).

    Not np.cbrt: libm's (~25 ns a call) cannot be reproduced bit for bit in compiled code.  x is
    clipped to [1e-300, 1e300] (the estimate is clipped to [1, MAX_COUNT] anyway); r = x^(-1/3)
    from a third of the exponent (integer arithmetic on the bits), four Newton steps
    r ← r (4 − x r³)/3 (no division: they vectorise), then x^(1/3) = x r² (to ~1e-15).
    """
    x = np.clip(x, 1e-300, 1e300)
    r = (_kernels.CBRT_MAGIC - x.view(np.int64) // 3).view(np.float64)
    for _ in range(4):
        r = r * (4.0 - x * r * r * r) * (1.0 / 3.0)
    return x * r * r


def compress_axis(axis: int, ideal_ticks: np.ndarray, dirs: np.ndarray, early_ticks: float,
                  min_spacing: int, frac_bits: int = FRAC_BITS, merge_rounds: int = 1,
                  est_gain: float = 3.0, fit: str = "mid", parities=(0, 1),
                  compiled: bool = True) -> AxisSegments:
    """Segments for one axis whose ideal step ticks (relative to the tick of t0) are given.

    ``compiled``: windows, chunks, bisection and merging in one compiled pass
    (stepping_kernels, fit="mid") where numba is present; it returns the
    reference's segments exactly, and leaves a refusal to the numpy route below.
    """
    if compiled and fit == "mid" and _kernels.HAVE_NUMBA and ideal_ticks.size:
        src = (np.ascontiguousarray(ideal_ticks, dtype=np.float64), 0.0, 1.0)
        segs = _compress_compiled(axis, src, dirs, early_ticks, min_spacing, frac_bits,
                                  merge_rounds, est_gain, tuple(int(p) for p in parities))
        if segs is not None:
            return segs
    K = ideal_ticks.size
    # the move starts early_ticks before t0 so that no window is clipped by the start
    start_anchor = -int(math.ceil(early_ticks))
    empty = np.zeros(0, np.int64)
    if K == 0:
        return AxisSegments(empty, empty, empty, empty, empty, start_anchor, dirs, (ideal_ticks, 0.0, 1.0), frac_bits)
    lo = np.ceil(ideal_ticks - early_ticks).astype(np.int64)
    hi = np.floor(ideal_ticks).astype(np.int64)
    c = (lo + hi) // 2
    W = (lo, hi, c, (lo + hi + 1) * 0.5)
    run_start = np.r_[0, np.flatnonzero(np.diff(dirs)) + 1]
    run_end = np.r_[run_start[1:], K]
    # accepted segments, indexed by their first step: interval, add; exec ticks per step
    I_at = np.zeros(K, np.int64)
    A_at = np.zeros(K, np.int64)
    end_at = np.zeros(K, np.int64)

    def try_fit(b, e):
        ok, I, A, ex = _fit(b, e, W, min_spacing, frac_bits, start_anchor, fit)
        g = b[ok]
        I_at[g], A_at[g], end_at[g] = I[ok], A[ok], e[ok]
        return ok

    b = _initial_chunks(ideal_ticks, early_ticks, run_start, run_end, est_gain)
    e = np.r_[b[1:], K]
    accepted = []
    while b.size:                                   # bisect what fails
        ok = try_fit(b, e)
        accepted.append(b[ok])
        bad_b, bad_e = b[~ok], e[~ok]
        single = bad_e - bad_b == 1
        if np.any(single):
            raise SpacingError(axis, int(bad_b[single][0]))
        mid = (bad_b + bad_e) // 2
        b = np.concatenate((bad_b, mid))
        e = np.concatenate((mid, bad_e))
        o = np.argsort(b)
        b, e = b[o], e[o]
    b = np.sort(np.concatenate(accepted))
    is_run_start = np.zeros(K + 1, bool)
    is_run_start[run_start] = True
    for _ in range(merge_rounds):                   # merge neighbours while the fit holds
        merged = False
        for parity in parities:
            e = end_at[b]
            j = np.arange(parity, b.size - 1, 2)
            cand = j[(~is_run_start[b[j + 1]]) & (e[j + 1] - b[j] <= MAX_COUNT)]
            if cand.size == 0:
                continue
            ok = try_fit(b[cand], e[cand + 1])
            if ok.any():
                merged = True
                drop = np.zeros(b.size, bool)
                drop[cand[ok] + 1] = True
                b = b[~drop]
        if not merged:
            break
    e = end_at[b]
    n = e - b
    I, A = I_at[b], A_at[b]
    neg = dirs[b] < 0
    heads = (axis + np.where(neg, HEAD_DIR_NEG, 0)).astype(np.int64)
    heads[-1] |= HEAD_FINAL
    anchors = np.where(b > 0, c[np.maximum(b - 1, 0)], start_anchor)
    return AxisSegments(heads, n.astype(np.int64), I, A, anchors, start_anchor, dirs, (ideal_ticks, 0.0, 1.0),
                        frac_bits)


def compress_times(axis: int, times: np.ndarray, t0: float, clock_hz: float, dirs: np.ndarray,
                   early_ticks: float, min_spacing: int, *, compiled: bool = True) -> AxisSegments:
    """`compress_axis` of the ideal ticks (times - t0) · clock_hz, without making that array first.

    The compiled route reads the ticks off the step times as it goes; the numpy
    route (``compiled=False`` or no numba) makes them and calls compress_axis.
    """
    src = (np.ascontiguousarray(times, dtype=np.float64), float(t0), float(clock_hz))
    if compiled and _kernels.HAVE_NUMBA and times.size:
        segs = _compress_compiled(axis, src, dirs, early_ticks, min_spacing, FRAC_BITS, 1, 3.0, (0, 1))
        if segs is not None:
            return segs
    return compress_axis(axis, (times - t0) * clock_hz, dirs, early_ticks, min_spacing, compiled=False)


def _compress_compiled(axis, src, dirs, early_ticks, min_spacing, frac_bits, merge_rounds, est_gain, parities):
    """`compress_axis` by the compiled kernel of the tick source ``src``; None where the numpy route must
    decide (a refusal).

    The scratch arrays are this thread's, reused from plan to plan (``stepping_buffers``: fresh pages
    cost more than the arithmetic here).
    """
    dr = np.ascontiguousarray(dirs, dtype=np.int8)
    K = src[0].size
    E = float(early_ticks)
    run_end, ratio, root = (POOL.scratch("run_end", K, np.int64), POOL.scratch("ratio", K),
                            POOL.scratch("root", K))     # this thread's
    nr = _kernels.chunk_levels(src, E, run_end, ratio, root)
    root = root[:nr]
    for cap in (min(K, K // 16 + 256), K):        # room for the usual number of segments, else for K
        segs = np.empty((4, cap), np.int64)
        code, ns = _kernels.compress(src, dr, E, int(min_spacing), int(frac_bits), (run_end, root),
                                     float(est_gain), int(merge_rounds), parities, segs)
        if code != _kernels.FULL:
            break
    if code != _kernels.OK:
        return None
    b, e, I, A = (segs[r, :ns].copy() for r in range(4))
    start_anchor = -int(math.ceil(early_ticks))
    v, t0, f = src
    prev = (v[b - 1] - t0) * f
    anchors = np.where(b > 0, (np.ceil(prev - early_ticks).astype(np.int64) + np.floor(prev).astype(np.int64)) // 2,
                       start_anchor)
    heads = (axis + np.where(dirs[b] < 0, HEAD_DIR_NEG, 0)).astype(np.int64)
    heads[-1] |= HEAD_FINAL
    return AxisSegments(heads, e - b, I, A, anchors, start_anchor, dirs, src, int(frac_bits))


def warm_kernels() -> None:
    """Compile (or load from numba's cache) the planner's kernels now, on a ten-step ramp.

    A first plan otherwise does it, holding the interpreter for the while: the
    Board calls this before its link (and the board's watchdog) starts.
    """
    if not _kernels.HAVE_NUMBA:
        return
    t = np.array([0.0, 0.5, 1.0])
    q = np.array([0.0, 0.25, 0.5])
    coeffs = np.zeros((2, 6))
    coeffs[:, 0], coeffs[:, 1] = q[:-1], np.diff(q)
    ist = ideal_steps(t, coeffs, 20.0, q)
    segs = compress_times(0, ist.times, 0.0, 1e6, ist.dirs, 25.0, 4)
    _kernels.min_gap(ist.times, 1e6)
    assert segs.exec_ticks.size == ist.times.size == 10


class SpacingError(Exception):
    """Two ideal steps closer than the pulse limit allows (raised to the planner)."""

    def __init__(self, axis, step):
        self.axis = axis
        self.step = step
        super().__init__(f"axis {axis + 1}: step {step} cannot keep the pulse spacing")
