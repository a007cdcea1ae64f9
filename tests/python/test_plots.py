"""rrnn.plots: the paper's figures and the metrics table, from Traces."""

from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib.figure import Figure

import rrnn
from rrnn import plots, report
from rrnn.scenarios import Scenario

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def traces():
    """The square task scaled down (5 cm side in 10 s: the paper's speed), every method, and the
    paper's gains for a second (unstable, run anyway)."""
    s = Scenario.preset("square", size=0.05, duration=10.0, orders=5)
    runs = {m: rrnn.simulate(s.replace(method=m)) for m in ("pinv", "rnn")}
    # The paper's structure comes to rest by the end (the robust one still lags this fast,
    # small square at t = T), so every finite-difference window is visible in the samples.
    runs["rrnn"] = rrnn.simulate(s.replace(controller={"structure": "paper"}))
    runs["paper"] = rrnn.simulate(
        s.replace(method="rrnn", gains="paper", duration=1.0, controller={"allow_unstable": True})
    )
    return runs


def fake_trace(q, dt=0.001, H=0.01):
    """Just what finite_differences reads."""
    t = np.arange(len(q)) * dt
    return SimpleNamespace(
        t=t, q=np.asarray(q, float).reshape(len(q), -1), dt=dt, metrics={"fd_spacing_s": H}
    )


# ------------------------------------------------------------------ finite differences


def test_finite_differences_of_a_polynomial_are_exact():
    # θ = t^3 from rest: the interval-mean velocity of [t-H, t] is (t^3 - (t-H)^3)/H, its first
    # backward difference over H is the second derivative at t - H (6 (t - H)), its second the
    # third derivative, 6, once away from t = 0.
    dt, H = 0.001, 0.01
    t = np.arange(2001) * dt
    tr = fake_trace(t**3, dt, H)
    tt, v, h = plots.finite_differences(tr, 1)
    assert h == pytest.approx(H) and tt[0] == pytest.approx(H) and len(tt) == 200
    np.testing.assert_allclose(v[:, 0], (tt**3 - (tt - H) ** 3) / H, rtol=1e-9, atol=1e-12)
    tt, a, _ = plots.finite_differences(tr, 2)
    np.testing.assert_allclose(a[1:, 0], 6 * (tt[1:] - H), rtol=1e-6)
    tt, j, _ = plots.finite_differences(tr, 3)
    np.testing.assert_allclose(j[2:, 0], 6.0, rtol=1e-6)
    tt, s, _ = plots.finite_differences(tr, 4)
    np.testing.assert_allclose(s[3:, 0], 0.0, atol=1e-3)
    t0, q0, _ = plots.finite_differences(tr, 0)
    np.testing.assert_array_equal(q0[:, 0], t[::10] ** 3)


def test_finite_differences_spacing_follows_the_samples():
    tr = fake_trace(np.zeros(100), dt=0.003, H=0.01)  # H is not a multiple of 3 ms
    _, _, h = plots.finite_differences(tr, 2)
    assert h == pytest.approx(0.009)
    _, _, h = plots.finite_differences(tr, 2, spacing=0.001)  # below the sample spacing
    assert h == pytest.approx(0.003)


def test_finite_differences_match_the_simulator_metrics(traces):
    for method in ("pinv", "rnn", "rrnn"):
        tr = traces[method]
        for k in range(1, 6):
            _, v, h = plots.finite_differences(tr, k)
            assert h == pytest.approx(tr.metrics["fd_spacing_s"])
            want = np.array(tr.metrics["per_order"][k]["finite_differences"]["max_abs"])
            got = np.abs(v).max(axis=0)
            # Same estimator; the simulator differences the exact step increments, we difference
            # θ as recorded, so rounding grows with the order (×1/H per order).
            np.testing.assert_allclose(got, want, rtol=1e-6 if k <= 3 else 1e-2, atol=1e-12)


# -------------------------------------------------------------------------------- figures


def test_tracking_figure(traces):
    fig = plots.tracking_figure(traces["rrnn"])
    assert isinstance(fig, Figure)
    axes = fig.get_axes()
    assert len(axes) == 2 and axes[0].name == "3d"
    assert axes[1].get_ylabel() == "error (mm)" and axes[1].get_xlabel() == "t (s)"
    labels = [line.get_label() for line in axes[1].get_lines()]
    assert labels == ["x", "y", "z", "|e|"]
    line = axes[1].get_lines()[3]
    assert_thinned_copy(line, traces["rrnn"].t, traces["rrnn"].error * 1e3)
    assert "max" in axes[1].get_title() and "mm" in axes[1].get_title()
    several = plots.tracking_figure(list(traces.values()))
    assert len(several.get_axes()) == 8
    assert "UNSTABLE" in several.get_axes()[6].get_title()  # creation order: 3D, error, 3D…
    with pytest.raises(ValueError):
        plots.tracking_figure([])


