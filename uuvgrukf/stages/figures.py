"""Report figures (MATH §10: Figs. 8-11, the leader estimate, metric-vs-parameter sweeps).

Plain arrays in, one PNG out, written atomically. matplotlib is imported inside the functions (object API,
Agg canvas, no pyplot state) so that importing this module and ``uuvgrukf --help`` stay fast.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from uuvgrukf.io import write_atomic

DPI = 110
# the ten error panels of Figs. 8 and 11 (paper captions; velocities are inertial-frame eta_dot, MATH A15)
PANELS = (
    ("north error x", "m"), ("east error y", "m"), ("vertical error z", "m"),
    ("pitch error θ", "rad"), ("yaw error ψ", "rad"),
    ("longitudinal speed error ẋ", "m/s"), ("lateral speed error ẏ", "m/s"),
    ("vertical speed error ż", "m/s"), ("pitch-rate error θ̇", "rad/s"), ("yaw-rate error ψ̇", "rad/s"),
)
LOST_STYLE = {"color": "tab:red", "alpha": 0.35, "linewidth": 0.8, "linestyle": ":"}


def _figure(width: float, height: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained")


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return write_atomic(path, lambda p: fig.savefig(p, format="png", dpi=DPI))


def _mark_lost(ax, lost_t: np.ndarray | None) -> None:
    if lost_t is None:
        return
    lo, hi = ax.get_xlim()
    for t in lost_t:
        if lo <= t <= hi:
            ax.axvline(t, **LOST_STYLE)


def error_panels(path: Path, curves: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str,
                 lost_t: np.ndarray | None = None) -> Path:
    """Figs. 8 and 11: ten panels of follower errors; ``curves`` are (label, t (T,), e (T, 10))."""
    fig = _figure(17, 6.5)
    axes = fig.subplots(2, 5, sharex=True)
    for j, ax in enumerate(axes.ravel()):
        for label, t, e in curves:
            ax.plot(t, e[:, j], linewidth=0.9, label=label)
        ax.axhline(0.0, color="0.6", linewidth=0.5)
        name, unit = PANELS[j]
        ax.set_title(f"({'abcdefghij'[j]}) {name}", fontsize=9)
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        _mark_lost(ax, lost_t)
        if j >= 5:
            ax.set_xlabel("t [s]", fontsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if lost_t is not None and len(lost_t):
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], **LOST_STYLE))
        labels.append("lost broadcast")
    fig.legend(handles, labels, loc="outside upper right", ncols=len(labels), fontsize=8)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def trajectories_2d(path: Path, tracks: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str) -> Path:
    """Fig. 9: north-east tracks, ``tracks`` are (label, north x (T,), east y (T,)); east is horizontal."""
    fig = _figure(7, 6.5)
    ax = fig.subplots()
    for label, x, y in tracks:
        (line,) = ax.plot(y, x, linewidth=1.0, label=label)
        ax.plot(y[:1], x[:1], "o", color=line.get_color(), markersize=4)
        ax.plot(y[-1:], x[-1:], "s", color=line.get_color(), markersize=4)
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, title="o start, ■ end", title_fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def trajectories_3d(path: Path, tracks: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                    title: str) -> Path:
    """Fig. 10: 3-D tracks (label, north x, east y, depth z), depth axis inverted (down is down)."""
    fig = _figure(8, 7)
    ax = fig.add_subplot(projection="3d")
    for label, x, y, z in tracks:
        (line,) = ax.plot(x, y, z, linewidth=1.0, label=label)
        ax.scatter(x[:1], y[:1], z[:1], color=line.get_color(), s=12)
    ax.set_xlabel("north x [m]")
    ax.set_ylabel("east y [m]")
    ax.set_zlabel("depth z [m]")
    ax.invert_zaxis()
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def leader_estimate(path: Path, t: np.ndarray, curves: Sequence[tuple[str, np.ndarray]],
                    lost_t: np.ndarray, window: tuple[float, float] | None, title: str) -> Path:
    """Leader-estimate error: ``curves`` are (estimator, (T, 3) of hat_x - x, hat_y - y, wrap(hat_psi - psi));
    left the whole run, right (when ``window`` is given) a zoom around the first losses."""
    cols = 2 if window is not None else 1
    fig = _figure(7 * cols, 7.5)
    axes = np.asarray(fig.subplots(3, cols, sharex="col", squeeze=False))
    names = (("north x̂ − x", "m"), ("east ŷ − y", "m"), ("yaw ψ̂ − ψ", "rad"))
    for c in range(cols):
        for r, (name, unit) in enumerate(names):
            ax = axes[r, c]
            sel = slice(None) if c == 0 else (t >= window[0]) & (t <= window[1])
            for label, d in curves:
                ax.plot(t[sel], d[sel, r], linewidth=0.9, label=label, drawstyle="steps-post")
            ax.axhline(0.0, color="0.6", linewidth=0.5)
            if c == 1:
                ax.set_xlim(*window)
            _mark_lost(ax, lost_t)
            ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[0, c].set_title("whole run" if c == 0 else f"zoom {window[0]:.0f}-{window[1]:.0f} s", fontsize=9)
        axes[-1, c].set_xlabel("t [s]", fontsize=8)
    from matplotlib.lines import Line2D

    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles.append(Line2D([], [], **LOST_STYLE))
    labels.append("lost broadcast")
    fig.legend(handles, labels, loc="outside upper right", ncols=len(labels), fontsize=8)
    fig.suptitle(title, fontsize=11)
    return _save(fig, path)


def sweep_metric(path: Path, lines: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                 x_label: str, y_label: str, title: str, x_ticks: Sequence[str] | None = None) -> Path:
    """One metric against the swept parameter: ``lines`` are (label, x, mean, ci_low, ci_high), one per
    estimator, each drawn with its 95 % band; ``x_ticks`` labels categorical x positions 0, 1, ..."""
    fig = _figure(7, 4.8)
    ax = fig.subplots()
    for label, x, mean, lo, hi in lines:
        (line,) = ax.plot(x, mean, marker="o", markersize=4, linewidth=1.2, label=label)
        ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
    if x_ticks is not None:
        ax.set_xticks(range(len(x_ticks)), list(x_ticks), rotation=20, fontsize=8)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)
