"""The reference governor and the strict default (issue 9, items 2–3): the iiwa, N = 5, the
paper's bounds, the default strict robust RRNN with its automatic governor unless stated.

"Every order within its bound" is checked on the states (exact derivatives of the commanded
piecewise polynomial) with the simulator's 1e-9 relative tolerance. "2×" halves the preset's
duration. Contour error is the distance (m) of the tool point from the geometric path."""

import functools
import json

import numpy as np
import pytest
from click.testing import CliRunner

import rrnn
from rrnn.cli import main
from rrnn.scenarios import Scenario

N = 5
MM = 1e-3
TOLERANCE = 1e-9  # relative, as the simulator counts violations

# The whole grid runs at both steps: one run costs ≲ 1 s at 1 ms (≈ 5 s for the 8 runs at 1 ms,
# ≈ 2 s at 10 ms on an idle core), so no combination had to be dropped to stay within budget.
GRID = [
    (path, timing, speed)
    for path in ("circle", "square")
    for timing in ("const", "sin2")
    for speed in (1, 2)
]
# Issue 9's contour targets: tighter at 1 ms on the circle than on the square's corners.
CONTOUR_1MS_M = {"circle": 0.01 * MM, "square": 0.1 * MM}
CONTOUR_10MS_M = 0.25 * MM


def scenario(path, timing, speed=1, dt=1e-3, **fields):
    base = Scenario.preset(path, timing=timing, dt=dt, orders=N, **fields)
    return base.replace(duration=base.duration / speed)


@functools.cache
def governed(path, timing, speed, dt):
    """The metrics of the default (strict, auto-governed) run; cached: several tests read them."""
    return rrnn.simulate(scenario(path, timing, speed, dt)).metrics


def state_ratios(metrics):
    return {o["order"]: o["states"]["max_ratio"] for o in metrics["per_order"]}


# ------------------------------------------------------------------------------ the grid


@pytest.mark.parametrize("dt", [1e-3, 1e-2], ids=["1ms", "10ms"])
@pytest.mark.parametrize("path,timing,speed", GRID)
def test_grid_every_order_within_its_bound_and_the_filter_never_infeasible(path, timing, speed, dt):
    m = governed(path, timing, speed, dt)
    assert m["strict"] and m["governor"] is not None and not m["governor"]["identity"]
    assert m["orders"] == N
    ratios = state_ratios(m)
    assert sorted(ratios) == list(range(N + 1))
    for k, ratio in ratios.items():
        assert ratio is not None and ratio <= 1 + TOLERANCE, (k, ratio)
    assert [o["states"]["violations_total"] for o in m["per_order"]] == [0] * (N + 1)
    assert m["within_bounds_states"]
    assert m["filter_infeasible_steps"] == 0


@pytest.mark.parametrize("dt", [1e-3, 1e-2], ids=["1ms", "10ms"])
@pytest.mark.parametrize("path,timing,speed", GRID)
def test_grid_contour_error_within_the_issue_target(path, timing, speed, dt):
    m = governed(path, timing, speed, dt)
    bound = CONTOUR_1MS_M[path] if dt == 1e-3 else CONTOUR_10MS_M
    assert 0 <= m["contour_error_m"] <= bound, (m["contour_error_m"], bound)


@pytest.mark.parametrize(
    "path,timing,bound_s",
    [
        ("circle", "sin2", 3.0),
        ("circle", "const", 3.0),
        ("square", "const", 10.0),
        ("square", "sin2", 10.0),
    ],
)
def test_end_lag_at_1x_within_the_issue_target(path, timing, bound_s):
    m = governed(path, timing, 1, 1e-3)
    assert 0 <= m["end_lag_s"] <= bound_s, m["end_lag_s"]
    assert m["end_lag_s"] == m["governor"]["end_lag_s"]


@functools.cache
def never_faster(path, timing):
    """Metrics of the same run with max_speed = 1: the cruise never outruns the path's timing."""
    return rrnn.simulate(scenario(path, timing, governor={"max_speed": 1.0})).metrics


@pytest.mark.parametrize("path,timing", [("circle", "const"), ("square", "const")])
def test_catching_up_cuts_the_lag_that_never_faster_ramps_leave(path, timing):
    """With max_speed = 1 the speed ramps out of and into each rest point cost their own time
    (the circle with const timing: 3.26 s, the square: 9.26 s, measured 2026-12-16); the default
    cruise makes it up where the bounds allow, at least halving it here, within the same bounds
    and contour error."""
    slow, fast = never_faster(path, timing), governed(path, timing, 1, 1e-3)
    assert slow["end_lag_s"] > 2 * fast["end_lag_s"] >= 0, (slow["end_lag_s"], fast["end_lag_s"])
    assert slow["end_lag_s"] > 3.0
    for m in (slow, fast):
        assert m["within_bounds_states"] and m["filter_active_steps"] == 0
        assert m["contour_error_m"] <= CONTOUR_1MS_M[path]


