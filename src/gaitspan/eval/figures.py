"""Paper-style figures from metrics and recorded rollouts (matplotlib, Agg, no pyplot state).

Every function writes ``<out_path>.png`` and ``<out_path>.pdf`` (an image suffix such as
``.png`` on ``out_path`` is dropped first, parent folders are created) and returns ``(png_path, pdf_path)``.
Figures are built on ``matplotlib.figure.Figure`` directly, so nothing touches the global
pyplot backend and nothing leaks between calls.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from gaitspan.eval.metrics import as_numpy

LEFT_COLOR = "tab:red"
RIGHT_COLOR = "tab:blue"
OOD_COLOR = "0.85"
IMAGE_SUFFIXES = {".png", ".pdf", ".svg", ".jpg", ".jpeg"}
METRIC_LABELS = {
    "tracking_error": "Tracking error [m/s]",
    "mean_flight_time": "Flight time [s]",
    "flight_fraction": "Flight fraction",
    "mean_power": "Mean |joint power| [W]",
    "cost_of_transport": "Cost of transport",
    "mean_forward_velocity": "Forward velocity [m/s]",
    "stride_frequency": "Stride frequency [Hz]",
    "duty_factor": "Duty factor",
    "touchdown_asymmetry": "Touchdown asymmetry L/R",
    "fall_rate": "Fall rate",
}
FRACTION_METRICS = {"flight_fraction", "duty_factor", "fall_rate"}  # drawn on [0, 1] when constant


def _save(fig: Figure, out_path: str | Path) -> tuple[Path, Path]:
    base = Path(out_path)
    if base.suffix.lower() in IMAGE_SUFFIXES:  # keep e.g. "contacts_v2.5" intact
        base = base.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    png, pdf = base.with_name(base.name + ".png"), base.with_name(base.name + ".pdf")
    fig.savefig(png, dpi=150, bbox_inches="tight")
    fig.savefig(pdf, bbox_inches="tight")
    return png, pdf


# ----------------------------------------------------------------------------- metric vs speed


def plot_metric_vs_speed(
    results: Mapping[str, Mapping[float, Mapping[str, float]]],
    metric: str,
    out_path: str | Path,
    ood_from: float | None = 2.2,
    ylabel: str | None = None,
    title: str | None = None,
    resolution: float | None = None,
) -> tuple[Path, Path]:
    """One line per policy of ``results[policy][speed][metric]`` against commanded speed.

    Speeds above ``ood_from`` (outside the training range) are shaded and labelled "OOD".
    If a metrics dict also holds ``f"{metric}_std"``, a +-std band is drawn; if it holds ``f"{metric}_min"`` and
    ``f"{metric}_max"`` (the range over `gaitspan compare`'s repeats), that band is shaded. A constant metric gets an axis
    from 0 (or [0, 1] for a fraction) instead of a zoom onto rounding noise.
    ``resolution``: the smallest value the metric resolves (a flight time of one control step is a single
    sample without contact, not flight); values at or below it are drawn at 0 as open markers, noted on the plot.
    """
    fig = Figure(figsize=(4.0, 3.2))
    ax = fig.add_subplot()
    all_speeds: list[float] = []
    all_y: list[np.ndarray] = []
    unresolved = False
    for name, per_speed in results.items():
        speeds = sorted(per_speed)
        all_speeds += speeds
        y = np.array([np.nan if per_speed[s][metric] is None else per_speed[s][metric] for s in speeds], dtype=float)
        below = np.zeros(y.shape, dtype=bool)
        if resolution is not None:
            below = y <= resolution * (1 + 1e-6)
            y = np.where(below, 0.0, y)
            unresolved |= bool(below.any())
        all_y.append(y)
        (line,) = ax.plot(speeds, y, marker="o", markersize=3.5, label=name)
        if below.any():
            ax.plot(np.asarray(speeds)[below], y[below], linestyle="none", marker="o", markersize=5.5,
                    markerfacecolor="white", markeredgecolor=line.get_color())
        std_key = f"{metric}_std"
        if speeds and all(std_key in per_speed[s] for s in speeds):
            std = np.array([per_speed[s][std_key] for s in speeds], dtype=float)
            ax.fill_between(speeds, y - std, y + std, color=line.get_color(), alpha=0.2, linewidth=0)
        lo_key, hi_key = f"{metric}_min", f"{metric}_max"
        if speeds and all(lo_key in per_speed[s] and hi_key in per_speed[s] for s in speeds):
            band = [np.array([np.nan if per_speed[s][k] is None else per_speed[s][k] for s in speeds], dtype=float)
                    for k in (lo_key, hi_key)]
            if resolution is not None:  # as the line: unresolved values at 0
                band = [np.where(b <= resolution * (1 + 1e-6), 0.0, b) for b in band]
            ax.fill_between(speeds, band[0], band[1], color=line.get_color(), alpha=0.2, linewidth=0)
            all_y += band
    if ood_from is not None and all_speeds and max(all_speeds) > ood_from:
        x_max = max(all_speeds) + 0.05 * (max(all_speeds) - min(all_speeds) + 1e-6)
        ax.axvspan(ood_from, x_max, color=OOD_COLOR, alpha=0.6, zorder=0, linewidth=0)
        ax.axvline(ood_from, color="0.5", linestyle="--", linewidth=0.8)
        ax.text((ood_from + x_max) / 2, 0.97, "OOD", transform=ax.get_xaxis_transform(),
                ha="center", va="top", fontsize=9, color="0.3")
        ax.set_xlim(right=x_max)
    zero_span = 1.0 if resolution is None else 5 * resolution  # all zero: show up to 5 resolution steps
    _axis_for_constant(ax, np.concatenate(all_y) if all_y else np.array([]), metric in FRACTION_METRICS, zero_span)
    if unresolved:
        ax.text(0.02, 0.97, f"open: \u2264 {resolution:g} s (one control step) = no flight", transform=ax.transAxes,
                ha="left", va="top", fontsize=7, color="0.3")
    ax.set_xlabel("Commanded speed [m/s]")
    ax.set_ylabel(ylabel or METRIC_LABELS.get(metric, metric))
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    if results:
        ax.legend(fontsize=8, frameon=False)
    return _save(fig, out_path)


def _axis_for_constant(ax: Axes, y: np.ndarray, fraction: bool, zero_span: float = 1.0) -> None:
    """matplotlib zooms a constant series to +-4 % around it (-0.04..0.04 for all zeros): show it from 0 instead
    (a fraction on [0, 1]; all zeros on [0, zero_span])."""
    y = y[np.isfinite(y)]
    if y.size == 0 or np.ptp(y) > 1e-9 * max(1.0, float(np.abs(y).max())):
        return
    value = float(y[0])
    lo, hi = (0.0, 1.0) if fraction and 0.0 <= value <= 1.0 else (min(0.0, value), max(0.0, value))
    if hi == lo:
        hi = lo + zero_span
    pad = 0.05 * (hi - lo)
    ax.set_ylim(lo - pad, hi + pad)


# ----------------------------------------------------------------------------- contact timelines


def _contact_runs(in_contact: np.ndarray, dt: float) -> list[tuple[float, float]]:
    """(start time, duration) of each run of True steps."""
    padded = np.concatenate([[0], in_contact.astype(np.int8), [0]])
    edges = np.diff(padded)
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(s * dt, (e - s) * dt) for s, e in zip(starts, ends)]


def _draw_contacts(ax: Axes, contact: np.ndarray, dt: float) -> None:
    """Left foot on the upper row (red), right foot below (blue); bold = contact, light = air."""
    contact = as_numpy(contact).astype(bool)
    duration = contact.shape[0] * dt
    for row, (foot, color) in enumerate([(0, LEFT_COLOR), (1, RIGHT_COLOR)]):
        y = 1 - row  # left on top
        ax.broken_barh([(0.0, duration)], (y - 0.4, 0.8), facecolors=color, alpha=0.15)
        ax.broken_barh(_contact_runs(contact[:, foot], dt), (y - 0.4, 0.8), facecolors=color)
    ax.set_yticks([1, 0], ["L", "R"])
    ax.set_ylim(-0.6, 1.6)
    ax.set_xlim(0.0, duration)


def plot_contact_timeline(
    contact: np.ndarray, dt: float, out_path: str | Path, title: str | None = None
) -> tuple[Path, Path]:
    """Foot-contact bars of one env, ``contact`` (T, 2) bool (left, right)."""
    fig = Figure(figsize=(6.0, 1.4))
    ax = fig.add_subplot()
    _draw_contacts(ax, contact, dt)
    ax.set_xlabel("Time [s]")
    if title:
        ax.set_title(title)
    return _save(fig, out_path)


def plot_contact_timelines(
    contacts: Mapping[float, np.ndarray], dt: float, out_path: str | Path, title: str | None = None
) -> tuple[Path, Path]:
    """Stacked foot-contact bars, one row per commanded speed (``speed -> (T, 2)`` bool)."""
    speeds = sorted(contacts)
    fig = Figure(figsize=(6.0, 0.9 * len(speeds) + 0.6))
    axes = fig.subplots(len(speeds), 1, sharex=True, squeeze=False)[:, 0]
    for ax, speed in zip(axes, speeds):
        _draw_contacts(ax, contacts[speed], dt)
        ax.set_ylabel(f"{speed:g} m/s", rotation=0, ha="right", va="center", fontsize=8)
        ax.tick_params(axis="y", labelsize=7)
    axes[-1].set_xlabel("Time [s]")
    if title:
        fig.suptitle(title)
    return _save(fig, out_path)


# ----------------------------------------------------------------------------- foot trajectories


def plot_foot_trajectories(
    foot_pos: np.ndarray, speed: np.ndarray, out_path: str | Path, title: str | None = None,
    cmap: str = "viridis",
) -> tuple[Path, Path]:
    """Side view (world x vs height z) of each foot, coloured by commanded speed.

    ``foot_pos`` (T, 2, 3) world positions of (left, right) foot; ``speed`` (T,) commanded speed
    at each step (e.g. a speed ramp).
    """
    foot_pos, speed = as_numpy(foot_pos).astype(float), as_numpy(speed).astype(float)
    norm = Normalize(vmin=float(speed.min()), vmax=float(max(speed.max(), speed.min() + 1e-6)))
    fig = Figure(figsize=(7.0, 3.6))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, foot, name in zip(axes, (0, 1), ("Left foot", "Right foot")):
        xz = foot_pos[:, foot][:, [0, 2]]
        segments = np.stack([xz[:-1], xz[1:]], axis=1)  # (T-1, 2, 2)
        lines = LineCollection(segments, cmap=colormaps[cmap], norm=norm, linewidth=1.2)
        lines.set_array(0.5 * (speed[:-1] + speed[1:]))
        ax.add_collection(lines)
        ax.autoscale_view()
        ax.set_ylabel("z [m]")
        ax.set_title(name, fontsize=9, loc="left")
    axes[-1].set_xlabel("x [m]")
    fig.colorbar(lines, ax=list(axes), label="Commanded speed [m/s]")
    if title:
        fig.suptitle(title)
    return _save(fig, out_path)


# ----------------------------------------------------------------------------- GaitWave coefficients


def plot_coefficient_heatmap(
    speeds: np.ndarray, alpha: np.ndarray, scales: np.ndarray, out_path: str | Path,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Heatmap of the wave coefficients ``alpha`` (S, K) over speed (x) and wave scale (y)."""
    speeds, alpha, scales = (as_numpy(a).astype(float) for a in (speeds, alpha, scales))
    fig = Figure(figsize=(5.0, 2.8))
    ax = fig.add_subplot()
    # Cell edges halfway between samples so non-uniform speed grids are drawn faithfully.
    if speeds.size > 1:
        mid = 0.5 * (speeds[:-1] + speeds[1:])
        x_edges = np.concatenate([[2 * speeds[0] - mid[0]], mid, [2 * speeds[-1] - mid[-1]]])
    else:
        x_edges = np.array([speeds[0] - 0.5, speeds[0] + 0.5])
    y_edges = np.arange(scales.size + 1) - 0.5
    mesh = ax.pcolormesh(x_edges, y_edges, alpha.T, cmap="magma", shading="flat")
    ax.set_yticks(np.arange(scales.size), [f"{s:g}" for s in scales])
    ax.set_xlabel("Commanded speed [m/s]")
    ax.set_ylabel("Wave scale")
    fig.colorbar(mesh, ax=ax, label=r"$\alpha$")
    if title:
        ax.set_title(title)
    return _save(fig, out_path)


# ----------------------------------------------------------------------------- generic curve


def plot_learning_curve(
    x: Sequence[float] | np.ndarray,
    y: Sequence[float] | np.ndarray | Mapping[str, Sequence[float]],
    xlabel: str,
    ylabel: str,
    out_path: str | Path,
    title: str | None = None,
) -> tuple[Path, Path]:
    """Line plot of y against x; ``y`` may be a dict ``label -> values`` for several curves."""
    fig = Figure(figsize=(4.5, 3.0))
    ax = fig.add_subplot()
    x = as_numpy(x)
    curves = y if isinstance(y, Mapping) else {None: y}
    for label, values in curves.items():
        ax.plot(x, as_numpy(values), label=label)
    if isinstance(y, Mapping):
        ax.legend(fontsize=8, frameon=False)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, out_path)