def assert_thinned_copy(line, t, values):
    """A drawn line is the series itself or its envelope: samples of it (same t, same value),
    at most about plots.MAX_POINTS of them, with the series' own extremes kept."""
    x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
    t, values = np.asarray(t), np.asarray(values)
    idx = np.searchsorted(t, x)
    np.testing.assert_array_equal(t[idx], x)
    np.testing.assert_allclose(y, values[idx], rtol=1e-12, atol=0)
    assert len(x) <= plots.MAX_POINTS + 8 or len(x) == len(t)
    assert y.max() == values.max() and y.min() == values.min()


def test_envelope_keeps_every_extreme_and_thins():
    t = np.linspace(0, 1, 100_001)
    v = np.sin(40 * t)
    v[31_337] = 5.0  # a one-sample spike must survive
    tt, vv = plots.envelope(t, v, max_points=500)
    assert len(tt) <= 502 and vv.max() == 5.0 and vv.min() == v.min()
    assert tt[0] == t[0] and tt[-1] == t[-1]
    short_t, short_v = plots.envelope(t[:100], v[:100])
    assert len(short_t) == 100


def test_column_envelopes_are_each_columns_envelope():
    rng = np.random.default_rng(11)
    t = np.linspace(0, 40, 40_001)
    values = np.cumsum(rng.normal(size=(40_001, 7)), axis=0)
    values[12_345, 2] = 1e3  # a spike in one column only
    values[20_000:20_010, 5] = values[19_999, 5]  # a flat stretch: repeated picks
    for max_points in (plots.MAX_POINTS, 500, 40_001):
        both = plots.column_envelopes(t, values, max_points)
        assert len(both) == 7
        for j, (tj, vj) in enumerate(both):
            et, ev = plots.envelope(t, values[:, j], max_points)
            np.testing.assert_array_equal(tj, et)
            np.testing.assert_array_equal(vj, ev)
    assert plots.column_envelopes(t, values)[2][1].max() == 1e3


def test_thinned_panels_have_the_full_data_limits(traces):
    # Drawing envelopes instead of every sample must not move an axis: each panel's data
    # limits are those of the full series (and of the dashed bounds).
    tr = traces["rrnn"]
    t = np.asarray(tr.t)
    for k, ax in enumerate(plots.joint_orders_figure(tr).get_axes()):
        full = np.asarray(tr.derivatives[k])
        bounds = np.concatenate([np.asarray(tr.lower[k], float), np.asarray(tr.upper[k], float)])
        bounds = bounds[np.isfinite(bounds)]
        low, high = min(full.min(), *bounds), max(full.max(), *bounds)
        lim = ax.dataLim
        assert (lim.x0, lim.x1) == (t[0], t[-1]), k
        # A dashed bound enters the limits through axhline's axes-to-data transform, which
        # rounds in the last bits (0.4 -> 0.40000000000000013); the samples' own are exact.
        np.testing.assert_allclose(
            (lim.y0, lim.y1), (low, high), rtol=1e-14, atol=0, err_msg=str(k)
        )
    error_panel = plots.tracking_figure(tr).get_axes()[1]
    e_mm = np.column_stack(
        [(np.asarray(tr.ee) - np.asarray(tr.ee_desired)) * 1e3, np.asarray(tr.error) * 1e3]
    )
    lim = error_panel.dataLim
    assert (lim.x0, lim.x1, lim.y0, lim.y1) == (t[0], t[-1], e_mm.min(), e_mm.max())


def _dashed_levels(ax):
    return sorted(
        {
            round(float(line.get_ydata()[0]), 12)
            for line in ax.get_lines()
            if line.get_linestyle() == "--"
        }
    )