def test_max_speed_below_the_paths_own_speed_is_refused():
    with pytest.raises(rrnn.RrnnError, match="max_speed"):
        scenario("square", "const", dt=1e-2, governor={"max_speed": 0.5}).build()


# ------------------------------------------------------------------------------ identity


@pytest.mark.parametrize("path", ["circle", "square"])
def test_smooth_timing_is_the_identity_and_bit_identical_to_not_strict(path):
    strict = scenario(path, "smooth")
    assert not strict.start_offset and strict.noise == 0  # the exact start
    setup = strict.build()
    assert setup.governor is not None and setup.governor.identity
    assert setup.governor.end_lag == 0 and setup.governor.pieces == []
    a = rrnn.simulate(strict)
    b = rrnn.simulate(strict.replace(controller={"strict": False}))
    assert a.metrics["strict"] and not b.metrics["strict"]
    assert a.metrics["governor"]["identity"] and b.metrics["governor"] is None
    assert a.metrics["end_lag_s"] == 0 and a.metrics["filter_active_steps"] == 0
    for name in ("t", "q", "derivatives", "ee", "ee_desired", "error"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


# ----------------------------------------------------------------- exact landing and C^N


@pytest.fixture(scope="module")
def square_governor():
    """The re-timed square (const timing: its own speed jumps at every corner)."""
    g = scenario("square", "const", dt=1e-2).build().governor
    assert g is not None and not g.identity and len(g.pieces) == 4
    return g


def knots(piece):
    """Every time (s) of a piece where s^(N+1) may jump: the subset sums of each ramp's box
    widths (the ramp ṡ = v · step ∗ box ∗ … ∗ box), from the start up and from the end down."""

    def sums(widths):
        out = {0.0}
        for w in widths:
            out |= {x + w for x in out}
        return sorted(out)

    return [piece["t_begin"] + x for x in sums(piece["up"])] + [
        piece["t_end"] - x for x in sums(piece["down"])
    ]


def test_progress_lands_exactly_on_every_rest_point_with_derivatives_zero(square_governor):
    g = square_governor
    rests = g.path.rest_times
    assert [p["s_end"] for p in g.pieces] == rests[1:]
    for piece in g.pieces:
        s = g.progress(piece["t_end"], N + 1)
        assert s[0] == piece["s_end"], (piece, s)
        assert np.all(s[1 : N + 1] == 0), (piece, s)
    assert g.pieces[-1]["t_end"] == g.end_time
    assert g.end_lag == g.end_time - g.path.duration


def test_progress_is_monotone_non_decreasing(square_governor):
    g = square_governor
    times = np.linspace(0.0, g.end_time + 1.0, 100_001)
    s = np.array([g.progress(t, 1) for t in times])
    assert np.all(np.diff(s[:, 0]) >= 0), np.diff(s[:, 0]).min()
    assert np.all(s[:, 1] >= 0), s[:, 1].min()
    assert s[0, 0] == 0 and s[-1, 0] == g.path.duration


def test_progress_derivatives_1_to_N_continuous_across_every_switch(square_governor):
    g = square_governor
    eps = 1e-9  # s
    times = np.linspace(0.0, g.end_time, 20_001)
    # Largest |s^(k)| over the run, k = 0..N+1: a derivative's jump over 2 eps is at most
    # 2 eps max|s^(k+1)| when s^(k) is continuous; the factor 2 covers round-off.
    peak = np.abs(np.array([g.progress(t, N + 1) for t in times])).max(axis=0)
    assert np.all(peak[1 : N + 2] > 0)
    checked = 0
    for piece in g.pieces:
        for t in knots(piece):
            below, above = g.progress(t - eps, N + 1), g.progress(t + eps, N + 1)
            for k in range(1, N + 1):
                jump = abs(above[k] - below[k])
                assert jump <= 2 * (2 * eps * peak[k + 1]), (t, k, jump, peak[k + 1])
            checked += 1
    assert checked == 4 * 2 * 2**N


def test_retimed_reference_lies_on_the_geometric_path(square_governor):
    g = square_governor
    worst = max(
        g.path.distance_to(g.reference(t).position) for t in np.linspace(0.0, g.end_time, 1000)
    )
    assert worst <= 1e-12, worst


# ------------------------------------------------------------- governed vs plain, 2× speed


@pytest.mark.parametrize(
    "path,timing",
    [("circle", "const"), ("circle", "sin2"), ("square", "const"), ("square", "sin2")],
)
def test_without_the_governor_at_2x_the_contour_error_is_far_larger(path, timing):
    plain_strict_off = scenario(path, timing, speed=2, controller={"strict": False})
    with_governor = rrnn.simulate(plain_strict_off.replace(governor=True)).metrics
    without = rrnn.simulate(plain_strict_off.replace(governor=False)).metrics
    assert with_governor["governor"] is not None and without["governor"] is None
    # Measured: 0.04–0.1 m without the governor against ≤ 1e-7 m with it; the top order rides
    # its bound without it (the cascade is clipped), at ≈ 0.8 (the share) with it.
    assert without["contour_error_m"] >= 1000 * with_governor["contour_error_m"], (
        without["contour_error_m"],
        with_governor["contour_error_m"],
    )
    assert without["contour_error_m"] > 1 * MM
    assert state_ratios(without)[N] >= 1 - TOLERANCE
    assert state_ratios(with_governor)[N] < 0.9


# -------------------------------------------------------------------------------- errors


@pytest.mark.parametrize(
    "settings,named",
    [
        ({"bogus": 1}, "bogus"),
        ({"share": 0}, "share"),
        ({"share": 1.5}, "share"),
        ({"min_box": 0}, "min_box"),
        ({"min_box": -0.01}, "min_box"),
        ({"check_samples": 3}, "check_samples"),
    ],
)
def test_bad_governor_settings_raise_naming_the_setting(settings, named):
    value = str(next(iter(settings.values())))
    with pytest.raises(rrnn.RrnnError) as info:
        scenario("square", "const", dt=1e-2, governor=settings).build()
    message = str(info.value)
    assert named in message
    if named != "bogus":
        assert value in message


def test_bad_governor_field_raises():
    with pytest.raises(rrnn.RrnnError, match="governor must be None, True, False or a dict"):
        scenario("square", "const", dt=1e-2, governor="yes").build()


def test_governor_true_with_pinv_re_times_the_path():
    m = rrnn.simulate(scenario("square", "const", dt=1e-2, method="pinv", governor=True)).metrics
    assert m["method"] == "pinv" and not m["strict"]
    assert m["governor"] is not None and not m["governor"]["identity"]
    assert m["end_lag_s"] == m["governor"]["end_lag_s"] > 0
    assert m["contour_error_m"] <= CONTOUR_10MS_M


def test_governor_defaults_off_for_pinv():
    assert scenario("square", "const", dt=1e-2, method="pinv").build().governor is None


# ----------------------------------------------------------------------------------- CLI


def invoke(args):
    result = CliRunner().invoke(main, args, prog_name="rrnn")
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def simulate_json(tmp_path, *extra):
    result = invoke(
        [
            "simulate",
            "--path",
            "square",
            "--timing",
            "const",
            "--json",
            "-q",
            "--out",
            str(tmp_path / "run.mcap"),
            *extra,
        ]
    )
    return json.loads(result.stdout)


@pytest.mark.slow
def test_cli_json_has_the_governor_keys_and_the_switches_change_them(tmp_path):
    default = simulate_json(tmp_path)
    for key in ("contour_error_m", "end_lag_s", "filter_active_steps"):
        assert key in default, key
    assert default["strict"] and default["governor"] is not None
    assert default["end_lag_s"] > 0 and default["contour_error_m"] <= CONTOUR_1MS_M["square"]
    assert default["filter_active_steps"] == 0

    not_strict = simulate_json(tmp_path, "--no-strict")
    assert not not_strict["strict"] and not_strict["governor"] is None  # auto: off
    assert not_strict["end_lag_s"] == 0
    assert not_strict["contour_error_m"] > 100 * default["contour_error_m"]

    no_governor = simulate_json(tmp_path, "--no-governor")
    assert no_governor["strict"] and no_governor["governor"] is None
    assert no_governor["end_lag_s"] == 0
    assert no_governor["contour_error_m"] > 100 * default["contour_error_m"]

    forced = simulate_json(tmp_path, "--no-strict", "--governor")
    assert not forced["strict"] and forced["governor"] is not None
    assert forced["end_lag_s"] == default["end_lag_s"]


@pytest.mark.slow
def test_cli_compare_lists_a_not_strict_row(tmp_path):
    invoke(
        [
            "compare",
            "--path",
            "square",
            "--timing",
            "const",
            "--duration",
            "4",
            "-q",
            "--out",
            str(tmp_path),
        ]
    )
    table = (tmp_path / "metrics.md").read_text()
    rows = [line for line in table.splitlines() if line.startswith("| RRNN N=5, tuned gains")]
    summary = [line.split("|")[1].strip() for line in rows]
    assert "RRNN N=5, tuned gains" in summary
    assert "RRNN N=5, tuned gains, not strict" in summary
    assert summary.index("RRNN N=5, tuned gains") < summary.index(
        "RRNN N=5, tuned gains, not strict"
    )
