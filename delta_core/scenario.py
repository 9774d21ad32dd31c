"""The scenario a robot description carries (theory §4.3): reference path, start point, disturbance, gain sets.

A preset carries the thesis's scenario of that robot; a user's robot file may
carry its own (``scenario:`` in the YAML/TOML).  What a description leaves out
is completed by ``robot.scenario_of``: the disturbance amplitude and the gain
sets from the built robot of its family (``BUILT_ROBOT`` of the family
module); the path and the start point are never borrowed (without a path the
reference is a circle about the home pose, without a start the path's start).

Fields (every one optional):

``path``         a path spec for ``trajectory.make_path``, e.g.
                 ``{kind: circle, center: [0, 0, -0.7], radius: 0.3, period: 1.0}`` or
                 ``{kind: harmonic, offset: [...], terms: [[axis, ω, cos, sin], ...], period: 4.0}``;
                 its ``period`` is the reference period T0.
``start``        P(0) of the closed-loop runs, m (the §4.3 start off the path).
``disturbance``  amplitude of d(t) = a [sin 20t, cos 20t, ...] (12 entries, §4.3).
``gains``        gain sets: ``{set name: {controller: gains}}``; a controller's
                 entry may be ``{1: gains, 2: gains}`` per design model.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Mapping

from .errors import DescriptionError
from .loading import refuse_unknown_fields


@dataclass(frozen=True)
class Scenario:
    """Scenario data of one robot (see the module docstring); None: not given."""

    path: Mapping | None = None
    start: tuple | None = None
    disturbance: float | None = None
    gains: Mapping | None = None

    def __post_init__(self):
        if self.path is not None and not (isinstance(self.path, Mapping) and "kind" in self.path):
            raise DescriptionError("scenario.path", f"must be a path spec with a 'kind', got {self.path!r}")
        if self.start is not None:
            try:
                st = tuple(float(x) for x in self.start)
            except (TypeError, ValueError):
                st = ()
            if len(st) != 3 or not all(math.isfinite(x) for x in st):
                raise DescriptionError("scenario.start", f"must be 3 finite numbers (m), got {self.start!r}")
            object.__setattr__(self, "start", st)
        if self.disturbance is not None:
            d = self.disturbance
            if not (isinstance(d, (int, float)) and not isinstance(d, bool) and math.isfinite(d) and d >= 0):
                raise DescriptionError("scenario.disturbance", f"must be an amplitude >= 0, got {d!r}")
            object.__setattr__(self, "disturbance", float(d))
        if self.gains is not None:
            if not isinstance(self.gains, Mapping) or not all(isinstance(v, Mapping) for v in self.gains.values()):
                raise DescriptionError("scenario.gains", "must map gain-set names to {controller: gains}")

    @property
    def period(self) -> float | None:
        """The reference period T0 (the path's), s."""
        return None if self.path is None else self.path.get("period")

    def completed(self, other: "Scenario") -> "Scenario":
        """This scenario with the disturbance and gains it lacks taken from ``other``."""
        return replace(self,
                       disturbance=other.disturbance if self.disturbance is None else self.disturbance,
                       gains=other.gains if self.gains is None else self.gains)

    def to_dict(self) -> dict:
        """Plain data (lists, not tuples) for a YAML/JSON file."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None}
        if "start" in d:
            d["start"] = list(d["start"])
        return d


def scenario_from(data: Any, source: str | None = None) -> Scenario:
    """A Scenario from a mapping (a parsed file's ``scenario:``) or a Scenario."""
    if isinstance(data, Scenario):
        return data
    if not isinstance(data, Mapping):
        raise DescriptionError("scenario", f"must be a mapping of scenario fields, got {data!r}", source)
    refuse_unknown_fields(Scenario, data, "scenario.", source)
    try:
        return Scenario(**data)
    except DescriptionError as exc:
        raise DescriptionError(exc.field, exc.reason, source) from None
