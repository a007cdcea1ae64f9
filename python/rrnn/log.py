"""MCAP logs of a simulation that Foxglove opens directly, and that `read` turns back into a Trace.

The channels, schemas and message layout are described in `rrnn.foxglove` (protobuf messages,
simulated time). The file is written by the foxglove-sdk's compiled MCAP writer (zstd chunks,
chunk / data-section / summary / attachment CRCs) and read back by a verifying reader here.

Metadata records: "rrnn.scenario" (every Scenario parameter, each value JSON text) and "rrnn.run"
(rrnn version, method, orders, dt, the message layout, the logging rates and the SHA-256 of the
URDF, each value JSON text). Attachment "robot.urdf" (application/xml): the URDF the run used.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import pathlib
import struct
import zlib
from typing import Callable, Optional

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from rrnn import _core, files
from rrnn import foxglove as fg
from rrnn.errors import InputFileError
from rrnn.jsonutil import json_safe as _json_safe
from rrnn.robot import Robot
from rrnn.scenarios import Scenario, methods
from rrnn.simulate import Trace

SCENARIO_METADATA = "rrnn.scenario"
RUN_METADATA = "rrnn.run"
URDF_ATTACHMENT = "robot.urdf"
#: Version of the channel layout; read refuses other versions with a clear message.
LOG_FORMAT = 2
#: Target uncompressed size (bytes) of an MCAP chunk.
CHUNK_SIZE = 16 << 20
#: Messages between two progress callbacks (the 40 s square has ~82 000).
_PROGRESS_EVERY = 1024


class LogError(InputFileError):
    """A log cannot be written or read: the message names the file and what is wrong where."""


# ------------------------------------------------------------------------------------- writing
def write(trace: Trace, path, *, rate_hz: Optional[float] = None,
          progress: Optional[Callable[[float], None]] = None,
          compression: Optional[str] = "zstd", precision: str = "mixed") -> pathlib.Path:
    """Write `trace` as an MCAP log at `path` and return the path.

    rate_hz: logging rate (Hz) of /joint_state and /tool. None = every sample of the trace.
    Otherwise every k-th sample is kept, k = 1 / (rate_hz · Δt), Δt being the trace's sample
    spacing (s): the rate must be the sample rate 1/Δt divided by a whole number k, and k · Δt
    at most the run's span, so two samples or more are logged (rrnn.foxglove.check_log_rate;
    any other rate is refused with the nearest exact ones rather than silently rounded). /tf is
    decimated further, to at most rrnn.foxglove.TF_MAX_RATE_HZ. `read` reproduces the trace at
    the logged rate.

    progress: called with the fraction (0..1) of the messages written, about every 1000
    messages, and with 1.0 once the file is in place.

    compression: "zstd" (default), "lz4" or None, for the MCAP chunks.

    precision: how /joint_state and /tool store their values (rrnn.foxglove.PRECISIONS; t,
    bounds and metrics are always exact):
      "mixed" (default): joint positions (order 0) and tool points (actual, desired) exact in
        float64; the derivatives (orders >= 1) and error_norm in float32, rounded toward zero,
        i.e. within one float32 step (relative 2**-23 ≈ 1.2e-7) of the exact value and never
        farther from 0, so a derivative within its bounds stays within them. The 40 s square:
        15.2 MB in float64 → 8.5 MB. A run with a derivative beyond float32's range (±3.4e38, a
        diverged run) is written in float64 instead; the metadata records which.
      "float64": every value exact (the 40 s square: 15.2 MB).
      "float32": positions and tool points in float32 too (~7 significant digits, so a
        micrometre error of a 1 m tool position is rounded by ~0.06 µm).
    `read` returns exactly the values stored, float32 ones converted to float64.

    The file is written through `rrnn.files.atomic_output`: a temporary `.rrnn-<8 hex>.tmp` next
    to `path`, renamed into place once complete, so an exception or interrupt (KeyboardInterrupt
    too) leaves neither the temporary file nor a truncated `path` behind (an existing `path` is
    left as it was); stale temporary files of that pattern are removed first.

    Raises rrnn.RrnnError (a ValueError) if the directory does not exist or is not writable or
    `path` is a directory, device, pipe or socket; LogError for a bad rate_hz, compression or
    precision, an empty trace, or (precision "float32") a value beyond float32's range.
    """
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    target = files.check_target(path, "log")
    codecs = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4, None: None}
    if compression not in codecs:
        raise LogError(f"compression must be 'zstd', 'lz4' or None, got {compression!r}")
    try:
        stride = fg.sample_stride(trace, rate_hz)
        try:
            all_streams = fg.streams(trace, stride, precision)
        except fg.Float32RangeError:
            if precision != "mixed":
                raise
            precision = "float64"  # a diverged run: exact rather than not at all
            all_streams = fg.streams(trace, stride, precision)
    except _core.RrnnError as exc:
        raise LogError(f"cannot write log {str(target)!r}: {exc}") from None
    robot = fg.robot_of(trace)
    urdf = robot.urdf.encode()
    run = {"rrnn_version": _core.__version__, "log_format": LOG_FORMAT, "method": trace.method,
           "orders": trace.orders, "dt": trace.dt,
           "top_derivative_order": int(trace.derivatives.shape[0] - 1),
           "bound_order": int(len(trace.lower) - 1), "n_joints": int(trace.q.shape[1]),
           "joint_names": robot.joint_names, "link_names": robot.link_names,
           "base_link": robot.base_link, "tip_link": robot.tip_link,
           "has_scenario": trace.scenario is not None,
           "rate_hz": rate_hz, "sample_stride": stride, "precision": precision,
           "sample_period_s": stride * fg.sample_period(trace),
           "urdf_sha256": hashlib.sha256(urdf).hexdigest()}

    with files.atomic_output(target, "log") as stream:
        context = foxglove.Context()  # a private context: no other sink sees these channels
        # 16 MB chunks (uncompressed): the 40 s square's log is 9.91 MB against 9.98 MB with 4
        # MB and 10.19 MB with 1 MB chunks, and a seek in Foxglove still decompresses one chunk.
        # zstd at its default level 3: level 5 saves 2 % more but costs 0.2 s of a 0.8 s run.
        options = MCAPWriteOptions(compression=codecs[compression], profile="",
                                   chunk_size=CHUNK_SIZE, compression_threads=0)
        with foxglove.open_mcap(stream, context=context, writer_options=options) as writer:
            if trace.scenario is not None:
                writer.write_metadata(SCENARIO_METADATA, _json_values(trace.scenario.to_dict()))
            writer.write_metadata(RUN_METADATA, _json_values(run))
            # Times 0 keep the file a function of the trace alone (no wall clock).
            writer.attach(log_time=0, create_time=0, name=URDF_ATTACHMENT,
                          media_type="application/xml", data=urdf)
            publish(all_streams, fg.open_channels(all_streams, context), progress)
    if progress is not None:
        progress(1.0)
    return target


def publish(all_streams: list, channels: list, progress=None) -> None:
    """Log every message of every stream on its channel, in log-time order."""
    which, index, times = fg.merged_order(all_streams)
    logs = [c.base.log for c in channels]
    payloads = [s.payloads for s in all_streams]
    total = len(times)
    for done, (w, i, ns) in enumerate(zip(which.tolist(), index.tolist(), times.tolist()), 1):
        logs[w](payloads[w][i], ns)
        if progress is not None and done % _PROGRESS_EVERY == 0:
            progress(done / total)


def _json_values(d: dict) -> dict:
    """MCAP metadata values are strings: each one is JSON text."""
    return {k: json.dumps(_json_safe(v), allow_nan=False) for k, v in d.items()}


# ------------------------------------------------------------------------------------- reading
def read(path) -> Trace:
    """Read a log written by `write` back into a Trace.

    The arrays are those of the logged samples (all of them at the default rate), bit for bit;
    metrics and gains as written; the scenario rebuilt from the "rrnn.scenario" metadata with the
    robot loaded from the attached URDF.

    Every byte is verified before anything is decoded: the MCAP structure, every chunk's CRC, the
    data-section and summary CRCs, the attachment CRC, and the URDF against the SHA-256 recorded
    at write time. Then the metadata, which a rewrite with valid CRCs could still have edited,
    is checked against itself and the data: every "rrnn.run" field's type and range (method
    among rrnn.methods(), dt > 0 and finite, whole orders, ...), the joint count and names
    against the URDF and /bounds, dt and the sample period against the logged timestamps,
    method / orders / dt against /metrics, and the scenario's method, orders, dt, bounds,
    duration and path against the run (the path through the logged desired tool points: at
    their times, or, where a governor re-timed the path, geometrically). Raises LogError (an
    rrnn.RrnnError) naming the file and, for a damaged or truncated log, what is damaged at
    which byte, for edited metadata the record, field, value and what was expected; a valid
    MCAP file that rrnn did not write is called "not an rrnn log".
    """
    path = pathlib.Path(path)
    where = repr(str(path))
    try:
        files.check_input(path, "log", files.MAX_LOG_BYTES, LogError, where=where)
        data = path.read_bytes()
    except OSError as exc:
        raise LogError(f"cannot read log {where}: {exc.strerror or exc}") from None
    mcap = _Mcap(data, where)

    run_raw = mcap.metadata.get(RUN_METADATA)
    if run_raw is None:
        raise LogError(f"{where} is an intact MCAP file but not an rrnn log: no "
                       f"{RUN_METADATA!r} metadata")
    try:
        run = {k: json.loads(v) for k, v in run_raw.items()}
        params = {k: json.loads(v) for k, v in mcap.metadata.get(SCENARIO_METADATA, {}).items()}
    except ValueError as exc:
        raise LogError(f"{where}: metadata is not JSON text: {exc}") from None
    if run.get("log_format") != LOG_FORMAT:
        raise LogError(f"{where} was written by rrnn {run.get('rrnn_version', '?')} in log format "
                       f"{run.get('log_format', 1)}; this rrnn reads format {LOG_FORMAT}: "
                       "re-run the simulation to write a new log")
    urdf = mcap.attachments.get(URDF_ATTACHMENT)
    if urdf is None:
        raise LogError(f"{where}: attachment {URDF_ATTACHMENT!r} is missing")
    digest = hashlib.sha256(urdf).hexdigest()
    if digest != run.get("urdf_sha256"):
        raise LogError(f"{where}: attachment {URDF_ATTACHMENT!r} does not match the SHA-256 "
                       f"recorded when the log was written ({run.get('urdf_sha256')}; the "
                       f"attachment's is {digest}): the robot model was altered")

    _check_run_record(run, where)
    top, bound_order, n = run["top_derivative_order"], run["bound_order"], run["n_joints"]
    precision = run["precision"]
    # The messages' size follows from these fields: an edited one shows as a layout mismatch.
    joint = _decode(mcap, where, "/joint_state", fg.joint_state_layout(top, n, precision),
                    f" (the layout metadata {RUN_METADATA!r} gives: top_derivative_order {top}, "
                    f"n_joints {n}, precision {precision!r})")
    tool = _decode(mcap, where, "/tool", fg.tool_layout(precision),
                   f" (the layout metadata {RUN_METADATA!r} gives: precision {precision!r})")
    try:
        bound_names, lower, upper = fg.decode_bounds(_first(mcap, where, "/bounds"),
                                                     bound_order, n)
        metrics, gains = fg.decode_metrics(_first(mcap, where, "/metrics", last=True))
    except ValueError as exc:
        raise LogError(f"{where}: {exc}") from None
    if len(joint) != len(tool):
        raise LogError(f"{where}: {len(joint)} /joint_state messages but {len(tool)} /tool")
    if list(bound_names) != run["joint_names"]:
        raise _bad_field(where, RUN_METADATA, "joint_names", run["joint_names"],
                         f"the joint names of the /bounds messages, {list(bound_names)}")
    _check_times(joint["t"], run, where)
    _check_metrics(metrics, run, where)

    if run["has_scenario"] and not params:
        raise LogError(f"{where}: metadata {SCENARIO_METADATA!r} is missing")
    if not run["has_scenario"] and params:
        raise _bad_field(where, RUN_METADATA, "has_scenario", False,
                         f"true: the log holds {SCENARIO_METADATA!r} metadata")
    try:
        robot = Robot.from_urdf_string(urdf.decode(), run["base_link"], run["tip_link"])
    except (TypeError, ValueError) as exc:
        raise LogError(f"{where}: cannot rebuild the robot from attachment {URDF_ATTACHMENT!r} "
                       f"between links {run['base_link']!r} and {run['tip_link']!r}: "
                       f"{exc}") from None
    for key, value in (("n_joints", robot.n_joints), ("joint_names", list(robot.joint_names)),
                       ("link_names", list(robot.link_names))):
        if run[key] != value:
            raise _bad_field(where, RUN_METADATA, key, run[key],
                             f"{value!r}, those of the attached URDF")
    try:
        scenario = _scenario(params, robot) if run["has_scenario"] else None
    except (KeyError, TypeError, ValueError) as exc:
        raise LogError(f"{where}: cannot rebuild the scenario from its metadata: "
                       f"{type(exc).__name__}: {exc}") from None
    ee_desired = _vectors(tool, "desired")
    if scenario is not None:
        _check_scenario(scenario, run, lower, upper, joint["t"], ee_desired, metrics, where)
    derivatives = np.empty((top + 1, len(joint), n))
    for k in range(top + 1):  # one converting copy per order (stack then astype made two)
        derivatives[k] = joint[fg.ORDER_FIELDS[k]]
    fields = dict(
        scenario=scenario, method=run["method"], orders=run["orders"], dt=run["dt"],
        t=joint["t"].copy(), q=derivatives[0].copy(), derivatives=derivatives,
        ee=_vectors(tool, "actual"), ee_desired=ee_desired,
        error=tool["error_norm"].astype(float), lower=lower, upper=upper,
        gains=None if gains is None or gains.size == 0 else gains, metrics=metrics)
    if "robot" in {f.name for f in dataclasses.fields(Trace)}:
        fields["robot"] = robot
    return Trace(**fields)


# ------------------------------------------------------------------ the metadata against the data
# A log rewritten with valid CRCs but edited metadata (by hand or by another tool) passes every
# byte-level check; these say where its description of the run contradicts itself or the data.
#: Relative round-off allowed between the recorded sample period and the logged timestamps (and
#: dt): times are sums and products of a few float64s.
_TIME_RTOL = 1e-9
#: Most samples whose desired tool point is compared with the scenario's path.
_PATH_CHECKS = 200


def _bad_field(where: str, record: str, field: str, value, expected: str) -> LogError:
    shown = json.dumps(_json_safe(value)) if _jsonable(value) else repr(value)
    if len(shown) > 120:
        shown = shown[:100] + " … " + shown[-12:]
    return LogError(f"{where}: metadata {record!r} field {field!r} is {shown}; expected "
                    f"{expected}")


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


def _check_run_record(run: dict, where: str) -> None:
    """Every field of the "rrnn.run" record has the type and range `write` gives it, and the
    fields agree with one another."""
    top_order = len(fg.ORDER_FIELDS) - 1

    def need(key, ok, expected):
        if key not in run:
            raise LogError(f"{where}: metadata {RUN_METADATA!r} has no field {key!r} (expected "
                           f"{expected})")
        if not ok(run[key]):
            raise _bad_field(where, RUN_METADATA, key, run[key], expected)

    def strings(v):
        return isinstance(v, list) and all(isinstance(x, str) for x in v)

    need("rrnn_version", lambda v: isinstance(v, str), "a version string")
    need("method", lambda v: v in methods(), "one of " + ", ".join(methods()))
    need("orders", lambda v: _is_int(v) and 1 <= v <= top_order,
         f"a whole number of orders from 1 to {top_order}")
    need("dt", lambda v: _is_real(v) and v > 0, "the control step in s, a finite number > 0")
    need("top_derivative_order", lambda v: _is_int(v) and 1 <= v <= run["orders"],
         f"the controller's top derivative order, a whole number from 1 to orders = "
         f"{run['orders']}")
    need("bound_order", lambda v: _is_int(v) and v == run["orders"],
         f"the orders of the run, {run['orders']}")
    need("n_joints", lambda v: _is_int(v) and v >= 1, "the number of joints, a whole number ≥ 1")
    need("joint_names", lambda v: strings(v) and len(v) == run["n_joints"],
         f"a list of n_joints = {run['n_joints']} joint names (strings)")
    need("link_names", strings, "a list of link names (strings)")
    need("base_link", lambda v: isinstance(v, str), "a link name (a string)")
    need("tip_link", lambda v: isinstance(v, str), "a link name (a string)")
    need("has_scenario", lambda v: isinstance(v, bool), "true or false")
    need("precision", lambda v: isinstance(v, str) and v in fg.PRECISIONS,
         "one of " + ", ".join(fg.PRECISIONS))
    need("rate_hz", lambda v: v is None or (_is_real(v) and v > 0),
         "null (every sample) or the logging rate in Hz, a finite number > 0")
    need("sample_stride", lambda v: _is_int(v) and v >= 1 and (run["rate_hz"] is not None
                                                                or v == 1),
         "a whole number ≥ 1, and 1 when rate_hz is null")
    need("sample_period_s", lambda v: _is_real(v) and v > 0,
         "the spacing of the logged samples in s, a finite number > 0")
    period, stride, dt = run["sample_period_s"], run["sample_stride"], run["dt"]
    # period = stride · record_every · dt, record_every a whole number of control steps.
    steps = period / (stride * dt)
    if not (steps >= 1 - _TIME_RTOL and abs(steps - round(steps)) <= _TIME_RTOL * steps):
        raise _bad_field(where, RUN_METADATA, "sample_period_s", period,
                         f"sample_stride · a whole number of control steps of dt = {dt!r} s "
                         f"(sample_stride {stride}; the ratio is {steps:.9g})")
    rate = run["rate_hz"]
    if rate is not None and abs(rate * period - 1) > _TIME_RTOL:
        raise _bad_field(where, RUN_METADATA, "rate_hz", rate,
                         f"1 / sample_period_s = {1 / period:.9g} Hz")


def _check_times(t: np.ndarray, run: dict, where: str) -> None:
    """The logged timestamps are finite and spaced by the recorded sample period."""
    if not np.all(np.isfinite(t)):
        raise LogError(f"{where}: /joint_state message {int(np.argmin(np.isfinite(t)))} has a "
                       "time t that is not finite")
    if len(t) < 2:
        return
    gaps = np.diff(t)
    period = run["sample_period_s"]
    tol = _TIME_RTOL * period + 4 * float(np.spacing(np.max(np.abs(t))))
    worst = int(np.argmax(np.abs(gaps - period)))
    if abs(gaps[worst] - period) > tol:
        raise _bad_field(where, RUN_METADATA, "sample_period_s", period,
                         f"the spacing of the logged times: /joint_state messages {worst} and "
                         f"{worst + 1} are {float(gaps[worst])!r} s apart (t = "
                         f"{float(t[worst])!r} and {float(t[worst + 1])!r} s)")


def _check_metrics(metrics, run: dict, where: str) -> None:
    """The /metrics message describes the same run as the metadata (where it says)."""
    if not isinstance(metrics, dict):
        raise LogError(f"{where}: the /metrics message holds {type(metrics).__name__} JSON, not "
                       "an object of metrics")
    pairs = (("method", "method"), ("orders", "orders"), ("dt", "dt_s"),
             ("top_derivative_order", "controller_orders"))
    for key, name in pairs:
        if name in metrics and not _same_value(metrics[name], run[key]):
            raise _bad_field(where, RUN_METADATA, key, run[key],
                             f"{json.dumps(_json_safe(metrics[name]))}, the {name!r} of the "
                             "/metrics message")
    per_order = metrics.get("per_order")
    if per_order is not None and (not isinstance(per_order, list)
                                  or len(per_order) != run["orders"] + 1):
        raise _bad_field(where, RUN_METADATA, "orders", run["orders"],
                         f"one less than the {len(per_order) if isinstance(per_order, list) else 0}"
                         " orders of the /metrics message's per_order table")


def _same_value(a, b) -> bool:
    """a == b, but True is not 1 and "1" is not 1."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if _is_real(a) and _is_real(b):
        return a == b
    return type(a) is type(b) and a == b


