"""The messages of an rrnn run, as Foxglove reads them: schemas, encoders and the 3D entities.

Shared by the MCAP log (`rrnn.log`) and the live view (`rrnn.live`), so a file and a live session
carry the same channels and bytes.

Every message is protobuf. The rrnn.* schemas are those of rrnn.proto, in this package's
proto folder (one FileDescriptorSet, package `rrnn`, built by the protobuf runtime:
`file_descriptor`); the foxglove.* ones are Foxglove's own, and their messages are encoded by the
foxglove-sdk's message classes (`foxglove.messages`). The protobuf runtime encodes and decodes
/bounds and /metrics.
Why protobuf and not JSON: formatting 2.9 M floats as JSON text costs ~0.3 s even from C++ and
~10 s from Python, and the text is twice the size of the binary doubles. /joint_state and /tool
(two messages per sample, 80 000 for the 40 s square) have every field present at a fixed size,
so T of them are one numpy structured array (`Layout`): encoding and decoding are column copies,
not a Python object per message (the protobuf runtime takes ~7 µs a message: 0.3 s for the
square's 40 000 /joint_state messages, against 0.04 s); the tests decode them with the runtime.

Times are SIMULATED: log time = round(t · 1e9) ns, so a run starts at the epoch in Foxglove's
timeline.

Channels (topic: schema):

    /joint_state   rrnn.JointState           every logged sample: t (s) and, per derivative order
                                             k = 0..K, a field named after it (position (rad),
                                             velocity (rad/s), acceleration, jerk, snap, crackle,
                                             d6, d7, d8 (rad/s^k)), one value per joint.
                                             /joint_state.velocity[3] is a plot path.
    /tool          rrnn.ToolPoint            every logged sample: t (s), actual and desired tool
                                             point ({x, y, z}, m), error_norm = |actual − desired|
                                             (m). (The error vector is one subtraction away and
                                             would add ~1 MB to a 40 s log.)
    /bounds        rrnn.Bounds               joint names and, per order k = 0..N, <order>_lower
                                             and <order>_upper (rad/s^k; ±inf = none), once per
                                             BOUNDS_PERIOD_S and at the end, so a plot draws a line.
    /metrics       rrnn.Metrics              at the end: Trace.metrics as JSON text and the gains
                                             (1/s; empty for the baselines).
    /tf            foxglove.FrameTransforms  one transform per link (parent link → link), at most
                                             TF_MAX_RATE_HZ.
    /path/desired  foxglove.PosesInFrame     at the start: the whole desired tool path.
    /path/actual   foxglove.PosesInFrame     the tool path so far, once per PATH_PERIOD_S, and
                                             whole at the end.
    /scene         foxglove.SceneUpdate      at the start: the desired path as a line and a stick
                                             figure of the arm (one frame-locked segment per
                                             link); at the end: the actual path.

In Foxglove: a 3D panel with display frame = the robot's base link shows the arm (/tf, /scene)
and the paths; a Plot panel takes /joint_state.<order>[j] against /bounds.<order>_upper[j].
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass

import numpy as np

from rrnn import _core
from rrnn.jsonutil import json_safe as _json_safe

#: Field name of derivative order k in /joint_state and (with _lower / _upper) in /bounds.
ORDER_FIELDS = ("position", "velocity", "acceleration", "jerk", "snap", "crackle", "d6", "d7", "d8")
#: /tf is written at most this often (Hz): film rate, at which the iiwa's tool point moves at
#: most ~2 mm between frames on the paper's paths; 50 Hz cost 0.26 MB more of the 40 s square's
#: log (10.24 against 9.98 MB) and 100 Hz 1 MB more.
TF_MAX_RATE_HZ = 25.0
#: Period (s) of the growing /path/actual messages and of the repeated /bounds.
PATH_PERIOD_S = 1.0
BOUNDS_PERIOD_S = 1.0
#: Paths (/path/*, /scene lines) are subsampled to at most this many points: a 0.15 m circle drawn
#: with 1000 points is smooth, and a growing path stays small.
MAX_PATH_POINTS = 1000

JOINT_STATE, TOOL_POINT, BOUNDS, METRICS = (
    "rrnn.JointState",
    "rrnn.ToolPoint",
    "rrnn.Bounds",
    "rrnn.Metrics",
)

_NS = 1_000_000_000


# ------------------------------------------------------------------------ protobuf wire format
# https://protobuf.dev/programming-guides/encoding/ : a key is varint(field << 3 | wire type);
# wire type 1 = 8 bytes little-endian (double), 5 = 4 bytes (float), 2 = varint length + bytes
# (messages, packed repeated scalars). Only the constant key and length bytes of the fixed
# layouts (`Layout`) are written here; every other message goes through the protobuf runtime
# or the foxglove-sdk's message classes.
_FIXED64, _LEN, _FIXED32 = 1, 2, 5


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        low, n = n & 0x7F, n >> 7
        if n:
            out.append(low | 0x80)
        else:
            out.append(low)
            return bytes(out)


def _key(number: int, wire: int) -> bytes:
    return _varint(number << 3 | wire)


def _bounds_fields(top: int) -> list:
    names = []
    for k in range(top + 1):
        names += [f"{ORDER_FIELDS[k]}_lower", f"{ORDER_FIELDS[k]}_upper"]
    return names


#: Value precision of /joint_state and /tool: the numpy type of each group of values. t, bounds
#: and metrics are always float64.
#:   "float64": every value exact.
#:   "mixed" (the log's default): the joint positions (order 0) and the tool points in float64,
#:     since they carry micrometre errors of metre-sized values; the derivatives (orders >= 1) and
#:     error_norm in float32, each relative to its own magnitude (2**-23 ≈ 1.2e-7), which no plot
#:     shows and which shrinks the 40 s square's log by 40 %.
#:   "float32": every value of /joint_state and /tool in float32.
#: float32 values are rounded toward zero (see `to_float32`).
PRECISIONS = {
    "float64": {"position": "<f8", "derivatives": "<f8", "point": "<f8", "error": "<f8"},
    "mixed": {"position": "<f8", "derivatives": "<f4", "point": "<f8", "error": "<f4"},
    "float32": {"position": "<f4", "derivatives": "<f4", "point": "<f4", "error": "<f4"},
}
_FLOAT32_MAX = float(np.finfo(np.float32).max)


class Float32RangeError(_core.RrnnError):
    """A value to be stored as float32 is beyond float32's range."""


