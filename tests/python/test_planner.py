"""The planner's front half (issue 18, items 1 and 4): corners rounded within a tolerance so that
a dense polyline runs without stopping at its samples, and paths the arm cannot follow refused
before the run, in one line that names where on the path and why.

The iiwa, N = 5, the paper's circle bounds, the default strict robust RRNN with its governor."""

import numpy as np
import pytest
from click.testing import CliRunner

import rrnn
from rrnn import _core
from rrnn.cli import main
from rrnn.scenarios import DEFAULT_BLEND_M, Scenario

TOLERANCE = 1e-9  # relative, as the simulator counts violations
FIXTURES = __import__("pathlib").Path(__file__).resolve().parents[1] / "fixtures"


def arc(n, radius=0.065, angle=2.0, noise=0.0, seed=0):
    """n points (offsets from the start, m) on an arc in the y-z plane: 0.13 m of a smooth curve
    sampled as a polyline, as a CAM or vision program would hand it over."""
    phi = np.linspace(0.0, angle, n)
    pts = np.stack([np.zeros(n), radius * (np.cos(phi) - 1.0), radius * np.sin(phi)], axis=1)
    if noise:
        pts[1:-1] += np.random.default_rng(seed).uniform(-noise, noise, (n - 2, 3))
    return pts


def arc_scenario(n, **fields):
    return Scenario(
        name="arc",
        path="waypoints",
        waypoints=arc(n),
        duration=6.7,
        bounds=tuple(_core.paper.circle_bounds),
        **fields,
    )


def ratios(metrics):
    return {o["order"]: o["states"]["max_ratio"] for o in metrics["per_order"]}


# ------------------------------------------------------------------------------ blending


@pytest.mark.parametrize("n", [200, 300])
def test_a_dense_arc_runs_without_stopping_at_its_samples(n):
    sc = arc_scenario(n)
    path = sc.make_path()
    assert path.blend == DEFAULT_BLEND_M
    assert path.rest_times == [0.0, sc.duration]  # no stop at any of the n - 2 samples
    assert path.blended_corners > 0
    m = rrnn.simulate(sc).metrics
    for k, r in ratios(m).items():
        assert r is not None and r <= 1 + TOLERANCE, (k, r)
    assert m["filter_active_steps"] == 0
    # Stopping at every sample ran the 6.7 s arc for 562 s (300 points); blended it is one piece.
    assert m["governor"]["pieces"] == 1
    assert m["end_lag_s"] < 2 * sc.duration
    # The contour error counts against the given polyline: the tolerance plus the tracking.
    assert m["contour_error_m"] <= DEFAULT_BLEND_M + 1e-6


def test_every_point_of_a_rounded_noisy_polyline_lies_within_the_tolerance():
    for blend in (2e-4, 1e-3, 5e-3):
        pts = arc(500, noise=0.3 * blend, seed=3)
        r0 = np.array([0.69, 0.0, 0.5])
        rounded = _core.Path.waypoints(r0 + pts, 6.7, "smooth", blend)
        exact = _core.Path.waypoints(r0 + pts, 6.7, "smooth")
        samples = rounded.positions(np.linspace(0.0, 6.7, 40001))
        worst = max(exact.distance_to(p) for p in samples)
        assert worst <= blend
        assert rounded.blend_deviation <= blend
        assert len(rounded.rest_times) == 2
        assert np.array_equal(samples[0], r0 + pts[0]) and np.array_equal(samples[-1], r0 + pts[-1])


def test_blend_zero_stops_exactly_at_every_waypoint():
    sc = arc_scenario(12, blend=0.0)
    path = sc.make_path()
    assert path.blend == 0.0 and path.blended_corners == 0
    assert len(path.rest_times) == 12
    for t in path.rest_times:
        _, v = path.sample(t)
        assert np.linalg.norm(v) == 0.0


def test_the_square_given_as_waypoints_keeps_its_exact_corners():
    # 90 degree corners between 0.2 m sides stay stops under any tolerance.
    sc = Scenario.preset("waypoints", blend=5e-3)
    assert (
        sc.make_path().rest_times == Scenario.preset("waypoints", blend=0.0).make_path().rest_times
    )


@pytest.mark.parametrize("blend", [-1e-3, float("nan"), float("inf"), "1mm", True])
def test_a_bad_blend_is_refused(blend):
    with pytest.raises(rrnn.RrnnError, match="blend"):
        arc_scenario(10, blend=blend).make_path()


def test_only_a_waypoints_path_takes_a_blend():
    with pytest.raises(rrnn.RrnnError, match="only a waypoints path"):
        Scenario.preset("circle", blend=1e-3).make_path()
    assert Scenario.preset("circle", blend=0.0).make_path().blend == 0.0


def test_a_scenario_written_before_blending_replays_with_exact_stops():
    d = arc_scenario(12).to_dict()
    del d["blend"]
    assert Scenario.from_dict(d).blend_m() == 0.0


# ------------------------------------------------------------------------------ refusals


def paper_bounds(angle=None):
    b = list(_core.paper.circle_bounds)
    if angle is not None:
        b[0] = angle
    return tuple(b)


