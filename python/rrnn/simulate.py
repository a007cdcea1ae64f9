"""The pure simulation core: a scenario in, a `Trace` out. No files, no plots, no printing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from rrnn import _core
from rrnn.scenarios import LAMBDA_MARGIN, MAX_ORDERS, METHODS, Scenario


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
        metrics: a plain JSON-serialisable dict (see `Trace.metrics` keys in docs/method.md).
    """

    scenario: Scenario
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
    gains: Optional[np.ndarray]
    metrics: dict = field(default_factory=dict)

    @property
    def n_joints(self) -> int:
        return self.q.shape[1]


def simulate(scenario: Scenario, method: str = "rrnn", orders: Optional[int] = None,
             progress: Optional[_core.Progress] = None) -> Trace:
    """Run `method` ("rrnn", "pinv" or "rnn") on `scenario` with N = `orders` (default
    scenario.orders). The control loop runs in C++.

    `progress`, an `rrnn._core.Progress`, counts the control steps done while the loop runs
    (read it from another thread). The bounds of orders 0..N are enforced by the RRNN (orders 0 and 1 by the RNN, none by the
    pseudoinverse) and measured for every method. Raises ValueError / rrnn.RrnnError for bad
    input, including RRNN gains that check_gains proves unstable unless
    scenario.allow_unstable; raises RrnnError if the run produced a non-finite state.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    n_orders = scenario.orders if orders is None else orders
    if not isinstance(n_orders, (int, np.integer)) or not 1 <= n_orders <= MAX_ORDERS:
        raise ValueError(f"orders must be an integer in 1..{MAX_ORDERS}, got {n_orders!r}")
    n_orders = int(n_orders)
    _positive(scenario.dt, "dt (s)")
    _positive(scenario.duration, "duration (s)")
    robot = scenario.robot
    theta0 = np.asarray(scenario.theta0, dtype=float)
    if theta0.shape != (robot.n_joints,):
        raise ValueError(f"theta0 must have shape ({robot.n_joints},), got {theta0.shape}")
    lower, upper = scenario.limits(n_orders)
    path = scenario.make_path()

    gains = None
    report = None
    if method == "rrnn":
        gains = scenario.resolved_gains(n_orders)
        report = scenario.gain_report(n_orders)
        if not report["stable"] and not scenario.allow_unstable:
            raise _core.RrnnError(
                "rrnn: gains proven unstable at dt = {} s (max real part {:.4g} 1/s, discrete "
                "spectral radius {:.6g}); pass allow_unstable to run them anyway. {}".format(
                    scenario.dt, report["max_real_part"], report["spectral_radius"],
                    report["summary"]))
        controller = _core.Controller.rrnn(robot._core, n_orders, gains, lower, upper,
                                           scenario.dt, scenario.kappa, scenario.feedforward)
    elif method == "pinv":
        controller = _core.Controller.pinv(robot._core, scenario.pinv_gain, scenario.dt)
    else:
        controller = _core.Controller.rnn(robot._core, scenario.rnn_gain, scenario.rnn_epsilon,
                                          lower, upper, scenario.dt, scenario.kappa,
                                          scenario.feedforward)

    record_every = scenario.record_every or max(1, round(1e-3 / scenario.dt))
    # Python checked the gains above (to say so before building anything); the C++ simulator
    # checks again for C++ users, with the same margin.
    raw = _core.simulate(controller, path, theta0, lower, upper, scenario.duration,
                         record_every, scenario.fd_spacing, 1e-9, scenario.allow_unstable,
                         LAMBDA_MARGIN, progress)
    if raw["result"] != _core.Result.Finished:
        raise _core.RrnnError(f"rrnn: {raw['message']}")
    if not (math.isfinite(raw["metrics"]["max_error"]) and np.isfinite(raw["ee_desired"]).all()):
        raise _core.RrnnError("rrnn: the tool-point error is not finite: the path (size "
                              f"{scenario.size} m) leaves the range of floating point")

    trace = Trace(scenario=scenario, method=method, orders=n_orders, dt=scenario.dt,
                  t=raw["t"], q=raw["q"], derivatives=np.stack(raw["derivatives"]),
                  ee=raw["ee"], ee_desired=raw["ee_desired"], error=raw["error"],
                  lower=lower, upper=upper, gains=gains)
    trace.metrics = _metrics(trace, raw, report, controller)
    return trace


def _metrics(trace: Trace, raw: dict, report: Optional[dict], controller) -> dict:
    m = raw["metrics"]
    per_order = []
    for k in range(trace.orders + 1):
        entry = {
            "order": k,
            "name": _core.order_name(k),
            "unit": _core.order_unit(k),
            "lower": _finite_or_none(trace.lower[k]),
            "upper": _finite_or_none(trace.upper[k]),
            "states": _stats(m["states"][k], trace.lower[k], trace.upper[k]),
            "finite_differences": _stats(m["finite_differences"][k], trace.lower[k],
                                         trace.upper[k]),
        }
        per_order.append(entry)

    def within(kind):
        return all(o[kind]["violations_total"] == 0 for o in per_order if o[kind]["available"])

    return {
        "method": trace.method,
        "controller": repr(controller),
        "orders": trace.orders,
        "dt_s": trace.dt,
        "duration_s": trace.scenario.duration,
        "fd_spacing_s": m["fd_spacing"],
        "max_error_m": m["max_error"],
        "rms_error_m": m["rms_error"],
        "gains": None if trace.gains is None else [float(g) for g in trace.gains],
        "gain_check": None if report is None else {k: v for k, v in report.items()},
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
    ratio = [r if (b and math.isfinite(r)) else None for r, b in zip(s["ratio"], bounded)]
    infinite = any(b and not math.isfinite(r) for r, b in zip(s["ratio"], bounded))
    finite = [r for r in ratio if r is not None]
    return {
        "available": True,
        "max_abs": list(s["max_abs"]),
        "ratio": ratio,
        "max_ratio": max(finite) if finite and not infinite else None,
        "violations": list(s["violations"]),
        "violations_total": int(sum(s["violations"])),
        "violation_time_s": list(s["violation_time"]),
        # Round-off floor of the finite differences (rad/s^k, 0 for states), see simulator.hpp.
        "resolution": list(s["resolution"]),
    }


def _finite_or_none(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in values]


def _positive(value, what):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a finite number > 0, got {value!r}")