#: The smallest float64 magnitude that float32 rounds to infinity: FLT_MAX plus half a step.
_FLOAT32_OVERFLOW = 2.0**128 - 2.0**103
#: Below this magnitude float32 is subnormal, with fewer than 24 significant bits.
_FLOAT32_TINY = 2.0**-126
#: The float64 significand bits float32 does not have.
_BELOW_FLOAT32 = np.uint64((1 << 29) - 1)


def to_float32(values) -> np.ndarray:
    """`values` as float32, rounded toward zero: |stored| <= |exact|, so a value within bounds
    that contain 0 (every derivative bound does) stays within them after rounding. Off by less
    than one float32 step (relative 2**-23); NaN and ±inf stay as they are.

    Raises ValueError (naming the first such value) for a finite value beyond float32's range
    (±3.4e38), which float32 cannot store."""
    x = np.ascontiguousarray(values, dtype=float)
    magnitude = np.abs(x)
    big = (magnitude >= _FLOAT32_OVERFLOW) & np.isfinite(x)
    if big.any():
        where = np.unravel_index(np.flatnonzero(big)[0], x.shape)
        raise ValueError(
            f"value {float(x[where])!r} at index {tuple(int(i) for i in where)} is "
            f"beyond float32's range (|value| <= {_FLOAT32_MAX:.6g})"
        )
    # Toward zero is truncation: with the 29 significand bits float32 lacks cleared, a normal
    # float32 magnitude is exact in float32 and converts without rounding (one pass, no
    # fix-up of the half that rounding to nearest moves away from zero). NaN keeps its bits.
    bits = x.view(np.uint64)
    f = np.where(np.isnan(x), bits, bits & ~_BELOW_FLOAT32).view(np.float64).astype(np.float32)
    tiny = (magnitude < _FLOAT32_TINY) & (magnitude > 0)
    if tiny.any():  # subnormal in float32: round, then step back toward zero where it went out
        small = x[tiny]
        g = small.astype(np.float32)
        away = np.abs(g.astype(float)) > np.abs(small)
        g[away] = np.nextafter(g[away], np.float32(0))
        f[tiny] = g
    return f


#: The schema file of the rrnn.* messages, as the logs name it; its text (at precision "mixed")
#: is python/rrnn/proto/rrnn.proto.
PROTO_FILE = "rrnn/rrnn.proto"


