"""rrnn.certify and `rrnn certify`: the seeded generator, the invariants it checks (strict mode
holds every order of every joint inside its bound; a non-strict run on the same cases is caught
and reproduced), the local pool and Dask giving the same summary, and the CI certification of
10 000 cases."""

import copy
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import rrnn
from rrnn import certify as cert
from rrnn.cli.certify import certify
from rrnn.cli.shell import EXIT_VIOLATION


def _strip(summary):
    return {k: v for k, v in summary.items() if k not in cert.TIMING_KEYS}


# ------------------------------------------------------------------------------ generator
def test_same_seed_same_cases_and_another_seed_others():
    a, b = cert.generate(60, 11), cert.generate(60, 11)
    assert json.dumps(a) == json.dumps(b)
    c = cert.generate(60, 12)
    assert json.dumps(a) != json.dumps(c)


def test_a_case_depends_on_its_index_not_on_the_count():
    short, long = cert.generate(10, 4, pool=3), cert.generate(30, 4, pool=3)
    assert json.dumps(short) == json.dumps(long[:10])
    assert json.dumps(cert.generate(5, 4, pool=3, start=10)) == json.dumps(long[10:15])


def test_generator_covers_every_order_step_timing_and_path_within_its_ranges(iiwa):
    cases = cert.generate(300, 1)
    sc = [c["scenario"] for c in cases]
    assert {s["orders"] for s in sc} == set(range(1, 9))
    assert {s["dt"] for s in sc} == {0.5e-3, 1e-3, 2e-3, 5e-3, 10e-3}
    assert {s["timing"] for s in sc} == {"smooth", "sin2", "const"}
    assert {s["path"] for s in sc} == {"circle", "square", "line", "waypoints"}
    lo, hi = iiwa.position_limits
    offsets = []
    for s in sc:
        assert s["controller"]["strict"] is True
        b = s["bounds"]
        assert len(b) == s["orders"] + 1 and all(x > 0 for x in b)
        q0 = np.asarray(s["q0"])
        assert np.all(q0 >= lo) and np.all(q0 <= hi)
        start = q0.copy()
        for j, rad in s["start_offset"].items():
            start[int(j) - 1] += rad
            offsets.append(abs(rad))
        # The start (offset included) is at rest inside the angle bound: inside the viable set.
        assert np.all(np.abs(start) < b[0] * (1 - 1e-3))
        assert cert.MIN_DURATION_S <= s["duration"] <= cert.MAX_DURATION_S
        if s["path"] == "waypoints":
            steps = np.linalg.norm(
                np.diff(np.vstack([np.zeros(3), s["waypoints"]]), axis=0), axis=1
            )
            assert np.all(steps <= cert.SIZE_RANGE_M[1] * (1 + 1e-12))
        else:
            assert cert.SIZE_RANGE_M[0] * (1 - 1e-12) <= s["size"] <= cert.SIZE_RANGE_M[1]
    assert 0 < max(offsets) <= cert.MAX_START_OFFSET_RAD
    assert {s["noise"] for s in sc} == set(cert.NOISE_LEVELS_RAD)
    feasible = [c["feasible_estimate"] for c in cases]
    assert any(feasible) and not all(feasible)


def test_bounds_of_a_pool_span_three_decades_per_order():
    for orders in cert.ORDERS[1:]:
        for dt in cert.STEPS_S:
            lo, hi = cert.tau_range_log10_s(orders, dt)
            assert hi - lo >= 3 - 1e-12 and lo >= math.log10(dt) - 1e-12, (orders, dt, lo, hi)
            sets = np.array([cert.bound_set(0, orders, dt, j) for j in range(400)])
            ratios = sets[:, 2:] / sets[:, 1:-1]  # b_k / b_(k-1) = 1 / τ_k (1/s)
            spread = np.log10(ratios.max(axis=0) / ratios.min(axis=0))
            assert np.all(spread > 2.8), (orders, dt, spread)


#: ViabilityOptions' defaults (cpp/include/rrnn/viability.hpp), with which a strict controller
#: builds its tables.
_TIGHTENING = 1e-6


def _between_samples_slack(b, dt):
    """The slack of the checks by which the table build (make_model in
    cpp/src/viability_sets.cpp, between_samples on) refuses the symmetric bound set b_0..b_N
    (rad, rad/s, …) at step dt (s); refused iff the slack is not > 0. Order k = 1..N−1 is refused
    unless c_k = 1 − t − (h²/8·b_(k+2))/b_k > 0.5 (no excess for k + 2 > N), the angle unless
    its tightening t + (h²/8·b_2)/b_0 is below 1 (the box [−b_0, b_0] scaled by b_0). N = 1
    builds no model."""
    n = len(b) - 1
    if n == 1:
        return math.inf
    slack = 1 - (_TIGHTENING + dt * dt / 8 * b[2] / b[0])
    for k in range(1, n):
        excess = dt * dt / 8 * b[k + 2] if k + 2 <= n else 0.0
        slack = min(slack, 1 - _TIGHTENING - excess / b[k] - 0.5)
    return slack