def test_joint_orders_figure_rrnn_states(traces):
    tr = traces["rrnn"]
    fig = plots.joint_orders_figure(tr)
    axes = fig.get_axes()
    assert len(axes) == 6
    for k, (ax, b) in enumerate(zip(axes, (2.0, 0.1, 0.15, 0.2, 0.4, 0.5))):
        assert _dashed_levels(ax) == [-b, b]
        assert "FD" not in ax.get_title()
        solid = [line for line in ax.get_lines() if line.get_linestyle() == "-"]
        assert len(solid) == 7
        assert_thinned_copy(solid[3], tr.t, tr.derivatives[k][:, 3])
    assert axes[5].get_title() == "(f) θ⁽⁵⁾ (rad/s⁵)"
    assert [ax.get_ylabel() for ax in axes[:3]] == [
        "θ (rad)",
        "θ\u0307 (rad/s)",
        "θ\u0308 (rad/s²)",
    ]
    assert "iiwa_joint_7" in [t.get_text() for t in fig.legends[0].get_texts()]


def test_joint_orders_figure_baseline_uses_finite_differences(traces):
    fig = plots.joint_orders_figure(traces["pinv"])
    titles = [ax.get_title() for ax in fig.get_axes()]
    assert all("FD" not in t for t in titles[:2])
    assert all("FD at H = 10 ms" in t for t in titles[2:])
    _, v, _ = plots.finite_differences(traces["pinv"], 4)
    line = fig.get_axes()[4].get_lines()[0]
    np.testing.assert_array_equal(line.get_ydata(), v[:, 0])


def test_joint_orders_figure_per_joint_and_missing_bounds():
    lower = (
        np.array([-0.1, -0.2, -0.1, -0.1, -0.1, -0.1, -0.3]),
        np.array([0.1, 0.2, 0.1, 0.1, 0.1, 0.1, 0.3]),
    )
    # strict False: the strict filter needs a finite top bound, and this one has none.
    s = Scenario.preset(
        "line",
        size=0.01,
        duration=1.0,
        bounds=(2.0, np.stack(lower), float("inf")),
        method="rrnn",
        orders=2,
        controller={"strict": False},
    )
    tr = rrnn.simulate(s)
    axes = plots.joint_orders_figure(tr).get_axes()
    assert _dashed_levels(axes[1]) == [-0.3, -0.2, -0.1, 0.1, 0.2, 0.3]
    assert _dashed_levels(axes[2]) == []


def test_save_figures(traces, tmp_path):
    written = plots.save_figures([traces["rrnn"], traces["paper"]], tmp_path)
    names = [p.name for p in written]
    assert names == [
        "tracking-square.png",
        "joints-square-rrnn-N5-paper-structure.png",
        "joints-square-rrnn-N5-paper.png",
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)  # no temporary files
    for p in written:
        data = p.read_bytes()
        assert data[:8] == PNG and len(data) > 30_000
    one = plots.save_figures(traces["pinv"], tmp_path)
    assert [p.name for p in one] == ["tracking-square-pinv-N5.png", "joints-square-pinv-N5.png"]
    twice = plots.save_figures([traces["rnn"], traces["rnn"]], tmp_path)
    assert [p.name for p in twice][1:] == ["joints-square-rnn-N5.png", "joints-square-rnn-N5-2.png"]
    with pytest.raises(ValueError, match="does not exist"):
        plots.save_figures(traces["rrnn"], tmp_path / "nope")


def test_saved_png_is_savefigs_png(traces, tmp_path):
    # save_figure is savefig into a temporary file renamed into place: the file holds savefig's
    # PNG byte for byte, the figure keeps its dpi, and the savefig settings of the user's
    # matplotlibrc apply.
    import io

    import matplotlib

    for setting in (
        {},
        {"savefig.facecolor": "black"},
        {"savefig.transparent": True},
        {"savefig.bbox": "tight"},
    ):
        with matplotlib.rc_context(setting):
            fig = plots.joint_orders_figure(traces["pinv"])
            reference = io.BytesIO()
            fig.savefig(reference, format="png", dpi=110)
            dpi = fig.dpi
            path = plots.save_figure(fig, tmp_path / "f.png", dpi=110)
            assert fig.dpi == dpi
            assert path.read_bytes() == reference.getvalue(), setting
    assert [p.name for p in tmp_path.iterdir()] == ["f.png"]  # no temporary file left


def test_figures_have_no_mathtext_and_a_fixed_layout(traces):
    # Plain Unicode text and fixed margins: mathtext's parser and the constrained layout's
    # measuring pass took half of `rrnn plot`. No panel (ticks, labels, title included) may
    # cross the figure's edge or another panel, nor the joint legend.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    for fig in (
        plots.tracking_figure(list(traces.values())),
        *(plots.joint_orders_figure(tr) for tr in traces.values()),
    ):
        assert fig.get_layout_engine() is None
        texts = [t.get_text() for t in fig.findobj(Text)]
        assert texts and not [t for t in texts if "$" in t]
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        box = fig.bbox
        extents = [a.get_tightbbox(renderer) for a in fig.get_axes() + fig.legends]
        for e in extents:
            assert e.x0 >= box.x0 - 1 and e.x1 <= box.x1 + 1, e
            assert e.y0 >= box.y0 - 1 and e.y1 <= box.y1 + 1, e
        for i, a in enumerate(extents):
            for b in extents[i + 1 :]:
                assert not a.overlaps(b), (a, b)


