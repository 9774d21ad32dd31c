"""Compiled kernels of hardware/stepping.py (numba): the same arithmetic, a step at a time.

``stepping.py``'s numpy route is the reference definition; these kernels do
the identical IEEE operations in the identical order (no fast-math, so no
reassociation or fused multiply-add), one step or one candidate segment at a
time instead of one array at a time, and stop verifying a candidate at its
first misplaced step.  Results equal the reference's exactly (step times,
segments and ticks bit for bit: tests/hardware/test_hw_planner_compiled.py).
The steps whose first Newton step does not settle take a second one, and the
few left the reference's bracketed iteration with its own round schedule (`newton`); a segment that
cannot keep the pulse spacing is handed back to the numpy route, which
raises the refusal.  All kernels release the GIL (the planner runs the axes
on two threads).
"""
from __future__ import annotations

import math

import numpy as np

from delta_core.jit import HAVE_NUMBA, njit

from .protocol import MAX_ADD, MAX_COUNT, MAX_INTERVAL

FILTER_HALF = 16           # the chunk estimate's running maximum spans 33 steps (stepping._initial_chunks)
OK, SPACING, FULL = 0, 1, 2   # compress kernel outcomes (FULL: more segments than ``segs`` holds)
BERN = np.array([[math.comb(k, j) / math.comb(4, j) if j <= k else 0.0 for j in range(5)] for k in range(5)])
CBRT_MAGIC = 0x553F000000000000   # bits of a double x: this − bits // 3 ≈ the bits of x^(-1/3) (within 7.5 %)


# ----------------------------------------------------------------- ideal steps

@njit(cache=True, nogil=True)
def _polyval(cx, p, s, deg):
    """Horner from the top, as stepping._polyval: row p of cx, degree ``deg``, at s."""
    out = cx[p, deg]
    for j in range(deg - 1, -1, -1):
        out = out * s + cx[p, j]
    return out


@njit(cache=True, nogil=True)
def _fdiv(a, b):
    """a / b as numpy computes it (±inf, NaN for 0/0): numba raises ZeroDivisionError instead.

    A monotone piece of zero length in s (a knot that is also an extremum) has span_s = 0.
    """
    if b != 0.0:
        return a / b
    if a == 0.0 or a != a:
        return np.nan
    return np.inf if (a > 0.0) == (np.copysign(1.0, b) > 0.0) else -np.inf


@njit(cache=True, nogil=True)
def _clip03(x):
    """np.clip(x, 0, 3): a NaN stays NaN, -0.0 stays -0.0."""
    if x < 0.0:
        x = 0.0
    if x > 3.0:
        x = 3.0
    return x


@njit(cache=True, nogil=True)
def _arg_extreme(x, sign):
    """np.argmin (sign 1) / np.argmax (sign -1): the first extreme, or the first NaN."""
    best, at = x[0], 0
    for k in range(1, x.size):
        if best != best:
            break
        v = x[k]
        if v != v or sign * v < sign * best:
            best, at = v, k
    return at


@njit(cache=True, nogil=True)
def monotone(cx, d, mono):
    """`stepping._classify` of every knot interval: d (P, 5) ← dx/ds's coefficients, mono (P,) ← monotone."""
    bern = np.empty(5)
    for p in range(cx.shape[0]):
        scale = 0.0
        for j in range(6):
            scale = max(scale, abs(cx[p, j]))
        scale += 1.0
        for j in range(5):
            d[p, j] = cx[p, j + 1] * float(j + 1)
        pos, neg, big = True, True, 0.0
        for k in range(5):
            b = d[p, 0] * BERN[k, 0]
            for j in range(1, k + 1):
                b = b + d[p, j] * BERN[k, j]
            pos &= b > 0
            neg &= b < 0
            big = max(big, abs(b))
        mono[p] = big <= 1e-13 * scale or pos or neg


