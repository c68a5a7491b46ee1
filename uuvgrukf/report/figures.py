"""Report figures (MATH §10: Figs. 8-11, the leader estimate, metric-vs-parameter sweeps; issue 10: the
leader-estimate error by packet age and around manoeuvre onsets, the leader's plans; issue 18: the acoustic link
budget against the realised loss, the age-of-information distribution).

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
# one colour per estimator, none shared (before imm and hybrid had one, the C0..C9 fallback drew imm in kf's green)
ESTIMATOR_COLORS = {"ideal": "tab:blue", "hold": "tab:gray", "kf": "tab:green", "gru": "tab:orange",
                    "gru_kf": "tab:red", "imm": "tab:purple", "hybrid": "tab:brown"}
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


def _positive(v: np.ndarray) -> np.ndarray:
    """``v`` with the values a log axis cannot show (<= 0) as NaN (ideal's estimate error is exactly 0)."""
    v = np.asarray(v, float)
    return np.where(v > 0, v, np.nan)


def _row(n: int, width: float, height: float, rows: int = 1):
    """A figure of ``rows`` x ``n`` panels sharing the y axis of each row (margins in inches, so that labels
    fit whatever the size)."""
    w, h = min(width * n, 22), height * rows + 0.9
    fig = _figure(w, h, left=0.8 / w, right=1 - 0.15 / w, bottom=0.55 / h, top=1 - 1.0 / h, wspace=0.08,
                  hspace=0.3)
    return fig, np.asarray(fig.subplots(rows, n, sharey="row", squeeze=False))


def _legend_and_title(fig, ax, title: str, more: Sequence = ()) -> None:
    """The title at the top left, the legend of ``ax`` (and of the axes ``more``, each label once) in a row under
    it."""
    handles, labels = ax.get_legend_handles_labels()
    for other in more:
        for h, label in zip(*other.get_legend_handles_labels(), strict=True):
            if label not in labels:
                handles.append(h)
                labels.append(label)
    fig.suptitle(title, fontsize=11, x=0.01, y=0.995, ha="left", va="top")
    fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.0, 1 - 0.3 / fig.get_figheight()),
               ncols=min(len(labels), 6), fontsize=8, frameon=False)


def error_by_age(path: Path, panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray,
                 np.ndarray]]]], edges: Sequence[float], title: str) -> Path:
    """Leader-estimate error against the packet age: per panel (title, curves), a curve is (estimator, age,
    median, low, high), drawn as the median and its band on a log axis; ``edges`` marked as dashed lines."""
    fig, axes = _row(len(panels), 6, 4.8)
    for ax, (name, lines) in zip(axes[0], panels, strict=True):
        for i, (est, age, med, lo, hi) in enumerate(lines):
            color = ESTIMATOR_COLORS.get(est, f"C{i % 10}")
            ax.plot(age, _positive(med), marker=".", linewidth=1.2, color=color, label=est)
            ax.fill_between(age, _positive(lo), _positive(hi), color=color, alpha=0.15, linewidth=0)
        for x in edges:
            ax.axvline(x, color="0.5", linewidth=0.6, linestyle="--")
        ax.set_yscale("log")
        ax.set_xlabel("time since the last received packet [s]", fontsize=8)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("leader-estimate error [m]", fontsize=8)
    _legend_and_title(fig, axes[0, 0], title)
    return _save(fig, path)


def onset_errors(path: Path, panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                 int]], title: str) -> Path:
    """Errors around manoeuvre onsets: per panel (title, curves, onsets), a curve is (estimator, tau, mean
    leader-estimate error, mean follower position error); top row the estimate, bottom row the follower."""
    fig, axes = _row(len(panels), 6, 3.6, rows=2)
    for c, (name, lines, n) in enumerate(panels):
        for i, (est, tau, d, pos) in enumerate(lines):
            color = ESTIMATOR_COLORS.get(est, f"C{i % 10}")
            axes[0, c].plot(tau, _positive(d), linewidth=1.1, color=color, label=est)
            axes[1, c].plot(tau, _positive(pos), linewidth=1.1, color=color, label=est)
        axes[0, c].set_title(f"{name} ({n} onsets)", fontsize=9)
        axes[1, c].set_xlabel("time from the onset [s]", fontsize=8)
        for ax in axes[:, c]:
            ax.axvline(0.0, color="0.4", linewidth=0.8)
            ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both")
            ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("leader-estimate error [m]", fontsize=8)
    axes[1, 0].set_ylabel("follower position error [m]", fontsize=8)
    _legend_and_title(fig, axes[0, 0], title)
    return _save(fig, path)


