"""Randomized certification of strict mode: a seeded scenario generator and a runner that checks,
case by case, that every order 0..N of every joint stayed inside its bound at every sample.

A case is a plain `rrnn.Scenario` (its `to_dict()` JSON), so whatever a Scenario gains (a
governor, strict by default, …) flows into certification unchanged, and a failing case is
reproduced with `rrnn.simulate(rrnn.Scenario.from_dict(json.loads(text)))`.

Cost: the viability tables are built per bound set when a strict controller is made (0.01–1 s).
Bound sets are therefore drawn from a seeded pool per (N, h), cases are batched by bound set, and
each worker process (or Dask worker thread) keeps the controllers it built and reuses them: a
controller's `initial_state` restarts its reference and its filters, so a reused controller runs a
case exactly as a fresh one does (tested).

Units: m, s, rad and rad/s^k throughout. docs/certify.md describes the distribution and the
invariants.
"""

from __future__ import annotations

import collections
import dataclasses
import itertools
import json
import math
import os
import threading
import time
from collections.abc import Callable, Iterable

import numpy as np

from rrnn import _core
from rrnn.errors import RrnnError
from rrnn.robot import Robot
from rrnn.scenarios import MAX_ORDERS, PATHS, TIMINGS, Scenario

#: Control steps (s) a case is drawn from.
STEPS_S = (0.5e-3, 1e-3, 2e-3, 5e-3, 10e-3)
ORDERS = tuple(range(1, MAX_ORDERS + 1))
#: Relative excess over a bound that counts as a violation (|x| > b (1 + tol)).
TOLERANCE = 1e-9
#: Path sizes (circle radius, square side, line length, waypoint spacing), m, log-uniform.
SIZE_RANGE_M = (0.02, 0.3)
#: Motion duration, s: at least max(this, 10 h), at most MAX_DURATION_S.
MIN_DURATION_S = 0.05
MAX_DURATION_S = 1.0
#: Duration = (estimated feasible duration) × 10^U(±DURATION_SPREAD_DECADES): below 1 the path
#: needs more than some bound (infeasible), above 1 it should not.
DURATION_SPREAD_DECADES = 0.7
#: Start offsets up to this (rad), on one to three joints of half the cases.
MAX_START_OFFSET_RAD = 0.1
#: Measurement noise σ (rad) on the fed-back θ, one drawn per case.
NOISE_LEVELS_RAD = (0.0, 0.0, 1e-7, 1e-5, 1e-4)
#: The start is drawn as home + U(±START_SPREAD_RAD) per joint, kept inside (1 − START_MARGIN)
#: of the angle bound (the viable set at rest is the angle box less 1e-3 of its half range).
START_SPREAD_RAD = 0.3
START_MARGIN = 0.02
#: Symmetric angle bound (rad), uniform; the upper end is the iiwa's tightest URDF limit (joints
#: 2, 4, 6: ±2.094 rad) so the bound box lies inside every joint's URDF limits.
ANGLE_BOUND_RANGE_RAD = (1.25, 2.09)
#: Velocity bound (rad/s), log-uniform.
VELOCITY_BOUND_RANGE = (0.1, 10.0)
#: b_k = b_(k−1) / τ_k with τ_k (s) log-uniform over TAU_DECADES decades below τ_max =
#: min(TAU_MAX_S, TAU_MAX_STEPS[N]·h): the tables' horizons grow with τ/h, so the slowest chains
#: are capped in steps to keep one table's build below about a second (docs/certify.md).
#: τ_k is never below TAU_MIN_STEPS·h: a sampled controller cannot hold a derivative whose time
#: constant is shorter than a sample, and the table build refuses a set in which h²/8·b_(k+2)
#: reaches half of b_k (about τ_(k+1)·τ_(k+2) <= h²/4); τ >= h keeps that share <= 1/8.
#: TAU_MAX_STEPS >= 10^3 · TAU_MIN_STEPS for every N, so the floor never narrows the 3 decades.
TAU_DECADES = 3.0
TAU_MAX_S = 10**1.5
TAU_MIN_STEPS = 1
TAU_MAX_STEPS = {1: 3000, 2: 3000, 3: 3000, 4: 1000, 5: 1000, 6: 1000, 7: 1000, 8: 1000}
#: Bound sets per (N, h) when the pool size is not given: about one per CASES_PER_BOUND_SET
#: cases, between 1 and MAX_POOL (so 10 000 cases use 4 per (N, h), 160 in all).
CASES_PER_BOUND_SET = 2500
MAX_POOL = 32
#: Lever arm (m) converting path size to joint amplitude in the duration estimate.
LEVER_M = 0.5
#: A case whose path leaves REACH_SHARE of the arm's reach (measured on REACH_SAMPLES samples;
#: Scenario refuses a path beyond the reach) is redrawn, its path scaled by REDRAW_SHRINK per
#: redraw, at most REDRAWS times.
REACH_SHARE = 0.95
REACH_SAMPLES = 64
REDRAW_SHRINK = 0.8
REDRAWS = 30
#: Cases per batch (one task of the process pool or of Dask); a batch shares one bound set.
BATCH_CASES = 25
#: Strict controllers a worker thread keeps (each holds its tables, up to tens of MB).
CONTROLLER_CACHE = 6

