"""Typed errors of the numeric core.

Every error says what was wrong and where (which field, which leg, which
sample) so that a user can act on it; none of them is ever replaced by a NaN.
"""
from __future__ import annotations


class DeltaError(Exception):
    """Base class of every error the suite raises on purpose."""


class DescriptionError(DeltaError, ValueError):
    """A robot description (preset or user file) has a bad field."""

    def __init__(self, field: str, reason: str, source: str | None = None):
        self.field = field
        self.reason = reason
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}field '{field}': {reason}")


class KinematicsError(DeltaError, ValueError):
    """A pose or joint vector cannot be handled; names sample, point and leg."""

    def __init__(self, reason: str, sample: int | None = None, point=None,
                 leg: int | None = None):
        self.reason = reason
        self.sample = sample
        self.point = None if point is None else tuple(float(v) for v in point)
        self.leg = leg
        parts = []
        if sample is not None:
            parts.append(f"sample {sample}")
        if self.point is not None:
            parts.append("point (" + ", ".join(f"{v:.6g}" for v in self.point) + ")")
        if leg is not None:
            parts.append(f"leg {leg + 1}")
        where = (" at " + ", ".join(parts)) if parts else ""
        super().__init__(f"{reason}{where}")


class UnreachableError(KinematicsError):
    """The target lies outside the workspace (or outside a joint limit)."""


class SingularityError(KinematicsError):
    """The configuration is at or too near a singularity (conditioning above threshold)."""


class InputError(DeltaError, ValueError):
    """A non-finite or badly shaped numeric input; names the argument and sample."""

    def __init__(self, what: str, reason: str, sample: int | None = None):
        self.what = what
        self.reason = reason
        self.sample = sample
        where = f" (sample {sample})" if sample is not None else ""
        super().__init__(f"{what}: {reason}{where}")


def check_finite(name: str, array) -> None:
    """Raise InputError naming the first non-finite sample of ``array``."""
    import numpy as np

    a = np.asarray(array, dtype=float)
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        sample = int(bad[0]) if a.ndim > 1 else None
        raise InputError(name, "contains a non-finite value", sample)
