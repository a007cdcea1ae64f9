"""The pure simulation core: robot, controller config, path and start in, a `Trace` out. No files,
no plots, no printing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from rrnn import _core
from rrnn.errors import RrnnError
from rrnn.jsonutil import json_safe
from rrnn.robot import Robot
from rrnn.scenarios import Scenario


@dataclass
class Trace:
    """What a run produced. Arrays are sampled every `record_every` control steps.

    Attributes:
        t: (T,) s. q: (T, n) rad.
        derivatives: (K + 1, T, n), row k = θ^(k) in rad/s^k, K = the controller's own top order
            (N for the cascade, 1 for the baselines). Rows below K are the state at t; row K is
            the value commanded over [t, t + dt) (for the RNN baseline, whose velocity is a
            filter state, its value at t + dt).
        ee, ee_desired: (T, 3) tool point and its desired position (m). error: (T,) |ee − ee_d| (m).
        lower, upper: (N + 1, n) bounds of orders 0..N used for the metrics (±inf = none).
        robot: the model the run used. scenario: the recipe, when the run came from one.
        metrics: a plain JSON-serialisable dict (keys in docs/method.md).
    """

    scenario: Scenario | None
    method: str
    orders: int
    dt: float
    t: np.ndarray
    q: np.ndarray
    derivatives: np.ndarray
    ee: np.ndarray
    ee_desired: np.ndarray
    error: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    gains: np.ndarray | None
    metrics: dict = field(default_factory=dict)
    robot: Robot | None = None

    def __post_init__(self):
        if self.robot is None and self.scenario is not None:
            self.robot = self.scenario.robot

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]


def make_controller(robot: Robot, config) -> _core.Controller:
    """The controller `config` (rrnn.Rrnn, rrnn.Pseudoinverse, …) describes, for `robot`: the
    stepping API for users who own their loop (`initial_state`, `step`)."""
    _require_types(robot, config)
    try:
        prepare_tables(config)
    except RrnnError:
        pass  # an invalid config: make() below names what is wrong in the config's own terms
    return config.make(robot._core)


def prepare_tables(config, progress=None) -> dict | None:
    """Fetches or builds the strict filter's viability tables of `config` (a strict robust
    rrnn.Rrnn) without holding the GIL, so that Ctrl-C stays responsive while they are built; the
    controller's constructor then finds them in memory. `progress(fraction)` is called while
    building. Returns what _core.prepare_viability_tables reports, or None for other configs."""
    if not (
        isinstance(config, _core.Rrnn)
        and config.structure == "robust"
        and config.strict
        and config.limits.orders >= config.orders >= 1
    ):
        return None
    return _core.prepare_viability_tables(
        config.limits, config.orders, config.dt, progress=progress
    )


def _require_types(robot, config, path=None) -> None:
    if not isinstance(robot, Robot):
        raise RrnnError(f"robot must be an rrnn.Robot, got {robot!r}")
    if not hasattr(config, "make") or not hasattr(type(config), "method"):
        raise RrnnError(
            f"controller must be a controller config such as rrnn.Rrnn(), got {config!r}"
        )
    if path is not None and not isinstance(path, _core.Path):
        raise RrnnError(f"path must be an rrnn.Path, got {path!r}")


def simulate(
    robot,
    controller: Any = None,
    path: _core.Path | None = None,
    q0=None,
    *,
    duration: float | None = None,
    options: _core.SimulationOptions | None = None,
    progress: _core.Progress | None = None,
    cancel: _core.Cancel | None = None,
    governor: _core.Governor | None = None,
) -> Trace:
    """Run `controller` (a config: rrnn.Rrnn, rrnn.Pseudoinverse, rrnn.ProjectionRnn) on `robot`
    along `path` from rest at `q0` (rad; default: the robot's home). The loop runs in C++.

    `simulate(scenario)` runs a Scenario's recipe (`scenario.build()`).

    What is enforced: the strict robust RRNN (the default) keeps every order 0..N of every joint
    inside its bound at every sample (the viability filter, docs/viability.md), and a Scenario
    re-times its path with the governor where the path's own timing needs more than the bounds.
    Without strict mode the RRNN clamps each order's *target* and the top order N itself, so
    order N always holds its bound and order N−1 holds it within b_N·dt, while orders ≤ N−2 can
    overshoot once a bound is active (docs/method.md §9). The RNN clamps its velocity target to
    the velocity box ∩ the converted angle box; the pseudoinverse enforces nothing. Every order
    0..N is measured.

    `options.limits` are the bounds the metrics use (default: the controller's own). `progress`
    counts control steps while the loop runs; `cancel.set()` (e.g. from a signal handler) stops
    it, and simulate raises KeyboardInterrupt. `governor` (an rrnn.Governor built for `path`)
    feeds the controller the re-timed path instead; a Scenario brings its own. Raises
    rrnn.RrnnError for bad input, including cascade gains check_gains proves unstable (unless
    allow_unstable) and a non-finite state.
    """
    scenario = None
    if isinstance(robot, Scenario):
        scenario = robot
        robot, controller, path, q0, options, governor = scenario.build()
    if controller is None or path is None:
        raise RrnnError("simulate needs a robot, a controller config and a path (or a Scenario)")
    _require_types(robot, controller, path)
    try:
        q0 = robot.home if q0 is None else np.asarray(q0, dtype=float)
    except (TypeError, ValueError):
        raise RrnnError(f"q0 must be joint angles (rad), got {q0!r}") from None
    if options is None:
        options = _core.SimulationOptions()
        limits = getattr(controller, "limits", None)
        options.limits = (
            limits
            if limits is not None and limits.orders >= 1
            else _core.Limits(
                np.full((2, robot.n_joints), -np.inf), np.full((2, robot.n_joints), np.inf)
            )
        )
    options = options.replace(q0=q0)
    if duration is not None:
        options.duration = duration
    built = make_controller(robot, controller)
    if governor is not None and not isinstance(governor, _core.Governor):
        raise RrnnError(f"governor must be an rrnn.Governor, got {governor!r}")
    raw = _core.simulate(built, path, options, progress, cancel, governor)
    if raw.result == _core.Result.Cancelled:
        raise KeyboardInterrupt(raw.message)
    if raw.result != _core.Result.Finished:
        raise RrnnError(f"rrnn: {raw.message}")
    metrics = raw.metrics
    if not (math.isfinite(metrics["max_error"]) and np.isfinite(raw.ee_desired).all()):
        raise RrnnError(
            "rrnn: the tool-point error is not finite: the path leaves the range of floating point"
        )
    info = dict(built.info)
    gains = np.asarray(info["gains"]) if "gains" in info else None
    limits = options.limits
    trace = Trace(
        scenario=scenario,
        method=type(controller).method,
        orders=limits.orders,
        dt=built.dt,
        t=raw.t,
        q=raw.q,
        derivatives=np.stack(raw.derivatives),
        ee=raw.ee,
        ee_desired=raw.ee_desired,
        error=raw.error,
        lower=limits.lower,
        upper=limits.upper,
        gains=gains,
        robot=robot,
    )
    trace.metrics = _metrics(trace, raw, info, built, options)
    trace.metrics["strict"] = (
        isinstance(controller, _core.Rrnn)
        and controller.structure == "robust"
        and controller.strict
    )
    trace.metrics["governor"] = (
        None
        if governor is None
        else {
            "identity": governor.identity,
            "end_lag_s": governor.end_lag,
            "planned_shares": [float(x) for x in governor.planned_shares],
            "pieces": len(governor.pieces),
        }
    )
    return trace


def _metrics(trace: Trace, raw, info: dict, built, options) -> dict:
    m = raw.metrics
    per_order = []
    for k in range(trace.orders + 1):
        per_order.append(
            {
                "order": k,
                "name": _core.order_name(k),
                "unit": _core.order_unit(k),
                "lower": _finite_or_none(trace.lower[k]),
                "upper": _finite_or_none(trace.upper[k]),
                "states": _stats(m["states"][k], trace.lower[k], trace.upper[k]),
                "finite_differences": _stats(
                    m["finite_differences"][k], trace.lower[k], trace.upper[k]
                ),
            }
        )

    def within(kind):
        return all(o[kind]["violations_total"] == 0 for o in per_order if o[kind]["available"])

    return {
        "method": trace.method,
        "controller": repr(built),
        "orders": trace.orders,
        "controller_orders": built.orders,
        "dt_s": trace.dt,
        "duration_s": raw.steps * trace.dt,
        "fd_spacing_s": m["fd_spacing"],
        "max_error_m": m["max_error"],
        "rms_error_m": m["rms_error"],
        "final_error_m": m["final_error"],
        "settle_time_s": m["settle_time"],
        "relay_fraction": m["relay_fraction"],
        "contour_error_m": m["contour_error"],
        "end_lag_s": m["end_lag"],
        "structure": info.get("structure"),
        "pole": json_safe(info.get("pole")),
        "bound_active_steps": int(raw.bound_active_steps),
        "filter_active_steps": int(raw.filter_active_steps),
        "filter_infeasible_steps": int(raw.filter_infeasible_steps),
        "gains": None if trace.gains is None else [float(g) for g in trace.gains],
        "gain_check": json_safe(info.get("gain_check")),
        "within_bounds_states": within("states"),
        "within_bounds_finite_differences": within("finite_differences"),
        "per_order": per_order,
    }


def _stats(s: dict, lower, upper) -> dict:
    """Per joint: `ratio` is None where the joint has no bound at that order (and where a zero
    bound was left, an infinite ratio, which JSON cannot hold; its violations still count);
    `max_ratio` is None when no joint has a bound, or when some ratio is infinite."""
    if not s["available"]:
        return {"available": False}
    bounded = [math.isfinite(lo) or math.isfinite(hi) for lo, hi in zip(lower, upper)]
    ratio = [float(r) if (b and math.isfinite(r)) else None for r, b in zip(s["ratio"], bounded)]
    infinite = any(b and not math.isfinite(r) for r, b in zip(s["ratio"], bounded))
    finite = [r for r in ratio if r is not None]
    return {
        "available": True,
        "max_abs": [float(x) for x in s["max_abs"]],
        "ratio": ratio,
        "max_ratio": max(finite) if finite and not infinite else None,
        "violations": [int(x) for x in s["violations"]],
        "violations_total": int(sum(s["violations"])),
        "violation_time_s": [float(x) for x in s["violation_time"]],
        # Round-off floor of the finite differences (rad/s^k, 0 for states), see simulator.hpp.
        "resolution": [float(x) for x in s["resolution"]],
    }


def _finite_or_none(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in values]
