"""Robot descriptions: presets as printed (theory §1), YAML/TOML round trips, and every bad file.

A bad file must raise DescriptionError naming the field and the reason (and
the file), never a KeyError/TypeError or a half-built robot.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml

from delta_core import DescriptionError, load_robot, preset_names
from delta_core.kinematics import inverse_kinematics

PRESETS = ("3rus", "3pus", "3rus-li-xu", "3rus-staicu")

# Parameter sets as printed (theory §1 table): L1, L2 (l), R, r, α, m1, m2 (rod total), mp
PRINTED = {
    "3rus": dict(family="rus", L1=0.3, L2=0.8, R=0.266, r=0.04, alpha=(0, 2 * math.pi / 3, 4 * math.pi / 3),
                 m1=0.42, m2=0.4, mp=0.75),
    "3pus": dict(family="pus", L2=0.242, R=0.16, r=0.029, alpha=(0, 2 * math.pi / 3, 4 * math.pi / 3),
                 m1=0.12, m2=0.3, mp=0.2),
    "3rus-li-xu": dict(family="rus", L1=0.2, L2=0.2, R=0.16, r=0.12, alpha=(0, math.pi / 2, math.pi),
                       m1=0.3, m2=0.1, mp=0.4),
    "3rus-staicu": dict(family="rus", L1=0.1, L2=0.35, R=0.35, r=0.175, alpha=(math.pi / 3, math.pi, -math.pi / 3),
                        m1=2.5, m2=14.0, mp=15.0),
}


def test_preset_names_exact():
    assert tuple(preset_names()) == PRESETS


@pytest.mark.parametrize("name", PRESETS)
def test_preset_loads_with_printed_parameters(name):
    d = load_robot(name)
    assert d.name == name
    for k, v in PRINTED[name].items():
        if isinstance(v, tuple):
            np.testing.assert_allclose(getattr(d, k), v, atol=1e-15)
        else:
            assert getattr(d, k) == pytest.approx(v, abs=1e-15), k
    assert d.g == pytest.approx(9.81)
    assert d.joint_names == (("theta1", "theta2", "theta3") if d.family == "rus" else ("d1", "d2", "d3"))
    # the home pose is usable
    ik = inverse_kinematics(d, np.array(d.home))
    assert np.all(np.isfinite(ik.s))


@pytest.mark.parametrize("name", ["3rus", "3pus", "3rus-li-xu"])
def test_default_inertia_is_slender_bar(name):
    """Sets without inertia: m L²/12 about the two transverse axes, 0 about the bar (theory §1)."""
    d = load_robot(name)
    i2 = d.m2 * d.L2 ** 2 / 12
    np.testing.assert_allclose(d.I2_array, np.diag([0.0, i2, i2]), atol=1e-16)
    if d.family == "rus":
        i1 = d.m1 * d.L1 ** 2 / 12
        np.testing.assert_allclose(d.I1_array, np.diag([0.0, i1, i1]), atol=1e-16)


def test_staicu_inertia_as_printed_and_path_mirrored():
    d = load_robot("3rus-staicu")
    np.testing.assert_allclose(d.I1_array, np.diag([0.05, 0.1, 0.1]))
    np.testing.assert_allclose(d.I2_array, 2 * np.diag([0.4, 0.2, 0.4]))
    # Staicu's platform is at z_S = 0.3331 + 0.07 cos(πt/3) > 0; the preset hangs below: z = -z_S
    for zS in (0.3331 + 0.07, 0.3331, 0.3331 - 0.07):
        inverse_kinematics(d, np.array([0.0, 0.0, -zS]))


def test_description_is_immutable():
    d = load_robot("3rus")
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.L1 = 0.5
    with pytest.raises(DescriptionError) as ei:
        d.with_(L1=-0.3)
    assert ei.value.field == "L1"
    assert d.with_(mp=1.0).mp == 1.0 and d.mp == 0.75


@pytest.mark.parametrize("name", PRESETS)
def test_yaml_round_trip(tmp_path, name):
    d = load_robot(name)
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(d.to_dict()))
    d2 = load_robot(str(path))
    assert d2 == d
    # and the loaded robot computes the same thing
    P = np.array(d.home)
    np.testing.assert_array_equal(inverse_kinematics(d2, P).s, inverse_kinematics(d, P).s)


def test_toml_file_and_preset_override(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text('name = "mine"\nfamily = "pus"\nR = 0.16\nr = 0.029\nL2 = 0.242\nm1 = 0.12\nm2 = 0.3\n'
                 'mp = 0.5\njoint_limits = [0.05, 0.6]\nhome = [0.0, 0.0, -0.5]\n')
    d = load_robot(p)
    assert d.family == "pus" and d.mp == 0.5
    q = tmp_path / "heavier.yaml"
    q.write_text("preset: 3rus\nmp: 1.5\nname: heavy-3rus\n")
    h = load_robot(q)
    assert h.mp == 1.5 and h.L1 == 0.3 and h.name == "heavy-3rus"


def _write(tmp_path, data, name="bad.yaml"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return str(p)


def _base():
    d = load_robot("3rus").to_dict()
    d["name"] = "user-robot"
    return d


def _without(k):
    d = _base()
    del d[k]
    return d


def _with(**kw):
    d = _base()
    d.update(kw)
    return d


BAD = {
    "missing L2": (_without("L2"), "L2", "required"),
    "missing mp": (_without("mp"), "mp", "required"),
    "missing family": (_without("family"), "family", "required"),
    "missing L1 for rus": (_without("L1"), "L1", "required"),
    "negative length": (_with(L1=-0.3), "L1", "positive"),
    "zero rod": (_with(L2=0.0), "L2", "positive"),
    "negative mass": (_with(m2=-0.4), "m2", ">= 0"),
    "nan length": (_with(R=float("nan")), "R", "positive"),
    "bool as length": (_with(r=True), "r", "positive"),
    "string mass": (_with(m1="heavy"), "m1", "mass"),
    "unknown field": (_with(colour="red"), "colour", "unknown"),
    "unknown drive field": (_with(drive={"gear": 3}), "drive.gear", "unknown"),
    "bad drive value": (_with(drive={"gear_ratio": -1.0}), "drive.gear_ratio", "positive"),
    "unreachable home": (_with(home=[0.0, 0.0, -5.0]), "home", "usable"),
    "non-symmetric inertia": (_with(I2=[[0, 0.1, 0], [0, 0.02, 0], [0, 0, 0.02]]), "I2", "symmetric"),
    "indefinite inertia": (_with(I1=[-0.1, 0.02, 0.02]), "I1", "semi-definite"),
    "bad inertia shape": (_with(I1=[0.1, 0.2]), "I1", "3x3"),
    "wrong family": (_with(family="rrr"), "family", "one of"),
    "alpha of two legs": (_with(alpha=[0.0, 2.0]), "alpha", "3"),
    "inverted limits": (_with(joint_limits=[1.0, -1.0]), "joint_limits", "below"),
    "negative gravity": (_with(g=-9.81), "g", ">= 0"),
    "unparsable yaml": ("name: [unclosed\nfamily: rus\n  : :\n", "<file>", "parse"),
    "not a mapping": ("- 1\n- 2\n", "<root>", "mapping"),
    "unknown preset": ("preset: 4rus\n", "preset", "unknown"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_file_names_the_field(tmp_path, case):
    data, field, reason = BAD[case]
    path = _write(tmp_path, data)
    with pytest.raises(DescriptionError) as ei:
        load_robot(path)
    e = ei.value
    assert e.field == field, (case, e.field, str(e))
    assert reason.lower() in e.reason.lower(), (case, e.reason)
    assert field in str(e) and path in str(e)


def test_missing_file_or_unknown_preset_name():
    with pytest.raises(DescriptionError) as ei:
        load_robot("no-such-robot")
    assert ei.value.field == "robot" and "no-such-robot" in str(ei.value)


@pytest.mark.parametrize("value", [5, None, "fast", [1, 2]])
def test_drive_must_be_a_mapping(tmp_path, value):
    with pytest.raises(DescriptionError) as ei:
        load_robot(_write(tmp_path, _with(drive=value)))
    assert ei.value.field.startswith("drive")


@pytest.mark.parametrize("value", [7, None, ["a"]])
def test_name_must_be_a_string(tmp_path, value):
    with pytest.raises(DescriptionError) as ei:
        load_robot(_write(tmp_path, _with(name=value)))
    assert ei.value.field == "name"
