"""The metadata of a log against itself and against the data.

A log rewritten with valid CRCs but edited metadata (by hand or by another tool) passes every
byte-level check; these say where its description of the run contradicts itself or the data,
naming the record, field, value and what was expected."""

from __future__ import annotations

import json
import math

import numpy as np

from rrnn import foxglove as fg
from rrnn.jsonutil import json_safe as _json_safe
from rrnn.log.format import RUN_METADATA, SCENARIO_METADATA, LogError
from rrnn.scenarios import Scenario, methods

#: Relative round-off allowed between the recorded sample period and the logged timestamps (and
#: dt): times are sums and products of a few float64s.
_TIME_RTOL = 1e-9
#: Most samples whose desired tool point is compared with the scenario's path.
_PATH_CHECKS = 200


def bad_field(where: str, record: str, field: str, value, expected: str) -> LogError:
    shown = json.dumps(_json_safe(value)) if _jsonable(value) else repr(value)
    if len(shown) > 120:
        shown = shown[:100] + " … " + shown[-12:]
    return LogError(f"{where}: metadata {record!r} field {field!r} is {shown}; expected {expected}")


def _jsonable(value) -> bool:
    try:
        json.dumps(_json_safe(value))
        return True
    except (TypeError, ValueError):
        return False


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_run_record(run: dict, where: str) -> None:
    """Every field of the "rrnn.run" record has the type and range `write` gives it, and the
    fields agree with one another."""
    top_order = len(fg.ORDER_FIELDS) - 1

    def need(key, ok, expected):
        if key not in run:
            raise LogError(
                f"{where}: metadata {RUN_METADATA!r} has no field {key!r} (expected {expected})"
            )
        if not ok(run[key]):
            raise bad_field(where, RUN_METADATA, key, run[key], expected)

    def strings(v):
        return isinstance(v, list) and all(isinstance(x, str) for x in v)

    need("rrnn_version", lambda v: isinstance(v, str), "a version string")
    need("method", lambda v: v in methods(), "one of " + ", ".join(methods()))
    need(
        "orders",
        lambda v: _is_int(v) and 1 <= v <= top_order,
        f"a whole number of orders from 1 to {top_order}",
    )
    need("dt", lambda v: _is_real(v) and v > 0, "the control step in s, a finite number > 0")
    need(
        "top_derivative_order",
        lambda v: _is_int(v) and 1 <= v <= run["orders"],
        f"the controller's top derivative order, a whole number from 1 to orders = {run['orders']}",
    )
    need(
        "bound_order",
        lambda v: _is_int(v) and v == run["orders"],
        f"the orders of the run, {run['orders']}",
    )
    need("n_joints", lambda v: _is_int(v) and v >= 1, "the number of joints, a whole number ≥ 1")
    need(
        "joint_names",
        lambda v: strings(v) and len(v) == run["n_joints"],
        f"a list of n_joints = {run['n_joints']} joint names (strings)",
    )
    need("link_names", strings, "a list of link names (strings)")
    need("base_link", lambda v: isinstance(v, str), "a link name (a string)")
    need("tip_link", lambda v: isinstance(v, str), "a link name (a string)")
    need("has_scenario", lambda v: isinstance(v, bool), "true or false")
    need(
        "precision",
        lambda v: isinstance(v, str) and v in fg.PRECISIONS,
        "one of " + ", ".join(fg.PRECISIONS),
    )
    need(
        "rate_hz",
        lambda v: v is None or (_is_real(v) and v > 0),
        "null (every sample) or the logging rate in Hz, a finite number > 0",
    )
    need(
        "sample_stride",
        lambda v: _is_int(v) and v >= 1 and (run["rate_hz"] is not None or v == 1),
        "a whole number ≥ 1, and 1 when rate_hz is null",
    )
    need(
        "sample_period_s",
        lambda v: _is_real(v) and v > 0,
        "the spacing of the logged samples in s, a finite number > 0",
    )
    period, stride, dt = run["sample_period_s"], run["sample_stride"], run["dt"]
    # period = stride · record_every · dt, record_every a whole number of control steps.
    steps = period / (stride * dt)
    if not (steps >= 1 - _TIME_RTOL and abs(steps - round(steps)) <= _TIME_RTOL * steps):
        raise bad_field(
            where,
            RUN_METADATA,
            "sample_period_s",
            period,
            f"sample_stride · a whole number of control steps of dt = {dt!r} s "
            f"(sample_stride {stride}; the ratio is {steps:.9g})",
        )
    rate = run["rate_hz"]
    if rate is not None and abs(rate * period - 1) > _TIME_RTOL:
        raise bad_field(
            where, RUN_METADATA, "rate_hz", rate, f"1 / sample_period_s = {1 / period:.9g} Hz"
        )


