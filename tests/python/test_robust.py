"""The robust cascade (the default structure): the numbers of issue 8 on the iiwa, N = 5, the
paper's bounds, h = 1 ms unless stated. Each test runs the default preset with one perturbation.

"Every order within its bound" is checked on the states (exact derivatives of the commanded
piecewise polynomial) with the simulator's 1e-9 relative tolerance; "no relay" is the share of
the last 30 % of the steps with the top order at its bound."""

import math

import numpy as np
import pytest

import rrnn
from rrnn import _core

UM = 1e-6


def run(preset="circle", **fields):
    scenario = rrnn.Scenario.preset(preset, **fields)
    trace = rrnn.simulate(scenario)
    assert trace.metrics["structure"] == "robust"
    return trace


def assert_bounds_and_no_relay(trace):
    m = trace.metrics
    assert m["within_bounds_states"], [
        (o["order"], o["states"]["max_ratio"]) for o in m["per_order"]
    ]
    for o in m["per_order"]:
        ratio = o["states"]["max_ratio"]
        assert ratio is None or ratio <= 1 + 1e-9, (o["order"], ratio)
    assert m["relay_fraction"] < 0.05, m["relay_fraction"]


# ------------------------------------------------------------------------------------ gains


@pytest.mark.parametrize("N", range(1, 9))
def test_designed_gains_put_every_pole_at_minus_p(N):
    p = 0.8
    config = rrnn.Rrnn(orders=N, pole=p, limits=rrnn.Limits.symmetric(7, [2.0] + [1.0] * N))
    gains = rrnn.make_controller(rrnn.Robot.iiwa14(), config).info["gains"]
    poly = [1.0]
    prod = 1.0
    for k in reversed(gains):
        prod *= k
        poly.append(prod)
    want = [math.comb(N, m) * p**m for m in range(N + 1)]
    np.testing.assert_allclose(poly, want, rtol=1e-12)


def test_the_pole_is_chosen_from_the_bounds_and_reported():
    tr = run()
    pole = tr.metrics["pole"]
    # The circle's shares make p_lin ≈ 1.12 1/s > p_max = 1: the cap binds (docs/method.md §11).
    assert pole["p"] == 1.0 and pole["binding"] == "p_max"
    assert 1.0 < pole["p_lin"] < 1.3
    np.testing.assert_allclose(pole["shares"], [0.416, 0.456, 0.272, 0.112, 0.107], atol=0.01)
    k = tr.metrics["gains"]
    np.testing.assert_allclose(k, [0.2, 0.5, 1.0, 2.0, 5.0], rtol=1e-12)


# ------------------------------------------------------------------------- exact start


@pytest.mark.parametrize("preset", ["circle", "square"])
def test_exact_start_tracks_to_two_micrometres(preset):
    tr = run(preset)
    assert tr.metrics["max_error_m"] <= 2 * UM, tr.metrics["max_error_m"]
    assert_bounds_and_no_relay(tr)


# ---------------------------------------------------------------------------- start offsets


def test_a_picoradian_start_offset_changes_nothing_measurable():
    exact, offset = run(), run(start_offset={1: 1e-10})
    assert offset.metrics["max_error_m"] <= 2 * UM
    assert abs(offset.metrics["max_error_m"] - exact.metrics["max_error_m"]) <= 2 * UM
    assert_bounds_and_no_relay(offset)


@pytest.mark.parametrize("joint", [1, 3])
def test_a_tenth_of_a_radian_start_offset_converges(joint):
    tr = run(start_offset={joint: 0.1}, duration=30.0)
    m = tr.metrics
    assert m["max_error_m"] > 0.04  # 5–7 cm at the tool: a real start off the path
    assert m["settle_time_s"] <= 16.0, m["settle_time_s"]
    assert m["final_error_m"] <= 1e-9, m["final_error_m"]
    assert_bounds_and_no_relay(tr)


