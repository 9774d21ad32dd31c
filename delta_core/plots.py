"""Every plot of the numeric core (PNG through matplotlib's Agg renderer).

Each function takes result objects and an output path, writes one PNG and
returns its path.  Figures are built with ``matplotlib.figure.Figure``
directly (no pyplot): no global figure state, no GUI backend, safe in tests
running in parallel and in headless ROS nodes.

Functions
---------
``plot_torques``            τ_i(t) of one or several inverse-dynamics results
                            (models overlaid; the difference of two below).
``plot_torque_comparison``  scenarios side by side (e.g. T = 10 s and T = 1 s),
                            models overlaid in each column.
``plot_joints``             q, q̇, q̈ of an IK result.
``plot_path``               the platform path in 3D (with the robot drawn at
                            the first sample when a description is given) and
                            its top and side views.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import numpy as np

from .atomic import atomic_path
from .errors import InputError, check_finite
from .kinematics import family

# Legends sit beside the axes: they never hide a curve, and matplotlib's
# loc="best" search costs ~0.5 s per figure on 10 000-sample curves.
_OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8)
# Line styles per overlaid result: model curves stay tellable apart in grey print.
_STYLES = ("-", "--", ":", "-.")
_JOINT_COLOURS = ("tab:blue", "tab:orange", "tab:green")


def _figure(width_in, height_in):
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # Figure.savefig renders PNG with the Agg canvas whatever MPLBACKEND says.
    # Tick labels can widen after the constrained layout has run (a new tick
    # like "−10.0" appears at the final size): aligned labels plus a tight
    # bounding box keep every label inside the image.
    fig.align_ylabels()
    with atomic_path(path) as tmp:      # a failed save keeps the old figure
        fig.savefig(tmp, format="png", bbox_inches="tight", pad_inches=0.08)
    return path


def _times(t) -> np.ndarray:
    """Accept a time array or anything with a ``t`` attribute (a Trajectory)."""
    tt = np.asarray(getattr(t, "t", t), dtype=float)
    if tt.ndim != 1 or tt.size == 0:
        raise InputError("t", f"must be a non-empty 1-D array of times, got shape {tt.shape}")
    check_finite("t", tt)
    return tt


def _series(name, v, n) -> np.ndarray:
    """An (n, 3) series matching n time samples, or a clear InputError."""
    a = np.atleast_2d(np.asarray(v, dtype=float))
    if a.shape != (n, 3):
        raise InputError(name, f"must have shape ({n}, 3) to match the {n} time samples, got {a.shape}")
    # NaNs would silently leave gaps in a curve: refuse them
    check_finite(name, a)
    return a


def _labels(desc):
    """(effort symbol, effort unit, joint symbol, joint unit) of a family."""
    if desc is None:
        return "τ", "N·m or N", "q", "rad or m"
    fam = family(desc)
    return fam.EFFORT_SYMBOL, fam.EFFORT_UNIT, fam.JOINT_SYMBOL, fam.JOINT_UNIT


def _as_mapping(results) -> Mapping:
    if isinstance(results, Mapping):
        if not results:
            raise InputError("results", "nothing to plot (empty mapping)")
        return results
    return {f"model {getattr(results, 'model', '?')}": results}


def _robot_name(desc) -> str:
    return "" if desc is None else f"{desc.name}: "


def torques_figure(results, t, desc=None, title: str | None = None):
    """τ_i(t), one row per joint; several results (e.g. models 1 and 2) overlaid.

    ``results``: an InverseDynamicsResult or a mapping label -> result (all on
    the same time samples ``t``).  With exactly two results a fourth row shows
    their difference (second minus first), which is what a model comparison
    is about.
    """
    res = _as_mapping(results)
    tt = _times(t)
    sym, unit, _, _ = _labels(desc)
    two = len(res) == 2
    rows = 4 if two else 3
    fig = _figure(11.0, 2.1 * rows + 0.6)
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    taus = {label: _series(f"tau of {label}", r.tau, tt.size) for label, r in res.items()}
    for k, (label, tau) in enumerate(taus.items()):
        for i in range(3):
            axes[i].plot(tt, tau[:, i], _STYLES[k % len(_STYLES)], lw=1.4,
                         label=f"{label}\nmax|{sym}{i + 1}| = {np.abs(tau[:, i]).max():.4g} {unit}")
    for i in range(3):
        axes[i].set_ylabel(f"{sym}{i + 1} [{unit}]")
        axes[i].grid(True, alpha=0.3)
        axes[i].legend(**_OUTSIDE)
    if two:
        (la, ta), (lb, tb) = taus.items()
        d = tb - ta
        for i in range(3):
            axes[3].plot(tt, d[:, i], color=_JOINT_COLOURS[i], lw=1.2, label=f"joint {i + 1}")
        axes[3].set_ylabel(f"Δ{sym} [{unit}]")
        axes[3].set_title(f"difference: {lb} − {la}", fontsize=9)
        axes[3].grid(True, alpha=0.3)
        axes[3].legend(**_OUTSIDE)
    axes[-1].set_xlabel("t [s]")
    what = "actuator forces" if sym == "F" else "actuator torques"
    fig.suptitle(title or f"{_robot_name(desc)}{what} (inverse dynamics)")
    return fig


def plot_torques(results, t, path, desc=None, title: str | None = None) -> Path:
    """Write :func:`torques_figure` as a PNG; returns the path."""
    return _save(torques_figure(results, t, desc, title), path)


def torque_comparison_figure(scenarios: Mapping, desc=None, title: str | None = None):
    """Scenarios side by side: one column each, one row per joint, results overlaid.

    ``scenarios``: mapping column title -> (t, {label: InverseDynamicsResult}).
    Each column has its own time axis (a 10 s and a 1 s circle fit together).
    """
    sym, unit, _, _ = _labels(desc)
    cols = len(scenarios)
    if cols == 0:
        raise InputError("scenarios", "nothing to plot (empty mapping)")
    fig = _figure(max(4.6 * cols + 0.6, 7.0), 7.6)
    # rows share y so that a slow and a fast scenario compare at a glance
    axes = fig.subplots(3, cols, squeeze=False, sharey="row")
    for c, (name, (t, res)) in enumerate(scenarios.items()):
        tt = _times(t)
        for k, (label, r) in enumerate(_as_mapping(res).items()):
            tau = _series(f"tau of {label} ({name})", r.tau, tt.size)
            for i in range(3):
                axes[i, c].plot(tt, tau[:, i], _STYLES[k % len(_STYLES)], lw=1.4,
                                label=f"{label} (max|{sym}| {np.abs(tau).max():.3g} {unit})" if i == 0 else None)
        axes[0, c].set_title(name)
        for i in range(3):
            axes[i, c].grid(True, alpha=0.3)
            if c == 0:
                axes[i, c].set_ylabel(f"{sym}{i + 1} [{unit}]")
        axes[2, c].set_xlabel("t [s]")
        # one legend per column, under it: the models are the same in every row
        axes[2, c].legend(*axes[0, c].get_legend_handles_labels(), loc="upper center",
                          bbox_to_anchor=(0.5, -0.3), ncol=2, fontsize=8)
    fig.suptitle(title or f"{_robot_name(desc)}model comparison")
    return fig


def plot_torque_comparison(scenarios: Mapping, path, desc=None, title: str | None = None) -> Path:
    """Write :func:`torque_comparison_figure` as a PNG; returns the path."""
    return _save(torque_comparison_figure(scenarios, desc, title), path)


def joints_figure(ik, t, desc=None, title: str | None = None):
    """Active joints q, q̇, q̈ (three rows, the three joints overlaid) of an IKResult."""
    tt = _times(t)
    _, _, jsym, junit = _labels(desc)
    fig = _figure(10.0, 7.0)
    axes = fig.subplots(3, 1, sharex=True)
    rows = ((ik.q, f"{jsym} [{junit}]"), (ik.dq, f"velocity [{junit}/s]"),
            (ik.ddq, f"acceleration [{junit}/s²]"))
    for ax, (v, ylabel) in zip(axes, rows):
        v = _series("joint trajectory", v, tt.size)
        for i in range(3):
            ax.plot(tt, v[:, i], color=_JOINT_COLOURS[i], lw=1.4, label=f"{jsym}{i + 1}")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        ax.legend(**_OUTSIDE)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title or f"{_robot_name(desc)}joint trajectories")
    return fig


def plot_joints(ik, t, path, desc=None, title: str | None = None) -> Path:
    """Write :func:`joints_figure` as a PNG; returns the path."""
    return _save(joints_figure(ik, t, desc, title), path)


def _robot_segments(desc, q, P):
    """Base triangle, actuator segments, rods and platform triangle at one pose (base frame)."""
    from .kinematics import leg_rotations

    Rz = leg_rotations(desc)
    fam = family(desc)
    B = np.einsum("lij,lj->li", Rz, fam.elbow(desc, np.asarray(q, dtype=float)[None])[0][0])
    A = np.einsum("lij,j->li", Rz, np.array([desc.R, 0.0, 0.0]))
    D = np.asarray(P, dtype=float) + np.einsum("lij,j->li", Rz, np.array([desc.r, 0.0, 0.0]))
    seg = fam.actuator_segments(desc, q)                       # leg frame, (3, 2, 3)
    acts = [(Rz[i] @ seg[i, 0], Rz[i] @ seg[i, 1]) for i in range(3)]
    return A, acts, B, D


def path_figure(P, desc=None, q=None, title: str | None = None):
    """Platform path: 3D view (robot drawn at the first sample if ``desc`` is given), x–y and x–z views.

    ``P`` is an (N, 3) array, an IKResult or a Trajectory (anything with
    ``P`` or ``s``).  ``q``: active joints at the first sample for the
    drawing; computed by IK when omitted.
    """
    import mpl_toolkits.mplot3d  # noqa: F401  registers the 3d projection

    if hasattr(P, "P"):
        P = P.P
    elif hasattr(P, "s"):
        P = np.atleast_2d(P.s)[:, -3:]
    P = np.atleast_2d(np.asarray(P, dtype=float))
    if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] == 0:
        raise InputError("path", f"must be a non-empty (N, 3) array of points, got shape {P.shape}")
    check_finite("path", P)
    fig = _figure(13.0, 5.2)
    gs = fig.add_gridspec(1, 3, width_ratios=(1.3, 1, 1))
    ax3 = fig.add_subplot(gs[0, 0], projection="3d")
    axt = fig.add_subplot(gs[0, 1])
    axs = fig.add_subplot(gs[0, 2])
    ax3.plot(P[:, 0], P[:, 1], P[:, 2], color="tab:red", lw=1.6, label="platform centre P")
    ax3.scatter(*P[0], color="k", s=18, label="start")
    if desc is not None:
        if q is None:
            from .kinematics import inverse_kinematics

            q = inverse_kinematics(desc, P[0], check=False).q
        A, acts, B, D = _robot_segments(desc, q, P[0])
        loop = lambda X: np.vstack((X, X[:1]))  # noqa: E731
        ax3.plot(*loop(A).T, color="0.3", lw=2.0, label="base")
        ax3.plot(*loop(D).T, color="tab:purple", lw=2.0, label="platform (at start)")
        for i in range(3):
            a0, a1 = acts[i]
            ax3.plot(*np.stack((a0, a1)).T, color="tab:blue", lw=2.5,
                     label=family(desc).ACTUATOR_LABEL if i == 0 else None)
            ax3.plot(*np.stack((B[i], D[i])).T, color="tab:gray", lw=1.2, label="rods" if i == 0 else None)
        pts = np.vstack((P, A, B, D, np.reshape(acts, (-1, 3))))
    else:
        pts = P
    # equal scale on the three axes, or circles look like ellipses
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    c, h = (lo + hi) / 2, max((hi - lo).max() / 2, 1e-3)
    ax3.set_xlim(c[0] - h, c[0] + h)
    ax3.set_ylim(c[1] - h, c[1] + h)
    ax3.set_zlim(c[2] - h, c[2] + h)
    ax3.set_box_aspect((1, 1, 1), zoom=0.85)  # room for the z label inside the axes
    from matplotlib.ticker import MaxNLocator

    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax3.set_xlabel("x [m]", labelpad=6)
    ax3.set_ylabel("y [m]", labelpad=6)
    ax3.set_zlabel("z [m]", labelpad=8)
    ax3.tick_params(labelsize=7)
    # under the figure: a legend inside the 3D box covers the axis labels
    fig.legend(*ax3.get_legend_handles_labels(), loc="outside lower center", fontsize=8, ncol=7)
    ax3.set_title("3D view")
    for ax, (i, j), name in ((axt, (0, 1), "top view (x–y)"), (axs, (0, 2), "side view (x–z)")):
        ax.plot(P[:, i], P[:, j], color="tab:red", lw=1.6)
        ax.plot(P[0, i], P[0, j], "ko", ms=4, label="start")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("xyz"[i] + " [m]")
        ax.set_ylabel("xyz"[j] + " [m]")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{name}, ● start")
    fig.suptitle(title or f"{_robot_name(desc)}platform path")
    return fig


def plot_path(P, path, desc=None, q=None, title: str | None = None) -> Path:
    """Write :func:`path_figure` as a PNG; returns the path."""
    return _save(path_figure(P, desc, q, title), path)


# ----------------------------------------------------------------------------- closed loop


def closed_loop_figure(res, desc=None, title: str | None = None):
    """Joint errors, platform error and applied torque of one closed-loop run."""
    es, eu, js, ju = _labels(desc)
    qu, tu = ju, f"{es} [{eu}]"
    fig = _figure(8.5, 8.0)
    ax = fig.subplots(3, 1, sharex=True)
    for i in range(3):
        ax[0].plot(res.t, res.q[:, i] - res.qd[:, i], color=_JOINT_COLOURS[i], lw=1, label=f"joint {i + 1}")
        ax[2].plot(res.t, res.tau[:, i], color=_JOINT_COLOURS[i], lw=1, label=f"joint {i + 1}")
    ep = np.linalg.norm(res.x - res.xd, axis=-1)
    ax[1].semilogy(res.t, np.maximum(ep, 1e-12), color="k", lw=1)
    # the start-up spike (initial error) would flatten the rest: scale to the
    # settled part and state the peak in words
    settled = res.t >= res.t[0] + 0.1 * (res.t[-1] - res.t[0])
    if np.any(settled):
        lo, hi = res.tau[settled].min(), res.tau[settled].max()
        pad = 0.15 * max(hi - lo, 1e-9)
        ax[2].set_ylim(lo - pad, hi + pad)
    k = int(np.argmax(np.abs(res.tau).max(axis=1)))
    ax[2].text(0.99, 0.95, f"peak |{es}| = {np.abs(res.tau[k]).max():.4g} {eu} at t = {res.t[k]:.3g} s (off scale)",
               transform=ax[2].transAxes, ha="right", va="top", fontsize=8)
    ax[0].set_ylabel(f"{js} − {js}ᵈ [{qu}]")
    ax[1].set_ylabel("|P − Pᵈ| [m]")
    ax[2].set_ylabel(f"applied {tu}")
    ax[2].set_xlabel("t [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
    ax[0].legend(**_OUTSIDE)
    ax[0].set_title(title or f"{res.controller}, design model {res.design_model}")
    return fig


def plot_closed_loop(res, path, desc=None, title: str | None = None) -> Path:
    return _save(closed_loop_figure(res, desc, title), path)


def comparison_figure(cmp, quantity: str, desc=None):
    """One quantity of the 16-case study on a 2×2 grid (design model × plant).

    quantity: ``platform`` (|P − Pᵈ|, log scale), ``joints`` (max_i |q_i − qᵈ_i|,
    log scale) or ``torque`` (τ_1).
    """
    es, eu, js, ju = _labels(desc)
    qu, tu = ju, f"{es} [{eu}]"
    fig = _figure(11.0, 7.5)
    ax = fig.subplots(2, 2, sharex=True)
    for (c, m, plant), r in cmp.results.items():
        a = ax[m - 1, 0 if plant == "exact" else 1]
        if quantity == "platform":
            y = np.maximum(np.linalg.norm(r.x - r.xd, axis=-1), 1e-12)
            a.semilogy(r.t, y, lw=1, label=c)
        elif quantity == "joints":
            a.semilogy(r.t, np.maximum(np.abs(r.q - r.qd).max(axis=-1), 1e-12), lw=1, label=c)
        else:
            a.plot(r.t, r.tau[:, 0], lw=1, label=c)
    ylab = {"platform": "|P − Pᵈ| [m]", "joints": f"max |q − qᵈ| [{qu}]", "torque": f"joint 1 {tu}"}[quantity]
    for m in (1, 2):
        for j, plant in enumerate(("exact", "perturbed")):
            a = ax[m - 1, j]
            a.set_title(f"designed on model {m}, {plant} plant", fontsize=10)
            a.grid(True, alpha=0.3)
            a.set_ylabel(ylab)
    for a in ax[1]:
        a.set_xlabel("t [s]")
    ax[0, 1].legend(**_OUTSIDE)
    fig.suptitle(f"{cmp.robot}: gains '{cmp.gains}'")
    return fig


def plot_comparison(cmp, out_dir, desc=None) -> list:
    """DIR/platform_errors.png, DIR/joint_errors.png, DIR/torques.png."""
    out = Path(out_dir)
    return [_save(comparison_figure(cmp, q, desc), out / f"{name}.png")
            for q, name in (("platform", "platform_errors"), ("joints", "joint_errors"), ("torque", "torques"))]
