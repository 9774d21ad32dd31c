"""Gain sets of the four controllers: ``text`` (thesis §4.3, the default),
``code`` (the appendix Matlab values) and ``tuned`` (ours, see docs/control.md),
or a YAML file / mapping.  Every gain is a diagonal given as 3 numbers (or one
number broadcast to the three joints).

The named sets are scenario data of the robot (``delta_core.presets``, or a
user's robot file ``scenario: {gains: ...}``); a robot without its own borrows
those of its family's built robot (``robot.scenario_of``).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import InputError
from ..loading import parse_description, real_number, shown, shown_key


def _numbers(name, v, what: str):
    """One number or a list of 3, strictly (no booleans, no strings: "024" is not 3 gains)."""
    if isinstance(v, np.ndarray):
        v = v.tolist()
    items = list(v) if isinstance(v, (list, tuple)) else [v]
    if len(items) not in (1, 3) or not all(real_number(x) for x in items):
        raise InputError(name, f"must be one {what} or a list of 3, got {shown(v)}")
    return np.broadcast_to(np.array(items, dtype=float), (3,)).copy()


def _diag(name, v):
    a = _numbers(name, v, "finite non-negative gain")
    if np.any(a < 0):
        raise InputError(name, f"must be 3 finite non-negative gains, got {shown(v)}")
    a.flags.writeable = False
    return a


def _scalar(name, v):
    if not real_number(v):
        raise InputError(name, f"must be a finite number, got {shown(v)}")
    return float(v)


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
        if not (isinstance(self.switching, str) and self.switching in ("arctan", "sign")):
            raise InputError("switching", f"must be 'arctan' or 'sign', got {shown(self.switching)}")


@dataclass(frozen=True)
class RBFGains:
    k: np.ndarray
    lam: np.ndarray
    eta: float
    gamma: float
    chi: np.ndarray
    c: np.ndarray

    def __post_init__(self):
        for n in ("k", "lam", "chi"):
            object.__setattr__(self, n, _diag(n, getattr(self, n)))
        object.__setattr__(self, "c", _numbers("c", self.c, "finite centre"))
        object.__setattr__(self, "eta", _scalar("eta", self.eta))
        object.__setattr__(self, "gamma", _scalar("gamma", self.gamma))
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
    if not (isinstance(controller, str) and controller in GAIN_TYPES):
        raise InputError("controller", f"must be one of {tuple(GAIN_TYPES)}, got {shown(controller)}")
    cls = GAIN_TYPES[controller]
    if isinstance(gains, cls):
        return gains
    if gains is None:
        gains = "text"
    if isinstance(gains, str) and gains in gain_set_names():
        data = _named_set(desc, gains, controller, int(design_model))
    elif isinstance(gains, (str, Path)):
        path = Path(gains)
        if "\0" in str(gains) or not str(gains).strip() or not os.path.lexists(path):
            raise InputError("gains", f"{shown(str(gains))} is neither a gain set {gain_set_names()} nor a file")
        try:
            raw = parse_description(path)    # regular files only, bounded, strict YAML/TOML
        except InputError as exc:
            raise InputError("gains", f"{path}: {exc.reason}") from None
        if not isinstance(raw, Mapping):
            raise InputError("gains", f"{path}: must be a mapping of gains (or of controller sections)")
        sections = set(raw) & set(GAIN_TYPES)
        if sections and controller not in raw:
            raise InputError("gains", f"{path}: no '{controller}' section (sections: {sorted(sections)})")
        data = raw.get(controller, raw)   # a file may hold several controllers
        if not isinstance(data, Mapping):
            raise InputError("gains", f"{path}: section '{controller}' must be a mapping of gains")
    elif isinstance(gains, Mapping):
        data = gains
    else:
        raise InputError("gains", f"unsupported gains {shown(gains)}")
    known = {f.name for f in fields(cls)}
    unknown = [k for k in data if k not in known]
    if unknown:
        names = sorted({shown_key(k) for k in unknown})[:5]
        raise InputError("gains", f"unknown gain(s) {names} for {controller} (known: {sorted(known)})")
    try:
        return cls(**data)
    except TypeError as exc:
        raise InputError("gains", f"{controller}: {exc}") from None