# ----------------------------------------------------------------------------- TensorBoard curves


def write_learning_curves(log_dir: Path, tags: Sequence[str], out: Path) -> Path:
    """``out/curves.csv`` and one figure per tag from a run's TensorBoard event files, against wall-clock.

    A resumed run writes one event file per call; the x axis includes the pauses between calls.
    """
    import csv
    import glob

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from gaitspan.errors import GaitSpanError

    files = sorted(glob.glob(str(Path(log_dir) / "events.out.tfevents.*")))
    if not files:
        raise GaitSpanError(f"no TensorBoard event files in {log_dir}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    series: dict[str, list[tuple[float, int, float]]] = {t: [] for t in tags}
    for f in files:
        acc = EventAccumulator(f)
        acc.Reload()
        for tag in tags:
            if tag in acc.Tags()["scalars"]:
                series[tag] += [(e.wall_time, e.step, e.value) for e in acc.Scalars(tag)]
    start = min((v[0][0] for v in series.values() if v), default=0.0)
    with open(out / "curves.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["tag", "wall_s", "step", "value"])
        for tag, values in series.items():
            for wall, step, value in values:
                writer.writerow([tag, f"{wall - start:.1f}", step, value])
    for tag, values in series.items():
        if values:
            x = [(w - start) / 60 for w, _, _ in values]
            plot_learning_curve(x, [v for _, _, v in values], "wall-clock (min)", tag, out / tag.replace("/", "_"))
            print(f"{tag}: {len(values)} points, last {values[-1][2]:.3f} at step {values[-1][1]}")
    print(f"wrote {out}")
    return out
