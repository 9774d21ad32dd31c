"""Sampling rule, the Trajectory record, CSV files: bit-exact round trip, spline derivatives, every bad file."""
import math

import numpy as np
import pytest

from delta_core.errors import DeltaError, InputError
from delta_core.trajectory import (COLUMNS, Circle, Line, Trajectory, TrajectoryFileError, read_csv, reference,
                                   sample, spline_derivatives, write_csv)
from delta_core.trajectory.smoothing import MIN_SAMPLES

# ----------------------------------------------------------------------------- sampling


def test_sample_count_grid_and_both_ends():
    path = Circle((0, 0, -0.7), 0.3, 1.0)
    tr = sample(path, 1.0, 1000.0)
    assert len(tr) == 1001
    np.testing.assert_array_equal(tr.t, np.arange(1001) / 1000.0)
    assert tr.t[-1] == 1.0
    tr = sample(path, 0.5, 3.0, t0=2.0)  # 1.5 samples per half second: round(1.5) = 2 -> 3 samples
    np.testing.assert_array_equal(tr.t, 2.0 + np.arange(3) / 3.0)
    assert len(sample(path, 0.0, 100.0)) == 1
    P, dP, ddP = path.evaluate(tr.t)
    np.testing.assert_array_equal(tr.P, P)
    np.testing.assert_array_equal(tr.ddP, ddP)


def test_sample_defaults_to_the_paths_duration_or_period():
    assert len(sample(Line((0, 0, -0.7), (0.1, 0, -0.7), 0.25), rate_hz=100)) == 26
    assert sample(reference("3rus-staicu"), rate_hz=10).t[-1] == 6.0
    # a finite path's own duration is rounded up to the grid: its final rest point is sampled
    line = Line((0, 0, -0.7), (0.1, 0, -0.7), 0.2549)
    tr = sample(line, rate_hz=100)
    assert len(tr) == 27 and tr.t[-1] == 0.26
    np.testing.assert_array_equal(tr.P[-1], line.p1)
    assert len(sample(line, 0.2549, 100.0)) == 26  # an explicit duration follows the rounding rule


@pytest.mark.parametrize("kw, match", [
    (dict(duration=-1.0), "duration"), (dict(duration=math.nan), "duration"),
    (dict(duration=1.0, rate_hz=0.0), "rate_hz"), (dict(duration=1.0, rate_hz=math.inf), "rate_hz"),
    (dict(duration=1.0, t0=math.nan), "t0"), (dict(duration=1e9, rate_hz=1e3), "samples"),
])
def test_sample_refuses_bad_arguments(kw, match):
    with pytest.raises(InputError, match=match):
        sample(Circle((0, 0, -0.7), 0.3, 1.0), **kw)


def test_sample_needs_a_duration_for_a_path_without_one():
    from delta_core.trajectory import Harmonic
    with pytest.raises(InputError, match="duration"):
        sample(Harmonic((0, 0, -0.5), ((0, 1.0, 0.1, 0.0),)))


# ----------------------------------------------------------------------------- Trajectory


def _traj(n=5):
    t = np.linspace(0, 1, n)
    P = np.c_[t, 2 * t, -0.7 + 0 * t]
    return Trajectory(t, P, np.ones((n, 3)), np.zeros((n, 3)))


def test_trajectory_is_read_only_and_slices_inclusively():
    tr = _traj(11)
    assert len(tr) == 11 and tr.duration == 1.0
    with pytest.raises(ValueError):
        tr.P[0, 0] = 1.0
    with pytest.raises(AttributeError):
        tr.t = np.zeros(3)
    s = tr.slice(0.2, 0.5)
    np.testing.assert_array_equal(s.t, tr.t[2:6])
    np.testing.assert_array_equal(s.P, tr.P[2:6])
    with pytest.raises(InputError, match="no sample"):
        tr.slice(0.21, 0.29)
    with pytest.raises(InputError, match="t0 <= t1"):
        tr.slice(0.5, 0.2)