def test_the_finite_difference_angle_starts_where_the_arm_starts():
    # Order 0 at spacing H samples the same angles the states hold (every H-th of them), so
    # its per-joint max |θ| can only fall short of the states' by what the arm moves within one
    # window. A 0.8 rad offset on joint 4 (q0 = -1.2 rad) used to read as θ − offset: 2.05 rad
    # against the ±2 rad bound, a violation the arm never made.
    tr = run(start_offset={4: 0.8}, duration=5.0, governor=False)
    angle = tr.metrics["per_order"][0]
    states = np.asarray(angle["states"]["max_abs"])
    fd = np.asarray(angle["finite_differences"]["max_abs"])
    window_rad = tr.metrics["per_order"][1]["upper"][0] * tr.metrics["fd_spacing_s"]
    assert np.all(fd <= states + 1e-12), (fd, states)
    assert np.all(fd >= states - window_rad), (fd, states)
    assert angle["finite_differences"]["violations_total"] == 0
    assert tr.metrics["within_bounds_finite_differences"]


# ----------------------------------------------------------------------- noise and steps


@pytest.mark.parametrize("sigma,limit_um", [(1e-7, 2.0), (1e-5, 2.0), (1e-4, 10.0)])
def test_measurement_noise(sigma, limit_um):
    tr = run(noise=sigma, seed=7)
    assert tr.metrics["max_error_m"] <= limit_um * UM, tr.metrics["max_error_m"]
    assert_bounds_and_no_relay(tr)


def test_noise_is_seeded():
    a, b = run(noise=1e-5, seed=3), run(noise=1e-5, seed=3)
    assert a.metrics["max_error_m"] == b.metrics["max_error_m"]
    assert run(noise=1e-5, seed=4).metrics["max_error_m"] != a.metrics["max_error_m"]


@pytest.mark.parametrize("when", [0.0005, 7.3, 15.0, 29.9])
@pytest.mark.parametrize("step", [(1e-8, 0, 0), (0, 0, -1e-8)])
def test_a_reference_step_of_ten_nanometres_changes_the_error_by_under_a_tenth_micrometre(
    when, step
):
    base = run().metrics["max_error_m"]
    tr = run(reference_step=(when, step))
    assert abs(tr.metrics["max_error_m"] - base) <= 0.1 * UM + 1e-8, tr.metrics["max_error_m"]
    assert_bounds_and_no_relay(tr)


# ---------------------------------------------------------------- velocity / acceleration jumps


@pytest.mark.parametrize("timing", ["sin2", "const"])
def test_a_jump_at_the_start_is_absorbed_by_46_s(timing):
    tr = run(timing=timing, duration=50.0)
    assert tr.metrics["settle_time_s"] <= 46.0, tr.metrics["settle_time_s"]
    assert_bounds_and_no_relay(tr)


# ------------------------------------------------------------- every order, two step sizes


CASES = [
    (N, preset, timing)
    for N in range(1, 9)
    for preset, timing in (
        ("circle", "smooth"),
        ("circle", "sin2"),
        ("square", "smooth"),
        ("square", "sin2"),
    )
    if (N, preset, timing) != (8, "square", "smooth")
]


def high_order_bounds(preset, N):
    return (tuple(rrnn.Scenario.preset(preset).bounds) + (1.0,) * 3)[: N + 1]  # 6..8: ±1


@pytest.mark.parametrize("N,preset,timing", CASES)
def test_every_order_holds_its_bounds_without_relay(N, preset, timing):
    tr = run(preset, orders=N, timing=timing, bounds=high_order_bounds(preset, N))
    assert_bounds_and_no_relay(tr)
    assert np.all(np.isfinite(tr.q))


def test_finding_n8_needs_a_reference_smoother_than_the_smooth_law_at_corners():
    """The degree-11 smoothstep is C⁵ at rest points (s⁽⁶⁾(0) = 332640): at the square's corners
    θ_d^(7) jumps, so the step mean of θ_d^(8) spikes to far beyond b_8 = 1 and the N = 8 cascade
    relays. A C^N reference (corner blends, issue 9's governor) is what removes it."""
    tr = run(
        "square",
        orders=8,
        timing="smooth",
        bounds=high_order_bounds("square", 8),
        controller={"strict": False},
    )
    assert tr.metrics["relay_fraction"] > 0.05
    assert not tr.metrics["within_bounds_states"]