@njit(cache=True, nogil=True)
def ideal(cx, d, piece, sa, sb, t_knots, h, xk, use_xk, tbuf, dbuf):
    """`stepping.ideal_steps` after the split into monotone pieces, in compiled passes.

    cx (P, 6), d (P, 5): coefficients of x and dx/ds per knot interval; piece/sa/sb
    the monotone pieces; xk the knot values (used where ``use_xk``); tbuf, dbuf: memory
    for the times and directions (their first entries are used; fresh arrays where they
    are too short).  Returns (times, dirs, x_start, x_end, x_min, x_max, t_min, t_max,
    code): code -1 when the times go backwards (a solver bug: never sent).
    """
    M = piece.size
    xa, xb, na = np.empty(M), np.empty(M), np.empty(M)
    n, sgn = np.empty(M, np.int64), np.empty(M, np.int64)
    safe, m0, m1, span_s = np.empty(M), np.empty(M), np.empty(M), np.empty(M)
    t0, hp = np.empty(M), np.empty(M)
    ext_t, ext_x = np.empty(M + 1), np.empty(M + 1)
    total = 0
    for i in range(M):
        p = piece[i]
        a = _polyval(cx, p, sa[i], 5)
        b = _polyval(cx, p, sb[i], 5)
        if use_xk:
            if sa[i] == 0.0:
                a = xk[p]
            if sb[i] == 1.0:
                b = xk[p + 1]
        xa[i], xb[i] = a, b
        na[i] = np.floor(a + 0.5)
        cnt = np.int64(np.floor(b + 0.5) - na[i])
        n[i] = abs(cnt)
        sgn[i] = (cnt > 0) - (cnt < 0)
        total += n[i]
        t0[i], hp[i] = t_knots[p], h[p]
        ext_t[i] = t_knots[p] + sa[i] * h[p]
        ext_x[i] = a
        dxa = _polyval(d, p, sa[i], 4)
        dxb = _polyval(d, p, sb[i], 4)
        span_x = b - a
        span_s[i] = sb[i] - sa[i]
        safe[i] = span_x if span_x != 0 else 1.0
        m0[i] = _clip03(_fdiv(span_x / dxa if dxa != 0 else 3.0, span_s[i])) - 1.0
        m1[i] = _clip03(_fdiv(span_x / dxb if dxb != 0 else 3.0, span_s[i])) - 1.0
    ext_t[M], ext_x[M] = t_knots[t_knots.size - 1], xb[M - 1]
    kmin, kmax = _arg_extreme(ext_x, 1.0), _arg_extreme(ext_x, -1.0)
    if total > tbuf.size or total > dbuf.size:
        tbuf, dbuf = np.empty(total), np.empty(total, np.int8)
    times, dirs = tbuf[:total], dbuf[:total]
    code = 0
    if total:
        code = crossings(cx, piece, na, sgn, n, xa, safe, m0, m1, sa, sb, span_s, t0, hp, times, dirs)
    return (times, dirs, xa[0], xb[M - 1], ext_x[kmin], ext_x[kmax], ext_t[kmin], ext_t[kmax], code)