def test_trajectory_copies_its_inputs():
    t = np.linspace(0, 1, 4)
    P = np.zeros((4, 3))
    tr = Trajectory(t, P, P, P)
    P[0, 0] = 9.0
    assert tr.P[0, 0] == 0.0


@pytest.mark.parametrize("change, match", [
    (dict(t=np.array([0.0, 0.5, 0.5, 0.7, 1.0])), r"increase strictly.*\(sample 2\)"),
    (dict(t=np.array([0.0, 0.5, 0.4, 0.7, 1.0])), r"trajectory.t.*\(sample 2\)"),
    (dict(t=np.array([0.0, 0.5, math.nan, 0.7, 1.0])), r"non-finite.*\(sample 2\)"),
    (dict(t=np.zeros((5, 1))), "1-D"),
    (dict(t=np.array([])), "non-empty"),
    (dict(P=np.zeros((4, 3))), r"trajectory.P.*shape \(5, 3\)"),
    (dict(dP=np.zeros((5, 2))), r"trajectory.dP"),
    (dict(ddP=np.where(np.arange(15).reshape(5, 3) == 10, math.inf, 0.0)), r"trajectory.ddP.*\(sample 3\)"),
    (dict(P="abc"), r"trajectory.P"),
])
def test_trajectory_validation_names_the_array_and_sample(change, match):
    base = _traj()
    kw = dict(t=base.t, P=base.P, dP=base.dP, ddP=base.ddP)
    kw.update(change)
    with pytest.raises(InputError, match=match):
        Trajectory(**kw)


# ----------------------------------------------------------------------------- CSV out and back


def test_round_trip_is_exact_to_the_bit(tmp_path):
    rng = np.random.default_rng(7)
    n = 200
    t = np.cumsum(rng.uniform(1e-4, 1e-2, n))
    data = rng.normal(size=(n, 9)) * 10.0 ** rng.integers(-300, 300, size=(n, 9))
    data[0, :4] = [-0.0, 5e-324, 1.7976931348623157e308, 0.1]
    tr = Trajectory(t, data[:, :3], data[:, 3:6], data[:, 6:])
    f = write_csv(tr, tmp_path / "x.csv")
    back = read_csv(f)
    for name in ("t", "P", "dP", "ddP"):
        a, b = getattr(tr, name), getattr(back, name)
        np.testing.assert_array_equal(a.view(np.uint64), b.view(np.uint64))
    lines = f.read_text().splitlines()
    assert lines[0] == "t,x,y,z,dx,dy,dz,ddx,ddy,ddz" == ",".join(COLUMNS)
    assert len(lines) == n + 1
    assert lines[1].split(",")[1] == "-0.0"


def test_sampled_path_round_trip(tmp_path):
    tr = sample(reference("3rus"), 1.0, 1000.0)
    back = read_csv(write_csv(tr, tmp_path / "ref.csv"))
    assert np.array_equal(tr.P, back.P) and np.array_equal(tr.ddP, back.ddP) and np.array_equal(tr.t, back.t)


def _write(tmp_path, text, name="f.csv"):
    f = tmp_path / name
    f.write_text(text)
    return f


def _positions_only(tmp_path, tr, decimals=None, name="pos.csv"):
    fmt = repr if decimals is None else (lambda v: f"{v:.{decimals}f}")
    rows = ["t,x,y,z"] + [",".join(fmt(float(v)) for v in (t, *p)) for t, p in zip(tr.t, tr.P)]
    return _write(tmp_path, "\n".join(rows) + "\n", name)


def test_missing_derivatives_from_full_precision_positions_are_accurate(tmp_path):
    tr = sample(reference("3rus"), 1.0, 1000.0)  # |Ṗ| = 1.88 m/s, |P̈| = 11.8 m/s²
    back = read_csv(_positions_only(tmp_path, tr))
    np.testing.assert_array_equal(back.P, tr.P)  # positions are kept as given
    assert np.abs(back.dP - tr.dP).max() < 1e-10
    assert np.abs(back.ddP - tr.ddP).max() < 1e-6


