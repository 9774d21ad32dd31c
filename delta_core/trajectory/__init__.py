"""Platform trajectories: analytic paths, time laws, the pick-and-place cycle,
the theory §4 reference paths, sampling and CSV files.

Every path has ``evaluate(t) -> (P, dP, ddP)`` with exact analytic
derivatives (scalar t -> (3,), array t (N,) -> (N, 3); m, m/s, m/s²) and
``duration`` (None for periodic or unbounded paths).  ``sample`` turns a path
into a validated ``Trajectory``; ``read_csv`` / ``write_csv`` move one to and
from a file.
"""
from .paths import (Circle, Dwell, Ellipse, Harmonic, Helix, Line, PointToPoint,  # noqa: F401
                    Sequence, default_duration, plane_basis)
from .timing import LimitedMove, QuinticScaling, smoothstep5  # noqa: F401
from .pick_and_place import PickAndPlace, STANDARD_HEIGHT_M, STANDARD_WIDTH_M  # noqa: F401
from .factory import make_path  # noqa: F401
from .reference import (reference, reference_period, fallback_circle,  # noqa: F401
                        largest_circle_radius)
from .sampled import MAX_SAMPLES, Trajectory, sample  # noqa: F401
from .csvio import read_csv, write_csv, TrajectoryFileError, COLUMNS  # noqa: F401
from .smoothing import spline_derivatives, noise_estimate  # noqa: F401

__all__ = [
    "Circle", "Dwell", "Ellipse", "Harmonic", "Helix", "Line", "PointToPoint", "Sequence",
    "default_duration", "plane_basis", "LimitedMove", "QuinticScaling", "smoothstep5",
    "PickAndPlace", "STANDARD_HEIGHT_M", "STANDARD_WIDTH_M", "reference", "reference_period",
    "fallback_circle", "largest_circle_radius", "Trajectory", "sample", "read_csv", "write_csv",
    "TrajectoryFileError", "COLUMNS", "spline_derivatives", "noise_estimate", "MAX_SAMPLES", "make_path",
]
