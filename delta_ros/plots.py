"""PNG of a runner run: the platform path, its tracking error and the commands."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_run(monitor, summary: dict, path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, P, Pd = monitor.platform_track()
    if t.size == 0:
        raise ValueError("nothing to plot: no platform poses were recorded")
    e = np.linalg.norm(P - Pd, axis=1)
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    ax[0].plot(Pd[:, 0], Pd[:, 1], "k--", lw=1, label="desired")
    ax[0].plot(P[:, 0], P[:, 1], lw=1, label="platform")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[0].set_xlabel("x (m)")
    ax[0].set_ylabel("y (m)")
    ax[0].set_title("platform centre, top view")
    ax[0].legend(loc="best", fontsize=8)
    ok = e > 0
    ax[1].semilogy(t[ok], e[ok], lw=1)
    ax[1].axvline(summary.get("t_from_s", 1.0), color="0.5", ls=":", lw=1)
    ax[1].set_xlabel("t (s) from the trajectory start")
    ax[1].set_ylabel("|P − Pᵈ| (m)")
    mx = summary.get("max_platform_error")
    ax[1].set_title("platform error" + (f" (max after {summary.get('t_from_s', 1.0):g} s: {mx:.2e} m)"
                                        if mx is not None else ""))
    if monitor.error_t:
        te = (np.array(monitor.error_t, dtype=np.int64) - monitor.origin_ns) * 1e-9
        E = np.array(monitor.error_v, dtype=float)
        unit = "N·m" if summary.get("robot", "3rus").startswith("3rus") else "N"
        for j in range(3):
            ax[2].plot(te, E[:, 3 + j], lw=1, label=f"joint {j + 1}")
        ax[2].set_xlabel("t (s) from the trajectory start")
        ax[2].set_ylabel(f"command ({unit})")
        ax[2].set_title(f"effort_commands ({summary.get('controller', '')})")
        ax[2].legend(loc="best", fontsize=8)
    fig.suptitle(f"delta-ros run {summary.get('mode', '')}: {summary.get('robot', '')}, "
                 f"{summary.get('clock', '')} clock, {summary.get('rate_hz', 0):g} Hz", fontsize=10)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    from delta_core.atomic import atomic_path
    try:
        with atomic_path(out) as tmp:       # a failed save keeps the old figure
            fig.savefig(tmp, dpi=110, format=out.suffix.lstrip(".").lower() or "png")
    finally:
        plt.close(fig)
    return out