def test_the_governor_removes_the_n8_corner_relay():
    """The same square with strict mode (the default): the governor stops at each corner with
    s⁽¹…⁸⁾ = 0, so r_d is C⁸ there, and every order holds without the filter acting."""
    tr = run("square", orders=8, timing="smooth", bounds=high_order_bounds("square", 8))
    assert not tr.metrics["governor"]["identity"]
    assert tr.metrics["relay_fraction"] == 0
    assert tr.metrics["within_bounds_states"]
    assert tr.metrics["filter_active_steps"] == 0
    assert tr.metrics["contour_error_m"] < 1e-6, tr.metrics["contour_error_m"]


@pytest.mark.parametrize("preset", ["circle", "square"])
def test_ten_millisecond_steps(preset):
    tr = run(preset, dt=0.01, options={"fd_spacing": 0.01})
    assert_bounds_and_no_relay(tr)
    assert tr.metrics["max_error_m"] < 1e-3, tr.metrics["max_error_m"]


# --------------------------------------------------------------------- the paper's structure


def test_the_paper_structure_stays_selectable_and_fragile():
    """docs/method.md §9: the same picoradian offset sends the paper's structure into its relay."""
    paper = run_paper(start_offset={1: 1e-10})
    assert paper.metrics["structure"] == "paper"
    assert paper.metrics["max_error_m"] > 0.5
    assert paper.metrics["relay_fraction"] > 0.5


def run_paper(**fields):
    return rrnn.simulate(
        rrnn.Scenario.preset("circle", controller={"structure": "paper"}, **fields)
    )


def test_stepping_api_runs_the_robust_cascade():
    robot = rrnn.Robot.iiwa14()
    limits = rrnn.Limits.symmetric(7, rrnn.paper.circle_bounds)
    ctrl = rrnn.make_controller(robot, rrnn.Rrnn(limits=limits, pole=1.0))
    r0 = robot.forward_kinematics(robot.home)[:3, 3]
    path = rrnn.Path.circle(r0, 0.15, 30.0, "smooth")
    state = ctrl.initial_state(robot.home)
    worst = 0.0
    for i in range(2000):
        out = ctrl.step(path.reference(i * 1e-3, 1e-3), state)
        worst = max(worst, float(np.linalg.norm(out.task_error)))
    assert worst < 2 * UM
    with pytest.raises(rrnn.RrnnError, match="step"):
        ctrl.step(rrnn.TaskReference(position=r0), state)  # no derivatives: order 1 < N + 1
    assert _core.Rrnn().structure == "robust"


def test_the_null_space_term_keeps_an_avoidable_angle_bound_away():
    """|θ| ≤ 1.25 rad on the circle: the elbow (joint 4, home −1.2 rad) would reach it. Without
    the null-space term the cascade's Ω1 clamp holds it at millimetres of error; centring joint 4
    on −1.0 rad in the reference's null space avoids the bound, and no clamp ever acts."""
    bounds = (1.25,) + tuple(rrnn.paper.circle_bounds[1:])
    clamped = run(bounds=bounds, controller={"strict": False})
    assert clamped.metrics["bound_active_steps"] > 0
    assert clamped.metrics["max_error_m"] > 1e-3
    target = rrnn.Robot.iiwa14().home.copy()
    target[3] = -1.0
    avoided = run(
        bounds=bounds, controller={"null_gain": 0.02, "null_target": list(target), "strict": False}
    )
    assert avoided.metrics["bound_active_steps"] == 0
    assert avoided.metrics["max_error_m"] <= 2 * UM, avoided.metrics["max_error_m"]
    assert_bounds_and_no_relay(avoided)
    assert_bounds_and_no_relay(clamped)


ANGLE_125 = (1.25,) + tuple(rrnn.paper.circle_bounds[1:])


def test_strict_filter_alone_holds_the_approached_angle_bound():
    """|θ| ≤ 1.25 rad on the circle, the filter without the governor: it holds every order of
    every joint inside its bound (the elbow's reference comes within 4 mrad of it, and leaves the
    filter's viable sets on the way there, so the filter acts)."""
    tr = run(bounds=ANGLE_125, governor=False)
    assert tr.metrics["filter_active_steps"] > 0
    assert tr.metrics["filter_infeasible_steps"] == 0
    for o in tr.metrics["per_order"]:
        assert o["states"]["max_ratio"] <= 1.0, (o["order"], o["states"]["max_ratio"])