def _build(b, orders, dt):
    b = np.asarray(b, dtype=float)[:, None]
    return rrnn._core.prepare_viability_tables(rrnn._core.Limits(-b, b), orders, dt)


@pytest.mark.parametrize("side", [-1, 1])
def test_the_between_samples_slack_is_the_table_builds_refusal_on_both_sides_of_it(
    side, tmp_path, monkeypatch
):
    monkeypatch.setenv("RRNN_CACHE_DIR", str(tmp_path))
    dt = 1e-3
    # Order 2 against order 4: τ_3 = τ_4 = τ at 1 ± 1e-3 of the limit τ² = h²/(4 (1 − 2t)).
    tau = dt / 2 / math.sqrt(1 - 2 * _TIGHTENING) * (1 + side * 1e-3)
    b = [1.5, 1.0, 1.0, 1.0 / tau, 1.0 / tau**2]
    # The angle against order 2: h²/8·b_2 at 1 ± 1e-3 of b_0 (1 − t).
    angle = [1.0, 10.0, 8 / dt**2 * (1 - _TIGHTENING) * (1 - side * 1e-3)]
    for bounds, refusal in (
        (b, "cannot be held between samples"),
        (angle, "narrower than their tightening"),
    ):
        assert np.sign(_between_samples_slack(bounds, dt)) == side
        if side < 0:
            with pytest.raises(rrnn.RrnnError, match=refusal):
                _build(bounds, len(bounds) - 1, dt)
        else:
            assert _build(bounds, len(bounds) - 1, dt)["tables"] == 1


def _pool_slacks(seeds):
    return sorted(
        (_between_samples_slack(cert.bound_set(seed, orders, dt, j), dt), seed, orders, dt, j)
        for seed in seeds
        for orders in cert.ORDERS
        for dt in cert.STEPS_S
        for j in range(cert.MAX_POOL)
    )


def test_no_bound_set_of_the_pool_is_refused_by_the_table_build(tmp_path, monkeypatch):
    """Every bound set of the pool (seeds 0..9, every N and h, indices up to MAX_POOL) passes
    the build's between-samples check, and the tables of the few nearest its limit build. A τ_k
    below the sample period let about 1 set in 300 be refused (seed 0, N = 7, h = 0.5 ms, set
    0: its every case a violation)."""
    slacks = _pool_slacks(range(10))
    refused = [s for s in slacks if not s[0] > 0]
    assert not refused, f"{len(refused)} of {len(slacks)} refused, e.g. {refused[:3]}"
    monkeypatch.setenv("RRNN_CACHE_DIR", str(tmp_path))
    for _, seed, orders, dt, j in slacks[:4]:
        assert _build(cert.bound_set(seed, orders, dt, j), orders, dt)["tables"] == 1


def test_every_case_is_a_scenario_that_round_trips_through_json():
    for case in cert.generate(20, 3):
        text = cert.scenario_json(case["scenario"])
        again = rrnn.Scenario.from_dict(json.loads(text))
        assert json.dumps(again.to_dict()) == json.dumps(case["scenario"])


@pytest.mark.parametrize("timing", ["smooth", "sin2", "const"])
def test_path_positions_are_sample_one_by_one_bit_for_bit(timing):
    start = np.array([0.55, 0.05, 0.6])
    paths = [
        rrnn.Path.circle(start, 0.12, 0.7, timing),
        rrnn.Path.square(start, 0.1, 0.9, timing),
        rrnn.Path.line(start, start + [0.0, 0.2, -0.05], 0.4, timing),
        rrnn.Path.waypoints(
            start + np.array([[0, 0, 0], [0, 0.1, 0], [0.02, 0.1, 0.1]]), 0.6, timing
        ),
    ]
    for path in paths:
        # Before the start, both ends, the rest points (corners) and past the end included.
        times = np.concatenate(
            [
                [-0.1],
                np.linspace(0.0, path.duration, 257),
                path.rest_times,
                [path.duration * (1 + 1e-12), 2 * path.duration],
            ]
        )
        one_by_one = np.array([path.sample(t)[0] for t in times])
        batch = path.positions(times)
        assert batch.shape == (len(times), 3)
        assert batch.tobytes() == one_by_one.tobytes(), path.kind
    assert paths[0].positions(np.empty(0)).shape == (0, 3)


