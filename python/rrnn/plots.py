"""The paper's figures and a metrics table, from `Trace` objects. Pure: figures are plain
`matplotlib.figure.Figure` objects, not pyplot's (no global figure registry, no backend switch);
saving to PNG renders them with Agg whatever the session's backend.

- `tracking_figure`: Fig. 2 — tool path against the desired path in 3D, and the error over time.
- `joint_orders_figure`: Figs. 3–8 — joint variables of orders 0..N with their bounds (dashed).
  Where a controller has no state of an order (the baselines above velocity), the panel shows the
  finite-difference estimate at spacing H computed from the trace (see `finite_differences`).
- `save_figures`, `metrics_table_markdown`.

Units: s, m (errors in mm on the plots), rad/s^k.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from rrnn import files
from rrnn.errors import RrnnError
from rrnn.report import (  # noqa: F401
    METHOD_NAMES,
    fd_spacing,
    format_bound,
    gains_kind,
    is_unstable,
    metrics_table_markdown,
    order_unit,
    trace_label,
    trace_stem,
)

PANEL_LETTERS = "abcdefghijklmnop"


_SUPERSCRIPTS = str.maketrans("0123456789()", "⁰¹²³⁴⁵⁶⁷⁸⁹⁽⁾")


def order_symbol(k: int) -> str:
    """θ^(k) as plain Unicode text: θ, θ̇, θ̈, θ⁽³⁾… Not mathtext, whose parser took a tenth of
    `rrnn plot`."""
    if k == 0:
        return "θ"
    if k == 1:
        return "θ\u0307"  # combining dot above
    if k == 2:
        return "θ\u0308"  # combining diaeresis
    return "θ" + f"({k})".translate(_SUPERSCRIPTS)


def _unit_text(k: int) -> str:
    return "rad" if k == 0 else ("rad/s" if k == 1 else "rad/s" + str(k).translate(_SUPERSCRIPTS))


# ------------------------------------------------------------------------ finite differences


def finite_differences(trace, order: int, spacing: float | None = None):
    """Finite-difference estimate of θ^(order) from the recorded joint angles.

    As in the simulator's metrics: θ is sampled every H (default: the trace's fd_spacing, rounded
    to a whole number of recorded samples), the interval-mean velocity over each H is formed, and
    θ^(k) for k >= 2 is the backward difference of order k − 1 of those velocities over H^(k−1),
    with the arm at rest before t = 0. Returns (t, values, H): t (M,) s are the ends of the
    intervals, values (M, n) in rad/s^k, H the spacing actually used (s).
    """
    t = np.asarray(trace.t, dtype=float)
    q = np.asarray(trace.q, dtype=float)
    if order < 0:
        raise RrnnError(f"order must be >= 0, got {order}")
    rec = float(t[1] - t[0]) if len(t) > 1 else float(trace.dt)
    wanted = fd_spacing(trace) if spacing is None else float(spacing)
    step = max(1, int(round(wanted / rec)))
    H = step * rec
    idx = np.arange(0, len(t), step)
    qs, ts = q[idx], t[idx]
    if order == 0:
        return ts, qs, H
    if len(idx) < 2:
        return ts[:0], qs[:0], H
    v = np.diff(qs, axis=0) / H  # interval-mean velocity over [t_{m-1}, t_m]
    d = np.vstack([np.zeros((order - 1, q.shape[1])), v])  # at rest before t = 0
    for _ in range(order - 1):
        d = np.diff(d, axis=0) / H
    return ts[1:], d, H


# --------------------------------------------------------------------------------- figures


def _as_list(traces_or_trace) -> list:
    if isinstance(traces_or_trace, (list, tuple)):
        return list(traces_or_trace)
    return [traces_or_trace]


def _cube_limits(ax, points: np.ndarray) -> None:
    lo, hi = np.nanmin(points, axis=0), np.nanmax(points, axis=0)
    centre, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-3) * 1.05
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1, 1, 1))


#: A drawn line keeps at most about this many points: a 40 000-sample trace then renders in a
#: fraction of the time, and the peaks survive (see `envelope`).
MAX_POINTS = 2000


def envelope(t, values, max_points: int = MAX_POINTS):
    """Thin a time series for drawing without hiding a peak: in each of max_points/2 buckets keep
    the samples with the smallest and the largest value (per column), in time order. `values`
    (T,) or (T, m); returns (t, values) of the kept samples (all of them when T is small)."""
    t = np.asarray(t)
    v = np.asarray(values)
    n = len(t)
    if n <= max_points:
        return t, v
    columns = v.reshape(n, -1)
    # Each bucket keeps two samples per column: the budget is shared by the columns.
    buckets = max(1, max_points // (2 * columns.shape[1]))
    size = -(-n // buckets)
    # Equal buckets as one (buckets, size) grid of indices; the last one is padded with the
    # last sample, which adds no extreme that is not in the series.
    grid = np.minimum(np.arange(buckets * size), n - 1).reshape(buckets, size)
    cells = columns[grid]  # (buckets, size, m)
    rows = np.arange(buckets)[:, None]
    picks = [grid[rows, cells.argmin(axis=1)], grid[rows, cells.argmax(axis=1)]]
    idx = np.unique(np.concatenate([p.ravel() for p in picks] + [np.array([0, n - 1])]))
    return t[idx], v[idx]


def column_envelopes(t, values, max_points: int = MAX_POINTS) -> list:
    """[envelope(t, values[:, j]) for each column j] of `values` (T, m), in one pass over the
    array (one envelope call per line of a panel cost 12 ms of `rrnn plot`)."""
    t = np.asarray(t)
    v = np.asarray(values)
    n, m = v.shape
    if n <= max_points:
        return [(t, v[:, j]) for j in range(m)]
    buckets = max(1, max_points // 2)
    size = -(-n // buckets)
    grid = np.minimum(np.arange(buckets * size), n - 1).reshape(buckets, size)
    cells = v[grid]  # (buckets, size, m)
    rows = np.arange(buckets)[:, None]
    lo, hi = grid[rows, cells.argmin(axis=1)], grid[rows, cells.argmax(axis=1)]
    picks = np.empty((2 * buckets + 2, m), dtype=np.intp)
    picks[0], picks[-1] = 0, n - 1
    picks[1:-1:2], picks[2:-1:2] = np.minimum(lo, hi), np.maximum(lo, hi)
    out = []
    for j in range(m):
        # Buckets follow one another, so each column's picks never decrease: dropping the
        # repeats leaves what np.unique would.
        idx = picks[:, j]
        idx = idx[np.r_[True, idx[1:] > idx[:-1]]]
        out.append((t[idx], v[idx, j]))
    return out


def _thin_path(points: np.ndarray, max_points: int = MAX_POINTS) -> np.ndarray:
    step = max(1, len(points) // max_points)
    return np.vstack([points[::step], points[-1:]])


def _margins(
    fig: Figure,
    rows: int,
    cols: int,
    *,
    left: float,
    right: float,
    top: float,
    bottom: float,
    hgap: float,
    wgap: float,
) -> None:
    """Place a rows × cols grid with margins and gaps given in inches. A fixed layout instead of
    matplotlib's constrained one, which measured every text of a figure before drawing it and
    took 40 % of `rrnn plot`."""
    width, height = fig.get_size_inches()
    axes_w = (width - left - right - (cols - 1) * wgap) / cols
    axes_h = (height - top - bottom - (rows - 1) * hgap) / rows
    fig.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top / height,
        wspace=wgap / axes_w,
        hspace=hgap / axes_h,
    )


def tracking_figure(traces_or_trace) -> Figure:
    """Fig. 2: per trace, one column: the tool path (solid) against the desired path (dashed) in
    3D (m), and below it the position error e = r − r_d over time (mm): e_x, e_y, e_z and |e|."""
    traces = _as_list(traces_or_trace)
    if not traces:
        raise ValueError("tracking_figure needs at least one trace")
    cols = len(traces)
    fig = Figure(figsize=(4.8 * cols, 8.2))
    # Left of each column: tick labels up to "−0.00025" (ScalarFormatter switches to an offset
    # beyond that) and the axis label.
    _margins(fig, 2, cols, left=0.95, right=0.2, top=0.35, bottom=0.5, hgap=0.55, wgap=1.0)
    for c, tr in enumerate(traces):
        ee, ed = np.asarray(tr.ee), np.asarray(tr.ee_desired)
        ax = fig.add_subplot(2, cols, c + 1, projection="3d")
        pd, pa = _thin_path(ed), _thin_path(ee)
        ax.plot(pd[:, 0], pd[:, 1], pd[:, 2], "k--", lw=1.2, label="desired")
        ax.plot(pa[:, 0], pa[:, 1], pa[:, 2], "-", color="C0", lw=1.0, label="tool point")
        ax.scatter(*ee[0], color="C3", s=12, label="start")
        _cube_limits(ax, np.vstack([ee, ed]))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        ax.set_title(f"({PANEL_LETTERS[c]}) {tr.scenario.path}: {trace_label(tr)}", fontsize=9)
        ax.legend(loc="upper left", fontsize=7)

        ax = fig.add_subplot(2, cols, cols + c + 1)
        e_mm = (ee - ed) * 1e3
        t = np.asarray(tr.t)
        for (te, ve), name in zip(column_envelopes(t, e_mm), "xyz"):
            ax.plot(te, ve, lw=0.9, label=name)
        ax.plot(*envelope(t, np.asarray(tr.error) * 1e3), "k", lw=0.9, label="|e|")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("error (mm)")
        m = tr.metrics or {}
        if "max_error_m" in m:
            # y given: see joint_orders_figure.
            ax.set_title(
                f"({PANEL_LETTERS[cols + c]}) max {m['max_error_m'] * 1e3:.3g} mm, "
                f"RMS {m['rms_error_m'] * 1e3:.3g} mm",
                fontsize=9,
                y=1.0,
            )
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, ncol=4, loc="best")
    return fig


def joint_orders_figure(trace) -> Figure:
    """Figs. 3–8: one panel per order k = 0..N, every joint, the bounds dashed. Orders the
    controller has as states are plotted from them; higher orders (the baselines above velocity)
    from finite differences at spacing H, labelled "FD at H"."""
    n_panels = trace.orders + 1
    n_states = np.asarray(trace.derivatives).shape[0]
    cols = 2 if n_panels > 1 else 1
    rows = math.ceil(n_panels / cols)
    fig = Figure(figsize=(6.2 * cols, 2.6 * rows + 0.8))
    # Bottom: x label, then the joint legend below the panels.
    _margins(fig, rows, cols, left=0.95, right=0.2, top=0.6, bottom=0.85, hgap=0.7, wgap=1.0)
    axes = [fig.add_subplot(rows, cols, k + 1) for k in range(n_panels)]
    n = trace.n_joints
    names = (
        list(trace.robot.joint_names)
        if trace.robot.n_joints == n
        else [f"joint {j + 1}" for j in range(n)]
    )
    lines = []
    for k, ax in enumerate(axes):
        if k < n_states:
            t, values, source = np.asarray(trace.t), np.asarray(trace.derivatives[k]), "state"
        else:
            t, values, H = finite_differences(trace, k)
            source = f"FD at H = {H * 1e3:g} ms"
        lines = [ax.plot(tj, vj, lw=0.8)[0] for tj, vj in column_envelopes(t, values)]
        lo, hi = np.asarray(trace.lower[k], float), np.asarray(trace.upper[k], float)
        for bound in (lo, hi):
            finite = np.isfinite(bound)
            if not finite.any():
                continue
            if np.all(bound == bound[0]):
                ax.axhline(bound[0], color="k", ls="--", lw=1.0)
            else:
                for j in np.flatnonzero(finite):
                    ax.axhline(bound[j], color=f"C{j % 10}", ls="--", lw=0.8)
        title = f"({PANEL_LETTERS[k]}) {order_symbol(k)} ({_unit_text(k)})"
        if source != "state":
            title += f" — {source}"
        # y given: matplotlib then skips the layout pass that lifts a title over top tick
        # labels (none here) or a y offset text it would overlap (at the left edge, which these
        # centred titles, under half the panel's width, never reach); same pixels, ~15 ms less.
        ax.set_title(title, fontsize=9, y=1.0)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{order_symbol(k)} ({_unit_text(k)})")
        ax.grid(True, alpha=0.3)
    fig.legend(lines, names, loc="lower center", ncol=min(n, 8), fontsize=8)
    fig.suptitle(
        f"{trace.scenario.path}: {trace_label(trace)} — joint variables of orders "
        f"0..{trace.orders}, bounds dashed",
        fontsize=10,
    )
    return fig


def save_figure(fig: Figure, path, dpi: int = 110) -> Path:
    """Save as PNG (matplotlib's savefig, Agg at `dpi`, the session's savefig.* settings)
    atomically: a temporary file in the same directory, then a rename."""
    with files.atomic_output(path, "figure") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    return Path(path)


def save_figures(traces, out_dir, dpi: int = 110) -> list:
    """Write the tracking figure of all traces and one joint-orders figure per trace as PNG into
    the existing directory `out_dir`; returns the paths written.

    Names: ``tracking-<stem>.png`` for one trace (``tracking-<path>.png`` for several on one
    path) and ``joints-<stem>.png`` per trace, with stem <path>-<method>-N<orders>[-<gains>].
    """
    traces = _as_list(traces)
    if not traces:
        raise RrnnError("save_figures needs at least one trace")
    out = files.check_directory(out_dir, "figure")
    stems = _unique([trace_stem(t) for t in traces])
    paths_ = {t.scenario.path if t.scenario is not None else "run" for t in traces}
    track = (
        f"tracking-{stems[0]}"
        if len(traces) == 1
        else f"tracking-{paths_.pop() if len(paths_) == 1 else 'all'}"
    )
    written = [save_figure(tracking_figure(traces), out / f"{track}.png", dpi)]
    for tr, stem in zip(traces, stems):
        written.append(save_figure(joint_orders_figure(tr), out / f"joints-{stem}.png", dpi))
    return written


def _unique(stems: Sequence[str]) -> list:
    seen, out = {}, []
    for s in stems:
        seen[s] = seen.get(s, 0) + 1
        out.append(s if seen[s] == 1 else f"{s}-{seen[s]}")
    return out
