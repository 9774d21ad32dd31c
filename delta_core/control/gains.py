"""Gain sets of the four controllers: ``text`` (thesis §4.3, the default),
``code`` (the appendix Matlab values) and ``tuned`` (ours, see docs/control.md),
or a YAML file / mapping.  Every gain is a diagonal given as 3 numbers (or one
number broadcast to the three joints).

The named sets are scenario data of the robot (``delta_core.presets``, or a
user's robot file ``scenario: {gains: ...}``); a robot without its own borrows
those of its family's built robot (``robot.scenario_of``).
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError


def _diag(name, v):
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InputError(name, f"must be 3 finite non-negative gains, got {v!r}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class PDGains:
    kp: np.ndarray
    kd: np.ndarray

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _diag(f.name, getattr(self, f.name)))
        if np.any(self.kp <= 0) or np.any(self.kd <= 0):
            raise InputError("gains", "PD needs kp > 0 and kd > 0 (s² + kd s + kp Hurwitz)")


@dataclass(frozen=True)
class PIDGains:
    kp: np.ndarray
    kd: np.ndarray
    ki: np.ndarray

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _diag(f.name, getattr(self, f.name)))
        if np.any(self.kp <= 0) or np.any(self.kd <= 0) or np.any(self.ki <= 0):
            raise InputError("gains", "PID needs kp, kd, ki > 0")
        bad = self.kd * self.kp - self.ki <= 0
        if np.any(bad):
            j = int(np.argmax(bad))
            raise InputError("gains", f"joint {j + 1}: kd·kp − ki = {self.kd[j] * self.kp[j] - self.ki[j]:.6g} "
                             "must be > 0 for s³ + kd s² + kp s + ki to be Hurwitz (4.35)")


@dataclass(frozen=True)
class SMCGains:
    k_pd: np.ndarray
    k_s: np.ndarray
    lam: np.ndarray
    switching: str = "arctan"   # "arctan": (2/π) arctan(v) against chattering; "sign"

    def __post_init__(self):
        for n in ("k_pd", "k_s", "lam"):
            object.__setattr__(self, n, _diag(n, getattr(self, n)))
        if np.any(self.lam <= 0):
            raise InputError("lam", "Λ must be positive definite (v = ė + Λe is then a stable filter)")
        if self.switching not in ("arctan", "sign"):
            raise InputError("switching", f"must be 'arctan' or 'sign', got {self.switching!r}")


@dataclass(frozen=True)
class RBFGains:
    k: np.ndarray
    lam: np.ndarray
    eta: float
    gamma: float
    chi: np.ndarray
    c: np.ndarray

    def __post_init__(self):
        for n in ("k", "lam", "chi", "c"):
            object.__setattr__(self, n, np.asarray(_diag(n, getattr(self, n)) if n != "c"
                                                   else np.broadcast_to(np.asarray(self.c, float), (3,))))
        if np.any(self.lam <= 0) or np.any(self.chi <= 0):
            raise InputError("gains", "RBF-SMC needs Λ > 0 and widths χ > 0")
        if not (self.eta > 0 and self.gamma > 0):
            raise InputError("gains", f"RBF-SMC needs η > 0 and γ > 0, got η={self.eta!r}, γ={self.gamma!r}")


GAIN_TYPES = {"pd": PDGains, "pid": PIDGains, "smc": SMCGains, "rbf-smc": RBFGains}


def _named_set(desc, name: str, controller: str, design_model: int) -> dict:
    """The gains of a named set from the robot's scenario (``robot.scenario_of``; presets: ``delta_core.presets``)."""
    from ..robot import scenario_of
    table = scenario_of(desc).gains or {}
    if name not in table or controller not in table[name]:
        raise InputError("gains", f"robot {desc.name!r} has no gain set {name!r} for {controller}")
    entry = table[name][controller]
    if set(entry) <= {1, 2}:      # per design model
        entry = entry[design_model]
    return dict(entry)


def gain_set_names() -> tuple:
    return ("text", "code", "tuned")


def load_gains(controller: str, desc, design_model: int = 1, gains="text"):
    """Gains for ``controller`` from a set name, a YAML file or a mapping."""
    if controller not in GAIN_TYPES:
        raise InputError("controller", f"must be one of {tuple(GAIN_TYPES)}, got {controller!r}")
    cls = GAIN_TYPES[controller]
    if isinstance(gains, cls):
        return gains
    if gains is None:
        gains = "text"
    if isinstance(gains, str) and gains in gain_set_names():
        data = _named_set(desc, gains, controller, int(design_model))
    elif isinstance(gains, (str, Path)):
        path = Path(gains)
        if not path.exists():
            raise InputError("gains", f"'{gains}' is neither a gain set {gain_set_names()} nor a file")
        import yaml
        try:
            raw = yaml.safe_load(path.read_text())
        except yaml.YAMLError as exc:
            raise InputError("gains", f"{path}: cannot be parsed: {exc}".replace("\n", " ")) from None
        if not isinstance(raw, Mapping):
            raise InputError("gains", f"{path}: must be a mapping")
        sections = set(raw) & set(GAIN_TYPES)
        if sections and controller not in raw:
            raise InputError("gains", f"{path}: no '{controller}' section (sections: {sorted(sections)})")
        data = raw.get(controller, raw)   # a file may hold several controllers
    elif isinstance(gains, Mapping):
        data = gains
    else:
        raise InputError("gains", f"unsupported gains {gains!r}")
    known = {f.name for f in fields(cls)}
    unknown = set(data) - known
    if unknown:
        raise InputError("gains", f"unknown gain(s) {sorted(unknown)} for {controller} (known: {sorted(known)})")
    try:
        return cls(**data)
    except TypeError as exc:
        raise InputError("gains", f"{controller}: {exc}") from None