@functools.cache
def file_descriptor(precision: str = "float64"):
    """The FileDescriptorProto (google.protobuf.descriptor_pb2) of every rrnn.* message, their
    reals typed as `precision` gives (see PRECISIONS and rrnn/proto/rrnn.proto). proto3, so the
    repeated reals are packed."""
    from google.protobuf import descriptor_pb2 as pb

    F = pb.FieldDescriptorProto
    real = {"<f8": F.TYPE_DOUBLE, "<f4": F.TYPE_FLOAT}
    types = {group: real[dtype] for group, dtype in PRECISIONS[precision].items()}
    file = pb.FileDescriptorProto(name=PROTO_FILE, package="rrnn", syntax="proto3")

    def message(name: str, fields: list) -> None:
        m = file.message_type.add(name=name)
        for field, number, type_, *repeated in fields:
            # json_name = name: Foxglove shows the snake_case name.
            f = m.field.add(
                name=field,
                number=number,
                json_name=field,
                type=type_,
                label=F.LABEL_REPEATED if repeated else F.LABEL_OPTIONAL,
            )
            if type_ == F.TYPE_MESSAGE:
                f.type_name = ".rrnn.Vector3"

    message("Vector3", [(a, i + 1, types["point"]) for i, a in enumerate("xyz")])
    message(
        "JointState",
        [("t", 1, F.TYPE_DOUBLE)]
        + [
            (name, k + 2, types["position" if k == 0 else "derivatives"], "repeated")
            for k, name in enumerate(ORDER_FIELDS)
        ],
    )
    message(
        "ToolPoint",
        [
            ("t", 1, F.TYPE_DOUBLE),
            ("actual", 2, F.TYPE_MESSAGE),
            ("desired", 3, F.TYPE_MESSAGE),
            ("error_norm", 5, types["error"]),
        ],
    )
    message(
        "Bounds",
        [("joint_names", 1, F.TYPE_STRING, "repeated")]
        + [
            (name, i + 2, F.TYPE_DOUBLE, "repeated")
            for i, name in enumerate(_bounds_fields(len(ORDER_FIELDS) - 1))
        ],
    )
    message(
        "Metrics", [("metrics_json", 1, F.TYPE_STRING), ("gains", 2, F.TYPE_DOUBLE, "repeated")]
    )
    return file


@functools.cache
def descriptor_set(precision: str = "float64") -> bytes:
    """The FileDescriptorSet of every rrnn.* schema (schema encoding "protobuf") at
    `precision`, serialized: what a log stores as each rrnn.* channel's schema."""
    from google.protobuf import descriptor_pb2 as pb

    return pb.FileDescriptorSet(file=[file_descriptor(precision)]).SerializeToString()


@functools.cache
def message_class(name: str, precision: str = "float64"):
    """The protobuf runtime's message class of rrnn.* message `name` (e.g. "rrnn.Bounds")."""
    from google.protobuf import descriptor_pool, message_factory

    pool = descriptor_pool.DescriptorPool()
    pool.Add(file_descriptor(precision))
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


@dataclass(frozen=True)
class SchemaSpec:
    """A channel's schema as MCAP stores it."""

    name: str
    encoding: str
    data: bytes


def rrnn_schema(name: str, precision: str = "float64") -> SchemaSpec:
    return SchemaSpec(name, "protobuf", descriptor_set(precision))


def foxglove_schema(name: str) -> SchemaSpec:
    """Foxglove's own schema of foxglove.<name>, as the SDK ships it."""
    from foxglove import messages

    schema = getattr(messages, name).get_schema()
    return SchemaSpec(schema.name, schema.encoding, bytes(schema.data))


