"""Velocities and accelerations of sampled positions by a quintic penalised smoothing spline.

Used by ``read_csv`` when a file gives positions without derivatives.

Method (a "P-spline", Eilers & Marx 1996): each coordinate is fitted by a
quintic B-spline on uniformly spaced knots, one knot interval per
``KNOT_EVERY`` (2) samples, extended past both ends so that the basis is
uniform everywhere, minimising  Σ (y_k − f(t_k))² + λ Σ (Δ⁴c)²  where Δ⁴c
are fourth differences of the B-spline coefficients (a discrete ∫ f⁗², which
leaves cubics unpenalised, so constant jerk is not biased, even at the ends).
The normal equations are banded and solved by Cholesky, O(N).  λ is chosen
per coordinate by the discrepancy principle, the criterion of FITPACK's
smoothing splines: the smoothest fit whose residual Σ r² does not exceed
``TARGET`` · N σ², σ being the noise of the positions.  ``TARGET`` = 1.1 keeps
the budget clear of the plateau at ≈ N σ² where the residual of any good fit
of a smooth curve sits (on it the choice of λ would be erratic).  σ is
``noise_m`` if given, else estimated from the data by sixth differences,
σ̂² = mean((Δ⁶y)²) / C(12, 6), which cancel a smooth signal and keep white
noise (rounding to q decimals gives σ ≈ 10^−q / √12).

A coordinate whose σ̂ is at round-off level (below ``EXACT_NOISE`` ulps of
its magnitude, as for a file written at full precision) is interpolated
instead, by a quintic not-a-knot spline (``make_interp_spline``, k = 5).

Why not the alternatives (measured on sampled circles, see
docs/readme/trajectories.md): an interpolating spline amplifies rounding
noise into the accelerations (about 100× worse on data rounded to 1 µm);
scipy's ``make_smoothing_spline`` is cubic with natural end conditions,
forcing the acceleration to zero at both ends, and its GCV choice of λ
over-smoothed our circles by orders of magnitude; ``UnivariateSpline``
(FITPACK, k = 5) is as accurate but its knot search grows quadratically
(about a minute for 10⁵ samples).

Uniform knots suit nearly uniform sampling; strongly uneven times (gaps
spanning many knot intervals) are handled (λ is kept where the system stays
positive definite) but give poor derivatives across the gaps.  The
estimated derivatives are returned; the positions themselves are kept as
given (never replaced by the fit).  Where the path itself has a jump in jerk
(the quintic's ends) no spline follows the acceleration's kink exactly: at
1 kHz expect errors of a few percent of the peak acceleration there.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline
from scipy.linalg import LinAlgError, solveh_banded

from ..errors import InputError

DEGREE = 5
KNOT_EVERY = 2          # samples per knot interval
PENALTY_ORDER = 4       # differences of this order are penalised (cubics pass unbiased)
TARGET = 1.1           # residual budget in units of N σ̂² (see the module docstring)
EXACT_NOISE = 1e4       # σ̂ below this many ulps of the data is round-off: interpolate
MIN_SAMPLES = 8         # a quintic and a 6th-difference noise estimate need a few more than 6
_DIFF_ORDER = 6
_LOG_LAMBDA = (-14.0, 14.0)


def noise_estimate(y, t=None) -> np.ndarray:
    """σ̂ of white noise on smooth samples, per column, from sixth divided differences.

    Each run of 7 consecutive samples gives d = Σ w_j y_j with the weights of
    the sixth divided difference, normalised to Σ w_j² = 1: d vanishes for any
    quintic and has variance σ² for white noise, so σ̂² = mean(d²).  With
    uniform sampling (or t None) this is mean((Δ⁶y)²) / C(12, 6).
    """
    y = np.asarray(y, dtype=float)
    if t is None:
        d = np.diff(y, _DIFF_ORDER, axis=0)
        return np.sqrt(np.mean(d * d, axis=0) / comb(2 * _DIFF_ORDER, _DIFF_ORDER))
    t = np.asarray(t, dtype=float)
    u = (t - t[0]) / (t[-1] - t[0])            # unit interval: the weights stay in range
    m = _DIFF_ORDER + 1
    win = np.lib.stride_tricks.sliding_window_view(u, m)          # (N-6, 7)
    gaps = win[:, :, None] - win[:, None, :]
    gaps[:, np.arange(m), np.arange(m)] = 1.0
    w = 1.0 / np.prod(gaps, axis=2)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    yw = np.lib.stride_tricks.sliding_window_view(y, m, axis=0)   # (N-6, d, 7)
    d = np.einsum("nj,ncj->nc", w, yw)
    return np.sqrt(np.mean(d * d, axis=0))


@dataclass(frozen=True, eq=False)
class SplineFit:
    """Derivatives (N, d) at the sample times, with the noise level and λ used per column."""

    d1: np.ndarray
    d2: np.ndarray
    noise_m: np.ndarray
    lam: np.ndarray


def _banded_gram(B, n):
    """BᵀB of a B-spline design matrix in upper banded storage (DEGREE super-diagonals)."""
    G = (B.T @ B).todia()
    ab = np.zeros((DEGREE + 1, n))
    for off, row in zip(G.offsets, G.data):
        if 0 <= off <= DEGREE:
            ab[DEGREE - off, off:] = row[off:]
    return ab


def _banded_penalty(n, order):
    """DᵀD of the ``order``-th difference operator in upper banded storage (``order`` super-diagonals)."""
    d = np.array([(-1.0) ** (order - i) * comb(order, i) for i in range(order + 1)])
    m = n - order
    P = np.zeros((order + 1, n))
    for i in range(order + 1):
        for j in range(i, order + 1):
            P[order - (j - i), j:j + m] += d[i] * d[j]
    return P


def _penalised(solve, col, target, lams):
    """Coefficients of the smoothest fit with residual <= target (bisection on log λ)."""

    def attempt(log_lam):
        try:
            return solve(col, log_lam)
        except LinAlgError:  # numerically singular at this λ (gaps in t, or λ swamping the data)
            return None

    lo, hi = _LOG_LAMBDA
    low = attempt(lo)
    while low is None and lo < hi:
        lo += 2.0
        low = attempt(lo)
    high = attempt(hi)
    while high is None and hi > lo:
        hi -= 2.0
        high = attempt(hi)
    if low is None or high is None:
        raise InputError("samples", "the times are too unevenly spaced for the smoothing spline "
                         "(knot intervals without samples)")
    (rss, c), (rss_hi, c_hi) = low, high
    if rss_hi <= target:
        lo, c = hi, c_hi
    elif rss < target:
        while hi - lo > 0.02:   # the residual grows monotonically with λ
            mid = 0.5 * (lo + hi)
            got = attempt(mid)
            if got is not None and got[0] <= target:
                lo, c = mid, got[1]
            else:
                hi = mid
    lams[col] = 10.0 ** lo
    return c


def spline_derivatives(t, Y, noise_m=None) -> SplineFit:
    """First and second time derivatives of the columns of Y (N, d) sampled at t (N,).

    ``noise_m``: None (estimate per column; round-off-level columns are
    interpolated), a number σ in the units of Y (the same for every column)
    or 0 (least squares on the knots with a vanishing regularisation).
    """
    t = np.asarray(t, dtype=float)
    Y = np.asarray(Y, dtype=float)
    one = Y.ndim == 1
    Y = Y[:, None] if one else Y
    N = t.size
    if N < MIN_SAMPLES:
        raise InputError("samples", f"at least {MIN_SAMPLES} are needed to estimate derivatives, got {N}")
    if Y.shape[0] != N:
        raise InputError("positions", f"must have {N} rows to match t, got {Y.shape[0]}")
    if noise_m is None:
        sigma = noise_estimate(Y, t)
    else:
        if not np.isfinite(noise_m) or noise_m < 0:
            raise InputError("noise_m", f"must be a finite number >= 0, got {noise_m!r}")
        sigma = np.full(Y.shape[1], float(noise_m))
    M = max(1, (N - 1) // KNOT_EVERY)
    h = (t[-1] - t[0]) / M
    knots = t[0] + h * np.arange(-DEGREE, M + DEGREE + 1)
    knots[DEGREE], knots[M + DEGREE] = t[0], t[-1]   # exact ends: every sample lies inside the base interval
    B = BSpline.design_matrix(t, knots, DEGREE).tocsr()
    n = B.shape[1]
    G = _banded_gram(B, n)
    Pen = _banded_penalty(n, PENALTY_ORDER)
    scale = float(np.mean(G[DEGREE]))  # λ is relative to the data term's mean diagonal (scale-free)
    BtY = B.T @ Y

    def solve(col, log_lam):
        A = G.copy()
        A[DEGREE - PENALTY_ORDER:] += (scale * 10.0 ** log_lam) * Pen
        c = solveh_banded(A, BtY[:, col], check_finite=False)
        r = B @ c - Y[:, col]
        return float(r @ r), c

    d1 = np.empty_like(Y)
    d2 = np.empty_like(Y)
    lams = np.zeros(Y.shape[1])
    exact = sigma <= EXACT_NOISE * np.finfo(float).eps * np.maximum(np.max(np.abs(Y), axis=0), 1e-300)
    for col in range(Y.shape[1]):
        if exact[col] and noise_m is None:
            # round-off-level noise (e.g. a file written at full precision): interpolate
            spl = make_interp_spline(t, Y[:, col], k=DEGREE)
        else:
            spl = BSpline(knots, _penalised(solve, col, TARGET * N * sigma[col] ** 2, lams), DEGREE)
        d1[:, col] = spl.derivative(1)(t)
        d2[:, col] = spl.derivative(2)(t)
    if one:
        d1, d2 = d1[:, 0], d2[:, 0]
    return SplineFit(d1, d2, sigma, lams)
