"""MCAP logs of a simulation that Foxglove opens directly, and that `read` turns back into a Trace.

Every message is JSON (message encoding "json", schema encoding "jsonschema"). Times are
SIMULATED time: `log_time` = `publish_time` = round(t · 1e9) ns, and the `timestamp` fields are
{"sec", "nsec"} of the same instant, so a run starts at the epoch in Foxglove's timeline.

Channels (topic: schema name):

    /joint_state    rrnn.JointState            every logged sample: θ (rad) and θ^(k) (rad/s^k)
    /tool           rrnn.ToolPoint             every logged sample: tool point, desired point,
                                               error vector and norm (m)
    /bounds         rrnn.Bounds                once, at t = 0: bounds of orders 0..N (null = none)
    /metrics        rrnn.Metrics               once, at the end: Trace.metrics and the gains
    /tf             foxglove.FrameTransforms   one transform per link (parent link -> link),
                                               decimated to at most TF_MAX_RATE_HZ
    /path/desired   foxglove.PosesInFrame      once, at t = 0: the whole desired path
    /path/actual    foxglove.PosesInFrame      the tool path so far, about once per
                                               PATH_PERIOD_S, and the whole path at the end
    /scene          foxglove.SceneUpdate       at t = 0: the desired path as a line and a stick
                                               figure of the arm (one segment per link, locked to
                                               the link frame); at the end: the actual path

Metadata records: "rrnn.scenario" (every Scenario parameter, each value JSON text) and
"rrnn.run" (rrnn version, method, orders, dt and the logging rates, each value JSON text).
Attachment "robot.urdf" (application/xml): the URDF the run used.

In Foxglove, open the file, add a 3D panel with display frame = the robot's base link: the
/tf frames and the /scene stick figure show the arm, /scene and /path/* the paths.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import secrets
from typing import Optional

import numpy as np
from mcap.reader import make_reader
from mcap.writer import Writer

from rrnn import _core
from rrnn.jsonutil import json_safe as _json_safe
from rrnn.robot import Robot
from rrnn.scenarios import Scenario
from rrnn.simulate import Trace

#: /tf is written at most this often (Hz): one FrameTransforms message holds a transform per link,
#: ~1.5 kB of JSON, and the 3D view gains nothing from more than its frame rate.
TF_MAX_RATE_HZ = 100.0
#: Period (s) of the growing /path/actual messages.
PATH_PERIOD_S = 1.0
#: Paths (/path/*, /scene lines) are subsampled to at most this many points: a 0.15 m circle
#: drawn with 1000 points is smooth, and a growing path stays small.
MAX_PATH_POINTS = 1000

SCENARIO_METADATA = "rrnn.scenario"
RUN_METADATA = "rrnn.run"
URDF_ATTACHMENT = "robot.urdf"

_NS = 1_000_000_000
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
_DESIRED_COLOR = {"r": 0.2, "g": 0.6, "b": 1.0, "a": 1.0}
_ACTUAL_COLOR = {"r": 1.0, "g": 0.45, "b": 0.1, "a": 1.0}
_ARM_COLOR = {"r": 0.8, "g": 0.8, "b": 0.8, "a": 1.0}


# ------------------------------------------------------------------------------------- writing
def write(trace: Trace, path, *, rate_hz: Optional[float] = None) -> pathlib.Path:
    """Write `trace` as an MCAP log at `path` and return the path.

    rate_hz: logging rate (Hz) of /joint_state and /tool. None = every sample of the trace (every
    control step up to 1 kHz). Otherwise every round(1 / (rate_hz · Δt))-th sample is kept, Δt
    being the trace's sample spacing (s); a rate above the sample rate keeps every sample. /tf
    is decimated further, to at most TF_MAX_RATE_HZ, to keep the file small; `read` needs only
    /joint_state and /tool, so it reproduces the trace at the logged rate.

    The log is written to a temporary file next to `path` and moved into place once complete:
    an exception or interrupt (KeyboardInterrupt too) leaves neither the temporary file nor a
    truncated `path` behind (an existing `path` is left as it was).

    Raises ValueError if the directory of `path` does not exist or is not writable, or for a
    bad rate_hz.
    """
    target = pathlib.Path(path)
    directory = target.parent
    if not directory.is_dir():
        raise ValueError(f"cannot write log {str(target)!r}: directory {str(directory)!r} "
                         "does not exist")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write log {str(target)!r}: directory {str(directory)!r} "
                         "is not writable")
    if target.is_dir():
        raise ValueError(f"cannot write log {str(target)!r}: it is a directory")
    if os.path.lexists(target) and not target.is_file():
        # The finished log is renamed into place: that would replace a device such as
        # /dev/null or a pipe with a regular file, for every program on the machine.
        raise ValueError(f"cannot write log {str(target)!r}: it exists and is not a regular "
                         "file (a device, pipe or socket); give a file name")

    n_samples = len(trace.t)
    if n_samples == 0:
        raise ValueError("cannot write a log of an empty trace")
    dt_sample = float(np.median(np.diff(trace.t))) if n_samples > 1 else float(trace.dt)
    stride = 1
    if rate_hz is not None:
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a finite number > 0, got {rate_hz!r}")
        stride = max(1, round(1.0 / (rate_hz * dt_sample)))
    logged = np.arange(0, n_samples, stride)
    dt_logged = stride * dt_sample
    # The 1e-9 keeps an exact ratio (10.000000000000002) from rounding up to one more.
    tf_every = max(1, math.ceil(1.0 / (TF_MAX_RATE_HZ * dt_logged) - 1e-9))

    # A fresh name opened with O_EXCL cannot clash with another writer; mode 0o666 lets the
    # umask decide the final permissions, as for any new file (mkstemp would force 0o600).
    tmp = directory / f".{target.name}.{secrets.token_hex(6)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as exc:
        raise ValueError(f"cannot write log {str(target)!r}: cannot create a file in directory "
                         f"{str(directory)!r}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as stream:
            _write_mcap(stream, trace, logged, tf_every,
                        {"rate_hz": rate_hz, "sample_stride": stride,
                         "sample_period_s": dt_logged, "tf_stride": tf_every})
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, target)
    except BaseException:
        # BaseException: a KeyboardInterrupt must not leave a half-written temp file either.
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return target


def _write_mcap(stream, trace: Trace, logged: np.ndarray, tf_every: int, logging: dict) -> None:
    robot = trace.scenario.robot
    base = robot.base_link
    top = trace.derivatives.shape[0] - 1
    writer = Writer(stream)
    writer.start(profile="", library=f"rrnn {_core.__version__}")

    schema_ids = {}
    channels = {}
    sequence = {}
    for topic, schema in (("/joint_state", _joint_state_schema(top)),
                          ("/tool", _TOOL_SCHEMA),
                          ("/bounds", _BOUNDS_SCHEMA),
                          ("/metrics", _METRICS_SCHEMA),
                          ("/tf", _FRAME_TRANSFORMS_SCHEMA),
                          ("/path/desired", _POSES_IN_FRAME_SCHEMA),
                          ("/path/actual", _POSES_IN_FRAME_SCHEMA),
                          ("/scene", _SCENE_UPDATE_SCHEMA)):
        name = schema["title"]
        if name not in schema_ids:  # the two paths share one PosesInFrame schema
            schema_ids[name] = writer.register_schema(name=name, encoding="jsonschema",
                                                      data=json.dumps(schema).encode())
        channels[topic] = writer.register_channel(topic=topic, message_encoding="json",
                                                  schema_id=schema_ids[name])
        sequence[topic] = 0

    def emit(topic: str, t: float, message: dict) -> None:
        ns = _ns(t)
        writer.add_message(channel_id=channels[topic], log_time=ns, publish_time=ns,
                           sequence=sequence[topic],
                           data=json.dumps(message, allow_nan=False,
                                           separators=(",", ":")).encode())
        sequence[topic] += 1

    writer.add_metadata(SCENARIO_METADATA, _json_values(trace.scenario.to_dict()))
    writer.add_metadata(RUN_METADATA, _json_values({
        "rrnn_version": _core.__version__, "method": trace.method, "orders": trace.orders,
        "dt": trace.dt, "top_derivative_order": top, "joint_names": robot.joint_names,
        "link_names": robot.link_names, **logging}))
    # Times 0 keep the file a function of the trace alone (no wall clock).
    writer.add_attachment(create_time=0, log_time=0, name=URDF_ATTACHMENT,
                          media_type="application/xml", data=robot.urdf.encode())

    t = trace.t
    t0 = float(t[logged[0]])
    path_idx = _subsample(logged, MAX_PATH_POINTS)
    desired_points = [_xyz(p) for p in trace.ee_desired[path_idx]]
    # Positions as in /tool; the orientation of the tip shows how the redundancy is used.
    actual_poses = [{"position": _xyz(p), "orientation": _quaternion(T[:3, :3])}
                    for p, T in zip(trace.ee[path_idx], _batch_fk(robot, trace.q[path_idx]))]

    emit("/bounds", t0, {"timestamp": _stamp(t0), "joint_names": robot.joint_names,
                         "orders": [_core.order_name(k) for k in range(len(trace.lower))],
                         "units": [_core.order_unit(k) for k in range(len(trace.lower))],
                         "lower": [_finite_or_none(row) for row in trace.lower],
                         "upper": [_finite_or_none(row) for row in trace.upper]})
    emit("/path/desired", t0, {"timestamp": _stamp(t0), "frame_id": base,
                               "poses": [{"position": p, "orientation": _IDENTITY}
                                         for p in desired_points]})
    emit("/scene", t0, {"deletions": [], "entities": [
        _line_entity(t0, base, "desired_path", desired_points, _DESIRED_COLOR),
        *_arm_entities(t0, robot, trace.q[logged[0]])]})

    next_path_t = t0 + PATH_PERIOD_S
    for j, i in enumerate(logged):
        ti = float(t[i])
        emit("/joint_state", ti, {
            "timestamp": _stamp(ti), "t": ti, "position": trace.q[i].tolist(),
            "derivatives": trace.derivatives[:, i, :].tolist(),
            "top_derivative": trace.derivatives[top, i, :].tolist()})
        emit("/tool", ti, {
            "timestamp": _stamp(ti), "t": ti, "actual": _xyz(trace.ee[i]),
            "desired": _xyz(trace.ee_desired[i]),
            "error": _xyz(trace.ee[i] - trace.ee_desired[i]), "error_norm": float(trace.error[i])})
        if j % tf_every == 0:
            emit("/tf", ti, {"transforms": _frame_transforms(ti, robot, trace.q[i])})
        if ti >= next_path_t:
            done = int(np.searchsorted(path_idx, i, side="right"))
            emit("/path/actual", ti, {"timestamp": _stamp(ti), "frame_id": base,
                                      "poses": actual_poses[:done]})
            next_path_t += PATH_PERIOD_S

    t_end = float(t[-1])
    emit("/path/actual", t_end, {"timestamp": _stamp(t_end), "frame_id": base,
                                 "poses": actual_poses})
    emit("/scene", t_end, {"deletions": [], "entities": [
        _line_entity(t_end, base, "actual_path", [p["position"] for p in actual_poses],
                     _ACTUAL_COLOR)]})
    emit("/metrics", t_end, {"timestamp": _stamp(t_end), "metrics": _json_safe(trace.metrics),
                             "gains": None if trace.gains is None
                             else [float(g) for g in trace.gains]})
    writer.finish()


def _frame_transforms(t: float, robot: Robot, q: np.ndarray) -> list:
    """One transform per link after the base: pose of the link in the previous link's frame.
    The base link is the root frame, so it has no transform of its own."""
    stamp = _stamp(t)
    out = []
    parent, parent_pose = None, None
    for name, pose in robot.link_poses(q).items():
        if parent is not None:
            rel = _relative(parent_pose, pose)
            out.append({"timestamp": stamp, "parent_frame_id": parent, "child_frame_id": name,
                        "translation": _xyz(rel[:3, 3]), "rotation": _quaternion(rel[:3, :3])})
        parent, parent_pose = name, pose
    return out


def _arm_entities(t: float, robot: Robot, q: np.ndarray) -> list:
    """A stick figure: in each link's frame, a segment to the next link's origin. For revolute
    joints that offset is constant in the parent frame, so one message, frame-locked, follows
    the arm through /tf for the whole run."""
    poses = list(robot.link_poses(q).items())
    entities = []
    for (name, pose), (_, child) in zip(poses, poses[1:]):
        offset = _relative(pose, child)[:3, 3]
        if np.linalg.norm(offset) < 1e-9:
            continue
        entity = _line_entity(t, name, f"arm/{name}", [_xyz(np.zeros(3)), _xyz(offset)],
                              _ARM_COLOR, thickness=0.02, scale_invariant=False)
        entity["frame_locked"] = True
        entities.append(entity)
    return entities


def _line_entity(t: float, frame: str, entity_id: str, points: list, color: dict,
                 thickness: float = 3.0, scale_invariant: bool = True) -> dict:
    # thickness is in px when scale_invariant, else in m.
    line = {"type": 0,  # LINE_STRIP
            "pose": {"position": _xyz(np.zeros(3)), "orientation": _IDENTITY},
            "thickness": thickness, "scale_invariant": scale_invariant, "points": points,
            "color": color, "colors": [], "indices": []}
    return {"timestamp": _stamp(t), "frame_id": frame, "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [line],
            "triangles": [], "texts": [], "models": []}


# ------------------------------------------------------------------------------------- reading
def read(path) -> Trace:
    """Read a log written by `write` back into a Trace.

    The arrays are those of the logged samples (all of them at the default rate), bit for bit;
    metrics and gains as written; the scenario rebuilt from the "rrnn.scenario" metadata with
    the robot loaded from the attached URDF. Raises ValueError naming the file if it is not an
    rrnn MCAP log.
    """
    path = pathlib.Path(path)
    try:
        stream = open(path, "rb")
    except OSError as exc:
        raise ValueError(f"cannot read log {str(path)!r}: {exc.strerror or exc}") from None
    try:
        with stream:
            reader = make_reader(stream)
            metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            attachments = {a.name: a.data for a in reader.iter_attachments()}
            messages = {}
            for _, channel, message in reader.iter_messages(
                    topics=["/joint_state", "/tool", "/bounds", "/metrics"]):
                messages.setdefault(channel.topic, []).append(json.loads(message.data))
    except Exception as exc:
        # Garbage or a truncated file surfaces as McapError or as whatever the record parser,
        # a seek or the decompressor raises (struct.error, OSError, zstd errors, JSON errors...).
        raise ValueError(f"{str(path)!r} is not an rrnn MCAP log: "
                         f"{str(exc) or type(exc).__name__}") from None

    missing = [name for name in (SCENARIO_METADATA, RUN_METADATA) if name not in metadata]
    missing += [name for name in (URDF_ATTACHMENT,) if name not in attachments]
    missing += [topic for topic in ("/joint_state", "/tool", "/bounds", "/metrics")
                if not messages.get(topic)]
    if missing:
        raise ValueError(f"{str(path)!r} is not an rrnn MCAP log: no {', '.join(missing)}")

    try:
        run = {k: json.loads(v) for k, v in metadata[RUN_METADATA].items()}
        params = {k: json.loads(v) for k, v in metadata[SCENARIO_METADATA].items()}
        scenario = _scenario(params, attachments[URDF_ATTACHMENT].decode())
        joint = messages["/joint_state"]
        tool = messages["/tool"]
        bounds = messages["/bounds"][0]
        final = messages["/metrics"][-1]
        derivatives = np.array([m["derivatives"] for m in joint], dtype=float)  # (T, K+1, n)
        return Trace(
            scenario=scenario, method=run["method"], orders=run["orders"], dt=run["dt"],
            t=np.array([m["t"] for m in joint], dtype=float),
            q=np.array([m["position"] for m in joint], dtype=float),
            derivatives=np.ascontiguousarray(derivatives.transpose(1, 0, 2)),
            ee=np.array([_vec(m["actual"]) for m in tool]),
            ee_desired=np.array([_vec(m["desired"]) for m in tool]),
            error=np.array([m["error_norm"] for m in tool], dtype=float),
            lower=_bounds_array(bounds["lower"], -np.inf),
            upper=_bounds_array(bounds["upper"], np.inf),
            gains=None if final["gains"] is None else np.array(final["gains"], dtype=float),
            metrics=final["metrics"])
    except (KeyError, TypeError, ValueError, IndexError, _core.RrnnError) as exc:
        raise ValueError(f"{str(path)!r} is not a readable rrnn MCAP log: "
                         f"{type(exc).__name__}: {exc}") from None


def _scenario(params: dict, urdf: str) -> Scenario:
    """Invert Scenario.to_dict: lists back to the arrays and tuples the fields hold."""
    robot_info = params.pop("robot")
    robot = Robot.from_urdf_string(urdf, robot_info["base"], robot_info["tip"])
    params["theta0"] = np.array(params["theta0"], dtype=float)
    if params["waypoints"] is not None:
        params["waypoints"] = np.array(params["waypoints"], dtype=float)
    params["bounds"] = tuple(b if isinstance(b, (int, float)) else np.array(b, dtype=float)
                             for b in params["bounds"])
    return Scenario(robot=robot, **params)


def _bounds_array(rows: list, missing: float) -> np.ndarray:
    return np.array([[missing if v is None else v for v in row] for row in rows], dtype=float)


# ------------------------------------------------------------------------------------- helpers
def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamp(t: float) -> dict:
    sec, nsec = divmod(_ns(t), _NS)
    return {"sec": sec, "nsec": nsec}


def _xyz(v) -> dict:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _vec(d: dict) -> list:
    return [d["x"], d["y"], d["z"]]


def _relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """parent⁻¹ · child of two rigid transforms; R is orthonormal, so Rᵀ inverts it."""
    R, p = parent[:3, :3], parent[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T @ child[:3, :3]
    out[:3, 3] = R.T @ (child[:3, 3] - p)
    return out


def _quaternion(R: np.ndarray) -> dict:
    """Unit quaternion {x, y, z, w} of a rotation matrix (Shepperd: pivot on the largest of
    w², x², y², z² so the square root is never of a small, cancellation-prone number)."""
    trace = R[0, 0] + R[1, 1] + R[2, 2]
    if trace > max(R[0, 0], R[1, 1], R[2, 2]):
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x, y, z = 0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, \
            (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] >= R[1, 1] and R[0, 0] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, \
            (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] >= R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, \
            (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, \
            (R[1, 2] + R[2, 1]) / s, 0.25 * s
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    return {"x": x / norm, "y": y / norm, "z": z / norm, "w": w / norm}


def _batch_fk(robot: Robot, q: np.ndarray) -> np.ndarray:
    poses = robot.forward_kinematics(q)
    return poses.reshape(-1, 4, 4)


def _subsample(indices: np.ndarray, limit: int) -> np.ndarray:
    """At most `limit` + 1 of `indices`, evenly spaced, always with the last one."""
    step = max(1, math.ceil(len(indices) / limit))
    picked = indices[::step]
    return picked if picked[-1] == indices[-1] else np.append(picked, indices[-1])


def _finite_or_none(values) -> list:
    return [float(v) if math.isfinite(v) else None for v in values]


def _json_values(d: dict) -> dict:
    """MCAP metadata values are strings: each one is JSON text."""
    return {k: json.dumps(_json_safe(v), allow_nan=False) for k, v in d.items()}


# ------------------------------------------------------------------------------------- schemas
# Foxglove recognises the well-known schemas by name; their JSON Schemas below follow Foxglove's
# own (foxglove-sdk schemas/jsonschema), trimmed to the fields rrnn writes.
def _obj(title: str, description: str, properties: dict, required=None) -> dict:
    out = {"type": "object", "properties": properties, "description": description}
    if title:
        out["title"] = title
    out["required"] = list(properties) if required is None else required
    return out


def _num(description: str) -> dict:
    return {"type": "number", "description": description}


def _time(description: str) -> dict:
    return {"type": "object", "title": "time", "description": description,
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}}}


def _vector3(title: str, description: str, unit: str) -> dict:
    return _obj(title, description, {a: _num(f"{a} ({unit})") for a in "xyz"})


_QUATERNION = _obj("foxglove.Quaternion", "Rotation as a unit quaternion",
                   {a: _num(f"{a} value") for a in "xyzw"})
_POSE = _obj("foxglove.Pose", "Position (m) and orientation",
             {"position": _vector3("foxglove.Vector3", "Position", "m"),
              "orientation": _QUATERNION})
_COLOR = _obj("foxglove.Color", "RGBA color", {c: _num(f"{c} value in [0, 1]") for c in "rgba"})


def _array(items: dict, description: str) -> dict:
    return {"type": "array", "items": items, "description": description}


def _joint_vector(description: str) -> dict:
    return _array({"type": "number"}, description + "; one entry per joint, in chain order")


def _joint_state_schema(top: int) -> dict:
    orders = ", ".join(f"{k}: {_core.order_name(k)} ({_core.order_unit(k)})"
                       for k in range(top + 1))
    return _obj("rrnn.JointState", "Joint state of one sample of the simulation", {
        "timestamp": _time("Simulated time of the sample"),
        "t": _num("Simulated time (s)"),
        "position": _joint_vector("Joint angles θ (rad)"),
        "derivatives": _array(
            _joint_vector("θ^(k) (rad/s^k)"),
            f"Row k = the k-th time derivative θ^(k) in rad/s^k, k = 0..{top} ({orders}). "
            f"Rows below {top} are the state at t; row {top} is the value commanded over "
            "[t, t + dt)"),
        "top_derivative": _joint_vector(
            f"θ^({top}) ({_core.order_unit(top)}): the controller's top order, as commanded"),
    })


_TOOL_SCHEMA = _obj("rrnn.ToolPoint", "Tool point of one sample, in the base frame", {
    "timestamp": _time("Simulated time of the sample"),
    "t": _num("Simulated time (s)"),
    "actual": _vector3("", "Tool point (m)", "m"),
    "desired": _vector3("", "Desired tool point (m)", "m"),
    "error": _vector3("", "actual − desired (m)", "m"),
    "error_norm": _num("|actual − desired| (m)"),
})

_BOUNDS_SCHEMA = _obj("rrnn.Bounds", "Joint bounds of orders 0..N used by the run", {
    "timestamp": _time("Simulated start time"),
    "joint_names": _array({"type": "string"}, "Joint names, in chain order"),
    "orders": _array({"type": "string"}, "Name of order k (angle, velocity, ...)"),
    "units": _array({"type": "string"}, "Unit of order k (rad/s^k)"),
    "lower": _array(_array({"type": ["number", "null"]}, "Per joint; null = unbounded"),
                    "Row k = lower bound of θ^(k) (rad/s^k)"),
    "upper": _array(_array({"type": ["number", "null"]}, "Per joint; null = unbounded"),
                    "Row k = upper bound of θ^(k) (rad/s^k)"),
})

_METRICS_SCHEMA = _obj("rrnn.Metrics", "Summary of the whole run", {
    "timestamp": _time("Simulated end time"),
    "metrics": {"type": "object", "description": "Trace.metrics: errors in m, times in s, "
                                                 "bounds in rad/s^k (see docs/method.md)"},
    "gains": {"type": ["array", "null"], "items": {"type": "number"},
              "description": "Cascade gains k1..kN (1/s); null for the baselines"},
})

_FRAME_TRANSFORM = _obj("foxglove.FrameTransform", "Pose of the child frame in the parent frame", {
    "timestamp": _time("Timestamp of transform"),
    "parent_frame_id": {"type": "string", "description": "Name of the parent frame"},
    "child_frame_id": {"type": "string", "description": "Name of the child frame"},
    "translation": _vector3("foxglove.Vector3", "Child origin in the parent frame (m)", "m"),
    "rotation": _QUATERNION,
})
_FRAME_TRANSFORMS_SCHEMA = _obj("foxglove.FrameTransforms", "An array of FrameTransform messages",
                                {"transforms": _array(_FRAME_TRANSFORM, "Array of transforms")})

_POSES_IN_FRAME_SCHEMA = _obj("foxglove.PosesInFrame", "An array of timestamped poses", {
    "timestamp": _time("Timestamp of pose"),
    "frame_id": {"type": "string", "description": "Frame of reference"},
    "poses": _array(_POSE, "Poses in 3D space"),
})

_LINE_PRIMITIVE = _obj("foxglove.LinePrimitive", "A series of points connected by lines", {
    "type": {"title": "foxglove.LineType", "description": "Drawing primitive to use for lines",
             "oneOf": [{"title": "LINE_STRIP", "const": 0}, {"title": "LINE_LOOP", "const": 1},
                       {"title": "LINE_LIST", "const": 2}]},
    "pose": _POSE,
    "thickness": _num("Line thickness (px if scale_invariant, else m)"),
    "scale_invariant": {"type": "boolean",
                        "description": "Whether thickness is in screen pixels"},
    "points": _array(_obj("foxglove.Point3", "A point (m)",
                          {a: _num(f"{a} (m)") for a in "xyz"}), "Points along the line"),
    "color": _COLOR,
    "colors": _array(_COLOR, "Per-point colors (empty = use color)"),
    "indices": _array({"type": "integer", "minimum": 0}, "Indices into points (empty = none)"),
})
_UNUSED_PRIMITIVES = _array({"type": "object"}, "Not written by rrnn (always empty)")
_SCENE_ENTITY = _obj("foxglove.SceneEntity", "A visual element in a 3D scene", {
    "timestamp": _time("Timestamp of the entity"),
    "frame_id": {"type": "string", "description": "Frame of reference"},
    "id": {"type": "string", "description": "Identifier: replaces any prior entity with this id"},
    "lifetime": {"type": "object", "title": "duration",
                 "description": "Zero = remains until replaced or deleted",
                 "properties": {"sec": {"type": "integer"},
                                "nsec": {"type": "integer", "minimum": 0,
                                         "maximum": 999999999}}},
    "frame_locked": {"type": "boolean", "description": "Whether the entity follows frame_id"},
    "metadata": _array(_obj("foxglove.KeyValuePair", "A key with its value",
                            {"key": {"type": "string"}, "value": {"type": "string"}}),
                       "Additional metadata"),
    "arrows": _UNUSED_PRIMITIVES, "cubes": _UNUSED_PRIMITIVES, "spheres": _UNUSED_PRIMITIVES,
    "cylinders": _UNUSED_PRIMITIVES,
    "lines": _array(_LINE_PRIMITIVE, "Line primitives"),
    "triangles": _UNUSED_PRIMITIVES, "texts": _UNUSED_PRIMITIVES, "models": _UNUSED_PRIMITIVES,
})
_SCENE_UPDATE_SCHEMA = _obj("foxglove.SceneUpdate", "An update to the entities of a 3D scene", {
    "deletions": _array(_obj("foxglove.SceneEntityDeletion", "Removal of entities", {
        "timestamp": _time("Only matching entities earlier than this are deleted"),
        "type": {"title": "foxglove.SceneEntityDeletionType",
                 "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}]},
        "id": {"type": "string"}}), "Scene entities to delete"),
    "entities": _array(_SCENE_ENTITY, "Scene entities to add or replace"),
})