def leader_plans(path: Path, tracks: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
                 title: str) -> Path:
    """The leader's trajectory per episode, ``tracks`` (label, t, north x, east y, depth z): left north-east
    (east horizontal), right depth against time (down is down)."""
    fig, ax_xy, ax_z = plan_depth_axes()
    for label, t, x, y, z in tracks:
        (line,) = ax_xy.plot(y, x, linewidth=1.0, label=label)
        ax_xy.plot(y[:1], x[:1], "o", color=line.get_color(), markersize=4)
        ax_z.plot(t, z, linewidth=1.0, color=line.get_color(), label=label)
    return finish_plan_depth(fig, ax_xy, ax_z, path, title)


def plan_depth_axes():
    """The figure of a plan view (east horizontal, north up) beside depth against time: ``fig, ax_xy, ax_z``."""
    fig = _figure(13, 5.5, left=0.07, right=0.98, bottom=0.1, top=0.88, wspace=0.22)
    ax_xy, ax_z = fig.subplots(1, 2)
    return fig, ax_xy, ax_z


def finish_plan_depth(fig, ax_xy, ax_z, path: Path, title: str, t_label: str = "t [s]") -> Path:
    """Labels, equal aspect, depth down, grid, legend and title of a :func:`plan_depth_axes` figure; writes it."""
    ax_xy.set_xlabel("east y [m]")
    ax_xy.set_ylabel("north x [m]")
    ax_xy.set_aspect("equal", adjustable="datalim")
    ax_z.set_xlabel(t_label)
    ax_z.set_ylabel("depth z [m]")
    ax_z.invert_yaxis()
    for ax in (ax_xy, ax_z):
        ax.grid(alpha=0.3)
    ax_xy.legend(fontsize=8, title="o start", title_fontsize=8)
    fig.suptitle(title, fontsize=11, x=0.01, ha="left")
    return _save(fig, path)


def sweep_metric(path: Path, panels: Sequence[tuple[str, Sequence[tuple[str, str, int, np.ndarray, np.ndarray,
                 np.ndarray, np.ndarray]]]], x_label: str, y_label: str, title: str,
                 x_ticks: Sequence[str] | None = None) -> Path:
    """One metric against the swept parameter, one panel per (title, lines) (e.g. per scenario kind). ``lines``
    are (label, estimator, variant, x, mean, ci_low, ci_high): colour by estimator, line style by variant (the
    other varying parameters), each line with its 95 % band; ``x_ticks`` labels categorical x positions 0, 1, ...
    A log axis when the positive means span more than a factor 100 (values <= 0 are then not drawn)."""
    fig, axes = _row(len(panels), 7.5 if len(panels) == 1 else 4.4, 5)
    means = np.concatenate([np.asarray(ln[4], float) for _, lines in panels for ln in lines] or [np.array([])])
    means = means[np.isfinite(means) & (means > 0)]
    log_y = bool(means.size) and means.max() / means.min() > 100
    styles = ("-", "--", ":", "-.")
    for ax, (name, lines) in zip(axes[0], panels, strict=True):
        for i, (label, estimator, variant, x, mean, lo, hi) in enumerate(lines):
            color = ESTIMATOR_COLORS.get(estimator, f"C{i % 10}")
            show = _positive if log_y else np.asarray
            ax.plot(x, show(mean), marker="o", markersize=4, linewidth=1.2, label=label, color=color,
                    linestyle=styles[variant % len(styles)])
            low = np.maximum(lo, 0.5 * means.min()) if log_y else lo  # a band below zero cannot be drawn on a log axis
            ax.fill_between(x, show(low), show(hi), color=color, alpha=0.15, linewidth=0)
        if log_y:
            ax.set_yscale("log")  # e.g. hold's metres next to the KF's centimetres
        if x_ticks is not None:
            ax.set_xticks(range(len(x_ticks)), list(x_ticks), rotation=20, fontsize=8)
        elif lines and len(xs := np.unique(np.concatenate([ln[3] for ln in lines]))) <= 8:
            ax.set_xticks(xs)  # a few swept values: tick exactly those
        ax.set_xlabel(x_label)
        ax.grid(alpha=0.3)
        if name:
            ax.set_title(name, fontsize=9)
    axes[0, 0].set_ylabel(y_label)
    if len(panels) == 1:
        axes[0, 0].legend(fontsize=7)
        axes[0, 0].set_title(title, fontsize=10)
    else:
        _legend_and_title(fig, axes[0, 0], title)
    return _save(fig, path)