REFUSED = {
    # The elbow's reference swings past a tightened angle bound on the paper's circle.
    "angle bound": (
        dict(path="circle", bounds=paper_bounds(1.21)),
        ["path time t = ", "tool at (", "joint 4", "angle bound -1.21 rad"],
    ),
    # A line across the base: joint 4 would have to fold past its bound.
    "folded": (
        dict(path="waypoints", waypoints=np.array([[-0.69, 0.0, 0.0]]), duration=10.0),
        ["joint 4", "angle bound -2 rad"],
    ),
    # A line to the edge of the workspace: the arm stretched out, the reference leaves the path.
    "stretched": (
        dict(path="waypoints", waypoints=np.array([[0.5, 0.0, 0.0]]), duration=10.0),
        ["path time t = ", "tool at ("],
    ),
    # The prismatic fixture: a line it cannot follow at 10 ms (it used to run 1200 s and fail).
    "prismatic": (
        dict(path="line", urdf=str(FIXTURES / "prismatic4.urdf"), timing="sin2", dt=0.01, orders=5),
        ["path time t = ", "tool at ("],
    ),
}


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_a_path_the_arm_cannot_follow_is_refused_before_the_run(case):
    fields, parts = REFUSED[case]
    with pytest.raises(rrnn.RrnnError) as info:
        Scenario(name=case, **fields).build()
    message = str(info.value)
    assert "\n" not in message
    for part in parts:
        assert part in message, (part, message)


def test_the_cli_refuses_in_one_line_with_exit_2_and_writes_nothing(tmp_path):
    out = tmp_path / "run.mcap"
    result = CliRunner().invoke(
        main,
        [
            "simulate",
            "--path",
            "circle",
            "--limits",
            str(write_limits(tmp_path, 1.21)),
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 2, result.output
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and "joint 4" in lines[0] and "path time" in lines[0], result.output
    assert not out.exists() and list(tmp_path.iterdir()) == [tmp_path / "limits.yaml"]


def write_limits(tmp_path, angle):
    b = list(_core.paper.circle_bounds)
    b[0] = angle
    p = tmp_path / "limits.yaml"
    p.write_text("orders:\n" + "".join(f"  {k}: {v!r}\n" for k, v in enumerate(b)))
    return p


def governor(path="circle", **settings):
    sc = Scenario.preset(path, timing="sin2")
    robot, config, p, q0, options, _ = sc.build()
    return _core.Governor(robot._core, p, q0, sc.limits(), sc.orders, sc.dt, **settings)


def test_a_plan_longer_than_its_cap_is_refused_naming_its_slowest_stretch():
    assert governor("square").end_lag > 0  # sin2 corners are re-timed: the plan is longer
    with pytest.raises(rrnn.RrnnError, match=r"plan would take .* more than 1 x .* slowest"):
        governor("square", max_plan_ratio=1.0, max_plan_extra=0.0)
    # Within the slack (a path of a fraction of a second needs its ramps' seconds): planned.
    assert governor("square", max_plan_ratio=1.0, max_plan_extra=5.0).end_lag > 0


def test_a_path_nearer_a_singularity_than_the_floor_is_refused():
    # The circle's smallest singular value is about 0.27 m/rad at the start.
    with pytest.raises(rrnn.RrnnError, match="smallest singular value falls to"):
        governor("circle", min_singular_value=0.5)
    assert governor("circle", min_singular_value=0.01).end_time > 0


@pytest.mark.parametrize(
    "name,value",
    [
        ("min_singular_value", 0.0),
        ("max_ik_error", -1.0),
        ("max_plan_ratio", 0.5),
        ("max_plan_ratio", float("nan")),
        ("max_plan_extra", -1.0),
    ],
)
def test_the_refusal_settings_are_range_checked(name, value):
    with pytest.raises(rrnn.RrnnError, match=name):
        governor("circle", **{name: value})


def test_the_plan_is_made_for_the_reference_the_controller_runs():
    """|θ| ≤ 1.25 rad on the circle with the reference's null-space centring on (null_gain,
    centred on the middle of the joint limits): the centring bends the elbow into its bound.
    The governor now profiles that same reference and refuses the run; it used to plan the
    null_gain = 0 slowdown for a reference the controller did not run. Without the governor the
    controller's own reference does cross the bound: the filter has to act."""
    bounds = paper_bounds(1.25)
    plain = Scenario.preset("circle", bounds=bounds).build().governor
    assert plain is not None and plain.end_lag > 0  # planned, slowed near the bound
    centred = Scenario.preset("circle", bounds=bounds, controller={"null_gain": 0.05})
    with pytest.raises(rrnn.RrnnError, match=r"joint 4 .* angle bound -1.25 rad"):
        centred.build()
    m = rrnn.simulate(centred.replace(governor=False)).metrics
    assert m["filter_active_steps"] > 0
    for k, r in ratios(m).items():
        assert r <= 1 + TOLERANCE, (k, r)


@pytest.mark.parametrize(
    "fields,field",
    [
        (dict(dt=1e-300), "dt"),
        (dict(dt=1e-9), "dt"),
        (dict(duration=1e12), "duration"),
        (dict(duration=3e5), "duration"),
    ],
)
def test_a_run_too_long_to_hold_is_refused_naming_its_field(fields, field):
    # 1e-300 s used to fail in a pybind cast, 1e12 s in std::bad_alloc; 3e5 s at 1 ms would need
    # a 100 GB profile for the governor.
    with pytest.raises(rrnn.RrnnError, match="shorter duration or a larger dt") as info:
        Scenario.preset("line", **fields).build()
    assert info.value.field == field
