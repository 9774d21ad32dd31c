"""The study's PNGs, drawn with the plotting module's figure and save helpers."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..plots import _OUTSIDE, _figure, _save
from .table import Table, group_key


def _groups(table: Table) -> dict:
    g = {}
    for i in range(len(table)):
        c, m, gs = group_key(table, i)
        g.setdefault(f"{c} m{m} {gs}", []).append(i)
    return g


def error_distribution_figure(table: Table, title: str = ""):
    """Max platform error after t_from, one box per controller (diverged runs counted apart)."""
    groups = _groups(table)
    e = table.column("max_platform_error") * 1e3
    div = table.column("diverged").astype(bool)
    fig = _figure(max(5.0, 0.9 * len(groups) + 2.0), 3.6)
    ax = fig.add_subplot()
    data, labels = [], []
    for label, idx in groups.items():
        idx = np.asarray(idx)
        ok = idx[~div[idx]]
        data.append(e[ok] if ok.size else np.array([np.nan]))
        nf = int(div[idx].sum())
        labels.append(label + (f"\n{nf} diverged" if nf else ""))
    ax.boxplot(data, whis=(5, 95), showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, fontsize=8)
    _log_if_positive(ax, np.concatenate(data))
    ax.set_ylabel("max platform error [mm]")
    ax.set_title(title or "error distribution per controller (whiskers 5–95 %)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def worst_vs_size_figure(table: Table, bins: int = 6, title: str = ""):
    """Worst max platform error in bins of the plant's uncertainty size max|factor − 1|."""
    groups = _groups(table)
    size = table.column("uncertainty_size") * 100
    e = table.column("max_platform_error") * 1e3
    div = table.column("diverged").astype(bool)
    edges = np.linspace(0.0, max(size.max(), 1e-9), bins + 1)
    fig = _figure(6.5, 3.6)
    ax = fig.add_subplot()
    for k, (label, idx) in enumerate(groups.items()):
        idx = np.asarray(idx)
        xs, ys = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = idx[(size[idx] >= a) & (size[idx] <= b) & ~div[idx]]
            if sel.size:
                xs.append(0.5 * (a + b))
                ys.append(e[sel].max())
        ax.plot(xs, ys, marker="o", linestyle=("-", "--", ":", "-.")[k % 4], label=label)
    _log_if_positive(ax, e[~div])
    ax.set_xlabel("uncertainty size max |mass/inertia factor − 1| [%]")
    ax.set_ylabel("worst max platform error [mm]")
    ax.set_title(title or "worst case vs uncertainty size (diverged runs left out)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(**_OUTSIDE)
    return fig


def _log_if_positive(ax, values):
    v = np.asarray(values, dtype=float)
    if np.any(np.isfinite(v) & (v > 0)):
        ax.set_yscale("log")


def plot_study(table: Table, out_dir, title: str = "") -> list:
    out = Path(out_dir)
    return [_save(error_distribution_figure(table, title), out / "errors.png"),
            _save(worst_vs_size_figure(table, title=title), out / "worst_vs_size.png")]