def _check_scenario(scenario: Scenario, run: dict, lower, upper, t, ee_desired, metrics: dict,
                    where: str) -> None:
    """The scenario rebuilt from its metadata describes this run: method, orders and dt as
    recorded, its bounds those logged on /bounds, its path through the logged desired tool
    points (at their times, unless a governor may have re-timed it; only up to a reference
    step)."""
    for field, key in (("method", "method"), ("orders", "orders"), ("dt", "dt")):
        if not _same_value(getattr(scenario, field), run[key]):
            raise _bad_field(where, SCENARIO_METADATA, field, getattr(scenario, field),
                             f"{json.dumps(run[key])}, the {key!r} of {RUN_METADATA!r}")
    try:
        limits = scenario.limits()
        path = scenario.make_path()
        retimed = _may_be_retimed(scenario)
    except (TypeError, ValueError) as exc:  # RrnnError is a ValueError
        raise LogError(f"{where}: cannot rebuild the scenario from its metadata: "
                       f"{type(exc).__name__}: {exc}") from None
    for side, logged, rebuilt in (("lower", lower, limits.lower), ("upper", upper, limits.upper)):
        rebuilt = np.asarray(rebuilt, dtype=float)
        if rebuilt.shape != logged.shape or not np.array_equal(rebuilt, logged):
            differ = np.argwhere(rebuilt != logged) if rebuilt.shape == logged.shape else None
            at = ""
            if differ is not None and len(differ):
                k, j = differ[0]
                at = (f" (order {k}, joint {j + 1}: {float(rebuilt[k, j])!r} against "
                      f"{float(logged[k, j])!r} logged)")
            raise _bad_field(where, SCENARIO_METADATA, "bounds", scenario.to_dict()["bounds"],
                             f"the {side} bounds logged on /bounds{at}")
    # A run lasts the path's duration, plus the governor's end lag, rounded up to a step.
    ran, lag = metrics.get("duration_s"), metrics.get("end_lag_s", 0.0)
    if _is_real(ran) and _is_real(lag) and _is_real(scenario.duration):
        planned = scenario.duration + lag
        if not abs(ran - planned) <= scenario.dt * (1 + _TIME_RTOL):
            raise _bad_field(where, SCENARIO_METADATA, "duration", scenario.duration,
                             f"the run's length {ran!r} s less the end lag {lag!r} s of its "
                             f"metrics, within one step dt = {scenario.dt!r} s")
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
        # The governor changes the pace, not the geometry.
        checks = [(i, path.distance_to(ee_desired[i]), "from the path") for i in picks]
    else:
        checks = [(i, float(np.linalg.norm(np.asarray(path.sample(float(t[i]))[0])
                                           - ee_desired[i])),
                   "from where the path puts it at that time") for i in picks]
    i, off, what = max(checks, key=lambda c: c[1] if c[1] == c[1] else math.inf)  # NaN worst
    if not off <= tol:
        fields = {k: v for k, v in scenario.to_dict().items()
                  if k in ("path", "size", "duration", "timing", "waypoints", "q0")
                  and v is not None}
        raise LogError(f"{where}: metadata {SCENARIO_METADATA!r} describes a path "
                       f"({json.dumps(fields)[1:-1]}) that is not the run's: the logged desired "
                       f"tool point at t = {float(t[i])!r} s is {off:.3g} m {what} (expected "
                       f"within {tol:.3g} m)")


