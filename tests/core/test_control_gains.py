"""Gain sets (text / code / tuned), gain files, and the PID Hurwitz condition (4.35).

The ``text`` values are compared with the theory §6 table and the ``code`` values
with the appendix figures quoted there; the Hurwitz check is compared with the
roots of s³ + k_D s² + k_P s + k_I computed here by numpy.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot
from delta_core.control import CONTROLLERS, gain_set_names, load_gains, make_controller
from delta_core.control.gains import PIDGains
from delta_core.errors import InputError

# theory §6, "Gains in the text (§4.3)"
TEXT = {
    "3rus": {"pd": dict(kp=800, kd=100), "pid": dict(kp=800, kd=100, ki=150),
             "smc": dict(k_pd=20, k_s=20, lam=10),
             "rbf-smc": dict(k=20, lam=10, eta=1.1, gamma=200, chi=(1, 2, 3), c=(0.01, 0.02, 0.03))},
    "3pus": {"pd": dict(kp=300, kd=50), "pid": dict(kp=300, kd=50, ki=80),
             "smc": dict(k_pd=15, k_s=80, lam=10),
             "rbf-smc": dict(k=15, lam=10, eta=1.1, gamma=200, chi=(1, 2, 3), c=(0.01, 0.02, 0.03))},
}


def _as_dict(g):
    return {k: np.asarray(getattr(g, k), float) for k in g.__dataclass_fields__ if k != "switching"}


@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("model", (1, 2))
def test_text_set_is_the_thesis_table_and_the_default(name, controller, model):
    d = load_robot(name)
    g = load_gains(controller, d, model, "text")
    for k, v in TEXT[name][controller].items():
        got = np.asarray(getattr(g, k), float)
        np.testing.assert_array_equal(got, np.broadcast_to(np.asarray(v, float), got.shape), err_msg=k)
        if k not in ("eta", "gamma"):
            assert got.shape == (3,), k          # diagonal gains: one per joint
    default = make_controller(controller, d, model).gains
    for k, v in _as_dict(g).items():
        np.testing.assert_array_equal(np.asarray(getattr(default, k), float), v)


def test_code_set_is_the_appendix_values():
    d = load_robot("3rus")
    np.testing.assert_array_equal(load_gains("pd", d, 1, "code").kp, 2500)
    np.testing.assert_array_equal(load_gains("pd", d, 1, "code").kd, 150)
    s1, s2 = load_gains("smc", d, 1, "code"), load_gains("smc", d, 2, "code")
    assert (s1.k_pd[0], s1.k_s[0], s1.lam[0]) == (80, 80, 80)
    assert (s2.k_pd[0], s2.k_s[0], s2.lam[0]) == (400, 400, 200)


@pytest.mark.parametrize("name", ("3rus", "3pus"))
@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("model", (1, 2))
def test_every_named_set_exists_and_is_valid(name, controller, model):
    d = load_robot(name)
    assert gain_set_names() == ("text", "code", "tuned")
    for gs in gain_set_names():
        g = load_gains(controller, d, model, gs)
        for v in _as_dict(g).values():
            assert np.all(np.isfinite(v))
        if controller == "pid":
            # the closed loop s³ + kd s² + kp s + ki is Hurwitz for every shipped set
            assert np.roots([1.0, g.kd[0], g.kp[0], g.ki[0]]).real.max() < 0


def test_unknown_controller_gain_set_and_gain_key_are_refused():
    d = load_robot("3rus")
    with pytest.raises(InputError, match="controller"):
        make_controller("lqr", d)
    with pytest.raises(InputError, match="controller"):
        load_gains("lqr", d)
    with pytest.raises(InputError, match="neither a gain set"):
        make_controller("pd", d, 1, "fancy")
    with pytest.raises(InputError, match="unknown gain.*'kx'"):
        load_gains("pd", d, 1, {"kp": 100, "kd": 20, "kx": 1})
    with pytest.raises(InputError):
        load_gains("pd", d, 1, {"kp": 100})                      # kd missing
    with pytest.raises(InputError):
        load_gains("pd", d, 1, {"kp": -100, "kd": 20})
    with pytest.raises(InputError):
        load_gains("smc", d, 1, {"k_pd": 20, "k_s": 20, "lam": float("nan")})
    with pytest.raises(InputError):
        load_gains("smc", d, 1, {"k_pd": 20, "k_s": 20, "lam": 10, "switching": "tanh"})
    with pytest.raises(InputError):
        load_gains("rbf-smc", d, 1, dict(k=20, lam=10, eta=0.0, gamma=200, chi=1, c=0))
    with pytest.raises(InputError):
        load_gains("pd", d, 1, 12.5)
    with pytest.raises(InputError, match="design_model"):
        make_controller("pd", d, 3)


def test_gains_from_yaml_files(tmp_path):
    d = load_robot("3rus")
    many = tmp_path / "gains.yaml"
    many.write_text("pd:\n  kp: [900, 950, 1000]\n  kd: 60\n"
                    "smc:\n  k_pd: 30\n  k_s: 5\n  lam: 12\n  switching: sign\n")
    g = load_gains("pd", d, 1, many)
    np.testing.assert_array_equal(g.kp, (900, 950, 1000))
    np.testing.assert_array_equal(g.kd, (60, 60, 60))                # one number → the three joints
    s = make_controller("smc", d, 2, str(many)).gains
    assert s.switching == "sign" and s.lam[2] == 12
    single = tmp_path / "pid.yaml"
    single.write_text("kp: 400\nkd: 40\nki: 100\n")
    p = load_gains("pid", d, 1, single)
    assert (p.kp[0], p.kd[1], p.ki[2]) == (400, 40, 100)
    # a file with sections but none for this controller is refused, naming the sections it has
    with pytest.raises(InputError, match="no .pid. section"):
        load_gains("pid", d, 1, many)
    bad = tmp_path / "bad.yaml"
    bad.write_text("pd: [kp: 1\n")
    with pytest.raises(InputError, match="cannot be parsed"):
        load_gains("pd", d, 1, bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n")
    with pytest.raises(InputError, match="mapping"):
        load_gains("pd", d, 1, lst)
    with pytest.raises(InputError, match="neither"):
        load_gains("pd", d, 1, tmp_path / "missing.yaml")


HURWITZ_CASES = [
    ((800, 100, 150), None),                   # text 3RUS
    ((10, 10, 100), 1),                        # kd kp − ki = 0: marginal (roots ±j√10)
    ((10, 10, 100.001), 1),                    # just unstable
    ((10, 10, 99.999), None),                  # just stable
    (((800, 800, 10), (100, 100, 10), (150, 150, 100)), 3),
    (((800, 5, 10), (100, 5, 10), (150, 30, 100)), 2),
]


@pytest.mark.parametrize("gains,bad_joint", HURWITZ_CASES)
def test_pid_hurwitz_condition_matches_the_characteristic_roots(gains, bad_joint):
    kp, kd, ki = (np.broadcast_to(np.asarray(x, float), (3,)) for x in gains)
    stable = [np.roots([1.0, kd[j], kp[j], ki[j]]).real.max() < -1e-9 for j in range(3)]
    if bad_joint is None:
        assert all(stable)
        PIDGains(kp=kp, kd=kd, ki=ki)
        return
    assert not stable[bad_joint - 1] and all(stable[: bad_joint - 1])
    with pytest.raises(InputError, match=f"joint {bad_joint}") as exc:
        PIDGains(kp=kp, kd=kd, ki=ki)
    assert "4.35" in str(exc.value)
    with pytest.raises(InputError, match=f"joint {bad_joint}"):
        make_controller("pid", load_robot("3rus"), 1, dict(kp=kp.tolist(), kd=kd.tolist(), ki=ki.tolist()))