# --------------------------------------------------------------- fixed-layout rrnn.* messages
class Layout:
    """A protobuf message in which every field is present with a fixed size, as a numpy
    structured dtype: key and length bytes are constant columns, values are float columns.

    items: (name, field number, count) for a real (count None) or a packed repeated real (count
    values), or (name, field number, [sub-items]) for an embedded message; a 4th element "<f8"
    or "<f4" overrides `real`, the numpy type of the reals (double or float on the wire).
    """

    def __init__(self, items: list, real: str = "<f8"):
        self.real = real
        self.columns: list = []  # (column name, numpy dtype)
        self.constants: dict = {}  # column name -> its bytes
        self.values: list = []  # value column names, in order
        self._add(items, "")
        self.dtype = np.dtype(self.columns)  # packed: no alignment padding
        self.size = self.dtype.itemsize

    def _add(self, items: list, prefix: str) -> int:
        size = 0
        for name, number, kind, *override in items:
            full = prefix + name
            real = override[0] if override else self.real
            width = np.dtype(real).itemsize
            if isinstance(kind, list):
                sub = Layout(kind, self.real)
                head = _key(number, _LEN) + _varint(sub.size)
                size += self._constant(f"{full}#", head)
                self._add(kind, full + ".")
                size += sub.size
            elif kind is None:
                wire = _FIXED64 if width == 8 else _FIXED32
                size += self._constant(f"{full}#", _key(number, wire))
                self.columns.append((full, real))
                self.values.append(full)
                size += width
            else:
                size += self._constant(f"{full}#", _key(number, _LEN) + _varint(width * kind))
                self.columns.append((full, real, (kind,)))
                self.values.append(full)
                size += width * kind
        return size

    def _constant(self, column: str, data: bytes) -> int:
        self.columns.append((column, "u1", (len(data),)))
        self.constants[column] = np.frombuffer(data, dtype=np.uint8)
        return len(data)

    def encode(self, count: int, values: dict) -> list[bytes]:
        """`count` messages; values maps each value column to an array of leading size count."""
        table = np.empty(count, dtype=self.dtype)
        for column, data in self.constants.items():
            table[column] = data
        for column in self.values:
            data = values[column]
            if self.dtype[column].base == np.float32:
                try:
                    data = to_float32(data)
                except ValueError as exc:
                    raise Float32RangeError(
                        f"field {column!r} (index: message, value): {exc}; "
                        "precision 'float64' stores it"
                    ) from None
            table[column] = data
        buffer = table.tobytes()
        size = self.size
        return [buffer[i : i + size] for i in range(0, count * size, size)]

    def decode(self, payloads: list[bytes]) -> np.ndarray:
        """The structured array of `payloads`; raises ValueError naming the first message that
        does not have this layout."""
        self.check_sizes(
            np.fromiter((len(p) for p in payloads), dtype=np.int64, count=len(payloads))
        )
        return self.decode_rows(np.frombuffer(b"".join(payloads), np.uint8).reshape(-1, self.size))

    def check_sizes(self, sizes: np.ndarray) -> None:
        """Raise ValueError naming the first message whose size (bytes) is not this layout's."""
        wrong = np.flatnonzero(np.asarray(sizes) != self.size)
        if wrong.size:
            raise ValueError(
                f"message {wrong[0]} has {sizes[wrong[0]]} bytes, not the "
                f"{self.size} of this layout"
            )

    def decode_rows(self, rows: np.ndarray) -> np.ndarray:
        """The structured array of messages given as a (messages, size) uint8 array; raises
        ValueError naming the first message that does not have this layout."""
        table = np.ascontiguousarray(rows).view(self.dtype).reshape(len(rows))
        for column, data in self.constants.items():
            bad = np.flatnonzero((table[column] != data).any(axis=1))
            if bad.size:
                raise ValueError(
                    f"message {bad[0]} has other field keys than this layout "
                    f"(at field {column[:-1]!r})"
                )
        return table


_VECTOR3 = [("x", 1, None), ("y", 2, None), ("z", 3, None)]


def joint_state_layout(top: int, n_joints: int, precision: str = "float64") -> Layout:
    """rrnn.JointState with orders 0..top of n_joints joints."""
    types = PRECISIONS[precision]
    return Layout(
        [("t", 1, None, "<f8")]
        + [
            (ORDER_FIELDS[k], k + 2, n_joints, types["position" if k == 0 else "derivatives"])
            for k in range(top + 1)
        ]
    )


def tool_layout(precision: str = "float64") -> Layout:
    types = PRECISIONS[precision]
    return Layout(
        [
            ("t", 1, None, "<f8"),
            ("actual", 2, _VECTOR3),
            ("desired", 3, _VECTOR3),
            ("error_norm", 5, None, types["error"]),
        ],
        types["point"],
    )


def encode_joint_states(
    t: np.ndarray, derivatives: np.ndarray, precision: str = "float64"
) -> list[bytes]:
    """t (T,) s, derivatives (K + 1, T, n) rad/s^k → T rrnn.JointState messages."""
    layout = joint_state_layout(derivatives.shape[0] - 1, derivatives.shape[2], precision)
    values = {"t": t, **{ORDER_FIELDS[k]: derivatives[k] for k in range(derivatives.shape[0])}}
    return layout.encode(len(t), values)


def encode_tool_points(
    t: np.ndarray,
    ee: np.ndarray,
    ee_desired: np.ndarray,
    error: np.ndarray,
    precision: str = "float64",
) -> list[bytes]:
    """t (T,) s, ee, ee_desired (T, 3) m, error (T,) m → T rrnn.ToolPoint messages."""
    values = {"t": t, "error_norm": error}
    for name, points in (("actual", ee), ("desired", ee_desired)):
        for i, axis in enumerate("xyz"):
            values[f"{name}.{axis}"] = points[:, i]
    return tool_layout(precision).encode(len(t), values)


def encode_bounds(joint_names: list, lower: np.ndarray, upper: np.ndarray) -> bytes:
    """lower, upper (N + 1, n) rad/s^k, ±inf = none (protobuf doubles carry ±inf exactly)."""
    fields = {}
    for k in range(len(lower)):
        fields[f"{ORDER_FIELDS[k]}_lower"] = np.asarray(lower[k], dtype=float).tolist()
        fields[f"{ORDER_FIELDS[k]}_upper"] = np.asarray(upper[k], dtype=float).tolist()
    return message_class(BOUNDS)(joint_names=list(joint_names), **fields).SerializeToString()