def test_titles_clear_the_y_offset_text(traces):
    # The panel titles are placed at a fixed height (y=1.0), without matplotlib's pass that
    # lifts a title over a y offset text it would overlap: they must not overlap one. Joint
    # variables around 1e6 and errors scaled by 1e8 give the panels one ("1e6", "1e7").
    import dataclasses

    from matplotlib.backends.backend_agg import FigureCanvasAgg

    tr = traces["rrnn"]
    shifted = dataclasses.replace(
        tr,
        derivatives=tr.derivatives + 1e6,
        ee=tr.ee_desired + (tr.ee - tr.ee_desired) * 1e8,
        error=tr.error * 1e8,
    )
    for fig in (plots.joint_orders_figure(shifted), plots.tracking_figure(shifted)):
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        renderer = canvas.get_renderer()
        panels = [ax for ax in fig.get_axes() if ax.name == "rectilinear"]
        with_offset = [ax for ax in panels if ax.yaxis.offsetText.get_text()]
        assert with_offset == panels, "a panel without a y offset text: the test lost its point"
        for ax in with_offset:
            title = ax.title.get_window_extent(renderer)
            offset = ax.yaxis.offsetText.get_window_extent(renderer)
            assert not title.overlaps(offset), (ax.get_title(), title, offset)


def test_importing_plots_changes_nothing_of_matplotlib_or_the_collector(tmp_path):
    # Importing rrnn.plots, under any program name (the `rrnn` command's too), leaves
    # matplotlib as it is (Artist.set keeps its signature and property table) and the garbage
    # collector on, with nothing frozen.
    import subprocess
    import sys

    script = tmp_path / "draw.py"
    script.write_text(
        "import gc, inspect, sys\n"
        "sys.argv[0] = sys.argv[1]\n"
        "from rrnn import plots\n"
        "from matplotlib.lines import Line2D\n"
        "print('Properties' in (Line2D.set.__doc__ or ''),\n"
        "      'linewidth' in inspect.signature(Line2D.set).parameters,\n"
        "      gc.get_freeze_count() == 0, gc.isenabled())\n"
    )
    for argv0 in ("/somewhere/bin/rrnn", "python"):
        out = subprocess.run(
            [sys.executable, str(script), argv0], capture_output=True, text=True, check=True
        )
        assert out.stdout.split() == ["True"] * 4, (argv0, out.stdout)


def test_figures_are_not_pyplot_figures(traces):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    plots.tracking_figure(traces["pinv"])
    plots.joint_orders_figure(traces["pinv"])
    assert plt.get_fignums() == before


# --------------------------------------------------------------------------- metrics table


def test_metrics_table_markdown(traces):
    md = plots.metrics_table_markdown(list(traces.values()))
    lines = md.splitlines()
    assert lines[0] == "# square: 5 orders, timing smooth, 10 s, dt = 1 ms"
    header = next(line for line in lines if line.startswith("| run | gains"))
    assert "max error (mm)" in header and "RMS error (mm)" in header
    rows = [
        line
        for line in lines
        if line.startswith("| RRNN N=5, tuned gains, paper structure | 0 angle")
    ]
    assert len(rows) == 1 and "| ±2 |" in rows[0]
    pinv_accel = next(line for line in lines if line.startswith("| pseudoinverse | 2 acc"))
    assert pinv_accel.split(" | ")[3:6] == ["n/a", "n/a", "n/a"]  # no state of order 2
    prefix = "| RRNN N=5, paper gains (UNSTABLE) | 100, 1e+05"
    paper = next(line for line in lines if line.startswith(prefix))
    assert "**UNSTABLE**" in paper and "**no**" in paper
    m = traces["rrnn"].metrics
    k1 = f"{m['gains'][0]:.4g}, "
    summary = next(
        line
        for line in lines
        if line.startswith(f"| RRNN N=5, tuned gains, paper structure | {k1}")
    )
    assert f"| {m['max_error_m'] * 1e3:.4g} | {m['rms_error_m'] * 1e3:.4g} |" in summary
    assert "FD spacing H = 10 ms." in md
    n_order_rows = sum(1 for line in lines if line.count("|") == 10 and "(rad" in line)
    assert n_order_rows == 4 * 6