def test_smoothing_spline_beats_interpolation_on_rounded_positions(tmp_path):
    from scipy.interpolate import make_interp_spline

    tr = sample(reference("3rus"), 1.0, 1000.0)
    back = read_csv(_positions_only(tmp_path, tr, decimals=6))  # 1 µm resolution
    err_v = np.abs(back.dP - tr.dP).max()
    err_a = np.abs(back.ddP - tr.ddP).max()
    assert err_v < 2e-4            # 1e-4 of the peak speed
    assert err_a < 0.05            # 0.4 % of the peak acceleration (measured 0.010 m/s²)
    interp = make_interp_spline(back.t, back.P, k=5).derivative(2)(back.t)
    assert np.abs(interp - tr.ddP).max() > 20 * err_a


def test_noise_level_can_be_given(tmp_path):
    tr = sample(reference("3rus-li-xu"), 4.0, 250.0)
    rng = np.random.default_rng(3)
    P = tr.P + rng.normal(0.0, 1e-5, tr.P.shape)
    fit = spline_derivatives(tr.t, P, noise_m=1e-5)
    assert np.abs(fit.d1 - tr.dP).max() < 5e-3  # of 0.31 m/s
    assert np.abs(fit.d2 - tr.ddP).max() < 0.1  # of 0.99 m/s²; ends dominate
    est = spline_derivatives(tr.t, P)
    assert est.noise_m == pytest.approx([1e-5] * 3, rel=0.15)
    with pytest.raises(InputError, match="noise_m"):
        spline_derivatives(tr.t, P, noise_m=-1.0)


def test_header_is_case_insensitive_columns_reorder_extras_are_ignored(tmp_path):
    tr = sample(Line((0, 0, -0.7), (0.1, 0, -0.7), 0.5), 0.5, 40.0)
    rows = ["Z, T ,note,x,y,DX,dy,dz"]
    for t, p, v in zip(tr.t, tr.P, tr.dP):
        p, v = p.tolist(), v.tolist()
        rows.append(",".join([repr(p[2]), repr(float(t)), "any text", repr(p[0]), repr(p[1]), *map(repr, v)]))
        rows.append("")  # blank lines are skipped
    back = read_csv(_write(tmp_path, "\n".join(rows)))
    np.testing.assert_array_equal(back.t, tr.t)
    np.testing.assert_array_equal(back.P, tr.P)
    np.testing.assert_array_equal(back.dP, tr.dP)
    assert np.abs(back.ddP - tr.ddP).max() < 0.05 * np.abs(tr.ddP).max()  # estimated


HEAD = "t,x,y,z\n"
GOOD = "".join(f"{k * 0.01!r},0.0,0.0,-0.7\n" for k in range(10))