#: Why cases run without the reference governor by default: building a governor re-times the
#: path by searching it, which measured 0.01–64 s per case (N = 7, 8 at 1–5 ms the slowest), so
#: 10 000 cases with it do not fit a CI budget; `governor=True` (--governor) certifies with it.
GOVERNOR_NOTE = "planning the governor costs 0.1-4.5 s per case (N = 8 at 0.5 ms the slowest)"
_HAS_GOVERNOR = "governor" in {f.name for f in dataclasses.fields(Scenario)}

_COMBOS = tuple(itertools.product(ORDERS, STEPS_S, TIMINGS, PATHS))


# ------------------------------------------------------------------------------- generator
def pool_size(cases: int) -> int:
    """Bound sets per (N, h) for a run of `cases` cases (see CASES_PER_BOUND_SET)."""
    return int(min(MAX_POOL, max(1, math.ceil(cases / CASES_PER_BOUND_SET))))


def bound_set(seed: int, orders: int, dt: float, index: int) -> list:
    """Bound set `index` of the pool for (N = orders, h = dt): symmetric scalars of orders 0..N
    (rad, rad/s, …, rad/s^N), the same for every joint."""
    seed, index = _seed(seed), _index(index, "bound set index")
    orders, dt = _orders_dt(orders, dt)
    rng = np.random.default_rng([seed, 1, orders, STEPS_S.index(dt), index])
    b = [
        float(rng.uniform(*ANGLE_BOUND_RANGE_RAD)),
        float(10 ** rng.uniform(*np.log10(VELOCITY_BOUND_RANGE))),
    ]
    lo, hi = tau_range_log10_s(orders, dt)
    for _ in range(2, orders + 1):
        tau = 10 ** rng.uniform(lo, hi)
        b.append(b[-1] / tau)
    return b


def tau_range_log10_s(orders: int, dt: float) -> tuple:
    """(log10 τ_min, log10 τ_max), τ in s: the range bound_set draws each τ_k from."""
    hi = math.log10(min(TAU_MAX_S, TAU_MAX_STEPS[orders] * dt))
    return max(hi - TAU_DECADES, math.log10(TAU_MIN_STEPS * dt)), hi


def feasible_duration(kind: str, size: float, bounds: list, waypoints=None) -> float:
    """A rough estimate (s) of the shortest duration whose reference stays inside every bound:
    the path as `segments` sine-like swings of joint amplitude A = size / LEVER_M, each needing
    2π (A / b_k)^(1/k) seconds for order k. Used only to aim durations at both sides of 1."""
    segments, amplitude = 1, size / LEVER_M
    if kind == "square":
        segments = 4
    elif kind == "waypoints" and waypoints is not None:
        steps = np.linalg.norm(np.diff(np.vstack([np.zeros(3), waypoints]), axis=0), axis=1)
        segments, amplitude = len(steps), float(np.mean(steps)) / LEVER_M
    need = max(2 * math.pi * (amplitude / b) ** (1.0 / k) for k, b in enumerate(bounds) if k >= 1)
    return segments * need


def _waypoints(rng, size: float) -> np.ndarray:
    """2–5 points (m, offsets from the start), each a step of size·U(0.3, 1) in a random
    direction of the y–z plane (with a small x component)."""
    points, p = [], np.zeros(3)
    for _ in range(int(rng.integers(2, 6))):
        a = rng.uniform(0, 2 * math.pi)
        step = np.array([0.1 * rng.uniform(-1, 1), math.cos(a), math.sin(a)])
        p = p + size * rng.uniform(0.3, 1.0) * step / np.linalg.norm(step)
        points.append(p.copy())
    return np.array(points)