def _may_be_retimed(scenario: Scenario) -> bool:
    """Whether Scenario.build gives this scenario a governor (the desired point then follows
    the path's geometry at its own pace)."""
    wanted = scenario.governor
    if wanted is False:
        return False
    if wanted is not None:
        return True
    config = scenario.controller_config()
    return bool(getattr(config, "structure", None) == "robust" and getattr(config, "strict",
                                                                             False))


def _scenario(params: dict, robot: Robot) -> Scenario:
    """Invert Scenario.to_dict, with the robot of the attached URDF."""
    from_dict = getattr(Scenario, "from_dict", None)
    if from_dict is not None:
        return from_dict(params, robot=robot)
    return Scenario(robot=robot, **params)


def _decode(mcap: _Mcap, where: str, topic: str, layout: fg.Layout,
            described_by: str = "") -> np.ndarray:
    sizes = mcap.sizes_of(topic)
    if not sizes.size:
        raise LogError(f"{where}: no {topic} messages")
    try:
        layout.check_sizes(sizes)
        return layout.decode_rows(mcap.rows_of(topic, layout.size))
    except ValueError as exc:
        raise LogError(f"{where}: {topic}: {exc}{described_by}") from None


def _first(mcap: _Mcap, where: str, topic: str, last: bool = False) -> bytes:
    payloads = mcap.messages_of(topic)
    if not payloads:
        raise LogError(f"{where}: no {topic} message")
    return payloads[-1 if last else 0]