def _parse(name: str, data: bytes):
    from google.protobuf.message import DecodeError

    try:
        return message_class(name).FromString(data)
    except DecodeError as exc:
        raise ValueError(f"the {name} message cannot be parsed: {exc}") from None


def decode_bounds(data: bytes, top: int, n_joints: int):
    """(joint names, lower (top + 1, n), upper (top + 1, n)) of an rrnn.Bounds message; raises
    ValueError naming a field of orders 0..top that does not have n_joints values."""
    message = _parse(BOUNDS, data)
    lower = np.empty((top + 1, n_joints))
    upper = np.empty((top + 1, n_joints))
    for k in range(top + 1):
        for side, out in (("lower", lower), ("upper", upper)):
            name = f"{ORDER_FIELDS[k]}_{side}"
            row = getattr(message, name)
            if len(row) != n_joints:
                raise ValueError(
                    f"field {name!r} is missing or has {len(row)} values, not {n_joints}"
                )
            out[k] = row
    return list(message.joint_names), lower, upper


def encode_metrics(metrics: dict, gains) -> bytes:
    text = json.dumps(_json_safe(metrics), allow_nan=False, separators=(",", ":"))
    gains = [] if gains is None else np.asarray(gains, dtype=float).tolist()
    return message_class(METRICS)(metrics_json=text, gains=gains).SerializeToString()


def decode_metrics(data: bytes):
    """(metrics dict, gains array, empty without gains) of an rrnn.Metrics message."""
    message = _parse(METRICS, data)
    if not message.metrics_json:
        raise ValueError("no metrics_json field")
    return json.loads(message.metrics_json), np.array(message.gains, dtype=float)


# ----------------------------------------------------------------------- what a run publishes
@dataclass
class Stream:
    """The messages of one channel: payloads[i] at log time times_ns[i] (ns of simulated time).
    `latched`: one-off messages a viewer that connects later still needs (the live view repeats
    the latest one to each new subscriber)."""

    topic: str
    schema: SchemaSpec
    times_ns: np.ndarray
    payloads: list[bytes]
    latched: bool = False


def robot_of(trace):
    """The robot a trace ran on (`trace.robot` where the Trace has it)."""
    robot = getattr(trace, "robot", None)
    return robot if robot is not None else trace.scenario.robot


def sample_stride(trace, rate_hz: float | None) -> int:
    """Every stride-th sample of the trace is logged; rate_hz None = every sample. See
    check_log_rate for the rates accepted."""
    if rate_hz is None:
        return 1
    t = trace.t
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return check_log_rate(rate_hz, sample_period(trace), span)


#: Relative round-off allowed when a rate divides the sample rate: the sample spacing is a
#: median of differences of times up to ~1e5 s, exact to ~1e-11 relative.
_RATE_RTOL = 1e-9


def check_log_rate(rate_hz, sample_period_s: float, span_s: float) -> int:
    """The stride (samples per logged sample) of logging rate `rate_hz` (Hz) for a trace sampled
    every `sample_period_s` s over `span_s` s (first to last sample), or RrnnError.

    A rate is accepted when it is the sample rate 1/sample_period_s divided by a whole number k
    (within round-off) and at least one logged interval fits in the run (k · sample_period_s ≤
    span_s), so the log holds two samples or more and its timestamps keep the trace's spacing.
    Anything else would have to be rounded to a different rate, which the log would then not
    say: it is refused, with the nearest rates that are exact. A run of one sample (span 0) logs
    that sample at any rate. Usable before a run: sample_period_s = record_every · dt,
    span_s = the duration."""
    if isinstance(rate_hz, bool) or not (
        isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0
    ):
        raise _core.RrnnError(f"rate_hz (Hz) must be a finite number > 0, got {rate_hz!r}")
    if not (span_s > 0):
        return 1
    if not (math.isfinite(sample_period_s) and sample_period_s > 0):
        raise _core.RrnnError(
            f"cannot log at rate_hz (--log-rate) {rate_hz:.6g} Hz: the "
            f"trace's sample spacing is {sample_period_s!r} s, not > 0"
        )
    sample_rate = 1.0 / sample_period_s
    most = max(1, math.floor(span_s / sample_period_s * (1.0 + _RATE_RTOL)))  # largest k
    name = f"rate_hz (--log-rate) {rate_hz:.6g} Hz"
    valid = (
        f"the valid rates are {sample_rate:.6g} Hz / k for a whole k from 1 to {most} "
        f"({sample_rate:.6g} down to {sample_rate / most:.6g} Hz), or none to log every "
        "sample"
    )
    ratio = sample_rate / rate_hz  # inf for a rate below ~1e-308 Hz: refused as too low
    if ratio < 1.0 - _RATE_RTOL:
        raise _core.RrnnError(
            f"{name} is above the run's sample rate of {sample_rate:.6g} Hz: {valid}"
        )
    if ratio > most * (1.0 + _RATE_RTOL):
        raise _core.RrnnError(
            f"{name} is below one logged interval in the {span_s:.6g} s run: {valid}"
        )
    stride = max(1, round(ratio))
    if abs(ratio - stride) > _RATE_RTOL * ratio:
        nearest = [
            f"{sample_rate / k:.6g} Hz (k = {k})"
            for k in (math.floor(ratio), math.ceil(ratio))
            if 1 <= k <= most
        ]
        raise _core.RrnnError(
            f"{name} is not {sample_rate:.6g} Hz divided by a whole number k "
            f"({sample_rate:.6g} / {rate_hz:.6g} = {ratio:.6g}): the nearest "
            f"valid rates are {' and '.join(nearest)}"
        )
    return stride


