"""The ``delta-core`` command line keeps its contract and its numbers are the physics'.

Every subcommand runs as a real process (``python -m delta_core.cli``; the
installed console script once).  Outputs are checked against the thesis's
equations written again here (constraints, rod lengths, the work balance),
not only against the library; every user error ends with exit status 2 and
exactly one line on stderr, without a traceback.
"""
from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from delta_core import load_robot, preset_names
from delta_core.dynamics import inverse_dynamics
from delta_core.kinematics import inverse_kinematics

CLI = [sys.executable, "-m", "delta_core.cli"]
ID_COLUMNS = ("t,x,y,z,q1,q2,q3,dq1,dq2,dq3,ddq1,ddq2,ddq3,tau1,tau2,tau3").split(",")


def run(*args, check=True, cwd=None):
    p = subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True, timeout=120, cwd=cwd)
    if check and p.returncode != 0:
        raise AssertionError(f"exit {p.returncode}: {p.stderr}")
    return p


def run_json(*args):
    return json.loads(run(*args, "--json").stdout)


def spec_constraints(desc, s):
    """The 9 model-1 constraints of theory §1 ((2.18) 3RUS, (2.67) 3PUS), written out."""
    s = np.asarray(s, float)
    f = []
    for i, a in enumerate(desc.alpha):
        ca, sa = math.cos(a), math.sin(a)
        x, y, z = s[9:12]
        if desc.family == "rus":
            th, psi, ga = s[i], s[3 + i], s[6 + i]
            h = desc.R - desc.r + desc.L1 * math.cos(th) + desc.L2 * math.cos(psi) * math.cos(ga)
            f += [x - h * ca + desc.L2 * math.sin(ga) * sa,
                  y - h * sa - desc.L2 * math.sin(ga) * ca,
                  z + desc.L1 * math.sin(th) + desc.L2 * math.sin(psi) * math.cos(ga)]
        else:
            d, th, ga = s[i], s[3 + i], s[6 + i]
            l, Rr = desc.L2, desc.R - desc.r
            f += [x - Rr * ca - l * ca * math.cos(th) * math.cos(ga) + l * sa * math.sin(ga),
                  y - Rr * sa - l * sa * math.cos(th) * math.cos(ga) - l * ca * math.sin(ga),
                  z + d + l * math.sin(th) * math.cos(ga)]
    return np.array(f)


def write_trajectory(path, t, P, dP=None, ddP=None):
    cols = ["t", "x", "y", "z"]
    data = [t[:, None], P]
    if dP is not None:
        cols += ["dx", "dy", "dz", "ddx", "ddy", "ddz"]
        data += [dP, ddP]
    np.savetxt(path, np.hstack(data), fmt="%.17g", delimiter=",", header=",".join(cols), comments="")
    return path


def read_out(path):
    with open(path) as fh:
        header = fh.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


# ----------------------------------------------------------------------------- presets


def test_presets_table_lists_every_preset():
    out = run("presets").stdout.splitlines()
    assert out[0].split()[:3] == ["name", "family", "key"] and "notes" in out[0]
    body = {ln.split()[0]: ln for ln in out[2:]}
    assert set(body) == set(preset_names())
    assert "L1=0.3 L2=0.8 R=0.266 r=0.04" in body["3rus"]
    assert body["3pus"].split()[1] == "pus" and "l=0.242" in body["3pus"]
    js = json.loads(run("presets", "--json").stdout)
    assert [d["name"] for d in js] == list(preset_names())


