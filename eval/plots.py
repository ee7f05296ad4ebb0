"""Matplotlib figures of the cross-check (written as PNG files, headless)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from eval.metrics import BOS_HEIGHT
from humos_sim.io import atomic_write_bytes

STYLE = {
    "A": dict(color="C0", label="A: analytic ZMP (mass points)"),
    "A_vertex": dict(color="C4", ls=":", label="A': analytic ZMP (vertices)"),
    "B": dict(color="k", ls="--", label="B: inverse-dynamics ZMP"),
    "C": dict(color="C3", label="C: simulated CoP"),
    "D": dict(color="C2", label="D: estimated CoP (HUMOS)"),
}


def figure(*args, **kwargs):
    """``(pyplot, plt.subplots(*args, **kwargs))`` on the headless Agg backend."""
    import matplotlib  # noqa: PLC0415  (heavy; imported on first plot)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415  (heavy)

    return plt, plt.subplots(*args, **kwargs)


def save_png(plt, fig, path, dpi: int = 110) -> None:
    """The figure as a PNG at ``path`` through a memory buffer and an atomic write (its folder made
    if missing); closes the figure."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_timeseries(result, path: str | Path, title: str = "") -> None:
    """x and y over time of A, A', B, C, D."""
    plt, (fig, axes) = figure(2, 1, figsize=(9, 5.5), sharex=True)
    t = result.frames / result.fps
    for k, ax in enumerate(axes):
        for name, style in STYLE.items():
            if name in result.points:
                ax.plot(t, result.points[name][:, k], lw=1.3, **style)
        vals = np.concatenate([p[:, k] for p in result.points.values()])
        vals = vals[np.isfinite(vals)]
        if vals.size:  # robust limits: ZMP spikes at mocap glitches would flatten the rest
            lo, hi = np.percentile(vals, [2, 98])
            ax.set_ylim(lo - 0.3, hi + 0.3)
        ax.set_ylabel(f"{'xy'[k]} (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_png(plt, fig, path)


SIM_STYLE = {
    "C_all": dict(color="C3", lw=2.2, alpha=0.6, label="C: simulated CoP (floor contact forces)"),
    "E": dict(color="k", lw=1.0, label="E: analytic ZMP of the simulated motion"),
}


def plot_simulated(result, path: str | Path, title: str = "") -> None:
    """x and y over time of E and C on the frames the simulated floor carries weight: the
    rigid-body identity E = C, fall or not."""
    plt, (fig, axes) = figure(2, 1, figsize=(9, 5), sharex=True)
    t = result.frames / result.fps
    for k, ax in enumerate(axes):
        for name, style in SIM_STYLE.items():
            ax.plot(t, np.where(result.sim_supported, result.points[name][:, k], np.nan), **style)
        ax.set_ylabel(f"{'xy'[k]} (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title(title)
    axes[-1].set_xlabel("time (s)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    save_png(plt, fig, path)


def plot_topdown(result, path: str | Path, title: str = "") -> None:
    """Top-down view: footprints (low vertices), ZMP and CoP paths."""
    plt, (fig, ax) = figure(figsize=(6, 6))
    low = result.footprints if result.footprints is not None else np.zeros((0, 3))
    if len(low):
        ax.scatter(low[::7, 0], low[::7, 1], s=1, c="0.75", label=f"vertices below {BOS_HEIGHT * 100:.0f} cm")
    for name, style in STYLE.items():
        if name in result.points:
            p = result.points[name]
            ax.plot(p[:, 0], p[:, 1], lw=1.2, **style)
    if len(low):  # frame the footprints; ZMP excursions far outside are clipped
        lo, hi = low[:, :2].min(0) - 0.4, low[:, :2].max(0) + 0.4
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    save_png(plt, fig, path)


def plot_crosscheck(result, out: str | Path, prefix: str, title: str = "") -> list[tuple[Path, str]]:
    """The cross-check's plots as ``<out>/<prefix>_{timeseries,topdown,simulated}.png`` (the last
    when the result has E), each with a caption."""
    ts, td, sim = (Path(out) / f"{prefix}_{name}.png" for name in ("timeseries", "topdown", "simulated"))
    plot_timeseries(result, ts, title)
    plot_topdown(result, td, title)
    figures = [(ts, f"ZMP and CoP over time, {title}"), (td, f"top-down: footprints, ZMP and CoP paths, {title}")]
    if "E" in result.points:
        plot_simulated(result, sim, title)
        figures.append((sim, f"E = C: the analytic ZMP of the simulated motion on the simulator's contact CoP, "
                             f"unassisted, fall included, {title}"))
    return figures