def _draw(
    rng,
    i: int,
    seed: int,
    robot: Robot,
    orders: int,
    dt: float,
    timing: str,
    kind: str,
    bounds: list,
    shrink: float,
) -> tuple:
    """One draw of a case's start, perturbations, path and duration: (Scenario, estimated
    feasible duration in s). `shrink` scales the path (< 1 on a redraw after a path out of
    reach)."""
    home = robot.home
    limit = (1 - START_MARGIN) * bounds[0]
    q0 = np.clip(home + rng.uniform(-START_SPREAD_RAD, START_SPREAD_RAD, home.size), -limit, limit)
    offset = {}
    if rng.random() < 0.5:
        for joint in rng.choice(home.size, size=int(rng.integers(1, 4)), replace=False):
            rad = rng.uniform(-MAX_START_OFFSET_RAD, MAX_START_OFFSET_RAD)
            rad = float(np.clip(q0[joint] + rad, -limit, limit) - q0[joint])
            if rad != 0.0:
                offset[str(int(joint) + 1)] = rad
    noise = float(NOISE_LEVELS_RAD[int(rng.integers(len(NOISE_LEVELS_RAD)))])
    size = max(SIZE_RANGE_M[0], shrink * float(10 ** rng.uniform(*np.log10(SIZE_RANGE_M))))
    waypoints = _waypoints(rng, size) if kind == "waypoints" else None
    factor = 10 ** rng.uniform(-DURATION_SPREAD_DECADES, DURATION_SPREAD_DECADES)
    shortest = max(MIN_DURATION_S, 10 * dt)
    # A path too long for a short motion at this factor is shrunk (down to the smallest size)
    # rather than stretched, so the case stays cheap.
    while (
        size > SIZE_RANGE_M[0]
        and factor * feasible_duration(kind, size, bounds, waypoints) > MAX_DURATION_S
    ):
        step = max(0.5, SIZE_RANGE_M[0] / size)
        size *= step
        waypoints = None if waypoints is None else waypoints * step
    estimate = feasible_duration(kind, size, bounds, waypoints)
    duration = float(np.clip(factor * estimate, shortest, MAX_DURATION_S))
    scenario = Scenario(
        name=f"certify-{seed}-{i}",
        path=kind,
        size=size,
        waypoints=waypoints,
        timing=timing,
        duration=duration,
        bounds=tuple(bounds),
        orders=orders,
        dt=dt,
        q0=q0,
        controller={"strict": True, "reference_shares": [0.0] * orders},
        start_offset=offset,
        noise=noise,
        seed=i,
        robot=robot,
    )
    return scenario, estimate


def _within_reach(scenario: Scenario, base: np.ndarray, reach: float) -> bool:
    points = scenario.make_path().positions(np.linspace(0.0, scenario.duration, REACH_SAMPLES))
    far = float(np.max(np.linalg.norm(points - base, axis=1)))
    return far <= REACH_SHARE * reach


def _order(seed: int) -> np.ndarray:
    return np.random.default_rng([seed, 0]).permutation(len(_COMBOS))


def _case_rng(seed: int, i: int):
    return np.random.default_rng([seed, 2, i])


def case_key(seed: int, i: int, pool: int, order: np.ndarray | None = None) -> tuple:
    """(N, h, bound set index) of case i, without drawing the rest of it."""
    if order is None:
        seed, i, pool = _seed(seed), _index(i), _pool(pool)
    orders, dt, _, _ = _COMBOS[(_order(seed) if order is None else order)[i % len(_COMBOS)]]
    return orders, dt, int(_case_rng(seed, i).integers(pool))


def generate(
    cases: int, seed: int, pool: int | None = None, start: int = 0, governor: bool = False
) -> list:
    """Cases start .. start + cases − 1 of the run (`cases` in all unless `start` is given):
    a list of dicts {"index", "bound_set", "feasible_estimate", "scenario"} with "scenario" a
    `Scenario.to_dict()`. Deterministic in (seed, index, pool); `pool` defaults to
    pool_size(cases). The (N, h, timing, path) combinations (480) are drawn from a seeded
    permutation, so every value of each appears within a few cases and every combination within
    480. `governor`: False turns the reference governor off in every case (the filter alone is
    certified); True leaves the Scenario's default (on for strict mode), see GOVERNOR_NOTE."""
    cases, seed = _count(cases), _seed(seed)
    start = _index(start, "start (first case index)")
    pool = pool_size(cases) if pool is None else _pool(pool)
    return generate_indices(range(start, start + cases), seed, pool, governor)


#: Largest case count of one run: plan() lists every case before the first one runs, measured
#: at 60 MB (peak, tracemalloc) for 10^6 cases and 3.4 s for 10^5 (2 busy cores), so 10^8
#: cases already need about 6 GB and about an hour of planning.
MAX_CASES = 10**8
#: Largest pool (bound sets per N and h): each set costs one table build per worker meeting it.
MAX_POOL_ARG = 10**6
#: Largest number of local worker processes: each is a Python process with its own tables.
MAX_WORKERS = 256
#: Seeds are those numpy's SeedSequence takes: integers 0 .. 2^64 - 1.
MAX_SEED = 2**64 - 1


def _power_text(n: int) -> str:
    """n as written in a message: 10^8, 2^64 - 1 or plain digits."""
    if n < 10**6:
        return str(n)
    for base in (10, 2):
        for offset in (0, 1):
            e = round(math.log(n + offset, base))
            if base**e == n + offset:
                return f"{base}^{e}" + (" - 1" if offset else "")
    return str(n)