@njit(cache=True, nogil=True)
def crossings(cx, piece, na, sgn, n, xa, safe, m0, m1, sa, sb, span_s, t0, h, times, dirs):
    """Half-integer crossings of the monotone pieces: Hermite guess of s(x) + one Newton step.

    Piece i (coefficients cx[piece[i]] in s, value xa[i] at sa[i]) carries n[i] steps
    in direction sgn[i].  Writes ``times``/``dirs``.  Steps whose first Newton step did
    not settle take a second one (`_second_step`); the few left go through `newton`, the
    reference's bracketed iteration.  Returns their number, or -1 when the times go backwards
    (a solver bug: never sent).
    """
    K = times.size
    left = np.zeros(piece.size, np.int64)           # per piece: steps unsettled after two Newton steps
    nbad = 0
    k = 0
    order_ok = True
    prev_left = 0                                   # left of the piece that holds step k - 1
    for i in range(piece.size):
        p = piece[i]
        tv, dv = times[k:k + n[i]], dirs[k:k + n[i]]
        _guess_and_step(cx[p, 0], cx[p, 1], cx[p, 2], cx[p, 3], cx[p, 4], cx[p, 5], na[i], sgn[i], xa[i],
                        safe[i], m0[i], m1[i], sa[i], sb[i], span_s[i], t0[i], h[i], tv, dv)
        for kk in range(n[i]):                      # while the piece is in cache: the unsettled (dirs 0, times: s)
            if dv[kk] == 0:
                s2 = _second_step(cx, p, na[i] + sgn[i] * (kk + 0.5), tv[kk], sa[i], sb[i])
                if s2 == s2:
                    tv[kk] = t0[i] + s2 * h[i]
                    dv[kk] = sgn[i]
                else:
                    left[i] += 1
        if n[i] and left[i] == 0:                   # the order check too (pieces with steps left: below)
            order_ok &= _ordered(times, k + 1 if (k == 0 or prev_left) else k, k + n[i])
        if n[i]:
            prev_left = left[i]
        nbad += left[i]
        k += n[i]
    bad, bad_s = np.empty((2, nbad), np.int64), np.empty(nbad)
    nbad = 0
    k = 0
    for i in range(piece.size):                     # the rest: dirs 0, times holding the first step's s
        if left[i]:
            for kk in range(k, k + n[i]):
                if dirs[kk] == 0:
                    bad[0, nbad] = kk
                    bad[1, nbad] = i
                    bad_s[nbad] = times[kk]
                    dirs[kk] = sgn[i]
                    nbad += 1
        k += n[i]
    if nbad:
        newton(cx, piece, na, sgn, n, sa, sb, t0, h, bad, bad_s, nbad, times)
        k = 0
        for i in range(piece.size):                 # the order around the pieces the iteration finished
            if left[i]:
                order_ok &= _ordered(times, max(k, 1), min(k + n[i] + 1, K))
            k += n[i]
    return nbad if order_ok else -1


@njit(cache=True, nogil=True)
def _ordered(times, a, b):
    """times[k] >= times[k - 1] for a <= k < b (a NaN passes, as it did in the one pass this replaces)."""
    x, y = times[a:b], times[a - 1:b - 1]          # views: no index wraparound, no early exit, so it vectorises
    back = 0
    for k in range(x.size):
        back += np.int64(x[k] < y[k])
    return back == 0


@njit(cache=True, nogil=True)
def _guess_and_step(c0, c1, c2, c3, c4, c5, na_i, sg, xa_i, safe_i, m0_i, m1_i, lo, hi, span, t0_i, h_i, tv, dv):
    """The steps of one piece; a straight loop (no early exit, no call), so that it vectorises.

    Settled steps get their time and direction, unsettled ones direction 0 and their s.
    """
    dr = np.int8(sg)
    for kk in range(tv.size):
        level = na_i + sg * (kk + 0.5)
        u = (level - xa_i) / safe_i
        v = 1.0 - u
        H = u + u * v * (m0_i * v - m1_i * u)
        s = lo + span * H
        p = c5
        dp = 0.0
        dp = dp * s + p
        p = p * s + c4
        dp = dp * s + p
        p = p * s + c3
        dp = dp * s + p
        p = p * s + c2
        dp = dp * s + p
        p = p * s + c1
        dp = dp * s + p
        p = p * s + (c0 - level)
        step = p / (dp if dp != 0 else np.inf)
        s = s - step
        ok = abs(step) <= 1e-7 and s >= lo and s <= hi and dp != 0
        tv[kk] = t0_i + s * h_i if ok else s
        dv[kk] = dr if ok else np.int8(0)


@njit(cache=True, nogil=True)
def _quintic(c, i, level, s):
    """Row i of c (a quintic in s, constant term first) minus level, and its derivative, by Horner."""
    p = c[i, 5]
    dp = 0.0
    for j in range(4, 0, -1):
        dp = dp * s + p
        p = p * s + c[i, j]
    dp = dp * s + p
    return p * s + (c[i, 0] - level), dp


