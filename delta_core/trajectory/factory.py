"""One path factory for every front end: the CLI, the ROS trajectory generator and the robots' scenarios.

``make_path(desc, spec)`` builds a path from a spec mapping ``{kind: ..., parameters}``:

================  ==================================================================
kind              parameters (defaults)
================  ==================================================================
reference         period (the scenario's T0): the robot's reference path (``reference``)
circle            center (home), radius, period (the reference period), phase (0), normal (+z)
helix             center (home), radius, period (the reference period), pitch, phase (0)
harmonic          offset, terms [[axis, ω, cos, sin], ...], period (informative)
line              start (home), end, duration
point_to_point    start (home), end, v_max, a_max   (alias ``p2p``)
pick-and-place    v_max, a_max (the standard cycle about home, ``PickAndPlace.for_robot``)
================  ==================================================================

Front ends check which parameters apply to which kind (their own option
rules) and pass the rest here; a missing required parameter is an
InputError naming it.
"""
from __future__ import annotations

from typing import Mapping

from ..errors import InputError
from .paths import Circle, Harmonic, Helix, Line, PointToPoint

KINDS = ("reference", "circle", "helix", "harmonic", "line", "point_to_point", "pick-and-place")
ALIASES = {"p2p": "point_to_point"}


def make_path(desc, spec: Mapping):
    """The path of ``spec`` for robot ``desc`` (see the module docstring)."""
    if not isinstance(spec, Mapping) or "kind" not in spec:
        raise InputError("path", f"must be a mapping with a 'kind' (one of {KINDS}), got {spec!r}")
    kind = ALIASES.get(spec["kind"], spec["kind"])
    if kind not in KINDS:
        raise InputError("path", f"kind must be one of {KINDS}, got {spec['kind']!r}")
    p = {k: v for k, v in spec.items() if k != "kind" and v is not None}

    def need(name):
        if name not in p:
            raise InputError(name, f"is required for a {spec['kind']} path")
        return p[name]

    home = tuple(desc.home)
    if kind == "reference":
        from .reference import reference
        return reference(desc, p.get("period"))
    if kind in ("circle", "helix"):
        from .reference import reference_period
        center = p.get("center", home)
        period = p.get("period") or reference_period(desc)
        if kind == "circle":
            return Circle(center, need("radius"), period, p.get("phase", 0.0), p.get("normal", (0.0, 0.0, 1.0)))
        return Helix(center, need("radius"), period, need("pitch"), p.get("phase", 0.0))
    if kind == "harmonic":
        return Harmonic(need("offset"), tuple(tuple(t) for t in need("terms")), p.get("period"))
    if kind == "line":
        return Line(p.get("start", home), need("end"), need("duration"))
    if kind == "point_to_point":
        return PointToPoint(p.get("start", home), need("end"), need("v_max"), need("a_max"))
    from .pick_and_place import PickAndPlace
    return PickAndPlace.for_robot(desc, **{k: p[k] for k in ("v_max", "a_max") if k in p})
