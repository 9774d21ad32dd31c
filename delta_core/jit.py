"""numba's ``njit``, or a no-op stand-in where numba is missing (callers then take the numpy routes).

The one place that decides whether compiled code is available (``HAVE_NUMBA``);
``dynamics.backend`` decides, once per model object, which route to take.
"""
from __future__ import annotations

try:  # numba is a core dependency, but keep the suite usable where it is missing
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    HAVE_NUMBA = False

    def njit(*a, **k):
        return (lambda f: f) if not (a and callable(a[0])) else a[0]

__all__ = ["HAVE_NUMBA", "njit"]