@njit(cache=True, nogil=True)
def _second_step(c, i, level, s, lo, hi):
    """`stepping._crossings`' second Newton step from s clipped to [lo, hi]: the new s, NaN if it does not settle."""
    if s < lo:                                       # np.clip(s, lo, hi)
        s = lo
    if s > hi:
        s = hi
    p, dp = _quintic(c, i, level, s)
    step = p / (dp if dp != 0 else np.inf)
    new = s - step
    if abs(step) <= 1e-7 and new >= lo and new <= hi and dp != 0:
        return new
    return np.nan


@njit(cache=True, nogil=True)
def _newton_update(c, i, level, sg, s, lo, hi, tol):
    """One step of `stepping._newton` for one root of row i of c: (new s, lo, hi, done)."""
    p, dp = _quintic(c, i, level, s)
    if sg * p < 0:                                   # the root lies later in s
        lo = s
    else:
        hi = s
    step = p / (dp if dp != 0 else np.inf)
    new = s - step
    done = (abs(step) <= tol and dp != 0) or (hi - lo <= 1e-15)
    if (dp == 0 or new < lo or new > hi) and not done:
        new = 0.5 * (lo + hi)
    return new, lo, hi, done


@njit(cache=True, nogil=True)
def newton(c, piece, na, sgn, n, sa, sb, t0, h, bad, bad_s, nbad, times, tol=1e-9, max_iter=100):
    """`stepping._newton` on the unsettled steps, root by root with the reference's schedule.

    The reference iterates all roots together until, from its third round on, more
    than half are done; from then on each root stops at its own first done round.
    The same rounds here, so the same roots bit for bit.
    """
    first = np.empty(n.size, np.int64)            # first step of each piece
    acc = 0
    for i in range(n.size):
        first[i] = acc
        acc += n[i]
    level = np.empty(nbad)
    s = np.empty(nbad)
    lo = np.empty(nbad)
    hi = np.empty(nbad)
    done = np.zeros(nbad, np.bool_)
    for q in range(nbad):
        k, i = bad[0, q], bad[1, q]
        level[q] = na[i] + sgn[i] * ((k - first[i]) + 0.5)
        lo[q], hi[q] = sa[i], sb[i]
        x = bad_s[q]                                 # np.clip(s, lo, hi)
        if x < lo[q]:
            x = lo[q]
        if x > hi[q]:
            x = hi[q]
        s[q] = x
    together = True
    it_end = max_iter
    for it in range(max_iter):                      # all roots in lock step
        nd = 0
        for q in range(nbad):
            i = bad[1, q]
            s[q], lo[q], hi[q], done[q] = _newton_update(c, piece[i], level[q], sgn[i], s[q], lo[q], hi[q],
                                                         tol)
            nd += done[q]
        if it >= 2 and nd / nbad > 0.5:
            it_end = it
            break
        if nd == nbad:
            together = False
            break
    if together and it_end < max_iter:
        for q in range(nbad):                       # then each root until its own first done round
            if done[q]:
                continue
            i = bad[1, q]
            for it in range(it_end + 1, max_iter):
                s[q], lo[q], hi[q], d = _newton_update(c, piece[i], level[q], sgn[i], s[q], lo[q], hi[q], tol)
                if d:
                    break
    for q in range(nbad):
        i = bad[1, q]
        times[bad[0, q]] = t0[i] + s[q] * h[i]


# ----------------------------------------------------------------- segments

@njit(cache=True, nogil=True)
def _tick(T, k):
    """Ideal tick k of the source T = (values, t0, scale): (values[k] - t0) · scale, as numpy computes it.

    (The planner passes the step times, so that no array of ticks is made; a caller
    with ticks passes (ticks, 0.0, 1.0), exactly the ticks.)
    """
    v, t0, f = T
    return (v[k] - t0) * f


@njit(cache=True, nogil=True)
def _d3(T, i):
    """|third difference| of the ideal ticks at i, the last one repeated for the final three steps."""
    j = min(i, T[0].size - 4)
    return abs(_tick(T, j + 3) - 3 * _tick(T, j + 2) + 3 * _tick(T, j + 1) - _tick(T, j))


