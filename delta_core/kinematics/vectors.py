"""Small-array vector helpers: np.stack / np.cross cost microseconds each on tiny arrays."""
from __future__ import annotations

import numpy as np


def vec3(x, y, z):
    """Stack three broadcastable arrays on a new last axis."""
    out = np.empty(np.broadcast_shapes(np.shape(x), np.shape(y), np.shape(z)) + (3,))
    out[..., 0], out[..., 1], out[..., 2] = x, y, z
    return out


def cross(a, b):
    """a × b on the last axis."""
    return vec3(a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0])