def _integer(value, name: str, low: int, high: int, why: str = "") -> int:
    """`value` as an int in low..high, else RrnnError naming `name`, the value and the range."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, np.integer))
        or not low <= value <= high
    ):
        shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:40] + "…"
        raise RrnnError(f"{name} must be an integer {low}..{_power_text(high)}{why}, got {shown}")
    return int(value)


def _count(cases) -> int:
    return _integer(
        cases,
        "cases",
        1,
        MAX_CASES,
        " (the plan lists every case in memory first, about 60 bytes each)",
    )


def _pool(pool) -> int:
    return _integer(pool, "pool (bound sets per N and h)", 1, MAX_POOL_ARG)


def _seed(seed) -> int:
    return _integer(seed, "seed", 0, MAX_SEED)


def _workers(workers) -> int:
    return _integer(
        workers,
        "workers",
        1,
        MAX_WORKERS,
        " (local processes, each holding its own viability tables)",
    )


def _index(i, name: str = "case index") -> int:
    return _integer(i, name, 0, 2**63 - 1)


def _orders_dt(orders, dt) -> tuple:
    orders = _integer(orders, "orders", 1, MAX_ORDERS)
    if dt not in STEPS_S:
        raise RrnnError(
            f"dt {dt!r} s is not one of the steps certification draws from "
            f"({', '.join(f'{h:g}' for h in STEPS_S)} s)"
        )
    return orders, dt


def _callback(fn, name: str):
    if fn is not None and not callable(fn):
        raise RrnnError(f"{name} must be callable or None, got {type(fn).__name__}")
    return fn


def _flag(value, name: str) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise RrnnError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def generate_indices(indices: Iterable[int], seed: int, pool: int, governor: bool = False) -> list:
    """The cases of the given indices (see generate), drawn where they run: a worker needs only
    (seed, pool, indices), so nothing but indices travels to it."""
    seed, pool, governor = _seed(seed), _pool(pool), _flag(governor, "governor")
    try:
        indices = [_index(i) for i in indices]
    except TypeError:
        raise RrnnError(
            f"indices must be an iterable of case indices, got {type(indices).__name__}"
        ) from None
    order = _order(seed)
    robot = _robot({})
    poses = np.array([p[:3, 3] for p in robot.link_poses(robot.home).values()])
    base = poses[0]
    # The arm's reach as Scenario's plausibility check measures it (the sum of its link lengths).
    reach = float(np.sum(np.linalg.norm(np.diff(poses, axis=0), axis=1)))
    out, pools = [], {}
    for i in indices:
        orders, dt, timing, kind = _COMBOS[order[i % len(_COMBOS)]]
        rng = _case_rng(seed, i)
        j = int(rng.integers(pool))
        # A task's cases share one bound set (plan): drawn once, not once per case.
        if (orders, dt, j) not in pools:
            pools[orders, dt, j] = bound_set(seed, orders, dt, j)
        bounds = pools[orders, dt, j]
        for attempt in range(REDRAWS):
            scenario, estimate = _draw(
                rng, i, seed, robot, orders, dt, timing, kind, bounds, shrink=REDRAW_SHRINK**attempt
            )
            if _within_reach(scenario, base, reach):
                break
        else:
            raise RrnnError(
                f"certify: case {i} found no start from which its path stays within "
                f"{REACH_SHARE:g} of the arm's reach ({REDRAWS} draws)"
            )
        if not governor and _HAS_GOVERNOR:
            scenario = scenario.replace(governor=False)
        out.append(
            {
                "index": int(i),
                "bound_set": [orders, dt, j],
                "feasible_estimate": bool(scenario.duration >= estimate),
                "scenario": scenario.to_dict(),
            }
        )
    return out


# ---------------------------------------------------------------------------------- runner
_local = threading.local()  # per thread: a controller is stateful, Dask may run threads


def _robot(d: dict) -> Robot:
    robots = getattr(_local, "robots", None)
    if robots is None:
        robots = _local.robots = {}
    key = (d.get("urdf"), d.get("tip"))
    if key not in robots:
        robots[key] = Robot.from_urdf(key[0], tip=key[1]) if key[0] else Robot.iiwa14()
    return robots[key]


def _config_key(config) -> tuple:
    """Every field of a controller config, exactly: equal keys build equal controllers."""
    return (type(config),) + tuple((f, _exact(getattr(config, f))) for f in config.fields)


def _exact(value):
    """A hashable stand-in for a config field equal only for equal values: arrays and limits by
    their bytes (a numpy repr rounds to 8 digits and costs tens of us per array), the rest by
    repr (exact for the numbers, strings and bools a config holds)."""
    if isinstance(value, np.ndarray):
        return value.dtype.str, value.shape, value.tobytes()
    if isinstance(value, _core.Limits):
        return "Limits", _exact(np.asarray(value.lower)), _exact(np.asarray(value.upper))
    return repr(value)


def _controller(robot: Robot, config) -> tuple:
    """(controller, built now?) from this thread's cache of built controllers (LRU)."""
    cache = getattr(_local, "controllers", None)
    if cache is None:
        cache = _local.controllers = collections.OrderedDict()
    key = (id(robot), _config_key(config))
    if key in cache:
        cache.move_to_end(key)
        return cache[key], False
    built = config.make(robot._core)
    cache[key] = built
    while len(cache) > CONTROLLER_CACHE:
        cache.popitem(last=False)
    return built, True