@njit(cache=True, nogil=True)
def _block(T, q, last_d3, tk, vals, pre, suf):
    """|d3| of padded block q (padded index p = step + FILTER_HALF, -1 outside), prefix and suffix maxima.

    The block's 36 ticks are computed once (``tk``); d3 at j uses ticks j..j+3, the
    last three steps repeat the value at K - 4 (``last_d3``).
    """
    K = T[0].size
    w = 2 * FILTER_HALF + 1
    j0 = q * w - FILTER_HALF
    for m in range(w + 3):
        jj = j0 + m
        tk[m] = _tick(T, jj) if 0 <= jj < K else 0.0
    for o in range(w):
        j = j0 + o
        if j < 0 or j >= K:
            vals[o] = -1.0
        elif j <= K - 4:
            vals[o] = abs(tk[o + 3] - 3 * tk[o + 2] + 3 * tk[o + 1] - tk[o])
        else:
            vals[o] = last_d3
    pre[0] = vals[0]
    for o in range(1, w):
        pre[o] = max(pre[o - 1], vals[o])
    suf[w - 1] = vals[w - 1]
    for o in range(w - 2, -1, -1):
        suf[o] = max(suf[o + 1], vals[o])


@njit(cache=True, nogil=True)
def cube_roots(x, root, n):
    """root[:n] ← `stepping.cube_root`(x[:n]), the same operations (x[:n] is clipped in place).

    Straight loops without a division (no call, no early exit), so that they vectorise.
    """
    xb, rb = x.view(np.int64), root.view(np.int64)
    for k in range(n):
        x[k] = min(max(x[k], 1e-300), 1e300)
        rb[k] = CBRT_MAGIC - xb[k] // 3
    for k in range(n):                              # the four Newton steps written out
        r, c = root[k], x[k]
        r = r * (4.0 - c * r * r * r) * (1.0 / 3.0)
        r = r * (4.0 - c * r * r * r) * (1.0 / 3.0)
        r = r * (4.0 - c * r * r * r) * (1.0 / 3.0)
        r = r * (4.0 - c * r * r * r) * (1.0 / 3.0)
        root[k] = c * r * r


@njit(cache=True, nogil=True)
def chunk_levels(T, early_ticks, run_end, ratio, root):
    """Runs of equal values of the filtered third difference d3m of the ideal ticks (`_initial_chunks`).

    d3m[i] = max |d3| over [i-16, i+16] clipped to the array (scipy's reflect mode,
    for a maximum), inf for fewer than four steps: van Herk / Gil-Werman blocks of 33
    (no array of K values).  Writes each run's end (exclusive) to ``run_end``,
    E / max(d3m, 1e-300) to ``ratio`` and its cube root (`cube_roots`) to ``root``; returns
    the number of runs.
    """
    K = T[0].size
    if K < 4:
        run_end[0] = K
        ratio[0] = early_ticks / max(np.inf, 1e-300)
        cube_roots(ratio, root, 1)
        return 1
    w = 2 * FILTER_HALF + 1
    vals, pre, suf = np.empty(w), np.empty(w), np.empty(w)
    vals2, pre2, suf2 = np.empty(w), np.empty(w), np.empty(w)
    tk = np.empty(w + 3)
    last_d3 = _d3(T, K - 4)
    _block(T, 0, last_d3, tk, vals, pre, suf)
    nr = 0
    last = 0.0
    i = 0
    q = 0
    while i < K:
        _block(T, q + 1, last_d3, tk, vals2, pre2, suf2)   # window [i, i + 32] (padded): suffix of q, prefix of q + 1
        for o in range(w):
            if i >= K:
                break
            m = suf[0] if o == 0 else max(suf[o], pre2[o - 1])
            if i == 0 or m != last:
                if i > 0:
                    run_end[nr - 1] = i
                ratio[nr] = early_ticks / max(m, 1e-300)
                nr += 1
                last = m
            i += 1
        vals, vals2 = vals2, vals
        pre, pre2 = pre2, pre
        suf, suf2 = suf2, suf
        q += 1
    run_end[nr - 1] = K
    cube_roots(ratio, root, nr)
    return nr