def test_labels_and_bounds_text(traces):
    assert plots.trace_label(traces["rrnn"]) == "RRNN N=5, tuned gains, paper structure"
    assert plots.trace_stem(traces["rrnn"]) == "square-rrnn-N5-paper-structure"
    assert plots.trace_label(traces["paper"]) == "RRNN N=5, paper gains (UNSTABLE)"
    assert plots.trace_label(traces["rnn"]) == "RNN"
    assert plots.trace_stem(traces["paper"]) == "square-rrnn-N5-paper"
    assert plots.format_bound([-0.2] * 3, [0.2] * 3) == "±0.2"
    assert plots.format_bound([-0.1] * 3, [0.3] * 3) == "[-0.1, 0.3]"
    assert plots.format_bound([-0.1, -0.2], [0.1, 0.2]) == "per joint"
    assert plots.format_bound([None, None], [None, None]) == "none"


# ------------------------------------------------------------------ summary wording
def _tool_line(trace) -> str:
    return next(
        line
        for line in report.summary_text(trace).splitlines()
        if line.startswith("tool-point error:")
    )


def test_settle_time_is_when_the_error_stays_below_to_the_end():
    # The pseudoinverse pulls a 0.01 rad start offset in within ~40 ms: the summary names the
    # time after the last sample at or above 0.1 mm, and the error stays below it from there.
    s = Scenario.preset("line", size=0.02, duration=1.0, method="pinv", start_offset={1: 0.01})
    tr = rrnn.simulate(s)
    last_above = np.flatnonzero(tr.error >= 1e-4)[-1]
    assert 0 < last_above < len(tr.t) - 1
    settled = tr.t[last_above] + tr.dt
    assert _tool_line(tr).endswith(f", below 0.1 mm from t = {settled:.4g} s to the end")
    assert np.all(tr.error[tr.t >= settled] < 1e-4)


def test_a_run_that_ends_off_the_path_never_settled():
    # A 0.5 rad start offset the RRNN cannot pull in within 0.3 s: the simulator's settle time
    # is the end of the run, which must not read as "settled from t = 0.3 s".
    s = Scenario.preset("line", size=0.02, duration=0.3, governor=False, start_offset={1: 0.5})
    tr = rrnn.simulate(s)
    assert tr.metrics["final_error_m"] > 1e-3
    line = _tool_line(tr)
    assert "never settled below 0.1 mm (at or above it at the end)" in line, line
    assert "from t =" not in line


def test_values_that_are_not_numbers_print_as_not_available():
    import dataclasses
    import json

    s = Scenario.preset("line", size=0.02, duration=0.2, method="pinv")
    tr = rrnn.simulate(s)
    assert _tool_line(tr).endswith(", below 0.1 mm throughout")  # never above it: settle time 0
    # A diverged run's metrics hold null (JSON's stand-in for NaN) where a value is not a
    # number, e.g. an error norm or every finite difference of an order.
    m = json.loads(json.dumps(tr.metrics))
    m.update(max_error_m=None, rms_error_m=None, final_error_m=None, relay_fraction=None)
    fd = m["per_order"][0]["finite_differences"]
    fd.update(max_abs=[None] * 7, max_ratio=None, violations_total=0, violation_time_s=[None] * 7)
    broken = dataclasses.replace(tr, metrics=m)
    line = _tool_line(broken)
    assert line == (
        "tool-point error: max n/a mm, RMS n/a mm, final n/a mm, never settled "
        "below 0.1 mm (the final error is not a number)"
    )
    relay = next(
        r
        for r in report.summary_text(broken, verbose=True).splitlines()
        if r.startswith("top-order command at its bound")
    )
    assert relay.startswith("top-order command at its bound in n/a % of the last 30 % of steps")
    row0 = next(r for r in report.summary_text(broken).splitlines() if r.startswith("0 "))
    assert row0.split()[-2:] == ["n/a", "n/a"]  # FD max |θ| and so its ratio unknown
    md = report.metrics_table_markdown(broken)
    angle = next(r for r in md.splitlines() if r.startswith("| pseudoinverse | 0 angle"))
    assert angle.split(" | ")[6:8] == ["n/a", "n/a"]
    summary = next(r for r in md.splitlines() if r.startswith("| pseudoinverse | n/a"))
    assert "| n/a | n/a |" in summary