def test_the_reach_checks_farthest_distance_is_that_of_the_one_by_one_samples():
    """Scenario's reach check and the generator's redraw compare the farthest of a path's
    samples from the base with the reach; the vectorised distance is the loop's, bit for bit,
    so a case is kept or redrawn (and a path refused) exactly as before."""
    robot = rrnn.Robot.iiwa14()
    base = np.array([p[:3, 3] for p in robot.link_poses(robot.home).values()])[0]
    for case in cert.generate(40, 6):
        path = rrnn.Scenario.from_dict(case["scenario"]).make_path()
        for samples in (cert.REACH_SAMPLES, rrnn.scenarios.REACH_CHECK_SAMPLES):
            times = np.linspace(0.0, path.duration, samples)
            loop = max(float(np.linalg.norm(path.sample(t)[0] - base)) for t in times)
            batch = float(np.max(np.linalg.norm(path.positions(times) - base, axis=1)))
            assert batch == loop


def test_controller_keys_are_equal_only_for_equal_configs():
    """Equal configs share a cached controller; configs that differ anywhere (an array entry in
    its 12th digit, which numpy's 8-digit repr would not show) do not."""

    def config(shares, velocity_rad_s=1.0):
        c = rrnn.Rrnn()
        c.orders, c.reference_shares = 2, shares
        c.limits = rrnn.Limits(
            np.array([[-2.0] * 7, [-velocity_rad_s] * 7, [-50.0] * 7]),
            np.array([[2.0] * 7, [velocity_rad_s] * 7, [50.0] * 7]),
        )
        return c

    key = cert._config_key(config([0.1, 0.2]))
    assert key == cert._config_key(config([0.1, 0.2]))
    assert hash(key) == hash(cert._config_key(config([0.1, 0.2])))
    assert key != cert._config_key(config([0.1 + 1e-12, 0.2]))
    assert key != cert._config_key(config([0.1, 0.2, 0.0]))
    assert key != cert._config_key(config([0.1, 0.2], np.nextafter(1.0, 2.0)))


# -------------------------------------------------------------------------------- runner
def test_a_reused_controller_runs_a_case_exactly_as_a_fresh_one_and_as_rrnn_simulate():
    cases = [c for c in cert.generate(40, 9, pool=1) if c["scenario"]["orders"] in (3, 5)][:6]
    first = [cert.run_case(c) for c in cases]  # builds (or reuses) per bound set
    again = [cert.run_case(c) for c in cases]  # every controller reused
    fresh = [cert.run_case(c, reuse=False) for c in cases]
    for a, b, f, c in zip(first, again, fresh, cases):
        for key in ("ok", "max_ratio", "filter_active_steps", "steps", "max_error_m"):
            assert a[key] == b[key] == f[key], key
        trace = cert.reproduce(c["scenario"])
        ratios = [o["states"]["max_ratio"] for o in trace.metrics["per_order"]]
        assert ratios == a["max_ratio"]
        assert trace.metrics["filter_active_steps"] == a["filter_active_steps"]


def test_a_few_hundred_cases_hold_every_order_of_every_joint():
    summary = cert.certify(300, 21, workers=2)
    assert summary["cases"] == 300
    assert summary["violations"] == 0, [f["problems"] for f in summary["failures"]]
    assert summary["failures"] == []
    assert {o["order"] for o in summary["worst_ratio_per_order"]} == set(range(9))
    for o in summary["worst_ratio_per_order"]:
        assert o["max_ratio"] <= 1 + cert.TOLERANCE
    # The cases reach the bounds: the filter acts, and some order is driven onto its bound.
    assert summary["filter_active_cases"] > 0
    assert max(o["max_ratio"] for o in summary["worst_ratio_per_order"]) > 0.999
    assert math.isfinite(summary["max_tracking_error_m"])


def _violating_non_strict_case(seed=5, search=60):
    """The first generated case that, with the filter turned off, breaks a bound."""
    for case in cert.generate(search, seed):
        broken = copy.deepcopy(case)
        broken["scenario"]["controller"]["strict"] = False
        result = cert.run_case(broken)
        if not result["ok"]:
            return case, broken, result
    raise AssertionError(f"no case of the first {search} breaks a bound without the filter")


def test_a_broken_invariant_is_reported_with_a_reproduction_that_violates_again():
    case, broken, result = _violating_non_strict_case()
    assert cert.run_case(case)["ok"]  # the same case in strict mode holds
    assert any("exceeds its bound" in p for p in result["problems"])
    summary = cert.summarize([cert.accumulate([result])], 1, 5, 1.0)
    assert summary["violations"] == 1
    failure = summary["failures"][0]
    text = cert.scenario_json(failure["scenario"])
    trace = rrnn.simulate(rrnn.Scenario.from_dict(json.loads(text)))
    assert not trace.metrics["within_bounds_states"]
    assert sum(o["states"]["violations_total"] for o in trace.metrics["per_order"]) > 0