@njit(cache=True, nogil=True)
def _window(T, k, E):
    """(lo, hi) of step k: never late, at most E early (integer ticks)."""
    t = _tick(T, k)
    return np.int64(np.ceil(t - E)), np.int64(np.floor(t))


@njit(cache=True, nogil=True)
def _centre(T, k, E):
    lo, hi = _window(T, k, E)
    return (lo + hi) // 2


@njit(cache=True, nogil=True)
def _fit_mid(T, E, b, e, start_anchor, min_spacing, F):
    """(ok, interval, add) of segment [b, e): `_fit(..., fit="mid")` of one candidate, first failure ends it."""
    n = e - b
    anchor = _centre(T, b - 1, E) if b > 0 else start_anchor
    c_last = _centre(T, e - 1, E)
    one = float(1 << F)
    nf = float(n)
    Yn = (c_last - anchor + 0.5) * one
    mm = (n + 1) // 2
    mmf = float(mm)
    den = mmf * (mmf - nf) * 0.5
    lo_m, hi_m = _window(T, b + mm - 1, E)
    mid_m = (lo_m + hi_m + 1) * 0.5
    ym = (mid_m - anchor) * one - Yn * mmf / nf
    Af = np.rint(ym / (den if den != 0 else np.inf))
    If = np.rint((Yn - Af * nf * (nf - 1) * 0.5) / nf)
    if not (abs(If) < 2.0 ** 62 and abs(Af) < 2.0 ** 62):
        return False, 0, 0
    I = np.int64(If)
    A = np.int64(Af)
    last = I + (n - 1) * A
    if not (I > 0 and I < MAX_INTERVAL and last > 0 and last < MAX_INTERVAL and abs(A) < MAX_ADD):
        return False, I, A
    a0 = anchor << F
    if ((a0 + n * I + A * ((n * (n - 1)) >> 1)) >> F) != c_last:
        return False, I, A
    # step m's tick (a0 + m I + A m(m-1)/2) >> F by exact integer sums (y += d, d += A), and the
    # window test on the float tick t: an integer ex is in [ceil(t - E), floor(t)] iff t - E <= ex <= t
    v, t0, f = T
    y, dy = a0, I
    prev = anchor if b > 0 else np.int64(-(1 << 62))    # the move's first step follows the start tick
    for k in range(b, e):
        y += dy
        dy += A
        ex = y >> F
        t = (v[k] - t0) * f
        x = float(ex)
        if x > t or x < t - E or ex - prev < min_spacing:
            return False, I, A
        prev = ex
    return True, I, A


@njit(cache=True, nogil=True)
def _bisect(T, E, b0, e0, start_anchor, min_spacing, F, segs, ns):
    """Accept [b0, e0) or bisect it until every part fits; appends (b, e, I, A) in step order."""
    stack = np.empty((64, 2), np.int64)
    stack[0, 0], stack[0, 1] = b0, e0
    top = 1
    while top:
        top -= 1
        b, e = stack[top, 0], stack[top, 1]
        ok, I, A = _fit_mid(T, E, b, e, start_anchor, min_spacing, F)
        if ok:
            if ns == segs.shape[1]:
                return -2
            segs[0, ns], segs[1, ns], segs[2, ns], segs[3, ns] = b, e, I, A
            ns += 1
        elif e - b == 1:
            return -1
        else:                                        # left half on top: segments come out in order
            m = (b + e) // 2
            stack[top, 0], stack[top, 1] = m, e
            stack[top + 1, 0], stack[top + 1, 1] = b, m
            top += 2
    return ns