def _vectors(table: np.ndarray, name: str) -> np.ndarray:
    out = np.empty((len(table), 3))
    for i, a in enumerate("xyz"):
        out[:, i] = table[f"{name}.{a}"]
    return out


# ---------------------------------------------------------------------- verifying MCAP reader
# https://mcap.dev/spec : magic, records (opcode u8, length u64, body), data section ending in
# DataEnd (CRC of every byte before it), summary section, Footer (CRC of the summary through the
# footer's offsets), magic. Every byte of a log written by `write` is covered by some CRC or
# structure check, so damage anywhere is an error, never a different number.
_MAGIC = b"\x89MCAP0\r\n"
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _ATTACHMENT, _METADATA, _DATA_END = 0x07, 0x09, 0x0C, 0x0F
#: Record header (opcode u8, length u64) and message header (channel u16, sequence u32,
#: log_time u64, publish_time u64) before a message's payload.
_RECORD_HEAD, _MESSAGE_HEAD = 9, 22
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


class _Damaged(Exception):
    """Internal: a structural error inside a record body, with the offset of the field."""


class _Mcap:
    """An MCAP file parsed and verified in one linear pass."""

    def __init__(self, data: bytes, where: str):
        self.where = where
        self.metadata: dict = {}
        self.attachments: dict = {}
        self.channels: dict = {}   # id -> topic
        # channel id -> its messages in file order: payloads (bytes) and _Run's
        self._messages: dict = {}
        size = len(data)
        if size == 0:
            raise LogError(f"{where} is empty (0 bytes): no log was written to it, or it was "
                           "truncated to nothing")
        if size < 8 and _MAGIC.startswith(data):
            raise LogError(f"{where} is truncated at byte {size}: it ends inside the MCAP magic")
        if data[:8] != _MAGIC:
            # Tell a damaged log (its closing magic or header record still there, or a magic
            # off by a byte or two) from a file that never was MCAP.
            near = len(data) >= 8 and sum(a != b for a, b in zip(data[:8], _MAGIC)) <= 2
            if near or data[-8:] == _MAGIC or (len(data) > 8 and data[8] == _HEADER):
                raise LogError(f"{where} is damaged: its first 8 bytes are not the MCAP magic")
            raise LogError(f"{where} is not an rrnn MCAP log: it is not an MCAP file (it does "
                           "not start with the MCAP magic bytes)")
        pos, in_data, summary_start = 8, True, None
        while True:
            if pos + 9 > size:
                raise LogError(f"{where} is truncated at byte {size}: it ends inside the "
                               f"record header at byte {pos}, before the MCAP footer")
            opcode = data[pos]
            length = _U64.unpack_from(data, pos + 1)[0]
            body, end = pos + 9, pos + 9 + length
            if end > size:
                raise LogError(f"{where} is truncated or damaged: the record at byte {pos} "
                               f"(opcode 0x{opcode:02x}) declares {length} bytes, but the file "
                               f"ends at byte {size}")
            try:
                if opcode == _HEADER and pos != 8:
                    raise _Damaged(f"a second header record at byte {pos}")
                if opcode == _FOOTER:
                    self._footer(data, pos, body, end, summary_start)
                    return
                if in_data:
                    if opcode == _DATA_END:
                        self._data_end(data, pos, body, end)
                        in_data, summary_start = False, end
                    elif opcode == _CHUNK:
                        self._chunk(data, pos, body, end)
                    elif opcode in (_SCHEMA, _CHANNEL, _MESSAGE):
                        self._record(opcode, data, body, end)
                    elif opcode == _ATTACHMENT:
                        self._attachment(data, pos, body, end)
                    elif opcode == _METADATA:
                        name, p = _string(data, body, end)
                        self.metadata[name], _ = _map(data, p, end)
            except _Damaged as exc:
                raise LogError(f"{where} is damaged: {exc}") from None
            except (struct.error, UnicodeDecodeError, IndexError) as exc:
                raise LogError(f"{where} is damaged: the record at byte {pos} (opcode "
                               f"0x{opcode:02x}) cannot be parsed: {exc}") from None
            pos = end

    def messages_of(self, topic: str) -> list:
        """The payloads (bytes) of `topic`'s messages, in file order."""
        out = []
        for item in self._items_of(topic):
            out += item.payloads() if isinstance(item, _Run) else [item]
        return out

    def sizes_of(self, topic: str) -> np.ndarray:
        """The payload size (bytes) of each of `topic`'s messages, in file order."""
        parts = [item.lengths if isinstance(item, _Run)
                 else np.fromiter(map(len, item), np.int64, len(item))
                 for item in self._pieces_of(topic)]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def rows_of(self, topic: str, size: int) -> np.ndarray:
        """`topic`'s payloads as one (messages, size) uint8 array; every one must have `size`
        bytes (sizes_of tells which do not)."""
        parts = [item.rows(size) if isinstance(item, _Run)
                 else np.frombuffer(b"".join(item), np.uint8).reshape(-1, size)
                 for item in self._pieces_of(topic)]
        return np.concatenate(parts) if parts else np.zeros((0, size), np.uint8)

    def _pieces_of(self, topic: str) -> list:
        """`topic`'s messages as _Run's and lists of consecutive payloads (bytes)."""
        pieces = []
        for item in self._items_of(topic):
            if isinstance(item, _Run):
                pieces.append(item)
            elif pieces and isinstance(pieces[-1], list):
                pieces[-1].append(item)
            else:
                pieces.append([item])
        return pieces

    def _items_of(self, topic: str) -> list:
        out = []
        for cid, name in self.channels.items():
            if name == topic:
                out += self._messages.get(cid, [])
        return out

    def _footer(self, data, pos, body, end, summary_start):
        if end - body != 20:
            raise _Damaged(f"the footer at byte {pos} has {end - body} bytes, not 20")
        start, _, crc = struct.unpack_from("<QQI", data, body)
        if summary_start is None:
            raise _Damaged(f"the footer at byte {pos} comes before the data section's end "
                           "record")
        expected_start = summary_start if summary_start < pos else 0
        if start != expected_start:
            raise _Damaged(f"the footer at byte {pos} places the summary at byte {start}, but it "
                           f"starts at byte {expected_start}")
        if crc:
            first = start if start else pos
            computed = zlib.crc32(data[first:body + 16])
            if computed != crc:
                raise _Damaged(f"the summary section (bytes {first}–{pos + 9 + 16}) fails its "
                               f"CRC (stored {crc:#010x}, computed {computed:#010x})")
        if data[end:] != _MAGIC:
            if len(data) - end < 8 and _MAGIC.startswith(data[end:]):
                raise LogError(f"{self.where} is truncated at byte {len(data)}: the closing "
                               "MCAP magic is incomplete")
            raise _Damaged(f"the file does not end with the MCAP magic after the footer at byte "
                           f"{pos}")

    def _data_end(self, data, pos, body, end):
        if end - body < 4:
            raise _Damaged(f"the data-end record at byte {pos} is too short")
        crc = _U32.unpack_from(data, body)[0]
        if crc:
            computed = zlib.crc32(memoryview(data)[:pos])
            if computed != crc:
                raise _Damaged(f"the data section (bytes 0–{pos}) fails its CRC (stored "
                               f"{crc:#010x}, computed {computed:#010x})")

    def _chunk(self, data, pos, body, end):
        uncompressed_size, crc = struct.unpack_from("<QI", data, body + 16)
        compression, p = _string(data, body + 28, end)
        size = _U64.unpack_from(data, p)[0]
        if p + 8 + size != end:
            raise _Damaged(f"the chunk at byte {pos} declares {size} bytes of records, which do "
                           "not fill the chunk")
        compressed = data[p + 8:end]
        try:
            if compression == "":
                records = compressed
            elif compression == "zstd":
                import zstandard

                records = zstandard.ZstdDecompressor().decompress(
                    compressed, max_output_size=uncompressed_size)
            elif compression == "lz4":
                import lz4.frame

                records = lz4.frame.decompress(compressed)
            else:
                raise _Damaged(f"the chunk at byte {pos} has unknown compression "
                               f"{compression!r}")
        except _Damaged:
            raise
        except Exception as exc:  # zstd / lz4 errors have no common base class
            raise _Damaged(f"the chunk at byte {pos} fails to decompress ({compression}): "
                           f"{exc}") from None
        if len(records) != uncompressed_size:
            raise _Damaged(f"the chunk at byte {pos} decompresses to {len(records)} bytes, not "
                           f"the {uncompressed_size} it declares")
        if crc:
            computed = zlib.crc32(records)
            if computed != crc:
                raise _Damaged(f"the chunk at byte {pos} fails its CRC (stored {crc:#010x}, "
                               f"computed {computed:#010x})")
        elif compression:
            # Our writer always stores chunk CRCs; without one a damaged chunk could decode.
            raise _Damaged(f"the chunk at byte {pos} has no CRC")
        if not self._indexed_chunk_records(records, _message_indexes(data, end)):
            self._chunk_records(records, pos)

    def _indexed_chunk_records(self, records: bytes, indexes: list) -> bool:
        """The chunk's messages located through the message-index records that follow the
        chunk, in a few array operations instead of one Python step per message (0.1 s of the
        40 s square's 84 000). Only if the chunk parses to exactly what `_chunk_records` would
        find: every indexed offset a message record on the indexed channel, those records and
        the others between them (parsed one by one; a message among them is not allowed)
        tiling the chunk from its first byte to its last, every message after its channel's
        definition. Returns False, with nothing recorded, for anything else: a chunk without an
        index, a stale, partial or edited index, or a damaged chunk, which `_chunk_records`
        then reads (or names the damage of) as before."""
        if not indexes:
            return False
        n = len(records)
        cids = np.concatenate([np.full(len(e), cid, np.int64) for cid, e in indexes])
        offsets = np.concatenate([e["offset"] for _, e in indexes])
        if not offsets.size or int(offsets.max()) > n - _RECORD_HEAD - _MESSAGE_HEAD:
            return False
        order = np.argsort(offsets, kind="stable")
        offsets, cids = offsets[order].astype(np.int64), cids[order]
        if np.any(np.diff(offsets) <= 0):
            return False
        buffer = np.frombuffer(records, np.uint8)
        heads = sliding_window_view(buffer, _RECORD_HEAD + 2)[offsets]
        lengths = heads[:, 1:9].copy().view("<u8")[:, 0]
        channel = heads[:, 9:11].copy().view("<u2")[:, 0]
        if (np.any(heads[:, 0] != _MESSAGE) or np.any(channel != cids)
                or np.any(lengths < _MESSAGE_HEAD) or np.any(lengths > n)):
            return False
        ends = offsets + _RECORD_HEAD + lengths.astype(np.int64)
        starts_after = np.append(offsets[1:], n)
        if np.any(ends > starts_after):
            return False
        # The other records: before the first message and wherever a message does not end
        # where the next one starts.
        gaps = [(0, int(offsets[0]))] + [(int(a), int(b)) for a, b in
                                         zip(ends[ends < starts_after],
                                             starts_after[ends < starts_after])]
        defined = {cid: -1 for cid in self.channels}  # channel id -> offset of its definition
        channel_records = []
        for a, b in gaps:
            p = a
            while p < b:
                if p + _RECORD_HEAD > b:
                    return False
                end = p + _RECORD_HEAD + _U64.unpack_from(records, p + 1)[0]
                if end > b or records[p] == _MESSAGE:
                    return False
                if records[p] == _CHANNEL:
                    channel_records.append((p, end))
                    defined.setdefault(_U16.unpack_from(records, p + _RECORD_HEAD)[0], p)
                p = end
        first = {}  # channel id -> offset of its first message
        for cid, entries in indexes:
            first[cid] = min(first.get(cid, n), int(entries["offset"].min(initial=n)))
        if any(cid not in defined or defined[cid] > offset for cid, offset in first.items()):
            return False
        try:
            topics = [(_U16.unpack_from(records, p + _RECORD_HEAD)[0],
                       _string(records, p + _RECORD_HEAD + 4, end)[0])
                      for p, end in channel_records]
        except (_Damaged, struct.error, UnicodeDecodeError):
            return False
        self.channels.update(topics)
        payload_starts = offsets + _RECORD_HEAD + _MESSAGE_HEAD
        payload_lengths = ends - payload_starts
        for cid in first:
            mine = cids == cid
            if not mine.any():
                continue
            self._messages.setdefault(cid, []).append(
                _Run(records, payload_starts[mine], payload_lengths[mine]))
        return True

    def _chunk_records(self, records: bytes, chunk_pos: int):
        p, n = 0, len(records)
        messages = self._messages
        unpack_u64 = _U64.unpack_from
        unpack_u16 = _U16.unpack_from
        while p < n:
            if p + 9 > n:
                raise _Damaged(f"the chunk at byte {chunk_pos} ends inside a record header")
            opcode = records[p]
            end = p + 9 + unpack_u64(records, p + 1)[0]
            if end > n:
                raise _Damaged(f"a record in the chunk at byte {chunk_pos} runs past the chunk")
            if opcode == _MESSAGE:
                cid = unpack_u16(records, p + 9)[0]
                bucket = messages.get(cid)
                if bucket is None:
                    if cid not in self.channels:
                        raise _Damaged(f"a message in the chunk at byte {chunk_pos} is on "
                                       f"channel {cid}, which is not defined before it")
                    bucket = messages[cid] = []
                bucket.append(records[p + 31:end])
            elif opcode in (_SCHEMA, _CHANNEL):
                self._record(opcode, records, p + 9, end)
            p = end

    def _record(self, opcode, data, body, end):
        if opcode == _CHANNEL:
            cid = _U16.unpack_from(data, body)[0]
            topic, _ = _string(data, body + 4, end)
            self.channels[cid] = topic
        elif opcode == _MESSAGE:
            cid = _U16.unpack_from(data, body)[0]
            if cid not in self.channels:
                raise _Damaged(f"a message at byte {body - 9} is on undefined channel {cid}")
            self._messages.setdefault(cid, []).append(data[body + 22:end])

    def _attachment(self, data, pos, body, end):
        p = body + 16
        name, p = _string(data, p, end)
        _, p = _string(data, p, end)
        size = _U64.unpack_from(data, p)[0]
        content = p + 8
        if content + size + 4 != end:
            raise _Damaged(f"the attachment at byte {pos} declares {size} bytes, which do not "
                           "fill the record")
        crc = _U32.unpack_from(data, content + size)[0]
        if crc:
            computed = zlib.crc32(memoryview(data)[body:content + size])
            if computed != crc:
                raise _Damaged(f"attachment {name!r} at byte {pos} fails its CRC (stored "
                               f"{crc:#010x}, computed {computed:#010x})")
        self.attachments[name] = data[content:content + size]


