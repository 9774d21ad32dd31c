"""Trajectory CSV readers (the core's and delta-hw's joint CSV) on fuzzed files: a Trajectory
or a typed refusal naming the file, never another exception, never a NaN."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delta_core.trajectory import TrajectoryFileError, read_csv
from hardware import JointTrajectory, TrajectoryInputError

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
_cells = st.one_of(st.sampled_from(["0", "1", "-0.7", "0.01", "1e300", "-1e300", "1e999", "nan", "inf", "",
                                    " ", "x", "0x10", "1_0", "٣", "\x00", '"', "1,2"]),
                   st.floats(allow_nan=True, allow_infinity=True).map(repr), st.text(max_size=4))


def _file(tmp_path, header, rows, raw_tail):
    text = ",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows)
    p = tmp_path / "fuzz.csv"
    p.write_bytes(text.encode("utf-8", "surrogatepass") + raw_tail)
    return p


_headers = st.lists(st.sampled_from(["t", "x", "y", "z", "dx", "dy", "dz", "ddx", "ddy", "ddz", "q1", "q2",
                                     "q3", "T", " x", "x ", "", "zz"]), min_size=1, max_size=11)


@SETTINGS
@given(header=_headers, rows=st.lists(st.lists(_cells, max_size=11), max_size=8),
       raw_tail=st.sampled_from([b"", b"\xff\xfe", b"\x00", b"\r\n\r\n", b"\xef\xbb\xbf"]))
def test_the_core_reader_returns_a_finite_trajectory_or_a_typed_refusal(tmp_path, header, rows, raw_tail):
    p = _file(tmp_path, header, rows, raw_tail)
    try:
        tr = read_csv(p)
    except TrajectoryFileError as exc:
        assert str(p) in str(exc) and len(str(exc)) < 600
        return
    assert all(np.isfinite(a).all() for a in (tr.t, tr.P, tr.dP, tr.ddP))


@SETTINGS
@given(header=_headers, rows=st.lists(st.lists(_cells, max_size=11), max_size=8),
       raw_tail=st.sampled_from([b"", b"\xff\xfe", b"\x00", b"\r\n"]))
def test_the_joint_csv_reader_returns_a_trajectory_or_a_typed_refusal(tmp_path, header, rows, raw_tail):
    p = _file(tmp_path, header, rows, raw_tail)
    try:
        tr = JointTrajectory.from_csv(p)
    except TrajectoryInputError as exc:
        assert len(str(exc)) < 600
        return
    assert np.isfinite(tr.q).all() and np.isfinite(tr.t).all()