def test_console_script_is_installed_and_runs():
    exe = shutil.which("delta-core", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("console script not installed in this interpreter's environment")
    p = subprocess.run([exe, "presets"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "3rus-staicu" in p.stdout


# ----------------------------------------------------------------------------- ik / fk


def test_ik_json_reproduces_the_thesis_check_value_and_satisfies_the_constraints():
    desc = load_robot("3rus")
    js = run_json("ik", "--robot", "3rus", "--point", 0.3, 0, -0.7)
    assert set(js) >= {"q_a", "s", "residual", "cond_active", "cond_passive"}
    assert len(js["q_a"]) == 3 and len(js["s"]) == 12 and len(js["cond_active"]) == 3
    s = np.array(js["s"])
    # theory §1 check value (appendix): θ, ψ, γ at P = (0.3, 0, -0.7)
    np.testing.assert_allclose(s[:3], [-0.2348, 0.8105, 0.8105], atol=1e-4)
    np.testing.assert_allclose(s[3:6], [1.8465, 2.4499, 2.4499], atol=1e-4)
    np.testing.assert_allclose(s[6:9], [0, -0.3308, 0.3308], atol=1e-4)
    np.testing.assert_array_equal(s[9:], [0.3, 0.0, -0.7])
    assert np.abs(spec_constraints(desc, s)).max() < 1e-14
    assert js["q_a"] == js["s"][:3]
    assert 0 <= js["residual"] < 1e-14
    # JSON carries full precision: identical to the library's numbers
    lib = inverse_kinematics(desc, np.array([0.3, 0.0, -0.7]))
    np.testing.assert_array_equal(s, lib.s)
    np.testing.assert_array_equal(js["cond_active"], lib.cond_active)
    assert js["cond_passive"] == float(lib.cond_passive) and all(c >= 1 for c in js["cond_active"])


@pytest.mark.parametrize("robot,point", [("3rus", (0.1, -0.2, -0.8)), ("3pus", (0.03, 0.02, -0.45)),
                                         ("3rus-staicu", (0.01, 0.02, -0.38))])
def test_fk_inverts_ik(robot, point):
    desc = load_robot(robot)
    ik = run_json("ik", "--robot", robot, "--point", *point)
    assert np.abs(spec_constraints(desc, ik["s"])).max() < 1e-13
    fk = run_json("fk", "--robot", robot, "--joints", *ik["q_a"])
    np.testing.assert_allclose(fk["point"], point, rtol=0, atol=1e-12)
    assert fk["residual"] < 1e-13


def test_ik_and_fk_tables_are_readable(tmp_path):
    out = run("ik", "--robot", "3pus", "--point", 0, 0, -0.5).stdout
    for word in ("d1", "d2", "d3", "theta1", "gamma3", "[m]", "residual"):
        assert word in out
    out = run("fk", "--robot", "3rus", "--joints", 0.5, 0.5, 0.5).stdout
    assert "x =" in out and "z =" in out


def test_robot_from_a_yaml_file(tmp_path):
    # a user's robot: the 3RUS with longer rods
    f = tmp_path / "long.yaml"
    f.write_text("preset: 3rus\nname: long-rods\nL2: 0.9\nhome: [0, 0, -0.8]\n")
    js = run_json("ik", "--robot", f, "--point", 0, 0, -0.8)
    d = load_robot(str(f))
    assert d.L2 == 0.9 and js["robot"] == "long-rods"
    assert np.abs(spec_constraints(d, js["s"])).max() < 1e-14


# ----------------------------------------------------------------------------- inverse dynamics


@pytest.fixture(scope="module")
def fast_circle_csv(tmp_path_factory, paths):
    """One period of the 3RUS fast reference circle at 1 kHz (with exact derivatives)."""
    t, P, dP, ddP = paths.reference("3rus", T=1.0, n=1001)
    f = tmp_path_factory.mktemp("id") / "circle.csv"
    return write_trajectory(f, t, P, dP, ddP), (t, P, dP, ddP)


def test_inverse_dynamics_csv_contract_precision_and_physics(fast_circle_csv, tmp_path):
    src, (t, P, dP, ddP) = fast_circle_csv
    desc = load_robot("3rus")
    out = tmp_path / "tau.csv"
    png = tmp_path / "tau.png"
    p = run("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory", src, "--out", out, "--plot", png)
    header, data = read_out(out)
    assert header == ID_COLUMNS
    assert data.shape == (len(t), 16)
    # full precision: the file holds exactly the library's doubles
    lib = inverse_dynamics(desc, P, dP, ddP, model=1)
    np.testing.assert_array_equal(data[:, 0], t)
    np.testing.assert_array_equal(data[:, 1:4], P)
    np.testing.assert_array_equal(data[:, 4:7], lib.ik.q)
    np.testing.assert_array_equal(data[:, 7:10], lib.ik.dq)
    np.testing.assert_array_equal(data[:, 10:13], lib.ik.ddq)
    np.testing.assert_array_equal(data[:, 13:16], lib.tau)
    # physics from the file alone: over a whole period the energy returns, so
    # the actuators' net work ∫ τ·q̇ dt vanishes (trapezoid error ~ dt²)
    power = np.einsum("ni,ni->n", data[:, 13:16], data[:, 7:10])
    work = np.trapezoid(power, data[:, 0])
    assert abs(work) < 1e-4 * np.trapezoid(np.abs(power), data[:, 0])
    # the printed summary: max |τ_i| and dτ_i per joint, with units
    lines = p.stdout.splitlines()
    assert "N·m" in p.stdout and "model 1" in lines[0]
    rows = {ln.split()[0]: ln.split()[1:3] for ln in lines if ln.split() and ln.split()[0] in desc.joint_names}
    for i, n in enumerate(desc.joint_names):
        mx, sp = map(float, rows[n])
        assert mx == pytest.approx(np.abs(lib.tau[:, i]).max(), rel=1e-5)
        assert sp == pytest.approx(np.ptp(lib.tau[:, i]), rel=1e-5)
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_inverse_dynamics_model2_and_multipliers(fast_circle_csv, tmp_path):
    src, (t, P, dP, ddP) = fast_circle_csv
    desc = load_robot("3rus")
    out = tmp_path / "tau2.csv"
    run("inverse-dynamics", "--robot", "3rus", "--model", 2, "--trajectory", src, "--out", out, "--multipliers")
    header, data = read_out(out)
    assert header == ID_COLUMNS + ["lam1", "lam2", "lam3"]
    lib = inverse_dynamics(desc, P, dP, ddP, model=2, multipliers=True)
    np.testing.assert_array_equal(data[:, 13:16], lib.tau)
    np.testing.assert_array_equal(data[:, 16:], lib.lam)
    # model 2 differs from model 1 on the fast circle by a clear margin (theory §4)
    tau1 = inverse_dynamics(desc, P, dP, ddP, model=1).tau
    assert np.abs(data[:, 13:16]).max() > 1.05 * np.abs(tau1).max()


def test_inverse_dynamics_of_a_position_only_csv_3pus_in_newton(tmp_path, paths):
    # t,x,y,z only: the derivatives come from the reader; slow circle at 200 Hz
    t, P, dP, ddP = paths.reference("3pus", T=10.0, n=2001)
    src = write_trajectory(tmp_path / "pos.csv", t, P)
    out = tmp_path / "f.csv"
    p = run("inverse-dynamics", "--robot", "3pus", "--model", "1", "--trajectory", src, "--out", out)
    header, data = read_out(out)
    assert header == ID_COLUMNS
    assert "[N]" in p.stdout and "N·m" not in p.stdout
    # q columns are slider travels d (> 0, downward); forces close to the exact-derivative ones
    assert np.all(data[:, 4:7] > 0)
    exact = inverse_dynamics(load_robot("3pus"), P, dP, ddP, model=1).tau
    inner = slice(50, -50)  # away from the ends, where a spline's derivatives are weakest
    np.testing.assert_allclose(data[inner, 13:16], exact[inner], atol=1e-3 * np.abs(exact).max())


# ----------------------------------------------------------------------------- trajectory


def test_trajectory_circle_then_inverse_dynamics(tmp_path):
    desc = load_robot("3rus")
    traj = tmp_path / "c.csv"
    run("trajectory", "--robot", "3rus", "--path", "circle", "--center", 0, 0, -0.7, "--radius", 0.3,
        "--period", 1, "--duration", 1, "--rate", 500, "--out", traj)
    header, data = read_out(traj)
    assert header[:4] == ["t", "x", "y", "z"]
    t, P = data[:, 0], data[:, 1:4]
    np.testing.assert_allclose(np.diff(t), 1 / 500, rtol=1e-9)
    np.testing.assert_allclose(np.hypot(P[:, 0], P[:, 1]), 0.3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P[:, 2], -0.7, atol=1e-15)
    out = tmp_path / "tau.csv"
    run("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory", traj, "--out", out)
    _, tau = read_out(out)
    # the CLI's circle is the thesis's reference circle: same torques as the exact one
    w = 2 * math.pi
    c, s = np.cos(w * t), np.sin(w * t)
    ref = inverse_dynamics(desc, P, np.stack((-0.3 * w * s, 0.3 * w * c, 0 * t), 1),
                           np.stack((-0.3 * w * w * c, -0.3 * w * w * s, 0 * t), 1), model=1)
    np.testing.assert_allclose(tau[:, 13:16], ref.tau, rtol=0, atol=1e-9)


@pytest.mark.parametrize("args", [
    ("--path", "reference", "--period", 2),
    ("--path", "helix", "--radius", 0.1, "--period", 1, "--pitch", 0.02, "--duration", 2),
    ("--path", "line", "--from", 0, 0, -0.7, "--to", 0.1, 0.1, -0.8, "--duration", 0.5),
    ("--path", "p2p", "--to", 0.1, 0.0, -0.75, "--vmax", 0.5, "--amax", 5),
    ("--path", "pick-and-place"),
])
def test_every_path_kind_writes_a_reachable_trajectory(tmp_path, args):
    desc = load_robot("3rus")
    out = tmp_path / "p.csv"
    png = tmp_path / "p.png"
    plot = ("--plot", png) if args[1] == "reference" else ()  # one PNG is enough to show --plot works
    run("trajectory", "--robot", "3rus", *args, "--rate", 200, "--out", out, *plot)
    _, data = read_out(out)
    assert data.shape[0] >= 20 and np.all(np.diff(data[:, 0]) > 0)
    inverse_kinematics(desc, data[:, 1:4])  # raises if any sample were unreachable
    if plot:
        assert png.read_bytes()[:4] == b"\x89PNG"
    if args[1] == "line":
        np.testing.assert_allclose(data[0, 1:4], [0, 0, -0.7], atol=1e-12)
        np.testing.assert_allclose(data[-1, 1:4], [0.1, 0.1, -0.8], atol=1e-9)


# ----------------------------------------------------------------------------- errors


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "neg.yaml").write_text("preset: 3rus\nL2: -0.8\n")
    (d / "broken.yaml").write_text("name: [unclosed\n")
    (d / "missing_col.csv").write_text("t,x,y\n0,0,0\n0.1,0,0\n")
    (d / "text.csv").write_text("t,x,y,z\n0,0,0,-0.7\n0.001,zero,0,-0.7\n")
    (d / "nan.csv").write_text("t,x,y,z\n0,0,0,-0.7\n0.001,nan,0,-0.7\n0.002,0,0,-0.7\n")
    t = np.linspace(0, 1, 101)
    P = np.stack((0 * t, 0 * t, -0.7 + 0 * t), 1)
    P[37] = (2.0, 0.0, -0.7)  # far out of reach
    write_trajectory(d / "unreachable.csv", t, P, 0 * P, 0 * P)
    return d


ERROR_CASES = {
    "unknown preset": (("ik", "--robot", "4rus", "--point", 0, 0, -0.7), "neither a preset"),
    "negative length in file": (("ik", "--robot", "{d}/neg.yaml", "--point", 0, 0, -0.7), "L2"),
    "unparsable file": (("fk", "--robot", "{d}/broken.yaml", "--joints", 0, 0, 0), "cannot be parsed"),
    "unreachable point": (("ik", "--robot", "3rus", "--point", 2, 0, -0.7), "outside the workspace"),
    "joint out of limits": (("fk", "--robot", "3rus", "--joints", 3, 0, 0), "joint limits"),
    "nan argument": (("ik", "--robot", "3rus", "--point", "nan", 0, -0.7), "finite"),
    "two coordinates": (("ik", "--robot", "3rus", "--point", 0, 0), "expected 3"),
    "no robot": (("ik", "--point", 0, 0, -0.7), "--robot"),
    "no subcommand": ((), "COMMAND"),
    "unknown subcommand": (("dance",), "invalid choice"),
    "model 3": (("inverse-dynamics", "--robot", "3rus", "--model", 3, "--trajectory", "{d}/nan.csv",
                 "--out", "{d}/o.csv"), "model"),
    "missing csv": (("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory", "{d}/none.csv",
                     "--out", "{d}/o.csv"), "none.csv"),
    "csv lacks z": (("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory",
                     "{d}/missing_col.csv", "--out", "{d}/o.csv"), "z"),
    "csv has text": (("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory",
                      "{d}/text.csv", "--out", "{d}/o.csv"), "text.csv"),
    "csv has nan": (("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory",
                     "{d}/nan.csv", "--out", "{d}/o.csv"), "finite"),
    "unreachable sample": (("inverse-dynamics", "--robot", "3rus", "--model", 2, "--trajectory",
                            "{d}/unreachable.csv", "--out", "{d}/o.csv"), "sample 37"),
    "circle without radius": (("trajectory", "--robot", "3rus", "--path", "circle", "--period", 1,
                               "--out", "{d}/c.csv"), "--radius"),
    "circle out of reach": (("trajectory", "--robot", "3rus", "--path", "circle", "--radius", 1.5,
                             "--period", 1, "--out", "{d}/c.csv"), "sample"),
    "option of another path": (("trajectory", "--robot", "3rus", "--path", "line", "--to", 0, 0, -0.8,
                                "--radius", 0.1, "--duration", 1, "--out", "{d}/c.csv"), "does not apply"),
    "line without duration": (("trajectory", "--robot", "3rus", "--path", "line", "--to", 0, 0, -0.8,
                               "--out", "{d}/c.csv"), "--duration"),
    "negative rate": (("trajectory", "--robot", "3rus", "--path", "reference", "--rate", -5,
                       "--out", "{d}/c.csv"), "> 0"),
}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_user_errors_exit_2_with_one_line(case, bad_files):
    args, needle = ERROR_CASES[case]
    args = [str(a).replace("{d}", str(bad_files)) for a in args]
    p = run(*args, check=False)
    assert p.returncode == 2, (case, p.returncode, p.stderr)
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert needle.lower() in lines[0].lower(), lines[0]
    assert lines[0].startswith("delta-core")
    assert not (bad_files / "o.csv").exists()  # nothing half-written


def test_unwritable_output_is_a_user_error(tmp_path, fast_circle_csv):
    src, _ = fast_circle_csv
    p = run("inverse-dynamics", "--robot", "3rus", "--model", 1, "--trajectory", src,
            "--out", tmp_path / "no" / "dir" / "o.csv", check=False)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "o.csv" in p.stderr


def test_large_trajectory_shows_progress(tmp_path, paths):
    t, P, dP, ddP = paths.reference("3rus", T=10.0, n=60_001)
    src = write_trajectory(tmp_path / "big.csv", t, P, dP, ddP)
    p = run("inverse-dynamics", "--robot", "3rus", "--model", 2, "--trajectory", src, "--out", tmp_path / "o.csv")
    prog = [ln for ln in p.stderr.splitlines() if "inverse dynamics:" in ln]
    assert prog and "100%" in prog[-1] and "60001/60001" in prog[-1]
