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
import itertools
import json
import math
import os
import threading
import time
from typing import Callable, Iterable, Optional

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
#: min(TAU_MAX_S, c_N h): the tables' horizons grow with τ/h, so the slowest chains are capped
#: in steps to keep one table's build below about a second (docs/certify.md).
TAU_DECADES = 3.0
TAU_MAX_S = 10 ** 1.5
TAU_MAX_STEPS = {1: 3000, 2: 3000, 3: 3000, 4: 1000, 5: 1000, 6: 400, 7: 400, 8: 400}
#: Bound sets per (N, h) when the pool size is not given: about one per CASES_PER_BOUND_SET
#: cases, between 1 and MAX_POOL (so 10 000 cases use 4 per (N, h), 160 in all).
CASES_PER_BOUND_SET = 2500
MAX_POOL = 32
#: Lever arm (m) converting path size to joint amplitude in the duration estimate.
LEVER_M = 0.5
#: Cases per batch (one task of the process pool or of Dask); a batch shares one bound set.
BATCH_CASES = 25
#: Strict controllers a worker thread keeps (each holds its tables, up to tens of MB).
CONTROLLER_CACHE = 6

_COMBOS = tuple(itertools.product(ORDERS, STEPS_S, TIMINGS, PATHS))


# ------------------------------------------------------------------------------- generator
def pool_size(cases: int) -> int:
    """Bound sets per (N, h) for a run of `cases` cases (see CASES_PER_BOUND_SET)."""
    return int(min(MAX_POOL, max(1, math.ceil(cases / CASES_PER_BOUND_SET))))


def bound_set(seed: int, orders: int, dt: float, index: int) -> list:
    """Bound set `index` of the pool for (N = orders, h = dt): symmetric scalars of orders 0..N
    (rad, rad/s, …, rad/s^N), the same for every joint."""
    rng = np.random.default_rng([seed, 1, orders, STEPS_S.index(dt), index])
    b = [float(rng.uniform(*ANGLE_BOUND_RANGE_RAD)),
         float(10 ** rng.uniform(*np.log10(VELOCITY_BOUND_RANGE)))]
    tau_max = min(TAU_MAX_S, TAU_MAX_STEPS[orders] * dt)
    for _ in range(2, orders + 1):
        tau = 10 ** rng.uniform(math.log10(tau_max) - TAU_DECADES, math.log10(tau_max))
        b.append(b[-1] / tau)
    return b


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