def test_a_non_finite_value_is_a_violation():
    case = cert.generate(1, 2)[0]
    result = cert.run_case(case)
    raw = type("Raw", (), {})()
    raw.result, raw.message, raw.steps, raw.filter_active_steps = (
        rrnn._core.Result.Finished,
        "",
        10,
        0,
    )
    n = 7
    orders = case["scenario"]["orders"]
    state = {"available": True, "ratio": [0.5] * n, "max_abs": [0.1] * n, "violations": [0] * n}
    bad = dict(state, max_abs=[float("nan")] + [0.1] * (n - 1))
    raw.metrics = {"states": [state] * orders + [bad], "max_error": 1e-3, "final_error": 1e-3}
    raw.q = raw.error = np.zeros((2, n))
    raw.derivatives = [np.zeros((2, n))]
    limits = rrnn.Scenario.from_dict(case["scenario"]).limits()
    problems = cert._check(raw, limits, dict(result, max_ratio=[None] * (orders + 1)))
    assert any("NaN/Inf" in p for p in problems)
    raw.metrics = dict(raw.metrics, states=[state] * (orders + 1), max_error=float("inf"))
    problems = cert._check(raw, limits, dict(result, max_ratio=[None] * (orders + 1)))
    assert any("max tracking error (m) is not finite" in p for p in problems)


# ---------------------------------------------------------------------------------- Dask
def test_a_dask_local_cluster_gives_the_summary_of_the_local_pool():
    distributed = pytest.importorskip("distributed")
    local = cert.certify(120, 8, workers=2)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = cert.certify(120, 8, scheduler=client)
    assert remote["scheduler"].startswith(("inproc://", "tcp://"))
    assert _strip(remote) == _strip(local)
    assert remote["violations"] == 0


# ----------------------------------------------------------------------------------- CLI
def test_cli_json_has_cases_and_violations_and_exits_0():
    r = CliRunner().invoke(certify, ["--cases", "30", "--seed", "3", "--workers", "1", "--json"])
    assert r.exit_code == 0, r.output
    summary = json.loads(r.output)
    assert summary["cases"] == 30 and summary["violations"] == 0
    assert _strip(summary) == _strip(cert.certify(30, 3, workers=1))


def test_cli_text_summary_exits_1_and_prints_a_reproduction_on_a_violation(monkeypatch):
    _, broken, _ = _violating_non_strict_case()
    monkeypatch.setattr(
        cert, "generate_indices", lambda indices, seed, pool, governor=False: [broken]
    )
    r = CliRunner().invoke(certify, ["--cases", "1", "--workers", "1"])
    assert r.exit_code == EXIT_VIOLATION, r.output
    assert "violations: 1" in r.output
    line = next(x for x in r.output.splitlines() if "reproduce:" in x)
    text = line.split("r'''", 1)[1].rsplit("'''", 1)[0]
    trace = rrnn.simulate(rrnn.Scenario.from_dict(json.loads(text)))
    assert not trace.metrics["within_bounds_states"]


def test_without_dask_only_scheduler_fails_in_one_line_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed → ImportError
    r = CliRunner().invoke(certify, ["--cases", "5", "--scheduler", "tcp://127.0.0.1:1"])
    assert r.exit_code == 2
    assert "rrnn[dask]" in r.output and len(r.output.strip().splitlines()) == 1
    code = (
        "import sys; sys.modules['distributed'] = sys.modules['dask'] = None\n"
        "import rrnn, rrnn.certify, rrnn.cli.certify\n"
        "s = rrnn.certify.certify(8, 1, workers=1)\n"
        "assert s['cases'] == 8 and s['violations'] == 0, s\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


# ----------------------------------------------------------------- CI certification
@pytest.mark.slow
def test_ci_certifies_10000_cases_with_no_violation():
    """The CI certification (issue 9): 10 000 seeded cases on 2 local workers, every order of
    every joint inside its bound at every sample. A few minutes on 2 cores."""
    summary = cert.certify(10_000, 2026, workers=2)
    assert summary["cases"] == 10_000
    assert summary["violations"] == 0, [f["problems"] for f in summary["failures"][:5]]
    assert all(o["max_ratio"] <= 1 + cert.TOLERANCE for o in summary["worst_ratio_per_order"])
    assert summary["filter_active_cases"] > 0