@njit(cache=True, nogil=True)
def compress(T, dirs, E, min_spacing, F, levels, gain, merge_rounds, parities, segs):
    """Chunks, bisection and merging of `stepping.compress_axis` (fit="mid"), windows on the fly.

    ``levels`` = (run_end, root): `chunk_levels`' runs and the cube root of each run's
    ratio; the chunk-length estimate is clip(gain · root, 1, MAX_COUNT).  ``segs``
    (4, capacity) int64 receives segment starts, ends, intervals and adds.  Returns
    (outcome, number of segments); SPACING: some single step cannot keep the
    pulse spacing (the numpy route names it); FULL: call again with room for K.
    """
    K = T[0].size
    start_anchor = -np.int64(math.ceil(E))
    run_end, root = levels
    # chunk starts: where floor(Σ 1/n_est) steps up, and every run of one direction
    ns = 0
    W = 0.0
    prev_floor = 0.0
    r = 0
    inv = 1.0 / min(max(gain * root[0], 1.0), float(MAX_COUNT))
    b0 = 0
    for k in range(K):
        if k == run_end[r]:
            r += 1
            inv = 1.0 / min(max(gain * root[r], 1.0), float(MAX_COUNT))
        W += inv
        f = np.floor(W)
        if k > 0 and (dirs[k] != dirs[k - 1] or f != prev_floor):
            ns = _chunk(T, E, b0, k, start_anchor, min_spacing, F, segs, ns)
            if ns < 0:
                return (SPACING if ns == -1 else FULL), 0
            b0 = k
        prev_floor = f
    ns = _chunk(T, E, b0, K, start_anchor, min_spacing, F, segs, ns)
    if ns < 0:
        return (SPACING if ns == -1 else FULL), 0
    for _ in range(merge_rounds):                  # merge neighbours while the fit holds
        merged = False
        for parity in parities:
            no = 0
            j = 0
            while j < ns:
                if j >= parity and (j - parity) % 2 == 0 and j + 1 < ns:
                    bj, bj1, e = segs[0, j], segs[0, j + 1], segs[1, j + 1]
                    if dirs[bj1] == dirs[bj1 - 1] and e - bj <= MAX_COUNT:
                        ok, I, A = _fit_mid(T, E, bj, e, start_anchor, min_spacing, F)
                        if ok:
                            segs[0, no], segs[1, no], segs[2, no], segs[3, no] = bj, e, I, A
                            merged = True
                            no += 1
                            j += 2
                            continue
                for row in range(4):
                    segs[row, no] = segs[row, j]
                no += 1
                j += 1
            ns = no
        if not merged:
            break
    return OK, ns


@njit(cache=True, nogil=True)
def step_ticks(anchors, counts, intervals, adds, F, ex):
    """The exact board tick of every step: (anchor·2^F + m·interval + add·m(m-1)/2) >> F, m = 1..count."""
    k = 0
    for j in range(counts.size):
        a0, I, A = anchors[j] << F, intervals[j], adds[j]
        for m in range(1, counts[j] + 1):
            ex[k] = (a0 + m * I + A * ((m * (m - 1)) >> 1)) >> F
            k += 1


@njit(cache=True, nogil=True)
def _chunk(T, E, b0, e0, start_anchor, min_spacing, F, segs, ns):
    """One initial chunk, cut into pieces of at most MAX_COUNT steps, each bisected as needed."""
    while b0 < e0:
        e1 = min(e0, b0 + MAX_COUNT)
        ns = _bisect(T, E, b0, e1, start_anchor, min_spacing, F, segs, ns)
        if ns < 0:
            return ns
        b0 = e1
    return ns


@njit(cache=True, nogil=True)
def min_gap(times, scale):
    """(min of (t[k+1] - t[k]) · scale, first k where it is reached): np.diff(times) * scale, no array."""
    best = np.inf
    at = 0
    for k in range(times.size - 1):
        d = (times[k + 1] - times[k]) * scale
        if d < best:
            best = d
            at = k
    return best, at


__all__ = ["HAVE_NUMBA", "monotone", "ideal", "crossings", "newton", "cube_roots", "chunk_levels", "compress",
           "step_ticks", "min_gap", "OK", "SPACING", "FULL", "BERN", "CBRT_MAGIC"]