def generate(cases: int, seed: int, pool: Optional[int] = None, start: int = 0) -> list:
    """Cases start .. start + cases − 1 of the run (`cases` in all unless `start` is given):
    a list of dicts {"index", "bound_set", "feasible_estimate", "scenario"} with "scenario" a
    `Scenario.to_dict()`. Deterministic in (seed, index, pool); `pool` defaults to
    pool_size(cases). The (N, h, timing, path) combinations (480) are drawn from a seeded
    permutation, so every value of each appears within a few cases and every combination within
    480."""
    if isinstance(cases, bool) or not isinstance(cases, (int, np.integer)) or cases < 1:
        raise RrnnError(f"cases must be an integer >= 1, got {cases!r}")
    pool = pool_size(cases) if pool is None else int(pool)
    if pool < 1:
        raise RrnnError(f"pool (bound sets per N and h) must be >= 1, got {pool}")
    order = np.random.default_rng([seed, 0]).permutation(len(_COMBOS))
    home = Robot.iiwa14().home
    out = []
    for i in range(start, start + cases):
        orders, dt, timing, kind = _COMBOS[order[i % len(_COMBOS)]]
        rng = np.random.default_rng([seed, 2, i])
        j = int(rng.integers(pool))
        bounds = bound_set(seed, orders, dt, j)
        limit = (1 - START_MARGIN) * bounds[0]
        q0 = np.clip(home + rng.uniform(-START_SPREAD_RAD, START_SPREAD_RAD, home.size),
                     -limit, limit)
        offset = {}
        if rng.random() < 0.5:
            for joint in rng.choice(home.size, size=int(rng.integers(1, 4)), replace=False):
                rad = rng.uniform(-MAX_START_OFFSET_RAD, MAX_START_OFFSET_RAD)
                rad = float(np.clip(q0[joint] + rad, -limit, limit) - q0[joint])
                if rad != 0.0:
                    offset[str(int(joint) + 1)] = rad
        noise = float(NOISE_LEVELS_RAD[int(rng.integers(len(NOISE_LEVELS_RAD)))])
        size = float(10 ** rng.uniform(*np.log10(SIZE_RANGE_M)))
        waypoints = _waypoints(rng, size) if kind == "waypoints" else None
        factor = 10 ** rng.uniform(-DURATION_SPREAD_DECADES, DURATION_SPREAD_DECADES)
        shortest = max(MIN_DURATION_S, 10 * dt)
        # A path too long for a short motion at this factor is shrunk (down to the smallest size)
        # rather than stretched, so the case stays cheap.
        while size > SIZE_RANGE_M[0] and \
                factor * feasible_duration(kind, size, bounds, waypoints) > MAX_DURATION_S:
            shrink = max(0.5, SIZE_RANGE_M[0] / size)
            size *= shrink
            waypoints = None if waypoints is None else waypoints * shrink
        estimate = feasible_duration(kind, size, bounds, waypoints)
        duration = float(np.clip(factor * estimate, shortest, MAX_DURATION_S))
        scenario = Scenario(
            name=f"certify-{seed}-{i}", path=kind, size=size, waypoints=waypoints,
            timing=timing, duration=duration, bounds=tuple(bounds), orders=orders, dt=dt,
            q0=q0, controller={"strict": True, "reference_shares": [0.0] * orders},
            start_offset=offset, noise=noise, seed=i)
        out.append({"index": i, "bound_set": [orders, dt, j],
                    "feasible_estimate": bool(duration >= estimate),
                    "scenario": scenario.to_dict()})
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


def _config_key(config) -> str:
    """Every field of a controller config, as text: equal keys build equal controllers."""
    return repr(type(config)) + repr([(f, repr(getattr(config, f))) for f in config.fields])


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
    result = {"index": case.get("index"), "ok": False, "problems": [], "orders": d["orders"],
              "max_ratio": [None] * (d["orders"] + 1), "filter_active_steps": 0, "steps": 0,
              "max_error_m": None, "build_s": 0.0, "run_s": 0.0,
              "feasible_estimate": case.get("feasible_estimate"), "scenario": d}
    t0 = time.perf_counter()
    try:
        scenario = Scenario.from_dict(d, robot=_robot(d))
        robot, config, path, q0, options = scenario.build()
        if reuse:
            built, fresh = _controller(robot, config)
        else:
            built, fresh = config.make(robot._core), True
        t1 = time.perf_counter()
        if fresh:
            result["build_s"] = t1 - t0
        raw = _core.simulate(built, path, options)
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
    for k, s in enumerate(m["states"]):
        if not s["available"]:
            problems.append(f"order {k} ({_core.order_name(k)}) was not measured from the states")
            continue
        bounded = np.isfinite(limits.lower[k]) | np.isfinite(limits.upper[k])
        ratio = np.asarray(s["ratio"], dtype=float)
        max_abs = np.asarray(s["max_abs"], dtype=float)
        if not np.all(np.isfinite(max_abs)):
            problems.append(f"order {k} ({_core.order_name(k)}): a non-finite value (NaN/Inf)")
        if np.any(bounded):
            result["max_ratio"][k] = float(np.max(ratio[bounded]))
        for j in np.flatnonzero(bounded & ((np.asarray(s["violations"]) > 0)
                                           | ~(ratio <= 1 + TOLERANCE))):
            bound = max(-limits.lower[k][j], limits.upper[k][j])
            problems.append(f"joint {j + 1} order {k} ({_core.order_name(k)}): max |x| "
                            f"{max_abs[j]:.17g} {_core.order_unit(k)} exceeds its bound "
                            f"{bound:.17g} by ratio {ratio[j]:.17g} on {s['violations'][j]} "
                            f"samples (tolerance {TOLERANCE:g} relative)")
    for name, value in (("max tracking error (m)", m["max_error"]),
                        ("final tracking error (m)", m["final_error"]),
                        ("contour error (m)", m.get("contour_error"))):
        if value is not None and not math.isfinite(value):
            problems.append(f"{name} is not finite: {value}")
    for what in ("q", "error"):
        if not np.all(np.isfinite(getattr(raw, what))):
            problems.append(f"the trace's {what} holds NaN/Inf")
    if not all(np.all(np.isfinite(x)) for x in raw.derivatives):
        problems.append("the trace's derivatives hold NaN/Inf")
    # The filter without an admissible u: counted once the trace reports it (issue 9).
    infeasible = getattr(raw, "filter_infeasible_steps", None)
    if infeasible is not None and int(infeasible) != 0:
        problems.append(f"the filter found no admissible u (Infeasible) on {int(infeasible)} "
                        "steps")
    return problems