def run_case(case: dict, reuse: bool = True) -> dict:
    """Run one case and check its invariants. Returns a plain dict: "index", "ok", "problems"
    (what broke, [] when ok), "orders", "max_ratio" (per order 0..N, the largest |x_k| / b_k
    over joints and samples; None if unbounded), "filter_active_steps", "steps",
    "max_error_m", "build_s" (table build when the controller was made here, else 0), "run_s",
    and "scenario" (the JSON dict that reproduces it)."""
    d = case["scenario"]
    result = {
        "index": case.get("index"),
        "ok": False,
        "problems": [],
        "orders": d["orders"],
        "dt": d["dt"],
        "max_ratio": [None] * (d["orders"] + 1),
        "filter_active_steps": 0,
        "steps": 0,
        "max_error_m": None,
        "build_s": 0.0,
        "run_s": 0.0,
        "feasible_estimate": case.get("feasible_estimate"),
        "scenario": d,
    }
    t0 = time.perf_counter()
    try:
        scenario = Scenario.from_dict(d, robot=_robot(d))
        setup = scenario.build()
        robot, config, path, options = setup.robot, setup.controller, setup.path, setup.options
        # A reference governor re-timing the path, where the scenario asks for one.
        governor = getattr(setup, "governor", None)
        if reuse:
            built, fresh = _controller(robot, config)
        else:
            built, fresh = config.make(robot._core), True
        t1 = time.perf_counter()
        if fresh:
            result["build_s"] = t1 - t0
        raw = (
            _core.simulate(built, path, options)
            if governor is None
            else _core.simulate(built, path, options, None, None, governor)
        )
    except (RrnnError, ValueError) as e:
        result["problems"].append(f"error: {e}")
        result["run_s"] = time.perf_counter() - t0
        return result
    result["run_s"] = time.perf_counter() - t1
    result["problems"] = _check(raw, options.limits, result)
    result["ok"] = not result["problems"]
    return result


def _check(raw, limits, result: dict) -> list:
    problems = []
    if raw.result != _core.Result.Finished:
        problems.append(f"the run stopped: {raw.message}")
        return problems
    m = raw.metrics
    result["steps"] = int(raw.steps)
    result["filter_active_steps"] = int(raw.filter_active_steps)
    result["max_error_m"] = float(m["max_error"])
    # The orders as rows of (orders + 1, n) arrays, tested in a few whole-array operations:
    # numpy's per-call cost, not the data, dominates at 7 joints. (Limits.lower/upper also build
    # a new array on every access.)
    lower, upper = limits.lower, limits.upper
    states = m["states"]
    measured = [k for k, s in enumerate(states) if s["available"]]
    if measured:
        bounded = (np.isfinite(lower) | np.isfinite(upper))[measured]
        ratio = np.array([states[k]["ratio"] for k in measured], dtype=float)
        max_abs = np.array([states[k]["max_abs"] for k in measured], dtype=float)
        over = bounded & (
            (np.array([states[k]["violations"] for k in measured]) > 0) | ~(ratio <= 1 + TOLERANCE)
        )
        finite, any_bounded, any_over = (
            np.isfinite(max_abs).all(axis=1).tolist(),
            bounded.any(axis=1).tolist(),
            over.any(axis=1).tolist(),
        )
        top = np.where(bounded, ratio, -np.inf).max(axis=1)
    row = {k: i for i, k in enumerate(measured)}
    for k, s in enumerate(states):
        if k not in row:
            problems.append(f"order {k} ({_core.order_name(k)}) was not measured from the states")
            continue
        i = row[k]
        if not finite[i]:
            problems.append(f"order {k} ({_core.order_name(k)}): a non-finite value (NaN/Inf)")
        if any_bounded[i]:
            result["max_ratio"][k] = float(top[i])
        for j in np.flatnonzero(over[i]) if any_over[i] else ():
            bound = max(-lower[k][j], upper[k][j])
            problems.append(
                f"joint {j + 1} order {k} ({_core.order_name(k)}): max |x| "
                f"{max_abs[i, j]:.17g} {_core.order_unit(k)} exceeds its bound "
                f"{bound:.17g} by ratio {ratio[i, j]:.17g} on {s['violations'][j]} "
                f"samples (tolerance {TOLERANCE:g} relative)"
            )
    for name, value in (
        ("max tracking error (m)", m["max_error"]),
        ("final tracking error (m)", m["final_error"]),
        ("contour error (m)", m.get("contour_error")),
    ):
        if value is not None and not math.isfinite(value):
            problems.append(f"{name} is not finite: {value}")
    for what in ("q", "error"):
        if not np.isfinite(getattr(raw, what)).all():
            problems.append(f"the trace's {what} holds NaN/Inf")
    if not all(np.isfinite(x).all() for x in raw.derivatives):
        problems.append("the trace's derivatives hold NaN/Inf")
    # The filter without an admissible u: counted once the trace reports it (issue 9).
    infeasible = getattr(raw, "filter_infeasible_steps", None)
    if infeasible is not None and int(infeasible) != 0:
        problems.append(f"the filter found no admissible u (Infeasible) on {int(infeasible)} steps")
    return problems