def test_strict_mode_ends_on_the_path_near_the_approached_angle_bound():
    """The same circle in strict mode as it is by default (with the governor): the reference's
    states leave the filter's viable sets near the bound, so the governor does not pass the
    path through but slows it until they stay inside; the filter then never acts, every order
    holds, the tool stays on the path and ends on it (issue 9: final error ≤ 1e-9 m). Only the
    stretch near the bound is slowed (one speed for the whole circle: 84 s of lag; measured
    with the slowdown: 22.9 s)."""
    tr = run(bounds=ANGLE_125)
    m = tr.metrics
    assert not m["governor"]["identity"]
    assert 0 < m["end_lag_s"] < 30.0, m["end_lag_s"]
    assert m["filter_active_steps"] == 0
    assert m["filter_infeasible_steps"] == 0
    assert m["final_error_m"] <= 1e-9, m["final_error_m"]
    assert m["contour_error_m"] <= 1e-8, m["contour_error_m"]
    for o in m["per_order"]:
        assert o["states"]["max_ratio"] <= 1.0, (o["order"], o["states"]["max_ratio"])


def test_a_reference_that_crosses_the_angle_bound_is_refused_and_the_filter_still_holds():
    """|θ| ≤ 1.24 rad: the elbow's reference itself goes 6 mrad past the bound, so no speed
    keeps it viable and the tool would leave the path there. The governor refuses the run before
    it starts, naming the place, the joint and the bound (it used to leave the bound to the
    filter and let the tool leave the path by 10.8 mm without a word). Forced to run without the
    governor, the filter still holds every order."""
    bounds = (1.24,) + ANGLE_125[1:]
    with pytest.raises(rrnn.RrnnError, match=r"path time t = .* joint 4 .* angle bound -1.24 rad"):
        run(bounds=bounds)
    m = run(bounds=bounds, governor=False).metrics
    assert m["governor"] is None
    assert m["filter_active_steps"] > 0 and m["filter_infeasible_steps"] == 0
    for o in m["per_order"]:
        assert o["states"]["max_ratio"] <= 1.0, (o["order"], o["states"]["max_ratio"])


@pytest.mark.parametrize("preset", ["circle", "square", "line", "waypoints"])
def test_the_joint_reference_stays_on_every_preset_path(preset):
    setup = rrnn.Scenario.preset(preset).build()
    profile = _core.profile_reference(
        setup.robot._core,
        setup.path,
        setup.q0,
        setup.options.limits,
        setup.controller.orders,
        setup.controller.dt,
        setup.controller.ik_gain,
    )
    assert profile["max_task_error_m"] <= 1e-9, profile["max_task_error_m"]


# ---------------------------------------------------------------------- strict (the default)


def test_strict_mode_is_the_default_and_bit_identical_where_nothing_is_active():
    strict, plain = run(), run(controller={"strict": False})
    assert strict.metrics["strict"] and not plain.metrics["strict"]
    assert strict.metrics["governor"]["identity"]
    assert strict.metrics["filter_active_steps"] == 0
    np.testing.assert_array_equal(strict.q, plain.q)
    np.testing.assert_array_equal(strict.derivatives, plain.derivatives)


def test_strict_mode_holds_every_order_of_an_infeasible_reference():
    """The circle at twice the speed needs more than the bounds: without the filter the clipped
    targets let the lower orders overshoot 8×; with it every order of every joint stays inside
    its bound at every sample (the reference is clipped, not re-timed — no governor here —: the
    error is large)."""
    fast = dict(duration=15.0, governor=False)
    plain = run(controller={"strict": False}, **fast)
    assert not plain.metrics["within_bounds_states"]
    strict = run(controller={"strict": True}, **fast)
    assert strict.metrics["filter_active_steps"] > 0
    assert strict.metrics["within_bounds_states"]
    for o in strict.metrics["per_order"]:
        assert o["states"]["max_ratio"] <= 1 + 1e-9, (o["order"], o["states"]["max_ratio"])


def test_strict_mode_needs_the_robust_structure():
    with pytest.raises(rrnn.RrnnError, match="strict mode"):
        rrnn.simulate(
            rrnn.Scenario.preset("circle", controller={"strict": True, "structure": "paper"})
        )
