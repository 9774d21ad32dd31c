"""The family interface: every public name over every registered family, and no family branch elsewhere.

A family module (``delta_core.kinematics.rus`` / ``pus``, registered in
``kinematics.FAMILIES``) is the only place that knows its family: names,
units, the elbow and actuator body (numpy and as compiled-kernel data), the
closed-form leg IK (numpy and compiled), the drawing.  The numbers are
checked against independent evaluations (finite differences, the rod-length
constraint), not against themselves.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.dynamics import compiled
from delta_core.kinematics import FAMILIES, inverse_kinematics, leg_rotations, platform_ends
from delta_core.robot import preset_names

ROOT = Path(__file__).resolve().parents[2]
NAMES = ("FAMILY", "TITLE", "JOINT_NAMES", "JOINT_SYMBOL", "JOINT_UNIT", "EFFORT_SYMBOL", "EFFORT_UNIT",
         "PASSIVE_NAMES", "ACTUATOR_KIND", "ACTUATOR_LABEL", "LENGTH_FIELDS", "BUILT_ROBOT")
FUNCTIONS = ("actuator_length", "key_dimensions", "elbow", "curve", "actuator_curve", "leg_ik",
             "actuator_body", "actuator_segments")


def _robots(fam):
    """Every preset of the family (at least its built robot)."""
    out = [load_robot(n) for n in preset_names() if load_robot(n).family == fam.FAMILY]
    assert out and fam.BUILT_ROBOT in [d.name for d in out]
    return out


def _joints(desc, n=7, seed=0):
    lo, hi = desc.joint_limits
    return np.random.default_rng(seed).uniform(lo, hi, (n, 3))


def _curve(c, q):
    q = q[..., None]
    return (c[0] + c[1] * q + c[2] * np.cos(q) + c[3] * np.sin(q),
            c[1] - c[2] * np.sin(q) + c[3] * np.cos(q), -c[2] * np.cos(q) - c[3] * np.sin(q))


@pytest.mark.parametrize("key", sorted(FAMILIES))
def test_every_family_has_the_whole_interface(key):
    fam = FAMILIES[key]
    assert fam.FAMILY == key
    missing = [n for n in NAMES + FUNCTIONS if not hasattr(fam, n)]
    assert not missing, f"family {key} lacks {missing}"
    assert len(fam.JOINT_NAMES) == 3 and len(fam.PASSIVE_NAMES) == 6
    assert len(set(fam.JOINT_NAMES + fam.PASSIVE_NAMES)) == 9
    assert fam.ACTUATOR_KIND in ("rotary", "linear")
    assert {"R", "r", "L2"} <= set(fam.LENGTH_FIELDS)
    for desc in _robots(fam):
        assert desc.joint_names == fam.JOINT_NAMES and desc.effort_unit == fam.EFFORT_UNIT
        assert isinstance(fam.key_dimensions(desc), str) and fam.actuator_length(desc) >= 0


@pytest.mark.parametrize("key", sorted(FAMILIES))
def test_elbow_and_actuator_derivatives_match_finite_differences(key):
    fam = FAMILIES[key]
    h = 1e-6
    for desc in _robots(fam):
        q = _joints(desc)
        B, dB, ddB = fam.elbow(desc, q)
        Bp, dBp, _ = fam.elbow(desc, q + h)
        Bm, dBm, _ = fam.elbow(desc, q - h)
        np.testing.assert_allclose((Bp - Bm) / (2 * h), dB, atol=1e-8)
        np.testing.assert_allclose((dBp - dBm) / (2 * h), ddB, atol=1e-8)
        c, dc, ddc, axis = fam.actuator_body(desc, q)
        cp, dcp, _, _ = fam.actuator_body(desc, q + h)
        cm, dcm, _, _ = fam.actuator_body(desc, q - h)
        np.testing.assert_allclose((cp - cm) / (2 * h), dc, atol=1e-8)
        np.testing.assert_allclose((dcp - dcm) / (2 * h), ddc, atol=1e-8)
        assert axis is None or np.isclose(np.linalg.norm(axis), 1.0)


@pytest.mark.parametrize("key", sorted(FAMILIES))
def test_the_kernel_data_is_the_same_elbow_and_actuator(key):
    # the compiled kernel reads the family from curve()/actuator_curve(): they must be elbow()/actuator_body()
    fam = FAMILIES[key]
    for desc in _robots(fam):
        q = _joints(desc)
        for got, want in zip(_curve(fam.curve(desc), q), fam.elbow(desc, q)):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
        for got, want in zip(_curve(fam.actuator_curve(desc), q), fam.actuator_body(desc, q)[:3]):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


@pytest.mark.parametrize("key", sorted(FAMILIES))
def test_leg_ik_puts_the_rod_at_its_length_and_the_compiled_one_agrees(key):
    fam = FAMILIES[key]
    for desc in _robots(fam):
        home = np.asarray(desc.home)
        P = home + np.random.default_rng(1).uniform(-0.02, 0.02, (9, 3)) * desc.L2
        e = platform_ends(desc, P) - np.array([desc.R, 0.0, 0.0])
        q, margin = fam.leg_ik(desc, e)
        assert np.all(margin > 0)
        B = fam.elbow(desc, q)[0]
        np.testing.assert_allclose(np.linalg.norm(platform_ends(desc, P) - B, axis=-1), desc.L2, atol=1e-12)
        p = compiled.pack(desc)          # the compiled kernels solve on the family's curve data
        for n in range(len(P)):
            for i in range(3):
                qi, mi = compiled.leg_ik_curve(p, desc.alpha[i], P[n])
                assert qi == pytest.approx(q[n, i], abs=1e-13) and mi == pytest.approx(margin[n, i], abs=1e-13)
        np.testing.assert_allclose(inverse_kinematics(desc, P).q, q, atol=1e-13)
        # beyond reach both say so, by the same margin
        far = home + np.array([3.0 * (desc.R + desc.L1 + desc.L2), 0.0, 0.0])
        _, m_far = fam.leg_ik(desc, platform_ends(desc, far[None]) - np.array([desc.R, 0.0, 0.0]))
        assert np.any(m_far[0] < 0)
        for i in range(3):
            assert compiled.leg_ik_curve(p, desc.alpha[i], far)[1] == pytest.approx(m_far[0, i], abs=1e-12)


@pytest.mark.parametrize("key", sorted(FAMILIES))
def test_the_drawing_segments_are_finite_leg_frame_points(key):
    fam = FAMILIES[key]
    for desc in _robots(fam):
        q = inverse_kinematics(desc, np.asarray(desc.home)).q
        seg = fam.actuator_segments(desc, q)
        assert seg.shape == (3, 2, 3) and np.all(np.isfinite(seg))
        # the drawn actuator passes through (or ends at) the rod's base end B
        B = fam.elbow(desc, q[None])[0][0]
        a, b = seg[:, 0], seg[:, 1]
        t = np.einsum("li,li->l", B - a, b - a) / np.einsum("li,li->l", b - a, b - a)
        np.testing.assert_allclose(a + t[:, None] * (b - a), B, atol=1e-12)
        assert leg_rotations(desc).shape == (3, 3, 3)


# a branch on the family: `family == ...`, `== "rus"`, `"pus" if`, a `rus` flag
BRANCH = re.compile(r"""family\s*[!=]=|[!=]=\s*["'](rus|pus)["']|["'](rus|pus)["']\s+(if|else)\b|\bif\s+rus\b|\brus\s*=[^=]""")
FAMILY_MODULES = {ROOT / "delta_core" / "kinematics" / f"{k}.py" for k in FAMILIES}
NOT_YET: set = set()      # files allowed a family branch for now (issue 10: none left)


def test_no_family_branch_outside_the_family_modules():
    hits = []
    for pkg in ("delta_core", "delta_ros", "hardware", "bench"):
        for f in sorted((ROOT / pkg).rglob("*.py")):
            if f in FAMILY_MODULES or f in NOT_YET:
                continue
            for n, line in enumerate(f.read_text().splitlines(), 1):
                if BRANCH.search(line.split("#")[0]):
                    hits.append(f"{f.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "family branches outside kinematics/<family>.py:\n" + "\n".join(hits)
