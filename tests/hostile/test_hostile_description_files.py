"""Robot and gains files: every hostile file is refused with a typed error, at once,
naming the file and the problem and never echoing a file's content."""
from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delta_core.control.gains import load_gains
from delta_core.errors import DescriptionError, InputError
from delta_core.robot import _presets, from_mapping, load_robot
from hostile_files import CASES_ALL, secret_free

SETTINGS = settings(max_examples=80, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])
# What each case must say (a word of the reason), beyond being a typed refusal.
REASON = {
    "fifo": "FIFO", "directory": "directory", "dev_zero": "character device", "missing": "",
    "nul_in_name": "", "alias_bomb": "aliases", "merge_key": "merge keys", "duplicate_key": "twice",
    "duplicate_toml": "TOML", "string_as_list": "alpha", "bool_as_number": "steps_per_rev",
    "bool_as_length": "'R'", "bool_in_list": "home", "string_number": "'R'", "huge_integer": "'R'",
    "huge_toml_integer": "", "infinity": "'R'", "binary": "binary", "latin1": "UTF-8",
    "deep_nesting": "nests", "deep_toml": "nests", "long_list": "values", "oversized": "limit",
    "not_a_mapping": "mapping", "unknown_tag": "YAML", "empty": "mapping",
    "secret_lines": "", "secret_yaml": "", "secret_bad_yaml": "YAML", "secret_toml": "TOML",
    "secret_value": "name",
}
CASES = list(CASES_ALL)


def test_every_case_has_an_expected_reason():
    assert set(REASON) == set(CASES)


@pytest.mark.parametrize("case", CASES)
def test_a_hostile_robot_file_is_refused_by_name(hostile, case):
    with pytest.raises(DescriptionError) as info:
        load_robot(hostile[case])
    msg = str(info.value)
    assert REASON[case] in msg and secret_free(msg) and len(msg) < 400, msg
    assert "\n" not in msg


@pytest.mark.parametrize("case", CASES)
def test_a_hostile_gains_file_is_refused_by_name(hostile, case):
    desc = load_robot("3rus")
    with pytest.raises(InputError) as info:
        load_gains("pd", desc, 1, hostile[case])
    msg = str(info.value)
    assert msg.startswith("gains:") and secret_free(msg) and len(msg) < 400, msg


def test_a_good_file_still_loads(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text("preset: 3rus\nR: 0.27\nalpha: [0, 2.0943951023931953, 4.1887902047863905]\n")
    assert load_robot(p).R == 0.27
    g = tmp_path / "g.yaml"
    g.write_text("pd: {kp: [800, 800, 810], kd: 100}\n")
    assert load_gains("pd", load_robot("3rus"), 1, g).kp.tolist() == [800, 800, 810]


# -- property-based: any value of any type in any field is a robot or a DescriptionError

_scalars = st.one_of(st.booleans(), st.none(), st.integers(-10 ** 30, 10 ** 30),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8))
_values = st.recursive(_scalars, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=12)
_FIELDS = ("name", "family", "R", "r", "L2", "L1", "m1", "m2", "mp", "alpha", "I1", "I2", "g",
           "joint_limits", "home", "max_cond_active", "max_cond_passive", "drive", "notes")


@SETTINGS
@given(field=st.sampled_from(_FIELDS), value=_values)
def test_any_value_in_a_robot_field_is_accepted_or_refused_by_field(field, value):
    data = dict(_presets()["3rus"], **{field: value})
    try:
        desc = from_mapping(data, "fuzz.yaml")
    except DescriptionError as exc:
        assert exc.field.split(".")[0] in (field, "home", "I1", "I2"), (field, str(exc))
        return
    for f in ("R", "r", "L2", "m1", "m2", "mp", "g"):   # an accepted one is a clean description
        v = getattr(desc, f)
        assert isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


_DRIVE_FIELDS = ("steps_per_rev", "gear_ratio", "lead_m", "motor_torque_Nm", "safety_factor",
                 "max_step_rate_hz", "max_accel_steps_s2")


@SETTINGS
@given(field=st.sampled_from(_DRIVE_FIELDS), value=_values)
def test_any_value_in_a_drive_field_is_accepted_or_refused_by_field(field, value):
    data = dict(_presets()["3rus"], drive={field: value})
    try:
        desc = from_mapping(data, "fuzz.yaml")
    except DescriptionError as exc:
        assert field in exc.field or exc.field == "home", str(exc)
        return
    v = getattr(desc.drive, field)
    assert not isinstance(v, bool) and math.isfinite(v) and v > 0


@SETTINGS
@given(controller=st.sampled_from(("pd", "pid", "smc", "rbf-smc")),
       gains=st.dictionaries(st.sampled_from(("kp", "kd", "ki", "k_pd", "k_s", "lam", "k", "eta",
                                              "gamma", "chi", "c", "switching", "bogus")),
                             _values, max_size=6))
def test_any_gains_mapping_is_accepted_or_refused(controller, gains):
    desc = load_robot("3rus")
    try:
        g = load_gains(controller, desc, 1, gains)
    except InputError:
        return
    for v in vars(g).values():
        if not isinstance(v, str):
            assert not isinstance(v, bool) and all(math.isfinite(x) for x in (v if hasattr(v, "__len__") else [v]))