def plan(
    cases: int, seed: int, pool: int | None = None, size: int = BATCH_CASES, governor: bool = False
) -> list:
    """The run's tasks: {"seed", "pool", "indices"} with up to `size` cases of one bound set
    each (so a task builds at most one table set), the largest groups first."""
    cases, seed, governor = _count(cases), _seed(seed), _flag(governor, "governor")
    pool = pool_size(cases) if pool is None else _pool(pool)
    size = _integer(size, "size (cases per task)", 1, MAX_CASES)
    order = _order(seed)
    groups = collections.defaultdict(list)
    for i in range(cases):
        groups[case_key(seed, i, pool, order)].append(i)
    chunks = sorted(
        ([g[k : k + size] for k in range(0, len(g), size)] for g in groups.values()),
        key=len,
        reverse=True,
    )
    return [
        {"seed": seed, "pool": pool, "indices": c, "governor": bool(governor)}
        for c in itertools.chain.from_iterable(chunks)
    ]


def run_task(task: dict) -> dict:
    """One task of the process pool or of Dask: draw its cases, run them, and return their
    partial summary (see accumulate)."""
    if not isinstance(task, dict) or not {"indices", "seed", "pool"} <= set(task):
        raise RrnnError(
            "a task must be a dict with the keys 'seed', 'pool' and 'indices' (as plan() gives)"
        )
    cases = generate_indices(
        task["indices"], task["seed"], task["pool"], task.get("governor", False)
    )
    return accumulate(run_case(c) for c in cases)


def _empty() -> dict:
    return {
        "cases": 0,
        "worst": [None] * (MAX_ORDERS + 1),
        "below": [None] * (MAX_ORDERS + 1),
        "filter_active_cases": 0,
        "filter_active_steps": 0,
        "steps": 0,
        "feasible_estimate_cases": 0,
        "table_build_s": 0.0,
        "run_s": 0.0,
        "max_tracking_error_m": 0.0,
        "cases_per_orders": {},
        "failures": [],
        "table_builds": {},
    }


def _worse(a, b):
    """The larger [ratio, case index] (the lower index on a tie, so any order gives one)."""
    if a is None or b is None:
        return a if b is None else b
    return a if (a[0], -a[1]) >= (b[0], -b[1]) else b


def accumulate(results: Iterable[dict]) -> dict:
    """A partial summary of some cases' results: small, mergeable (merge), independent of the
    order of the cases. Only failing cases keep their scenario."""
    p = _empty()
    for r in results:
        p["cases"] += 1
        key = str(r["orders"])
        p["cases_per_orders"][key] = p["cases_per_orders"].get(key, 0) + 1
        p["feasible_estimate_cases"] += bool(r.get("feasible_estimate"))
        for k, ratio in enumerate(r["max_ratio"]):
            if ratio is None:
                continue
            p["worst"][k] = _worse(p["worst"][k], [ratio, r["index"]])
            # Orders below a case's top order N are the filter's state, held within 1 − 1e-6 of
            # their bound (docs/viability.md §2); order N is u, clamped onto its bound.
            if k < r["orders"]:
                p["below"][k] = ratio if p["below"][k] is None else max(p["below"][k], ratio)
        p["filter_active_cases"] += r["filter_active_steps"] > 0
        p["filter_active_steps"] += r["filter_active_steps"]
        p["steps"] += r["steps"]
        p["table_build_s"] += r["build_s"]
        if r["build_s"] > 0:
            key = f"N={r['orders']} h={r['dt'] * 1e3:g}ms"
            n, total, worst = p["table_builds"].get(key, (0, 0.0, 0.0))
            p["table_builds"][key] = (n + 1, total + r["build_s"], max(worst, r["build_s"]))
        p["run_s"] += r["run_s"]
        if r["max_error_m"] is not None and math.isfinite(r["max_error_m"]):
            p["max_tracking_error_m"] = max(p["max_tracking_error_m"], r["max_error_m"])
        if not r["ok"]:
            p["failures"].append(
                {"index": r["index"], "problems": r["problems"], "scenario": r["scenario"]}
            )
    return p