def check_times(t: np.ndarray, run: dict, where: str) -> None:
    """The logged timestamps are finite and spaced by the recorded sample period."""
    if not np.all(np.isfinite(t)):
        raise LogError(
            f"{where}: /joint_state message {int(np.argmin(np.isfinite(t)))} has a "
            "time t that is not finite"
        )
    if len(t) < 2:
        return
    gaps = np.diff(t)
    period = run["sample_period_s"]
    tol = _TIME_RTOL * period + 4 * float(np.spacing(np.max(np.abs(t))))
    worst = int(np.argmax(np.abs(gaps - period)))
    if abs(gaps[worst] - period) > tol:
        raise bad_field(
            where,
            RUN_METADATA,
            "sample_period_s",
            period,
            f"the spacing of the logged times: /joint_state messages {worst} and "
            f"{worst + 1} are {float(gaps[worst])!r} s apart (t = "
            f"{float(t[worst])!r} and {float(t[worst + 1])!r} s)",
        )


def check_metrics(metrics, run: dict, where: str) -> None:
    """The /metrics message describes the same run as the metadata (where it says)."""
    if not isinstance(metrics, dict):
        raise LogError(
            f"{where}: the /metrics message holds {type(metrics).__name__} JSON, not "
            "an object of metrics"
        )
    pairs = (
        ("method", "method"),
        ("orders", "orders"),
        ("dt", "dt_s"),
        ("top_derivative_order", "controller_orders"),
    )
    for key, name in pairs:
        if name in metrics and not _same_value(metrics[name], run[key]):
            raise bad_field(
                where,
                RUN_METADATA,
                key,
                run[key],
                f"{json.dumps(_json_safe(metrics[name]))}, the {name!r} of the /metrics message",
            )
    per_order = metrics.get("per_order")
    if per_order is not None and (
        not isinstance(per_order, list) or len(per_order) != run["orders"] + 1
    ):
        raise bad_field(
            where,
            RUN_METADATA,
            "orders",
            run["orders"],
            f"one less than the {len(per_order) if isinstance(per_order, list) else 0}"
            " orders of the /metrics message's per_order table",
        )