def sample_period(trace) -> float:
    """Spacing (s) of the trace's samples: the median of the differences of the times."""
    t = trace.t
    return float(np.median(np.diff(np.asarray(t, dtype=float)))) if len(t) > 1 else float(trace.dt)


def streams(trace, stride: int = 1, precision: str = "float64") -> list[Stream]:
    """Every message of the run, channel by channel, logging every stride-th sample; the
    /joint_state and /tool values in `precision` (see PRECISIONS)."""
    if precision not in PRECISIONS:
        raise _core.RrnnError(
            f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}"
        )
    from foxglove import messages as fm

    robot = robot_of(trace)
    base = robot.base_link
    n_samples = len(trace.t)
    if n_samples == 0:
        raise _core.RrnnError("cannot log an empty trace (no samples)")
    logged = np.arange(0, n_samples, stride)
    t = np.asarray(trace.t, dtype=float)
    ns = np.round(t * 1e9).astype(np.int64)
    dt_logged = stride * sample_period(trace)
    # The 1e-9 keeps an exact ratio (10.000000000000002) from rounding up to one more.
    tf_every = max(1, math.ceil(1.0 / (TF_MAX_RATE_HZ * dt_logged) - 1e-9))
    t0_ns, end_ns = int(ns[logged[0]]), int(ns[-1])
    out = []

    def add(topic, schema, times, payloads, latched=False):
        out.append(Stream(topic, schema, np.asarray(times, dtype=np.int64), payloads, latched))

    add(
        "/joint_state",
        rrnn_schema(JOINT_STATE, precision),
        ns[logged],
        encode_joint_states(t[logged], trace.derivatives[:, logged], precision),
    )
    add(
        "/tool",
        rrnn_schema(TOOL_POINT, precision),
        ns[logged],
        encode_tool_points(
            t[logged], trace.ee[logged], trace.ee_desired[logged], trace.error[logged], precision
        ),
    )
    bounds = encode_bounds(
        robot.joint_names,
        np.asarray(trace.lower, dtype=float),
        np.asarray(trace.upper, dtype=float),
    )
    bound_times = _periodic(ns[logged], BOUNDS_PERIOD_S)
    add(
        "/bounds",
        rrnn_schema(BOUNDS, precision),
        bound_times,
        [bounds] * len(bound_times),
        latched=True,
    )

    tf_idx = logged[::tf_every]
    add(
        "/tf",
        foxglove_schema("FrameTransforms"),
        ns[tf_idx],
        frame_transforms(robot, ns[tf_idx], trace.q[tf_idx]),
    )

    path_idx = _subsample(logged, MAX_PATH_POINTS)
    desired_xyz = trace.ee_desired[path_idx].tolist()
    actual_xyz = trace.ee[path_idx].tolist()
    identity = fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
    add(
        "/path/desired",
        foxglove_schema("PosesInFrame"),
        [t0_ns],
        [
            fm.PosesInFrame(
                timestamp=_stamp(fm, t0_ns),
                frame_id=base,
                poses=[
                    fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=identity)
                    for x, y, z in desired_xyz
                ],
            ).encode()
        ],
        latched=True,
    )

    # Positions as in /tool; the orientation of the tip shows how the redundancy is used.
    tips = np.asarray(robot.forward_kinematics(trace.q[path_idx])).reshape(-1, 4, 4)
    quats = quaternions(tips[:, :3, :3])
    actual = [
        fm.Pose(
            position=fm.Vector3(x=x, y=y, z=z),
            orientation=fm.Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]),
        )
        for (x, y, z), q in zip(actual_xyz, quats.tolist())
    ]
    path_times = [int(x) for x in _periodic(ns[logged], PATH_PERIOD_S)[1:-1]] + [end_ns]
    path_payloads = []
    for when in path_times:
        done = int(np.searchsorted(ns[path_idx], when, side="right"))
        path_payloads.append(
            fm.PosesInFrame(timestamp=_stamp(fm, when), frame_id=base, poses=actual[:done]).encode()
        )
    add("/path/actual", foxglove_schema("PosesInFrame"), path_times, path_payloads)

    scene_start = fm.SceneUpdate(
        entities=[
            _line_entity(
                fm, t0_ns, base, "desired_path", _points(fm, desired_xyz), (0.2, 0.6, 1.0, 1.0)
            ),
            *arm_entities(fm, robot, t0_ns, trace.q[logged[0]]),
        ]
    ).encode()
    scene_end = fm.SceneUpdate(
        entities=[
            _line_entity(
                fm, end_ns, base, "actual_path", _points(fm, actual_xyz), (1.0, 0.45, 0.1, 1.0)
            )
        ]
    ).encode()
    add(
        "/scene",
        foxglove_schema("SceneUpdate"),
        [t0_ns, end_ns],
        [scene_start, scene_end],
        latched=True,
    )

    add(
        "/metrics",
        rrnn_schema(METRICS, precision),
        [end_ns],
        [encode_metrics(trace.metrics, trace.gains)],
        latched=True,
    )
    return out