def merge(a: dict, b: dict) -> dict:
    """Two partial summaries as one."""
    out = _empty()
    for key in (
        "cases",
        "filter_active_cases",
        "filter_active_steps",
        "steps",
        "feasible_estimate_cases",
        "table_build_s",
        "run_s",
    ):
        out[key] = a[key] + b[key]
    out["max_tracking_error_m"] = max(a["max_tracking_error_m"], b["max_tracking_error_m"])
    out["worst"] = [_worse(x, y) for x, y in zip(a["worst"], b["worst"])]
    out["below"] = [
        y if x is None else x if y is None else max(x, y) for x, y in zip(a["below"], b["below"])
    ]
    out["cases_per_orders"] = dict(a["cases_per_orders"])
    for k, n in b["cases_per_orders"].items():
        out["cases_per_orders"][k] = out["cases_per_orders"].get(k, 0) + n
    out["failures"] = a["failures"] + b["failures"]
    out["table_builds"] = dict(a["table_builds"])
    for k, (n, total, worst) in b["table_builds"].items():
        n0, total0, worst0 = out["table_builds"].get(k, (0, 0.0, 0.0))
        out["table_builds"][k] = (n0 + n, total0 + total, max(worst0, worst))
    return out


def summarize(
    partials: Iterable[dict],
    cases: int,
    seed: int,
    elapsed_s: float,
    workers: int | None = None,
    scheduler: str | None = None,
) -> dict:
    """The run's summary (JSON-ready) from its partial summaries: counts, violations, worst
    ratio per order, filter activity, table build share and a reproduction for every failing
    case (sorted by case index)."""
    p = _empty()
    for part in partials:
        p = merge(p, part)
    failures = sorted(p["failures"], key=lambda f: f["index"])
    return {
        "cases": p["cases"],
        "requested": cases,
        "seed": seed,
        "violations": len(failures),
        # Of those, cases that did not run to the end (a RrnnError building or stepping them).
        "errors": sum(
            any(x.startswith(("error:", "the run stopped")) for x in f["problems"])
            for f in failures
        ),
        "tolerance": TOLERANCE,
        "worst_ratio_per_order": [
            {
                "order": k,
                "name": _core.order_name(k),
                "max_ratio": w[0],
                "case": w[1],
                "max_ratio_below_top": p["below"][k],
            }
            for k, w in enumerate(p["worst"])
            if w is not None
        ],
        "filter_active_cases": p["filter_active_cases"],
        "filter_active_steps": p["filter_active_steps"],
        "steps": p["steps"],
        "feasible_estimate_cases": p["feasible_estimate_cases"],
        "cases_per_orders": {
            k: p["cases_per_orders"][k] for k in sorted(p["cases_per_orders"], key=int)
        },
        "max_tracking_error_m": p["max_tracking_error_m"],
        "table_build_s": p["table_build_s"],
        # Per (N, h): controllers built (each builds its tables), mean and max build time (s).
        "table_builds": {
            k: {"builds": n, "mean_s": total / n, "max_s": worst}
            for k, (n, total, worst) in sorted(p["table_builds"].items())
        },
        "run_s": p["run_s"],
        "elapsed_s": elapsed_s,
        "cases_per_s": p["cases"] / elapsed_s if elapsed_s > 0 else None,
        "workers": workers,
        "scheduler": scheduler,
        "failures": [
            dict(f, reproduce="rrnn.simulate(rrnn.Scenario.from_dict(json.loads(SCENARIO)))")
            for f in failures
        ],
    }


#: Keys of the summary that depend on the machine, not on the cases (left out when two runs'
#: summaries are compared).
TIMING_KEYS = (
    "table_build_s",
    "table_builds",
    "run_s",
    "elapsed_s",
    "cases_per_s",
    "workers",
    "scheduler",
)


def run_local(tasks: list, workers: int, on_batch: Callable[[int], None] | None = None) -> list:
    """Every task's partial summary, on `workers` processes (1: in this process). `on_batch(n)`
    is called with the number of cases each finished task held (for a progress bar).

    The worker processes end with this one, however it ends (SIGKILL included): on Linux the
    kernel sends them SIGKILL when it dies (PR_SET_PDEATHSIG), elsewhere each polls its parent."""
    workers, on_batch = _workers(workers), _callback(on_batch, "on_batch")
    if workers <= 1:
        out = []
        for t in tasks:
            out.append(run_task(t))
            if on_batch:
                on_batch(len(t["indices"]))
        return out
    import concurrent.futures
    import multiprocessing

    # spawn: the parent may hold threads (a progress bar), which fork would copy half-way.
    context = multiprocessing.get_context("spawn")
    out = []
    with concurrent.futures.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_end_with_parent,
        initargs=(os.getpid(),),
    ) as ex:
        futures = {ex.submit(run_task, t): len(t["indices"]) for t in tasks}
        for f in concurrent.futures.as_completed(futures):
            out.append(f.result())
            if on_batch:
                on_batch(futures[f])
    return out