def run_batch(cases: list) -> list:
    """run_case for each: one task of the process pool or of Dask."""
    return [_slim(run_case(c)) for c in cases]


def _slim(r: dict) -> dict:
    """Only failing cases carry their scenario back (the rest would only cost transfer)."""
    if r["ok"]:
        r = dict(r, scenario=None)
    return r


def batches(cases: list, size: int = BATCH_CASES) -> list:
    """Cases grouped by bound set (so a batch builds at most one table set), `size` at most per
    batch, the batches of different bound sets interleaved so that workers share the load."""
    groups = collections.defaultdict(list)
    for c in cases:
        groups[tuple(c["bound_set"])].append(c)
    chunks = [[g[i:i + size] for i in range(0, len(g), size)] for g in groups.values()]
    # Largest groups first, round robin: a group's chunks go to different workers only when
    # nothing else is left, keeping rebuilds of one table on two workers rare.
    chunks.sort(key=len, reverse=True)
    return [chunk for chunk in itertools.chain.from_iterable(chunks)]


def summarize(results: Iterable[dict], cases: int, seed: int, elapsed_s: float,
              workers: Optional[int] = None, scheduler: Optional[str] = None) -> dict:
    """The run's summary (JSON-ready): counts, violations, worst ratio per order, filter
    activity, table build share and a reproduction for every failing case."""
    results = sorted(results, key=lambda r: r["index"])
    worst = [None] * (MAX_ORDERS + 1)
    worst_case = [None] * (MAX_ORDERS + 1)
    # Orders below a case's top order N are the filter's state, held within 1 − 1e-6 of their
    # bound (docs/viability.md §2); order N is u, clamped onto its bound exactly when active.
    below = [None] * (MAX_ORDERS + 1)
    failures = []
    filter_cases = filter_steps = steps = feasible = 0
    build_s = run_s = 0.0
    max_error = 0.0
    by_orders = collections.Counter()
    for r in results:
        by_orders[r["orders"]] += 1
        feasible += bool(r.get("feasible_estimate"))
        for k, ratio in enumerate(r["max_ratio"]):
            if ratio is not None and (worst[k] is None or ratio > worst[k]):
                worst[k], worst_case[k] = ratio, r["index"]
            if ratio is not None and k < r["orders"] and (below[k] is None or ratio > below[k]):
                below[k] = ratio
        filter_cases += r["filter_active_steps"] > 0
        filter_steps += r["filter_active_steps"]
        steps += r["steps"]
        build_s += r["build_s"]
        run_s += r["run_s"]
        if r["max_error_m"] is not None and math.isfinite(r["max_error_m"]):
            max_error = max(max_error, r["max_error_m"])
        if not r["ok"]:
            failures.append({"index": r["index"], "problems": r["problems"],
                             "scenario": r["scenario"],
                             "reproduce": "rrnn.simulate(rrnn.Scenario.from_dict(json.loads("
                                          "SCENARIO)))"})
    return {
        "cases": len(results),
        "requested": cases,
        "seed": seed,
        "violations": len(failures),
        "tolerance": TOLERANCE,
        "worst_ratio_per_order": [
            {"order": k, "name": _core.order_name(k), "max_ratio": worst[k], "case": worst_case[k],
             "max_ratio_below_top": below[k]}
            for k in range(MAX_ORDERS + 1) if worst[k] is not None],
        "filter_active_cases": filter_cases,
        "filter_active_steps": filter_steps,
        "steps": steps,
        "feasible_estimate_cases": feasible,
        "cases_per_orders": {str(k): by_orders[k] for k in sorted(by_orders)},
        "max_tracking_error_m": max_error,
        "table_build_s": build_s,
        "run_s": run_s,
        "elapsed_s": elapsed_s,
        "cases_per_s": len(results) / elapsed_s if elapsed_s > 0 else None,
        "workers": workers,
        "scheduler": scheduler,
        "failures": failures,
    }