def _periodic(times_ns: np.ndarray, period_s: float) -> np.ndarray:
    """The first time, one per period after it and the last time."""
    start, end = int(times_ns[0]), int(times_ns[-1])
    step = round(period_s * _NS)
    picks = np.arange(start, end, step, dtype=np.int64)
    return np.append(picks, end)


def _subsample(indices: np.ndarray, limit: int) -> np.ndarray:
    """At most `limit` + 1 of `indices`, evenly spaced, always with the last one."""
    step = max(1, math.ceil(len(indices) / limit))
    picked = indices[::step]
    return picked if picked[-1] == indices[-1] else np.append(picked, indices[-1])


def _points(fm, xyz: list) -> list:
    return [fm.Point3(x=x, y=y, z=z) for x, y, z in xyz]


def _stamp(fm, ns: int):
    sec, nsec = divmod(int(ns), _NS)
    return fm.Timestamp(sec, nsec)


# ------------------------------------------------------------------------- kinematics for /tf
def link_poses_batch(robot, q: np.ndarray) -> np.ndarray:
    """(m, L, 4, 4): the pose of every link at each of the m configurations q (m, n) rad.
    Uses the robot's batched call where it exists; otherwise one C++ call per configuration
    (4000 calls for 40 s at 100 Hz take ~15 ms)."""
    batch = getattr(robot, "link_poses_batch", None)
    if batch is not None:
        return np.asarray(batch(q))
    core = getattr(robot, "_core", None)
    if core is not None:
        return np.array([np.asarray(core.link_poses(row)) for row in q])
    return np.array([list(robot.link_poses(row).values()) for row in q])