#: How often (s) a worker without PR_SET_PDEATHSIG checks that its parent is alive.
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


def _end_with_parent(parent_pid: int) -> None:
    """Worker initializer: this process ends when `parent_pid` does. The pool's own clean-up
    runs only when the parent can run it; after a SIGKILL a worker would finish its task (and
    the queued ones) first, 10-60 s."""
    import signal

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        armed = libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):  # not Linux
        armed = False
    # The parent may have died before the prctl: then this process was already re-parented.
    if os.getppid() != parent_pid:
        os._exit(1)
    if armed:
        return

    def watch():
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="rrnn-parent-watch", daemon=True).start()


DASK_MISSING = (
    "rrnn certify --scheduler needs Dask: install the optional extra "
    "`pip install rrnn[dask]` (dask[distributed])"
)


def _distributed():
    try:
        import distributed
    except ImportError:
        raise RrnnError(DASK_MISSING) from None
    return distributed


def run_dask(tasks: list, scheduler, on_batch: Callable[[int], None] | None = None) -> list:
    """Every task's partial summary on a Dask distributed cluster: `scheduler` is an address
    ("tcp://host:8786") or a `distributed.Client`. The workers need rrnn installed (same
    version)."""
    distributed = _distributed()
    on_batch = _callback(on_batch, "on_batch")
    own = not isinstance(scheduler, distributed.Client)
    if own and not isinstance(scheduler, str):
        raise RrnnError(
            f"scheduler must be an address such as 'tcp://host:8786' or a "
            f"distributed.Client, got {type(scheduler).__name__}"
        )
    if own:
        client = _connect(distributed, scheduler)
    else:
        client = scheduler
    try:
        futures = client.map(run_task, tasks, pure=False)
        sizes = {f.key: len(t["indices"]) for f, t in zip(futures, tasks)}
        out = []
        for f in distributed.as_completed(futures):
            out.append(f.result())
            if on_batch:
                on_batch(sizes[f.key])
        return out
    finally:
        if own:
            client.close()


def _connect(distributed, address: str):
    """A distributed.Client of the scheduler at `address`; RrnnError naming it if the address is
    malformed or nothing answers there."""
    try:
        return distributed.Client(address)
    except (ValueError, TypeError, OSError, TimeoutError) as exc:  # incl. CommClosedError
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RrnnError(f"cannot connect to the Dask scheduler {address!r}: {reason}") from None


def certify(
    cases: int,
    seed: int,
    workers: int | None = None,
    scheduler=None,
    pool: int | None = None,
    on_batch: Callable[[int], None] | None = None,
    governor: bool = False,
) -> dict:
    """Generate `cases` cases from `seed`, run them (locally on `workers` processes, default the
    CPU count, or on the Dask cluster at `scheduler`) and return the summary."""
    # Every argument is checked before any work (a plan of many cases takes seconds).
    cases, seed, governor = _count(cases), _seed(seed), _flag(governor, "governor")
    pool = None if pool is None else _pool(pool)
    on_batch = _callback(on_batch, "on_batch")
    if scheduler is not None:
        distributed = _distributed()  # the missing extra is reported before any work
        if workers is not None:
            raise RrnnError(
                "workers and scheduler exclude each other: the Dask cluster's workers run the cases"
            )
        if not isinstance(scheduler, (str, distributed.Client)):
            raise RrnnError(
                f"scheduler must be an address such as 'tcp://host:8786' or a "
                f"distributed.Client, got {type(scheduler).__name__}"
            )
    else:
        workers = min(os.cpu_count() or 1, MAX_WORKERS) if workers is None else _workers(workers)
    tasks = plan(cases, seed, pool, governor=governor)
    t0 = time.perf_counter()
    if scheduler is not None:
        results = run_dask(tasks, scheduler, on_batch)
        workers = None
    else:
        results = run_local(tasks, workers, on_batch)
    label = None if scheduler is None else _address(scheduler)
    return summarize(results, cases, seed, time.perf_counter() - t0, workers, label)


def _address(scheduler) -> str:
    if isinstance(scheduler, str):
        return scheduler
    try:
        return scheduler.scheduler.address
    except AttributeError:
        return repr(scheduler)


def reproduce(scenario: dict):
    """Re-run a failing case's scenario the way a user would (a fresh controller, through
    rrnn.simulate) and return its Trace."""
    from rrnn.simulate import simulate

    return simulate(Scenario.from_dict(scenario))


def scenario_json(scenario: dict) -> str:
    """A failing case's scenario as paste-able JSON (non-finite numbers as strings)."""
    return json.dumps(scenario, allow_nan=False, default=_plain)


def _plain(v):
    if hasattr(v, "tolist"):
        return v.tolist()
    raise TypeError(f"not JSON-serialisable: {v!r}")