class _Run:
    """Consecutive messages of one channel inside a chunk: payload offsets and lengths (bytes)
    into the chunk's records."""

    def __init__(self, records: bytes, starts: np.ndarray, lengths: np.ndarray):
        self.records, self.starts, self.lengths = records, starts, lengths

    def payloads(self) -> list:
        records = self.records
        return [records[a:a + n] for a, n in zip(self.starts.tolist(), self.lengths.tolist())]

    def rows(self, size: int) -> np.ndarray:
        """(messages, size) uint8, the payloads side by side; each one has `size` bytes."""
        if not len(self.starts):
            return np.zeros((0, size), np.uint8)
        window = sliding_window_view(np.frombuffer(self.records, np.uint8), size)
        return window[self.starts]


_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])


def _message_indexes(data: bytes, p: int) -> list:
    """The message-index records (channel id, entries) at `p` and right after it, where a
    writer puts those of the chunk before them; [] if there are none or one is malformed (the
    data-section CRC and the chunk's own parse catch damage, this is only a short cut)."""
    out, size = [], len(data)
    while p + _RECORD_HEAD + 6 <= size and data[p] == _MESSAGE_INDEX:
        end = p + _RECORD_HEAD + _U64.unpack_from(data, p + 1)[0]
        length = _U32.unpack_from(data, p + _RECORD_HEAD + 2)[0]
        if end > size or p + _RECORD_HEAD + 6 + length != end or length % _INDEX_ENTRY.itemsize:
            return []
        out.append((_U16.unpack_from(data, p + _RECORD_HEAD)[0],
                    np.frombuffer(data, _INDEX_ENTRY, length // _INDEX_ENTRY.itemsize,
                                  p + _RECORD_HEAD + 6)))
        p = end
    return out


def _string(data, p: int, end: int):
    size = _U32.unpack_from(data, p)[0]
    if p + 4 + size > end:
        raise _Damaged(f"a string at byte {p} runs past its record")
    return bytes(data[p + 4:p + 4 + size]).decode(), p + 4 + size


def _map(data, p: int, end: int):
    size = _U32.unpack_from(data, p)[0]
    stop = p + 4 + size
    if stop > end:
        raise _Damaged(f"a map at byte {p} runs past its record")
    out, p = {}, p + 4
    while p < stop:
        key, p = _string(data, p, stop)
        value, p = _string(data, p, stop)
        out[key] = value
    return out, stop