def link_budget(path: Path, r: np.ndarray, per: np.ndarray, per_faded: np.ndarray | None,
                points: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray, np.ndarray]], title: str) -> Path:
    """PER against range of an acoustic link budget: ``r`` (R,) [m] on a log axis, ``per`` (R,) the PER of the
    mean SNR (solid), ``per_faded`` (R,) its average over the fading (dashed; None without fading); ``points``
    (estimator, mean range (n,), realised loss (n,), low (n,), high (n,)) per range bin, with its 95 % interval."""
    fig = _figure(7.5, 4.8, left=0.1, right=0.97, bottom=0.12, top=0.9)
    ax = fig.subplots()
    ax.plot(r, per, color="0.15", linewidth=1.3, label="closed form, PER of the mean SNR")
    if per_faded is not None:
        ax.plot(r, per_faded, color="0.15", linewidth=1.1, linestyle="--", label="closed form, mean over the fading")
    for i, (est, x, loss, lo, hi) in enumerate(points):
        color = ESTIMATOR_COLORS.get(est, f"C{i % 10}")
        ax.errorbar(x, loss, yerr=np.stack([loss - lo, hi - loss]), fmt="o", markersize=4, capsize=2.5,
                    linewidth=0.9, color=color, label=f"realised loss, {est}")
    ax.set_xscale("log")
    ax.set_ylim(-0.03, 1.03)
    ax.set_xlabel("range at transmit time [m]")
    ax.set_ylabel("packet loss")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="center left")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def aoi_distribution(path: Path, panels: Sequence[tuple[str, Sequence[tuple[str, str | None, np.ndarray, np.ndarray]],
                     tuple[float, float] | None]], title: str) -> Path:
    """Age-of-information distribution, one panel per (title, curves, closed forms): a curve is (label, estimator
    or None (drawn in black), bin edges (n + 1,) [s], density (n,) [1/s]) as a step line on a log axis; the
    closed forms (mean, mean peak) [s], when given, as dashed and dotted vertical lines."""
    fig, axes = _row(len(panels), 5.5, 4.2)
    for ax, (name, curves, closed) in zip(axes[0], panels, strict=True):
        for i, (label, est, edges, density) in enumerate(curves):
            color = "0.1" if est is None else ESTIMATOR_COLORS.get(est, f"C{i % 10}")
            ax.stairs(_positive(density), edges, color=color, linewidth=1.1, label=label)
        if closed is not None:
            ax.axvline(closed[0], color="0.3", linewidth=0.9, linestyle="--", label="closed form, mean AoI")
            ax.axvline(closed[1], color="0.3", linewidth=0.9, linestyle=":", label="closed form, mean peak AoI")
        ax.set_yscale("log")
        ax.set_xlabel("age of information [s]", fontsize=8)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.tick_params(labelsize=7, which="both")
    axes[0, 0].set_ylabel("fraction of time per second [1/s]", fontsize=8)
    _legend_and_title(fig, axes[0, 0], title, axes[0, 1:])
    return _save(fig, path)