def _same_value(a, b) -> bool:
    """a == b, but True is not 1 and "1" is not 1."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if _is_real(a) and _is_real(b):
        return a == b
    return type(a) is type(b) and a == b


def check_scenario(
    scenario: Scenario, run: dict, lower, upper, t, ee_desired, metrics: dict, where: str
) -> None:
    """The scenario rebuilt from its metadata describes this run: method, orders and dt as
    recorded, its bounds those logged on /bounds, its path through the logged desired tool
    points (at their times, unless a governor may have re-timed it; only up to a reference
    step)."""
    for field, key in (("method", "method"), ("orders", "orders"), ("dt", "dt")):
        if not _same_value(getattr(scenario, field), run[key]):
            raise bad_field(
                where,
                SCENARIO_METADATA,
                field,
                getattr(scenario, field),
                f"{json.dumps(run[key])}, the {key!r} of {RUN_METADATA!r}",
            )
    try:
        limits = scenario.limits()
        path = scenario.make_path()
        retimed = _may_be_retimed(scenario)
    except (TypeError, ValueError) as exc:  # RrnnError is a ValueError
        raise LogError(
            f"{where}: cannot rebuild the scenario from its metadata: {type(exc).__name__}: {exc}"
        ) from None
    for side, logged, rebuilt in (("lower", lower, limits.lower), ("upper", upper, limits.upper)):
        rebuilt = np.asarray(rebuilt, dtype=float)
        if rebuilt.shape != logged.shape or not np.array_equal(rebuilt, logged):
            differ = np.argwhere(rebuilt != logged) if rebuilt.shape == logged.shape else None
            at = ""
            if differ is not None and len(differ):
                k, j = differ[0]
                at = (
                    f" (order {k}, joint {j + 1}: {float(rebuilt[k, j])!r} against "
                    f"{float(logged[k, j])!r} logged)"
                )
            raise bad_field(
                where,
                SCENARIO_METADATA,
                "bounds",
                scenario.to_dict()["bounds"],
                f"the {side} bounds logged on /bounds{at}",
            )
    # A run lasts the path's duration, plus the governor's end lag, rounded up to a step.
    ran, lag = metrics.get("duration_s"), metrics.get("end_lag_s", 0.0)
    if _is_real(ran) and _is_real(lag) and _is_real(scenario.duration):
        planned = scenario.duration + lag
        if not abs(ran - planned) <= scenario.dt * (1 + _TIME_RTOL):
            raise bad_field(
                where,
                SCENARIO_METADATA,
                "duration",
                scenario.duration,
                f"the run's length {ran!r} s less the end lag {lag!r} s of its "
                f"metrics, within one step dt = {scenario.dt!r} s",
            )
    step_time = None if scenario.reference_step is None else float(scenario.reference_step[0])
    usable = np.flatnonzero(t < step_time) if step_time is not None else np.arange(len(t))
    if not len(usable):
        return
    spread = np.linspace(0, len(usable) - 1, min(_PATH_CHECKS, len(usable))).round().astype(int)
    # (np.unique would import numpy.ma, 80 ms of a read)
    picks = usable[spread[np.r_[True, np.diff(spread) > 0]]]
    # float64 points are the path's own values; float32 ones within a float32 step of them.
    exact = run["precision"] != "float32"
    scale = float(np.max(np.abs(ee_desired))) if len(ee_desired) else 1.0
    tol = 1e-9 if exact else 1e-9 + 4 * float(np.finfo(np.float32).eps) * max(1.0, scale)
    if retimed:
        # The governor changes the pace, not the geometry; distance_to measures from the given
        # polyline, which rounded corners leave by at most their measured deviation.
        tol += path.blend_deviation
        checks = [(i, path.distance_to(ee_desired[i]), "from the path") for i in picks]
    else:
        checks = [
            (
                i,
                float(np.linalg.norm(np.asarray(path.sample(float(t[i]))[0]) - ee_desired[i])),
                "from where the path puts it at that time",
            )
            for i in picks
        ]
    i, off, what = max(checks, key=lambda c: c[1] if c[1] == c[1] else math.inf)  # NaN worst
    if not off <= tol:
        fields = {
            k: v
            for k, v in scenario.to_dict().items()
            if k in ("path", "size", "duration", "timing", "waypoints", "q0") and v is not None
        }
        raise LogError(
            f"{where}: metadata {SCENARIO_METADATA!r} describes a path "
            f"({json.dumps(fields)[1:-1]}) that is not the run's: the logged desired "
            f"tool point at t = {float(t[i])!r} s is {off:.3g} m {what} (expected "
            f"within {tol:.3g} m)"
        )


def _may_be_retimed(scenario: Scenario) -> bool:
    """Whether Scenario.build gives this scenario a governor (the desired point then follows
    the path's geometry at its own pace)."""
    wanted = scenario.governor
    if wanted is False:
        return False
    if wanted is not None:
        return True
    config = scenario.controller_config()
    return bool(getattr(config, "structure", None) == "robust" and getattr(config, "strict", False))
