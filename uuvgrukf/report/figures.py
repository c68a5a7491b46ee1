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
ESTIMATOR_COLORS = {"ideal": "tab:blue", "hold": "tab:gray", "kf": "tab:green", "gru": "tab:orange",
                    "gru_kf": "tab:red"}
LOST_STYLE = {"color": "tab:red", "alpha": 0.35, "linewidth": 0.8, "linestyle": ":"}


def _figure(width: float, height: float, **adjust: float):
    """A pyplot-free figure with a fixed layout (constrained layout doubles the drawing time)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(**({"left": 0.1, "right": 0.97, "bottom": 0.1, "top": 0.9} | adjust))
    return fig


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    FigureCanvasAgg(fig)
    return write_atomic(path, lambda p: fig.savefig(p, format="png", dpi=DPI))


def _mark_lost(ax, lost_t: np.ndarray | None) -> None:
    if lost_t is not None and len(lost_t):  # one collection, not one artist per lost packet
        ax.vlines(lost_t, 0, 1, transform=ax.get_xaxis_transform(), **LOST_STYLE)


def error_panels(path: Path, curves: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str,
                 lost_t: np.ndarray | None = None) -> Path:
    """Figs. 8 and 11: ten panels of follower errors; ``curves`` are (label, t (T,), e (T, 10))."""
    fig = _figure(17, 6.5, left=0.045, right=0.99, bottom=0.08, top=0.86, wspace=0.38, hspace=0.25)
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
    fig.legend(handles, labels, loc="upper right", ncols=len(labels), fontsize=8)
    fig.suptitle(title, fontsize=11, x=0.01, ha="left")
    return _save(fig, path)


def trajectories_2d(path: Path, tracks: Sequence[tuple[str, np.ndarray, np.ndarray]], title: str) -> Path:
    """Fig. 9: north-east tracks, ``tracks`` are (label, north x (T,), east y (T,)); east is horizontal."""
    fig = _figure(7, 6.5, left=0.12, bottom=0.09, top=0.93)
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
    fig = _figure(8, 7, left=0.0, right=0.95, bottom=0.03, top=0.95)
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
    fig = _figure(7 * cols, 7.5, left=0.09 / cols, right=0.99, bottom=0.07, top=0.88, wspace=0.2, hspace=0.15)
    axes = np.asarray(fig.subplots(3, cols, sharex="col", squeeze=False))
    names = (("north x̂ − x", "m"), ("east ŷ − y", "m"), ("yaw ψ̂ − ψ", "rad"))
    for c in range(cols):
        for r, (name, unit) in enumerate(names):
            ax = axes[r, c]
            sel = slice(None) if c == 0 else (t >= window[0]) & (t <= window[1])
            for i, (label, d) in enumerate(curves):
                ax.plot(t[sel], d[sel, r], linewidth=0.9, label=label, drawstyle="steps-post",
                        color=ESTIMATOR_COLORS.get(label, f"C{i % 10}"))
            ax.axhline(0.0, color="0.6", linewidth=0.5)
            _mark_lost(ax, lost_t if c == 0 else lost_t[(lost_t >= window[0]) & (lost_t <= window[1])])
            if c == 1:
                ax.set_xlim(*window)
            ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        axes[0, c].set_title("whole run" if c == 0 else f"zoom {window[0]:.0f}-{window[1]:.0f} s", fontsize=9)
        axes[-1, c].set_xlabel("t [s]", fontsize=8)
    from matplotlib.lines import Line2D

    handles, labels = axes[0, 0].get_legend_handles_labels()
    handles.append(Line2D([], [], **LOST_STYLE))
    labels.append("lost broadcast")
    fig.legend(handles, labels, loc="upper right", ncols=len(labels), fontsize=8)
    fig.suptitle(title, fontsize=11, x=0.01, ha="left")
    return _save(fig, path)


def sweep_metric(path: Path, lines: Sequence[tuple[str, str, int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                 x_label: str, y_label: str, title: str, x_ticks: Sequence[str] | None = None) -> Path:
    """One metric against the swept parameter. ``lines`` are (label, estimator, variant, x, mean, ci_low,
    ci_high): colour by estimator, line style by variant (the other varying parameters), each line with its
    95 % band; ``x_ticks`` labels categorical x positions 0, 1, ..."""
    fig = _figure(7.5, 5, left=0.12, bottom=0.13, top=0.9, right=0.97)
    ax = fig.subplots()
    means = np.concatenate([np.asarray(ln[4], float) for ln in lines]) if lines else np.array([])
    means = means[np.isfinite(means)]
    log_y = bool(means.size) and means.min() > 0 and means.max() / means.min() > 100
    floor = 0.5 * means.min() if log_y else -np.inf  # a band below zero cannot be drawn on a log axis
    styles = ("-", "--", ":", "-.")
    for i, (label, estimator, variant, x, mean, lo, hi) in enumerate(lines):
        color = ESTIMATOR_COLORS.get(estimator, f"C{i % 10}")
        ax.plot(x, mean, marker="o", markersize=4, linewidth=1.2, label=label, color=color,
                linestyle=styles[variant % len(styles)])
        ax.fill_between(x, np.maximum(lo, floor), hi, color=color, alpha=0.15, linewidth=0)
    if log_y:
        ax.set_yscale("log")  # e.g. hold's metres next to the KF's centimetres
    if x_ticks is not None:
        ax.set_xticks(range(len(x_ticks)), list(x_ticks), rotation=20, fontsize=8)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)
