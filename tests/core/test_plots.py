"""The plots show the data they are given, with units per family, and write real PNGs.

Figures are inspected through the ``*_figure`` builders (the plotted line
data must be the results' numbers); the ``plot_*`` writers must produce
decodable PNGs of a readable size.  Bad inputs get InputError, not a
matplotlib traceback or a silently gappy curve.
"""
from __future__ import annotations

import numpy as np
import pytest

from delta_core import load_robot, plots
from delta_core.dynamics import inverse_dynamics
from delta_core.errors import InputError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, f"{path} is not a PNG"
    # IHDR: width, height big-endian right after the chunk header
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


@pytest.fixture(scope="module")
def fast_circle(paths):
    desc = load_robot("3rus")
    t, P, dP, ddP = paths.reference("3rus", T=1.0, n=201)
    res = {f"model {m}": inverse_dynamics(desc, P, dP, ddP, model=m) for m in (1, 2)}
    return desc, t, P, res


def _lines(ax):
    return [(ln.get_xdata(), ln.get_ydata(), ln.get_label()) for ln in ax.get_lines()]


def test_torque_figure_plots_the_results_and_their_difference(fast_circle):
    desc, t, _, res = fast_circle
    fig = plots.torques_figure(res, t, desc=desc)
    axes = fig.axes
    assert len(axes) == 4  # three joints + the model difference
    for i in range(3):
        lines = _lines(axes[i])
        assert len(lines) == 2
        for (x, y, label), (name, r) in zip(lines, res.items()):
            np.testing.assert_array_equal(x, t)
            np.testing.assert_array_equal(y, r.tau[:, i])
            assert label.startswith(name) and f"{np.abs(r.tau[:, i]).max():.4g}" in label
        assert axes[i].get_ylabel() == f"τ{i + 1} [N·m]"
        assert axes[i].get_legend() is not None
    diff = _lines(axes[3])
    for i in range(3):
        np.testing.assert_allclose(diff[i][1], res["model 2"].tau[:, i] - res["model 1"].tau[:, i], rtol=0, atol=0)
    assert axes[3].get_xlabel() == "t [s]"
    assert "3rus" in fig._suptitle.get_text()


def test_pus_effort_is_a_force_in_newton(paths):
    desc = load_robot("3pus")
    t, P, dP, ddP = paths.reference("3pus", T=1.0, n=101)
    r = inverse_dynamics(desc, P, dP, ddP, model=1)
    fig = plots.torques_figure(r, t, desc=desc)
    assert [ax.get_ylabel() for ax in fig.axes] == ["F1 [N]", "F2 [N]", "F3 [N]"]
    assert "forces" in fig._suptitle.get_text()
    jf = plots.joints_figure(r.ik, t, desc=desc)
    assert jf.axes[0].get_ylabel() == "d [m]" and jf.axes[2].get_ylabel() == "acceleration [m/s²]"


def test_joint_figure_shows_q_dq_ddq(fast_circle):
    desc, t, _, res = fast_circle
    ik = res["model 1"].ik
    fig = plots.joints_figure(ik, t, desc=desc)
    for ax, v in zip(fig.axes, (ik.q, ik.dq, ik.ddq)):
        ys = [y for _, y, _ in _lines(ax)]
        for i in range(3):
            np.testing.assert_array_equal(ys[i], v[:, i])
    assert fig.axes[1].get_ylabel() == "velocity [rad/s]"


def test_comparison_figure_has_one_column_per_scenario_with_shared_rows(fast_circle, paths):
    desc, t, P, res = fast_circle
    ts, Ps, dPs, ddPs = paths.reference("3rus", T=10.0, n=201)
    slow = {f"model {m}": inverse_dynamics(desc, Ps, dPs, ddPs, model=m) for m in (1, 2)}
    fig = plots.torque_comparison_figure({"T = 10 s": (ts, slow), "T = 1 s": (t, res)}, desc=desc)
    axes = np.array(fig.axes).reshape(3, 2)
    assert axes[0, 0].get_title() == "T = 10 s" and axes[0, 1].get_title() == "T = 1 s"
    np.testing.assert_array_equal(_lines(axes[1, 0])[1][1], slow["model 2"].tau[:, 1])
    np.testing.assert_array_equal(_lines(axes[2, 1])[0][0], t)
    # shared y per row: slow and fast torques are read on one scale
    assert axes[0, 0].get_ylim() == axes[0, 1].get_ylim()


def test_path_figure_draws_the_path_and_the_robot(fast_circle):
    desc, _, P, res = fast_circle
    fig = plots.path_figure(P, desc=desc)
    ax3, top, side = fig.axes[:3]
    x, y, z = ax3.get_lines()[0].get_data_3d()
    np.testing.assert_array_equal(np.stack((x, y, z), 1), P)
    labels = {ln.get_label() for ln in ax3.get_lines()}
    assert {"base", "arms", "rods", "platform (at start)"} <= labels
    # the drawn rods have the rod length L2 (the robot is drawn, not sketched)
    rods = [ln for ln in ax3.get_lines() if ln.get_color() == "tab:gray"]
    assert len(rods) == 3
    for ln in rods:
        a = np.array(ln.get_data_3d()).T
        assert abs(np.linalg.norm(a[1] - a[0]) - desc.L2) < 1e-12
    np.testing.assert_array_equal(top.get_lines()[0].get_xydata(), P[:, :2])
    assert top.get_xlabel() == "x [m]" and side.get_ylabel() == "z [m]"


def test_writers_produce_readable_pngs(fast_circle, plot_dir):
    desc, t, P, res = fast_circle
    out = plot_dir / "sub" / "dir"
    written = [
        plots.plot_torques(res, t, out / "torques.png", desc=desc),
        plots.plot_torque_comparison({"T = 1 s": (t, res)}, out / "cmp.png", desc=desc),
        plots.plot_joints(res["model 1"].ik, t, out / "joints.png", desc=desc),
        plots.plot_path(P, out / "path.png", desc=desc),
        plots.plot_path(res["model 1"].ik, out / "path_from_ik.png"),
    ]
    for p in written:
        assert p.parent == out and p.exists()
        w, h = _png_size(p)
        assert w >= 600 and h >= 400, (p, w, h)


@pytest.mark.parametrize("bad", ["short", "nan", "empty"])
def test_bad_inputs_raise_input_error(fast_circle, bad):
    desc, t, P, res = fast_circle
    r = res["model 1"]
    if bad == "short":
        with pytest.raises(InputError, match="match the 200 time samples"):
            plots.torques_figure(r, t[:-1], desc=desc)
    elif bad == "nan":
        P2 = P.copy()
        P2[7, 1] = np.nan
        with pytest.raises(InputError, match="sample 7"):
            plots.path_figure(P2)
    else:
        with pytest.raises(InputError, match="nothing to plot"):
            plots.torques_figure({}, t)