def relative(parent: np.ndarray, child: np.ndarray) -> np.ndarray:
    """parent⁻¹ · child of stacks (..., 4, 4) of rigid transforms; Rᵀ inverts an orthonormal R."""
    R = np.swapaxes(parent[..., :3, :3], -1, -2)
    out = np.zeros(np.broadcast_shapes(parent.shape, child.shape))
    out[..., :3, :3] = R @ child[..., :3, :3]
    out[..., :3, 3] = (R @ (child[..., :3, 3] - parent[..., :3, 3])[..., None])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as x, y, z, w of rotation matrices (..., 3, 3). Shepperd: pivot
    on the largest of w², x², y², z², so no square root is of a small, cancellation-prone
    number."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    squares = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22],
        axis=-1,
    )  # 4w², 4x², 4y², 4z²
    pivot = np.argmax(squares, axis=-1)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(squares, pivot[..., None], -1)[..., 0], 1e-300))
    d21, d02, d10 = (
        R[..., 2, 1] - R[..., 1, 2],
        R[..., 0, 2] - R[..., 2, 0],
        R[..., 1, 0] - R[..., 0, 1],
    )
    s01, s02, s12 = (
        R[..., 0, 1] + R[..., 1, 0],
        R[..., 0, 2] + R[..., 2, 0],
        R[..., 1, 2] + R[..., 2, 1],
    )
    candidates = np.stack(
        [
            np.stack([d21 / s, d02 / s, d10 / s, 0.25 * s], -1),  # pivot w
            np.stack([0.25 * s, s01 / s, s02 / s, d21 / s], -1),  # pivot x
            np.stack([s01 / s, 0.25 * s, s12 / s, d02 / s], -1),  # pivot y
            np.stack([s02 / s, s12 / s, 0.25 * s, d10 / s], -1),  # pivot z
        ],
        axis=-2,
    )
    q = np.take_along_axis(candidates, pivot[..., None, None], -2)[..., 0, :]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def frame_transforms(robot, times_ns: np.ndarray, q: np.ndarray) -> list[bytes]:
    """One foxglove.FrameTransforms per configuration (the foxglove-sdk's message classes): each
    link after the base in its parent link's frame (the base link is the root frame, so it has
    no transform of its own)."""
    from foxglove import messages as fm

    names = robot.link_names
    poses = link_poses_batch(robot, q)  # (m, L, 4, 4)
    rel = relative(poses[:, :-1], poses[:, 1:])  # (m, L - 1, 4, 4)
    quats = quaternions(rel[..., :3, :3]).tolist()  # (m, L - 1, 4)
    trans = rel[..., :3, 3].tolist()  # (m, L - 1, 3)
    pairs = list(zip(names[:-1], names[1:]))
    out = []
    for when, translations, rotations in zip(times_ns.tolist(), trans, quats):
        stamp = _stamp(fm, when)
        out.append(
            fm.FrameTransforms(
                transforms=[
                    fm.FrameTransform(
                        timestamp=stamp,
                        parent_frame_id=parent,
                        child_frame_id=child,
                        translation=fm.Vector3(x=t[0], y=t[1], z=t[2]),
                        rotation=fm.Quaternion(x=r[0], y=r[1], z=r[2], w=r[3]),
                    )
                    for (parent, child), t, r in zip(pairs, translations, rotations)
                ]
            ).encode()
        )
    return out


def arm_entities(fm, robot, when_ns: int, q: np.ndarray) -> list:
    """A stick figure: in each link's frame, a segment to the next link's origin. For revolute
    joints that offset is constant in the parent frame, so one frame-locked message follows the
    arm through /tf for the whole run."""
    poses = link_poses_batch(robot, np.asarray(q, dtype=float)[None])[0]
    names = robot.link_names
    offsets = relative(poses[:-1], poses[1:])[:, :3, 3]
    entities = []
    for name, offset in zip(names, offsets):
        if np.linalg.norm(offset) < 1e-9:
            continue
        points = _points(fm, [[0.0, 0.0, 0.0], offset.tolist()])
        entities.append(
            _line_entity(
                fm,
                when_ns,
                name,
                f"arm/{name}",
                points,
                (0.8, 0.8, 0.8, 1.0),
                thickness=0.02,
                scale_invariant=False,
                frame_locked=True,
            )
        )
    return entities


def _line_entity(
    fm,
    when_ns: int,
    frame: str,
    entity_id: str,
    points: list,
    rgba: tuple,
    *,
    thickness: float = 3.0,
    scale_invariant: bool = True,
    frame_locked: bool = False,
):
    # thickness is in px when scale_invariant, else in m.
    line = fm.LinePrimitive(
        type=fm.LinePrimitiveLineType.LineStrip,
        pose=fm.Pose(
            position=fm.Vector3(x=0.0, y=0.0, z=0.0),
            orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
        ),
        thickness=thickness,
        scale_invariant=scale_invariant,
        points=points,
        color=fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
    )
    return fm.SceneEntity(
        timestamp=_stamp(fm, when_ns),
        frame_id=frame,
        id=entity_id,
        lifetime=fm.Duration(0, 0),
        frame_locked=frame_locked,
        lines=[line],
    )


def open_channels(all_streams: list[Stream], context) -> list:
    """One foxglove-sdk channel per stream, in `context` (a foxglove.Context: only the sinks
    of that context, one MCAP file or one server, see them)."""
    import foxglove

    return [
        foxglove.Channel(
            s.topic,
            message_encoding=s.schema.encoding,
            context=context,
            schema=foxglove.Schema(
                name=s.schema.name, encoding=s.schema.encoding, data=s.schema.data
            ),
        )
        for s in all_streams
    ]


def merged_order(all_streams: list[Stream]):
    """(stream index, message index, log time) of every message in log-time order; messages of
    one instant keep the channel order of `all_streams` (joint state before tool before /tf)."""
    times = np.concatenate([s.times_ns for s in all_streams])
    which = np.concatenate([np.full(len(s.times_ns), i) for i, s in enumerate(all_streams)])
    index = np.concatenate([np.arange(len(s.times_ns)) for s in all_streams])
    order = np.argsort(times, kind="stable")
    return which[order], index[order], times[order]