@pytest.mark.parametrize("text, line, sample_, column, match", [
    ("", None, None, None, "empty"),
    ("\n\n", None, None, None, "empty"),
    ("t,x,y\n0,0,0\n", 1, None, "z", "required column"),
    ("t,x,y,z,x\n", 1, None, "x", "twice"),
    ("t,x,,z\n", 1, None, None, "header field 3 is empty"),
    ("t,x,y,z,dx,dy\n0,0,0,0,0,0\n", 1, None, "dz", "in threes"),
    ("t,x,y,z,ddz\n", 1, None, "ddx", "in threes"),
    (HEAD + "0,0,0,-0.7\n0.1,0,0\n", 3, 1, None, "3 fields"),
    (HEAD + "0,0,0,-0.7\n0.1,0,abc,-0.7\n", 3, 1, "y", "'abc' is not a number"),
    (HEAD + "0,0,0,-0.7\n0.1,0,0,-0.7\n0.2,nan,0,-0.7\n", 4, 2, "x", "not finite"),
    (HEAD + "0,0,0,-0.7\n0.1,0,0,inf\n", 3, 1, "z", "not finite"),
    (HEAD + "0,0,0,-0.7\n0.2,0,0,-0.7\n0.1,0,0,-0.7\n" + "".join(f"{1 + k},0,0,-0.7\n" for k in range(8)),
     4, 2, "t", "increase strictly"),
    (HEAD + "0,0,0,-0.7\n\n0.1,0,0,-0.7\n0.1,0,0,-0.7\n" + "".join(f"{1 + k},0,0,-0.7\n" for k in range(8)),
     5, 2, "t", "increase strictly"),
    (HEAD + "".join(f"{k},0,0,-0.7\n" for k in range(MIN_SAMPLES - 1)), None, None, None,
     f"{MIN_SAMPLES - 1} data rows; at least {MIN_SAMPLES}"),
    ("t,x,y,z,dx,dy,dz,ddx,ddy,ddz\n0,0,0,0,0,0,0,0,0,0\n", None, None, None, "1 data rows; at least 2"),
    (HEAD + "0,0,0,-0.7\n" + "1" * 200_000 + ",0,0,0\n", 3, None, None, "not valid CSV"),
])
def test_bad_files_raise_a_typed_error_naming_line_sample_and_column(tmp_path, text, line, sample_, column, match):
    f = _write(tmp_path, text)
    with pytest.raises(TrajectoryFileError, match=match) as info:
        read_csv(f)
    err = info.value
    assert isinstance(err, InputError) and isinstance(err, DeltaError)
    assert (err.line, err.sample, err.column) == (line, sample_, column)
    msg = str(err)
    assert str(f) in msg and "\n" not in msg
    if line is not None:
        assert f"line {line}" in msg
    if column is not None:
        assert f"column '{column}'" in msg
    if sample_ is not None:
        assert f"(sample {sample_})" in msg


def test_good_file_reference_for_the_bad_cases(tmp_path):
    tr = read_csv(_write(tmp_path, HEAD + GOOD))
    assert len(tr) == 10 and np.abs(tr.dP).max() < 1e-12 and np.abs(tr.ddP).max() < 1e-9


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(TrajectoryFileError, match="does not exist"):
        read_csv(tmp_path / "nope.csv")
    with pytest.raises(TrajectoryFileError, match="is a directory; a regular file is needed"):
        read_csv(tmp_path)
    bad = tmp_path / "latin1.csv"
    bad.write_bytes(b"t,x,y,z\n0,\xe9,0,0\n")
    with pytest.raises(TrajectoryFileError, match="is not UTF-8 text"):
        read_csv(bad)
    with pytest.raises(InputError, match="cannot be written"):
        write_csv(_traj(), tmp_path / "no" / "such" / "dir.csv")
    with pytest.raises(InputError, match="Trajectory"):
        write_csv("not a trajectory", tmp_path / "x.csv")


def test_unevenly_sampled_rounded_positions_still_give_good_derivatives():
    rng = np.random.default_rng(2)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 1000))  # ±20 % jitter around 1 kHz
    path = reference("3rus")
    P, dP, ddP = path.evaluate(t)
    fit = spline_derivatives(t, np.round(P, 6))
    assert fit.noise_m[:2] == pytest.approx([1e-6 / math.sqrt(12)] * 2, rel=0.15)  # rounding noise q/√12
    assert np.abs(fit.d1 - dP).max() < 2e-3      # of 1.88 m/s
    assert np.abs(fit.d2 - ddP).max() < 0.3      # of 11.8 m/s² (measured 0.10)


def test_a_gap_in_the_times_does_not_break_the_spline():
    t = np.r_[np.arange(20) * 1e-3, 10 + np.arange(20) * 1e-3]
    Y = np.c_[np.sin(t), np.cos(t), np.round(np.sin(3 * t), 6)]
    fit = spline_derivatives(t, Y)
    assert np.all(np.isfinite(fit.d1)) and np.all(np.isfinite(fit.d2))