#: Keys of the summary that depend on the machine, not on the cases (left out when two runs'
#: summaries are compared).
TIMING_KEYS = ("table_build_s", "run_s", "elapsed_s", "cases_per_s", "workers", "scheduler")


def run_local(cases: list, workers: int, on_batch: Optional[Callable[[int], None]] = None) -> list:
    """Every case's result, on `workers` processes (1: in this process). `on_batch(n)` is called
    with the number of cases each finished batch held (for a progress bar)."""
    work = batches(cases)
    if workers <= 1:
        out = []
        for b in work:
            out.extend(run_batch(b))
            if on_batch:
                on_batch(len(b))
        return out
    import concurrent.futures
    import multiprocessing
    # spawn: the parent may hold threads (a progress bar), which fork would copy half-way.
    context = multiprocessing.get_context("spawn")
    out = []
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=context) as ex:
        futures = {ex.submit(run_batch, b): len(b) for b in work}
        for f in concurrent.futures.as_completed(futures):
            out.extend(f.result())
            if on_batch:
                on_batch(futures[f])
    return out


DASK_MISSING = ("rrnn certify --scheduler needs Dask: install the optional extra "
                "`pip install rrnn[dask]` (dask[distributed])")


def _distributed():
    try:
        import distributed
    except ImportError:
        raise RrnnError(DASK_MISSING) from None
    return distributed


def run_dask(cases: list, scheduler, on_batch: Optional[Callable[[int], None]] = None) -> list:
    """Every case's result on a Dask distributed cluster: `scheduler` is an address
    ("tcp://host:8786") or a `distributed.Client`. One task per batch; the workers need rrnn
    installed (same version)."""
    distributed = _distributed()
    own = not isinstance(scheduler, distributed.Client)
    client = distributed.Client(scheduler) if own else scheduler
    try:
        work = batches(cases)
        futures = client.map(run_batch, work, pure=False)
        sizes = {f.key: len(b) for f, b in zip(futures, work)}
        out = []
        for f in distributed.as_completed(futures):
            out.extend(f.result())
            if on_batch:
                on_batch(sizes[f.key])
        return out
    finally:
        if own:
            client.close()


def certify(cases: int, seed: int, workers: Optional[int] = None, scheduler=None,
            pool: Optional[int] = None, on_batch: Optional[Callable[[int], None]] = None) -> dict:
    """Generate `cases` cases from `seed`, run them (locally on `workers` processes, default the
    CPU count, or on the Dask cluster at `scheduler`) and return the summary."""
    if scheduler is not None:
        _distributed()  # the missing extra is reported before any work
    generated = generate(cases, seed, pool)
    t0 = time.perf_counter()
    if scheduler is not None:
        results = run_dask(generated, scheduler, on_batch)
        workers = None
    else:
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise RrnnError(f"workers must be >= 1, got {workers}")
        results = run_local(generated, workers, on_batch)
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
