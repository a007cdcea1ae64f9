"""MCAP logs: round trip, Foxglove-readable channels and paths, metadata, atomic writes, verified
reads of damaged files.

The files are read here with independent tools where that is possible: the `mcap` package for
the container and `google.protobuf` (loading the schemas stored in the file) for the messages.
"""

import dataclasses
import json
import math
import os
import pathlib
import re
import struct
import time
import zlib
from types import SimpleNamespace

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import Writer

import rrnn
from rrnn import files, log
from rrnn import foxglove as fg
from rrnn.log import mcap_reader

ARRAYS = ("t", "q", "derivatives", "ee", "ee_desired", "error", "lower", "upper")
FOXGLOVE = {
    "/tf": "foxglove.FrameTransforms",
    "/path/desired": "foxglove.PosesInFrame",
    "/path/actual": "foxglove.PosesInFrame",
    "/scene": "foxglove.SceneUpdate",
}
RRNN = {
    "/joint_state": "rrnn.JointState",
    "/tool": "rrnn.ToolPoint",
    "/bounds": "rrnn.Bounds",
    "/metrics": "rrnn.Metrics",
}
README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


@pytest.fixture(scope="module")
def circle():
    # governor=False: the path's own timing, so the run is 2 s (2000 samples at 1 kHz); the
    # governor would stretch a circle this fast to ~24 s, which only makes these tests slower.
    return rrnn.simulate(
        rrnn.Scenario.preset("circle", duration=2.0, method="rrnn", orders=5, governor=False)
    )


@pytest.fixture(scope="module")
def circle_log(circle, tmp_path_factory):
    return log.write(circle, tmp_path_factory.mktemp("log") / "circle.mcap")


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    """A small log for the damage tests: each read costs little, so many can run."""
    trace = rrnn.simulate(rrnn.Scenario.preset("circle", duration=0.3, orders=3))
    path = log.write(trace, tmp_path_factory.mktemp("short") / "short.mcap")
    return path, log.read(path)


# ------------------------------------------------------------------------ independent decoding
def _summary(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary()


def _decoder(schema):
    """Message class for `schema` (a stored MCAP schema), built by google.protobuf from the
    FileDescriptorSet in the file: what Foxglove does with a protobuf channel."""
    files = list(descriptor_pb2.FileDescriptorSet.FromString(schema.data).file)
    pool = descriptor_pool.DescriptorPool()
    added = set()
    while files:  # dependencies first
        ready = [f for f in files if set(f.dependency) <= added]
        assert ready, f"unresolvable dependencies in the schema of {schema.name}"
        for f in ready:
            pool.Add(f)
            added.add(f.name)
            files.remove(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))


def _messages(path, topic):
    """[(mcap message, decoded protobuf)] of `topic`, in log-time order."""
    with open(path, "rb") as f:
        out, classes = [], {}
        for schema, _, message in make_reader(f).iter_messages(topics=[topic]):
            cls = classes.setdefault(schema.id, _decoder(schema))
            out.append((message, cls.FromString(message.data)))
    return out


def _stored(trace, precision):
    """The arrays of `trace` as a log of `precision` stores them: float32 groups rounded toward
    zero (fg.to_float32, checked on its own in test_to_float32_rounds_toward_zero)."""
    types = fg.PRECISIONS[precision]

    def held(values, group):
        values = np.asarray(values, dtype=float)
        return fg.to_float32(values).astype(float) if types[group] == "<f4" else values

    d = np.asarray(trace.derivatives, dtype=float)
    derivatives = np.concatenate([held(d[:1], "position"), held(d[1:], "derivatives")])
    return {
        "t": trace.t,
        "q": held(trace.q, "position"),
        "derivatives": derivatives,
        "ee": held(trace.ee, "point"),
        "ee_desired": held(trace.ee_desired, "point"),
        "error": held(trace.error, "error"),
        "lower": trace.lower,
        "upper": trace.upper,
    }


def _assert_same_trace(back, trace, precision="mixed"):
    """`back` holds exactly what a log of `precision` stores of `trace`."""
    expected = _stored(trace, precision)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), expected[name], err_msg=name)
        assert getattr(back, name).shape == getattr(trace, name).shape, name
        assert getattr(back, name).dtype == np.float64, name
    if trace.gains is None:
        assert back.gains is None
    else:
        np.testing.assert_array_equal(back.gains, trace.gains)
    assert back.metrics == trace.metrics
    assert (back.method, back.orders, back.dt) == (trace.method, trace.orders, trace.dt)


def _assert_same_scenario(back, scenario):
    assert isinstance(back, rrnn.Scenario)
    assert back.to_dict() == scenario.to_dict()
    for f in dataclasses.fields(rrnn.Scenario):
        a, b = getattr(back, f.name), getattr(scenario, f.name)
        if f.name == "robot":
            assert (a.urdf, a.base_link, a.tip_link) == (b.urdf, b.base_link, b.tip_link)
        elif f.name == "bounds":
            assert len(a) == len(b)
            for x, y in zip(a, b):
                np.testing.assert_array_equal(x, y)
        elif isinstance(b, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=f.name)
        else:
            assert a == b, f.name


# ----------------------------------------------------------------------------------- round trip
def test_round_trip_rrnn(circle, circle_log):
    # The default precision ("mixed"): positions, tool points, t and bounds bit for bit; the
    # derivatives and error_norm as float32 stores them, rounded toward zero.
    back = log.read(circle_log)
    _assert_same_trace(back, circle, "mixed")
    _assert_same_scenario(back.scenario, circle.scenario)
    assert len(back.t) == len(circle.t) == 2000  # default rate: every sample
    for name in ("t", "q", "ee", "ee_desired", "lower", "upper"):
        np.testing.assert_array_equal(getattr(back, name), getattr(circle, name), err_msg=name)
    np.testing.assert_array_equal(back.derivatives[0], circle.derivatives[0])
    exact, held = circle.derivatives[1:], back.derivatives[1:]
    assert not np.array_equal(held, exact)  # float32 really is stored
    step = np.spacing(np.abs(exact).astype(np.float32)).astype(float)  # one float32 step
    assert np.all(np.abs(held - exact) < step)
    assert np.all(np.abs(held) <= np.abs(exact)) and np.all(held * exact >= 0)
    # Toward zero: every derivative the run held within its bounds is within them in the log.
    lo, hi = circle.lower[1:, None, :], circle.upper[1:, None, :]
    inside = (exact >= lo) & (exact <= hi)
    assert inside.mean() > 0.9
    assert ((held >= lo) & (held <= hi))[inside].all()


def test_round_trip_float64_is_exact(circle, tmp_path):
    back = log.read(log.write(circle, tmp_path / "f64.mcap", precision="float64"))
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(circle, name), err_msg=name)
    assert back.metrics == circle.metrics


def test_to_float32_rounds_toward_zero():
    # The float32 of largest magnitude not beyond the value: representable, not farther from 0,
    # and the next float32 away from 0 overshoots. Normal, subnormal and edge values.
    rng = np.random.default_rng(7)
    tiny = float(np.finfo(np.float32).smallest_subnormal)
    x = np.concatenate(
        [
            rng.normal(size=2000) * 10.0 ** rng.integers(-40, 38, 2000),
            [
                0.0,
                -0.0,
                1.0,
                -1.0,
                0.1,
                -0.1,
                1 / 3,
                tiny,
                -tiny,
                tiny / 3,
                float(np.finfo(np.float32).max),
                3.4e38,
                1.5e-45,
                1e-300,
            ],
        ]
    )
    r = fg.to_float32(x)
    assert r.dtype == np.float32
    r64 = r.astype(float)
    assert np.all(np.abs(r64) <= np.abs(x))
    assert np.all(r64 * x >= 0)
    with np.errstate(over="ignore"):  # the step beyond float32's largest value is inf
        away = np.nextafter(r, np.copysign(np.inf, x).astype(np.float32)).astype(float)
    assert np.all(np.abs(away) > np.abs(x))
    exact = x == x.astype(np.float32).astype(float)  # representable values stay as they are
    np.testing.assert_array_equal(r64[exact], x[exact])
    special = fg.to_float32([np.inf, -np.inf, np.nan])
    assert special[0] == np.inf and special[1] == -np.inf and np.isnan(special[2])
    with pytest.raises(ValueError, match=r"1e\+39 at index \(1,\).*float32's range"):
        fg.to_float32([1.0, 1e39])
    # Around the ends of float32's normal range: below FLT_MAX plus half a step the value is
    # stored as FLT_MAX (round to nearest would too), from there on it is refused; around the
    # smallest normal magnitude 2**-126 the same rule as everywhere.
    flt_max = float(np.finfo(np.float32).max)
    below = np.nextafter(2.0**128 - 2.0**103, 0.0)
    assert fg.to_float32([below, -below]).tolist() == [flt_max, -flt_max]
    with pytest.raises(ValueError, match="float32's range"):
        fg.to_float32([-(2.0**128 - 2.0**103)])
    edge = np.array(
        [
            2.0**-126,
            np.nextafter(2.0**-126, 0.0),
            np.nextafter(2.0**-126, 1.0),
            -np.nextafter(2.0**-126, 0.0),
            2.0**-149 * 1.5,
            2.0**-150,
        ]
    )
    stored = fg.to_float32(edge).astype(float)
    assert np.all(np.abs(stored) <= np.abs(edge)) and np.all(stored * edge >= 0)
    assert stored.tolist() == [
        2.0**-126,
        2.0**-126 - 2.0**-149,
        2.0**-126,
        -(2.0**-126 - 2.0**-149),
        2.0**-149,
        0.0,
    ]
    strided = rng.normal(size=(50, 6))[:, ::2]  # a column view of the logged arrays
    np.testing.assert_array_equal(fg.to_float32(strided), fg.to_float32(strided.copy()))


def test_round_trip_baseline_with_array_fields(tmp_path):
    # Waypoints, (2, n) bounds, explicit gains and unbounded orders: every kind of field, and
    # ±inf bounds that must come back as ±inf.
    n = 7
    scenario = rrnn.Scenario.preset(
        "waypoints",
        duration=0.5,
        method="pinv",
        orders=3,
        gains=[3.0, 4.0, 5.0],
        bounds=(2.0, np.vstack([-0.3 * np.ones(n), 0.2 * np.ones(n)])),
        options={"record_every": 2},
    )
    trace = rrnn.simulate(scenario)
    assert np.isinf(trace.upper[2:]).all()
    back = log.read(log.write(trace, tmp_path / "wp.mcap"))
    _assert_same_trace(back, trace, "mixed")
    _assert_same_scenario(back.scenario, scenario)
    assert back.gains is None


def test_round_trip_without_scenario(tmp_path):
    # simulate(robot, controller, path, ...) runs no recipe: the log holds the run alone.
    setup = rrnn.Scenario.preset("line", duration=0.2).build()
    robot = setup.robot
    trace = rrnn.simulate(robot, setup.controller, setup.path, setup.q0, options=setup.options)
    assert trace.scenario is None
    back = log.read(log.write(trace, tmp_path / "bare.mcap"))
    _assert_same_trace(back, trace, "mixed")
    assert back.scenario is None
    assert (back.robot.urdf, back.robot.base_link, back.robot.tip_link) == (
        robot.urdf,
        robot.base_link,
        robot.tip_link,
    )


def test_sample_period_is_the_median_spacing():
    # The median of the differences (odd and even counts), not the mean or the first one; dt
    # for a single sample; NaN if a time is NaN.
    t = np.cumsum(np.r_[0.0, np.full(500, 1e-3), np.full(499, 2e-3)])
    assert fg.sample_period(SimpleNamespace(t=t, dt=1e-3)) == float(np.median(np.diff(t)))
    assert fg.sample_period(SimpleNamespace(t=t[:4], dt=5.0)) == 1e-3
    assert fg.sample_period(SimpleNamespace(t=np.array([0.0, 1.0, 3.0]), dt=5.0)) == 1.5
    assert fg.sample_period(SimpleNamespace(t=np.array([7.0]), dt=0.25)) == 0.25
    assert math.isnan(fg.sample_period(SimpleNamespace(t=np.array([0.0, 1.0, np.nan]), dt=1.0)))


def test_rate_hz_subsamples(circle, tmp_path):
    back = log.read(log.write(circle, tmp_path / "c100.mcap", rate_hz=100))
    assert len(back.t) == 200  # 1/10 of the 2000 samples
    stored = _stored(circle, "mixed")
    for name in ("t", "q", "ee", "ee_desired", "error"):
        np.testing.assert_array_equal(getattr(back, name), stored[name][::10], err_msg=name)
    np.testing.assert_array_equal(back.derivatives, stored["derivatives"][:, ::10])
    assert back.metrics == circle.metrics
    assert len(_messages(tmp_path / "c100.mcap", "/tf")) == 50  # 25 Hz at most


def test_float32_precision_rounds_values_only(circle, circle_log, tmp_path):
    path = log.write(circle, tmp_path / "f32.mcap", precision="float32")
    back = log.read(path)
    # Each value is the float32 next to the exact one toward zero; times, bounds and metrics
    # stay exact.
    _assert_same_trace(back, circle, "float32")
    for name in ("q", "derivatives", "ee", "ee_desired", "error"):
        assert not np.array_equal(getattr(back, name), getattr(circle, name)), name
    for name in ("t", "lower", "upper"):
        np.testing.assert_array_equal(getattr(back, name), getattr(circle, name), err_msg=name)
    assert back.metrics == circle.metrics
    # What Foxglove sees: float fields in the stored schema.
    (_, decoded), *_ = _messages(path, "/joint_state")
    fields = decoded.DESCRIPTOR.fields_by_name
    assert fields["velocity"].type == fields["position"].type == fields["velocity"].TYPE_FLOAT
    assert fields["t"].type == fields["t"].TYPE_DOUBLE
    np.testing.assert_array_equal(decoded.velocity, fg.to_float32(circle.derivatives[1, 0]))
    f64 = log.write(circle, tmp_path / "f64.mcap", precision="float64").stat().st_size
    assert path.stat().st_size < circle_log.stat().st_size < 0.8 * f64
    with pytest.raises(log.LogError, match="precision"):
        log.write(circle, tmp_path / "x.mcap", precision="float16")


def test_mixed_precision_schema(circle, circle_log):
    # Default: position and the tool points are doubles in the schema, higher orders floats.
    (_, decoded), *_ = _messages(circle_log, "/joint_state")
    fields = decoded.DESCRIPTOR.fields_by_name
    double, single = fields["t"].TYPE_DOUBLE, fields["t"].TYPE_FLOAT
    assert fields["t"].type == fields["position"].type == double
    assert {fields[name].type for name in fg.ORDER_FIELDS[1:]} == {single}
    (_, tool), *_ = _messages(circle_log, "/tool")
    tool_fields = tool.DESCRIPTOR.fields_by_name
    assert tool_fields["error_norm"].type == single
    assert {f.type for f in tool_fields["actual"].message_type.fields} == {double}
    with open(circle_log, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(metadata["rrnn.run"]["precision"]) == "mixed"


def test_values_beyond_float32(circle, tmp_path):
    # A derivative float32 cannot store: "mixed" writes that log in float64, "float32" refuses.
    derivatives = circle.derivatives.copy()
    derivatives[2, 5, 3] = -1e39
    huge = dataclasses.replace(circle, derivatives=derivatives)
    path = log.write(huge, tmp_path / "huge.mcap")
    with open(path, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert json.loads(metadata["rrnn.run"]["precision"]) == "float64"
    back = log.read(path)
    np.testing.assert_array_equal(back.derivatives, derivatives)
    with pytest.raises(log.LogError, match=r"'acceleration'.*-1e\+39 at index \(5, 3\)"):
        log.write(huge, tmp_path / "f32.mcap", precision="float32")
    assert not (tmp_path / "f32.mcap").exists()


@pytest.mark.parametrize("rate", [0, -5.0, math.nan, math.inf, "100", True])
def test_bad_rate_raises(circle, tmp_path, rate):
    with pytest.raises(rrnn.RrnnError, match="rate_hz") as info:
        log.write(circle, tmp_path / "x.mcap", rate_hz=rate)
    assert isinstance(info.value, log.LogError)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "rate, expected",
    [
        # circle: 2000 samples 1 ms apart, spanning 1.999 s, so k (the stride) may be 1..1999.
        (
            1e-300,
            (
                "1e-300 Hz is below one logged interval in the 1.999 s run: the valid rates are "
                "1000 Hz / k for a whole k from 1 to 1999 (1000 down to 0.50025 Hz)"
            ),
        ),
        (0.5, "0.5 Hz is below one logged interval"),
        (1e300, "1e+300 Hz is above the run's sample rate of 1000 Hz"),
        (1000.5, "1000.5 Hz is above the run's sample rate of 1000 Hz"),
        (
            300,
            (
                "300 Hz is not 1000 Hz divided by a whole number k (1000 / 300 = 3.33333): the "
                "nearest valid rates are 333.333 Hz (k = 3) and 250 Hz (k = 4)"
            ),
        ),
        (1000 / 1999.5, "0.500125 Hz is below one logged interval"),  # between k = 1999 and 2000
    ],
)
def test_rate_without_a_whole_stride_raises(circle, tmp_path, rate, expected):
    with pytest.raises(log.LogError, match=r"rate_hz \(--log-rate\) ") as info:
        log.write(circle, tmp_path / "x.mcap", rate_hz=rate)
    assert expected in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_every_whole_stride_is_a_valid_rate(circle, tmp_path):
    # The extremes of the range: every sample, and two samples (the first and the last).
    assert fg.sample_stride(circle, 1000.0) == 1
    assert fg.sample_stride(circle, 1000 / 3) == 3  # 333.33… Hz: exact within round-off
    back = log.read(log.write(circle, tmp_path / "two.mcap", rate_hz=1000 / 1999))
    np.testing.assert_array_equal(back.t, circle.t[[0, 1999]])
    # Before a run: the same rule from the planned sample spacing and duration.
    assert fg.check_log_rate(10.0, 1e-3, 40.0) == 100
    with pytest.raises(rrnn.RrnnError, match="above the run's sample rate of 100 Hz"):
        fg.check_log_rate(1000.0, 1e-2, 40.0)


def test_progress_reaches_one(circle, tmp_path):
    seen = []
    log.write(circle, tmp_path / "p.mcap", progress=seen.append)
    assert len(seen) >= 3  # 2000 + 2000 + ... messages: at least two intermediate reports
    assert all(0 < a < b for a, b in zip(seen, seen[1:]))
    assert seen[-1] == 1.0


def test_write_progress_bar_shows_a_percentage(circle, tmp_path, monkeypatch):
    # As `rrnn simulate` draws it once a write takes longer than its delay: the bar follows
    # the writer's own fraction, intermediate percentages included.
    import io

    from rrnn import progress

    monkeypatch.setattr(log.writer, "_PROGRESS_EVERY", 50)
    done = [0.0]
    seen = []

    def report(f):
        done[0] = f
        seen.append(f)
        time.sleep(0.002)  # slow enough for the bar to draw between reports

    stream = io.StringIO()
    progress.run_with_progress(
        lambda: log.write(circle, tmp_path / "bar.mcap", progress=report),
        "writing bar.mcap",
        True,
        stream=stream,
        delay=0.0,
        interval=0.005,
        fraction=lambda: done[0],
    )
    shown = [int(x) for x in re.findall(r"writing bar\.mcap \[[#.]+\] +(\d+) %", stream.getvalue())]
    assert any(0 < x < 100 for x in shown), stream.getvalue()[:300]
    assert shown == sorted(shown)
    assert seen[-1] == 1.0


# ------------------------------------------------------------------------- channels and schemas
def test_channels_schemas_and_encodings(circle_log):
    from foxglove import messages

    summary = _summary(circle_log)
    by_topic = {c.topic: c for c in summary.channels.values()}
    assert set(by_topic) == {*RRNN, *FOXGLOVE}
    for topic, name in {**RRNN, **FOXGLOVE}.items():
        channel = by_topic[topic]
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding, schema.name) == (
            "protobuf",
            "protobuf",
            name,
        ), topic
        if name.startswith("foxglove."):
            # Foxglove's own schema, byte for byte as the SDK ships it: the 3D panel knows it.
            official = getattr(messages, name.split(".")[1]).get_schema()
            assert schema.data == bytes(official.data), topic
        else:
            assert schema.data == fg.descriptor_set("mixed"), topic
    counts = summary.statistics.channel_message_counts
    ids = {t: c.id for t, c in by_topic.items()}
    assert counts[ids["/metrics"]] == counts[ids["/path/desired"]] == 1
    assert counts[ids["/scene"]] == 2
    assert counts[ids["/joint_state"]] == counts[ids["/tool"]] == 2000
    assert counts[ids["/tf"]] == 50  # 1 kHz samples, /tf at 25 Hz
    assert counts[ids["/bounds"]] == 3  # t = 0, 1 s and the end: a line in a plot


def test_joint_state_fields_decode_to_the_trace(circle, circle_log):
    msgs = _messages(circle_log, "/joint_state")
    fields = [f.name for f in msgs[0][1].DESCRIPTOR.fields]
    assert fields == ["t", *fg.ORDER_FIELDS]
    times = np.round(circle.t * 1e9).astype(np.int64)
    stored = _stored(circle, "mixed")
    for i, (message, decoded) in enumerate(msgs):
        assert message.log_time == message.publish_time == times[i]
        assert decoded.t == circle.t[i]
        for k, name in enumerate(fg.ORDER_FIELDS[:6]):
            np.testing.assert_array_equal(getattr(decoded, name), stored["derivatives"][k, i])
        assert list(decoded.d6) == []  # orders above the run's top order stay empty
    tool = _messages(circle_log, "/tool")
    for i in (0, 777, 1999):
        d = tool[i][1]
        np.testing.assert_array_equal([d.actual.x, d.actual.y, d.actual.z], circle.ee[i])
        np.testing.assert_array_equal([d.desired.x, d.desired.y, d.desired.z], circle.ee_desired[i])
        assert d.error_norm == stored["error"][i]


def test_bounds_per_order_fields(tmp_path):
    trace = rrnn.simulate(
        rrnn.Scenario.preset("line", duration=0.3, bounds=(2.0, 0.2), method="pinv")
    )
    path = log.write(trace, tmp_path / "line.mcap")
    (_, first), *_ = _messages(path, "/bounds")
    assert list(first.joint_names) == trace.scenario.robot.joint_names
    assert list(first.velocity_lower) == [-0.2] * 7 and list(first.position_upper) == [2.0] * 7
    assert list(first.acceleration_upper) == [math.inf] * 7  # unbounded order: ±inf
    assert list(first.acceleration_lower) == [-math.inf] * 7


def test_metrics_message(circle, circle_log):
    ((_, metrics),) = _messages(circle_log, "/metrics")
    assert json.loads(metrics.metrics_json) == circle.metrics
    np.testing.assert_array_equal(metrics.gains, circle.gains)


# ----------------------------------------------------- message paths: Foxglove's grammar + schema
# Foxglove's message path syntax (https://docs.foxglove.dev/docs/visualization/message-path-syntax):
# a topic name, then a chain of `.field` (drill into a nested field) and `[index]` (index into an
# array, negative from the end), one level per step. Slices, filters and math modifiers exist
# too; the paths rrnn documents use none of them, so the check below rejects them.
_TOPIC = r"/[A-Za-z0-9_]+(?:/[A-Za-z0-9_]+)*"
_STEP = r"\.[A-Za-z_][A-Za-z0-9_]*|\[-?[0-9]+\]"
_PATH = re.compile(rf"({_TOPIC})((?:{_STEP})*)")


def _check_path(path: str, schemas: dict, n_joints: int) -> None:
    match = _PATH.fullmatch(path)
    assert match, f"{path!r} is not a Foxglove message path (topic, then .field / [index])"
    topic, rest = match.groups()
    assert topic in schemas, f"{path!r}: no channel {topic}"
    descriptor = schemas[topic].DESCRIPTOR
    repeated = False
    for step in re.findall(_STEP, rest):
        if step.startswith("."):
            assert descriptor is not None and not repeated, (
                f"{path!r}: {step} applied to a value without fields"
            )
            field = descriptor.fields_by_name.get(step[1:])
            assert field is not None, f"{path!r}: {descriptor.full_name} has no field {step[1:]}"
            repeated = field.is_repeated
            descriptor = field.message_type
        else:
            assert repeated, f"{path!r}: {step} indexes a value that is not an array"
            assert -n_joints <= int(step[1:-1]) < n_joints, f"{path!r}: index out of range"
            repeated = False


def _documented_paths(text: str) -> list:
    """Every `...` span of `text` that starts with / and is not a file path."""
    spans = re.findall(r"`(/[^`\s]*)`", text)
    return [s for s in spans if not re.search(r"\.(md|py|sh|cpp|hpp|urdf|mcap)$", s)]


@pytest.fixture(scope="module")
def schemas(circle_log):
    summary = _summary(circle_log)
    return {c.topic: _decoder(summary.schemas[c.schema_id]) for c in summary.channels.values()}


def test_message_path_check_rejects_bad_paths(schemas):
    for bad in (
        "/joint_state.derivatives[1][3]",
        "/joint_state.velocity.x",
        "/nope.x",
        "/joint_state.velocity[7]",
        "/tool[0]",
        "joint_state.velocity[0]",
        "/joint_state.velocity[1:3]",
    ):
        with pytest.raises(AssertionError):
            _check_path(bad, schemas, 7)
    for good in (
        "/joint_state.velocity[3]",
        "/joint_state.crackle[-1]",
        "/tool.actual.x",
        "/bounds.jerk_upper[0]",
        "/tf.transforms[2].translation.z",
        "/scene",
    ):
        _check_path(good, schemas, 7)


def test_module_documented_paths_are_plottable(schemas):
    paths = re.findall(r"(/[a-z_/]+(?:\.[a-z_]+|\[[0-9]+\])+)", fg.__doc__)
    assert "/joint_state.velocity[3]" in paths
    for path in paths:
        _check_path(path, schemas, 7)


@pytest.mark.parametrize("doc", [README, README.parent / "docs" / "cli.md"], ids=lambda p: p.name)
def test_readme_paths_are_plottable(schemas, doc):
    paths = _documented_paths(doc.read_text())
    assert any("." in p for p in paths), f"{doc.name} shows no plot path"
    for path in paths:
        _check_path(path, schemas, 7)


# ------------------------------------------------------------------- foxglove.* message content
def _to_matrix(tf):
    x, y, z, w = tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [tf.translation.x, tf.translation.y, tf.translation.z]
    return T


def test_tf_chains_to_forward_kinematics(circle, circle_log):
    robot = circle.scenario.robot
    msgs = _messages(circle_log, "/tf")
    times_ns = np.round(circle.t * 1e9).astype(np.int64)
    for message, d in msgs[::17] + [msgs[-1]]:
        transforms = list(d.transforms)
        # One transform per link; the base link is the root frame, not a child of anything.
        assert [tf.child_frame_id for tf in transforms] == robot.link_names[1:]
        assert [tf.parent_frame_id for tf in transforms] == robot.link_names[:-1]
        i = int(np.searchsorted(times_ns, message.log_time))
        assert times_ns[i] == message.log_time
        stamp = transforms[0].timestamp
        assert stamp.seconds * 10**9 + stamp.nanos == message.log_time
        T = np.eye(4)
        for tf, (name, pose) in zip(transforms, list(robot.link_poses(circle.q[i]).items())[1:]):
            T = T @ _to_matrix(tf)
            np.testing.assert_allclose(T, pose, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(T, robot.forward_kinematics(circle.q[i]), atol=1e-9)


def test_tf_bytes_equal_the_sdks_encoding(circle_log):
    # /tf is the foxglove-sdk's encoding: the message built again with the SDK's own
    # foxglove.messages objects from what the official schema decodes is the same bytes, with
    # no field left unknown to that schema.
    from foxglove import messages as fm
    from google.protobuf.unknown_fields import UnknownFieldSet

    msgs = _messages(circle_log, "/tf")
    cls = type(msgs[0][1])
    for message, d in msgs[::23] + [msgs[-1]]:
        assert len(UnknownFieldSet(d)) == 0
        for tf in d.transforms:
            assert len(UnknownFieldSet(tf)) == 0
        sdk = fm.FrameTransforms(
            transforms=[
                fm.FrameTransform(
                    timestamp=fm.Timestamp(tf.timestamp.seconds, tf.timestamp.nanos),
                    parent_frame_id=tf.parent_frame_id,
                    child_frame_id=tf.child_frame_id,
                    translation=fm.Vector3(
                        x=tf.translation.x, y=tf.translation.y, z=tf.translation.z
                    ),
                    rotation=fm.Quaternion(
                        x=tf.rotation.x, y=tf.rotation.y, z=tf.rotation.z, w=tf.rotation.w
                    ),
                )
                for tf in d.transforms
            ]
        ).encode()
        assert sdk == message.data
        assert cls.FromString(sdk) == d


def test_quaternions_of_every_pivot():
    # Rotations by π and near π about each axis exercise all four branches of Shepperd's method.
    rng = np.random.default_rng(3)
    axes = np.vstack([np.eye(3), rng.normal(size=(50, 3))])
    angles = np.concatenate([[math.pi] * 3, rng.uniform(-math.pi, math.pi, 50)])
    for axis, angle in zip(axes, angles):
        axis = axis / np.linalg.norm(axis)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        x, y, z, w = fg.quaternions(R)
        expected = np.append(axis * math.sin(angle / 2), math.cos(angle / 2))
        assert (
            min(
                np.abs(np.array([x, y, z, w]) - expected).max(),
                np.abs(np.array([x, y, z, w]) + expected).max(),
            )
            < 1e-12
        )


def test_paths_and_scene(circle, circle_log):
    base = circle.scenario.robot.base_link
    ((_, desired),) = _messages(circle_log, "/path/desired")
    assert desired.frame_id == base
    pts = np.array([[p.position.x, p.position.y, p.position.z] for p in desired.poses])
    np.testing.assert_array_equal(pts[0], circle.ee_desired[0])
    np.testing.assert_array_equal(pts[-1], circle.ee_desired[-1])
    actual = _messages(circle_log, "/path/actual")
    assert len(actual) >= 2 and all(d.frame_id == base for _, d in actual)
    assert len(actual[-1][1].poses) == len(desired.poses)  # full path at the end
    sizes = [len(d.poses) for _, d in actual]
    assert sizes == sorted(sizes)  # the path grows

    (_, first), (_, last) = _messages(circle_log, "/scene")
    ids = [e.id for e in first.entities]
    assert "desired_path" in ids and any(i.startswith("arm/") for i in ids)
    assert all(e.frame_locked for e in first.entities if e.id.startswith("arm/"))
    line = first.entities[ids.index("desired_path")].lines[0]
    assert line.type == 0 and len(line.points) == len(desired.poses)  # LINE_STRIP
    assert [e.id for e in last.entities] == ["actual_path"]
    end = last.entities[0].lines[0].points[-1]
    np.testing.assert_array_equal([end.x, end.y, end.z], circle.ee[-1])


# ------------------------------------------------------------------------ metadata, attachment
def test_metadata(circle, circle_log):
    with open(circle_log, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    scenario = metadata["rrnn.scenario"]
    assert all(isinstance(v, str) for v in scenario.values())
    assert {k: json.loads(v) for k, v in scenario.items()} == circle.scenario.to_dict()
    run = {k: json.loads(v) for k, v in metadata["rrnn.run"].items()}
    assert run["rrnn_version"] == rrnn.__version__
    assert (run["method"], run["orders"], run["dt"]) == ("rrnn", 5, circle.dt)
    import hashlib

    assert run["urdf_sha256"] == hashlib.sha256(circle.scenario.robot.urdf.encode()).hexdigest()


def test_urdf_attachment(circle, circle_log):
    with open(circle_log, "rb") as f:
        attachments = list(make_reader(f).iter_attachments())
    assert [(a.name, a.media_type) for a in attachments] == [("robot.urdf", "application/xml")]
    assert attachments[0].data.decode() == circle.scenario.robot.urdf


# ------------------------------------------------------------------------------- atomic writes
def test_failed_write_leaves_nothing(circle, tmp_path, monkeypatch):
    # Interrupted midway: the file already holds chunks of messages.
    monkeypatch.setattr(log.writer, "_PROGRESS_EVERY", 100)
    for error in (RuntimeError("boom"), KeyboardInterrupt()):
        seen = []

        def interrupt(fraction, seen=seen, error=error):
            seen.append(fraction)
            if fraction > 0.5:
                raise error

        with pytest.raises(type(error)):
            log.write(circle, tmp_path / "run.mcap", progress=interrupt)
        assert 0.5 < seen[-1] < 1.0
        assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_existing_file(circle, tmp_path):
    target = tmp_path / "run.mcap"
    target.write_bytes(b"previous")

    def failing(fraction):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError):
        log.write(circle, target, progress=failing)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_temp_name_is_short_and_hidden(circle, tmp_path, monkeypatch):
    names = []
    real = os.replace

    def spy(src, dst):
        names.append(pathlib.Path(src).name)
        return real(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    longest = tmp_path / ("x" * (os.pathconf(tmp_path, "PC_NAME_MAX") - 5) + ".mcap")
    log.write(circle, longest)  # a legal name stays legal: the temp name does not derive from it
    assert longest.is_file()
    assert re.fullmatch(r"\.rrnn-[0-9a-f]{8}\.tmp", names[0])


def test_only_unlocked_old_temps_of_ours_are_removed(circle, tmp_path):
    # The writer's rule (rrnn.files.remove_stale_temps): a temporary of our naming is a killed
    # writer's leftover only when no writer holds its flock AND it is older than
    # STALE_TEMP_AGE_S (the age covers the instant between a writer creating its temporary and
    # locking it). Every other combination stays.
    import fcntl

    old = time.time() - 2 * files.STALE_TEMP_AGE_S
    stale = tmp_path / ".rrnn-0123abcd.tmp"  # ours, old, unlocked: removed
    fresh = tmp_path / ".rrnn-89abcdef.tmp"  # ours, unlocked but new: just created, kept
    held = tmp_path / ".rrnn-4567cdef.tmp"  # ours, old but locked by a live writer: kept
    other = tmp_path / ".rrnn-notours.tmp"  # old and unlocked, not our naming: kept
    for p in (stale, fresh, held, other):
        p.write_bytes(b"partial")
    for p in (stale, held, other):
        os.utime(p, (old, old))
    writer = os.open(held, os.O_RDONLY)
    try:
        fcntl.flock(writer, fcntl.LOCK_EX)  # what a writer still filling it holds
        log.write(circle, tmp_path / "run.mcap")
        assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
            [fresh.name, held.name, other.name, "run.mcap"]
        )
    finally:
        os.close(writer)
    # Its writer gone (the lock dies with it), the old temporary is removed by the next write.
    log.write(circle, tmp_path / "run2.mcap")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [fresh.name, other.name, "run.mcap", "run2.mcap"]
    )


def test_refuses_pipe(circle, tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    with pytest.raises(rrnn.RrnnError, match="not a regular file"):
        log.write(circle, fifo)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]


def test_missing_directory_raises(circle, tmp_path):
    missing = tmp_path / "no" / "such"
    with pytest.raises(rrnn.RrnnError, match="does not exist") as info:
        log.write(circle, missing / "run.mcap")
    assert str(missing) in str(info.value)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(rrnn.RrnnError, match="is not a directory") as info:
        log.write(circle, a_file / "run.mcap")
    assert str(a_file) in str(info.value)


def test_unwritable_directory_raises(circle, tmp_path, monkeypatch):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):
            # root ignores the mode bits: make access() report what it would for anyone else.
            real_access = os.access
            monkeypatch.setattr(
                os,
                "access",
                lambda p, mode, **kw: (
                    False if str(p) == str(locked) else real_access(p, mode, **kw)
                ),
            )
        with pytest.raises(rrnn.RrnnError, match="not writable") as info:
            log.write(circle, locked / "run.mcap")
        assert str(locked) in str(info.value)
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)


# ------------------------------------------------------------------------------ verified reads
def _same(a, b) -> bool:
    try:
        _assert_same_trace(a, b)
        _assert_same_scenario(a.scenario, b.scenario)
        return True
    except AssertionError:
        return False


def _record_starts(data: bytes) -> list:
    """Offsets of the top-level MCAP records (opcode u8, length u64, body)."""
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        out.append(pos)
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    return out


def _expect_clean_failure(path, where):
    with pytest.raises(log.LogError) as info:
        log.read(path)
    message = str(info.value)
    assert str(path) in message, where
    assert "not an rrnn" not in message, f"{where}: a damaged rrnn log called foreign: {message}"
    return message


@pytest.mark.slow
def test_flipped_bytes_fail_cleanly_or_change_nothing(short_log, tmp_path):
    path, original = short_log
    data = path.read_bytes()
    rng = np.random.default_rng(20250610)
    # Seeded positions all over the file, plus each record's opcode and length and the
    # first/last byte of each record body: headers, chunks, CRC fields, footer, magic.
    positions = set(rng.integers(0, len(data), 300).tolist())
    for start in _record_starts(data):
        positions |= {start, start + 1, start + 8, start + 9}
    positions |= {0, 7, len(data) - 1, len(data) - 8, len(data) - 9}
    positions = sorted(p for p in positions if 0 <= p < len(data))
    damaged = tmp_path / "damaged.mcap"
    failures = 0
    for pos in positions:
        broken = bytearray(data)
        broken[pos] ^= int(rng.integers(1, 256))
        damaged.write_bytes(bytes(broken))
        try:
            back = log.read(damaged)
        except log.LogError as exc:
            message = str(exc)
            assert str(damaged) in message, pos
            assert "not an rrnn" not in message, (pos, message)
            failures += 1
            continue
        assert _same(back, original), f"byte {pos} flipped: read returned different data"
    assert failures == len(positions)  # every byte of a log is under some CRC


def test_chunk_damage_names_the_chunk(short_log, tmp_path):
    path, _ = short_log
    data = bytearray(path.read_bytes())
    chunk = next(p for p in _record_starts(bytes(data)) if data[p] == 0x06)
    data[chunk + 9 + 8 * 3 + 4 + 4 + 4 + 8 + 30] ^= 0x55  # inside the compressed records
    damaged = tmp_path / "d.mcap"
    damaged.write_bytes(bytes(data))
    message = _expect_clean_failure(damaged, "chunk")
    assert f"chunk at byte {chunk}" in message
    assert "CRC" in message or "decompress" in message


def test_truncated_logs_fail_cleanly(short_log, tmp_path):
    path, _ = short_log
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    for length in (
        0,
        5,
        8,
        12,
        100,
        1000,
        len(data) // 3,
        len(data) // 2,
        len(data) - 30,
        len(data) - 9,
        len(data) - 1,
    ):
        cut.write_bytes(data[:length])
        message = _expect_clean_failure(cut, length)
        assert "truncated" in message or "MCAP magic" in message or "damaged" in message, message


def _copy_log(source, target, urdf: bytes = None, edit=None):
    """A copy of `source` written by the `mcap` writer, with valid CRCs throughout: the URDF
    attachment replaced by `urdf` (bytes) and metadata records passed through
    `edit(name, values) -> values`, when given. Only rrnn's own checks of the content can tell
    such a copy from the original."""
    with open(source, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        metadata = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
        attachments = list(reader.iter_attachments())
        messages = list(reader.iter_messages())
    with open(target, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema_ids = {
            s.id: writer.register_schema(s.name, s.encoding, s.data)
            for s in summary.schemas.values()
        }
        channel_ids = {
            c.id: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id])
            for c in summary.channels.values()
        }
        for name, values in metadata:
            writer.add_metadata(name, edit(name, values) if edit else values)
        for a in attachments:
            writer.add_attachment(
                a.create_time, a.log_time, a.name, a.media_type, a.data if urdf is None else urdf
            )
        for _, channel, message in messages:
            writer.add_message(
                channel_ids[channel.id], message.log_time, message.data, message.publish_time
            )
        writer.finish()
    return target


def _rewrite(source, target, urdf: bytes):
    """A copy of `source` with another URDF attachment and valid CRCs throughout."""
    return _copy_log(source, target, urdf=urdf)


def test_edited_urdf_attachment_is_refused(short_log, tmp_path):
    path, original = short_log
    urdf = original.scenario.robot.urdf
    copy = tmp_path / "copy.mcap"
    _rewrite(path, copy, urdf.encode())
    assert _same(log.read(copy), original)  # the rewrite itself is faithful
    edited = tmp_path / "edited.mcap"
    _rewrite(path, edited, urdf.replace('lower="-2.9670597283903604"', 'lower="-1.0"', 1).encode())
    assert edited.read_bytes() != copy.read_bytes()
    message = _expect_clean_failure(edited, "urdf")
    assert "robot.urdf" in message and "SHA-256" in message


def test_read_rejects_other_files(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("not an MCAP file\n")
    with pytest.raises(log.LogError, match="not an rrnn MCAP log: it is not an MCAP file") as info:
        log.read(text)
    assert str(text) in str(info.value)
    foreign = tmp_path / "foreign.mcap"  # a valid MCAP, but not one of ours
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    with pytest.raises(log.LogError, match="not an rrnn log") as info:
        log.read(foreign)
    assert str(foreign) in str(info.value)
    with pytest.raises(log.LogError, match="cannot read") as info:
        log.read(tmp_path / "absent.mcap")
    assert "absent.mcap" in str(info.value)


# ------------------------------------------------- messages located through the message index
def _chunk_walks(monkeypatch) -> list:
    """Counts the chunks read record by record (not through their message index)."""
    walks = []
    walk = mcap_reader.McapFile._chunk_records

    def counted(self, records, chunk_pos):
        walks.append(chunk_pos)
        return walk(self, records, chunk_pos)

    monkeypatch.setattr(mcap_reader.McapFile, "_chunk_records", counted)
    return walks


def test_read_locates_messages_through_the_index(circle, circle_log, monkeypatch):
    walks = _chunk_walks(monkeypatch)
    fast = log.read(circle_log)
    assert walks == []  # every chunk of a log `write` wrote is read through its index
    _assert_same_trace(fast, circle)
    monkeypatch.setattr(
        mcap_reader.McapFile, "_indexed_chunk_records", lambda self, records, idx: False
    )
    walked = log.read(circle_log)
    assert len(walks) >= 1
    for name in ARRAYS:
        a, b = getattr(fast, name), getattr(walked, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name


def _message_index_entries(data: bytes) -> list:
    """(offset of the entries, number of entries) of each top-level message-index record."""
    out = []
    for start in _record_starts(data):
        if data[start] == 0x07:
            length = struct.unpack_from("<I", data, start + 9 + 2)[0]
            out.append((start + 9 + 6, length // 16))
    return out


def _with_data_crc(data: bytearray) -> bytes:
    """`data` with the data-end record's CRC recomputed: an edit inside the data section that
    every CRC accepts."""
    end = next(p for p in _record_starts(bytes(data)) if data[p] == 0x0F)
    struct.pack_into("<I", data, end + 9, zlib.crc32(bytes(data[:end])))
    return bytes(data)


def _edit_index(data: bytes, how: str) -> bytes:
    out = bytearray(data)
    (first, count), (second, _) = _message_index_entries(data)[:2]

    def offset(i):  # where entry i's offset field is
        return first + 16 * i + 8

    if how == "reversed":  # entries out of log-time order: still a valid index
        entries = [bytes(out[first + 16 * i : first + 16 * i + 16]) for i in range(count)]
        out[first : first + 16 * count] = b"".join(reversed(entries))
    elif how == "duplicate":  # one message indexed twice, another not at all
        out[offset(1) : offset(1) + 8] = out[offset(0) : offset(0) + 8]
    elif how == "inside a record":
        struct.pack_into("<Q", out, offset(0), struct.unpack_from("<Q", out, offset(0))[0] + 1)
    elif how == "other channel":  # the two first index records' channel ids swapped
        a, b = first - 6, second - 6
        out[a : a + 2], out[b : b + 2] = bytes(out[b : b + 2]), bytes(out[a : a + 2])
    elif how == "past the chunk":
        struct.pack_into("<Q", out, offset(0), 1 << 40)
    return _with_data_crc(out)


@pytest.mark.parametrize(
    "how, walked",
    [
        ("reversed", False),
        ("duplicate", True),
        ("inside a record", True),
        ("other channel", True),
        ("past the chunk", True),
    ],
)
def test_an_edited_index_is_not_trusted(short_log, tmp_path, monkeypatch, how, walked):
    # A message index edited with every CRC valid (the data section's recomputed) cannot change
    # what is read: one that does not tile the chunk exactly is ignored and the chunk walked.
    path, original = short_log
    edited = tmp_path / "edited.mcap"
    edited.write_bytes(_edit_index(path.read_bytes(), how))
    walks = _chunk_walks(monkeypatch)
    assert _same(log.read(edited), original)
    assert bool(walks) == walked


def test_a_chunk_the_index_does_not_cover_is_walked(monkeypatch):
    # Unit level: records of a chunk (a channel, messages) against indexes that miss one of
    # them, put one before its channel's definition, or cover everything.
    def record(opcode, body):
        return bytes([opcode]) + struct.pack("<Q", len(body)) + body

    def message(cid, payload):
        return record(0x05, struct.pack("<HIQQ", cid, 0, 0, 0) + payload)

    channel = record(
        0x04,
        struct.pack("<HH", 3, 1)
        + struct.pack("<I", 2)
        + b"/a"
        + struct.pack("<I", 0)
        + struct.pack("<I", 0)
        + struct.pack("<I", 0),
    )
    parts = [channel, message(3, b"x" * 5), message(3, b"y" * 5), message(3, b"z" * 5)]
    records = b"".join(parts)
    starts = np.cumsum([0] + [len(p) for p in parts])[:-1]

    def index(offsets, cid=3):
        entries = np.zeros(len(offsets), mcap_reader._INDEX_ENTRY)
        entries["offset"] = offsets
        return [(cid, entries)]

    def fresh():
        mcap = object.__new__(mcap_reader.McapFile)
        mcap.channels, mcap._messages = {}, {}
        return mcap

    mcap = fresh()
    assert mcap._indexed_chunk_records(records, index(starts[1:]))
    assert mcap.channels == {3: "/a"}
    assert mcap.messages_of("/a") == [b"x" * 5, b"y" * 5, b"z" * 5]
    np.testing.assert_array_equal(
        mcap.rows_of("/a", 5), np.frombuffer(b"xxxxxyyyyyzzzzz", np.uint8).reshape(3, 5)
    )
    for offsets in (starts[1:3], starts[[1, 3]], starts[2:]):  # a message left out
        mcap = fresh()
        assert not mcap._indexed_chunk_records(records, index(offsets))
        assert mcap.channels == {} and mcap._messages == {}  # nothing recorded
    before = b"".join([parts[1], channel, parts[2]])  # a message before its channel record
    mcap = fresh()
    assert not mcap._indexed_chunk_records(before, index([0, len(parts[1]) + len(channel)]))
    assert not mcap._indexed_chunk_records(records, index(starts[1:], cid=4))
    assert not mcap._indexed_chunk_records(records, [])


# --------------------------------------------------- hand-edited metadata (every CRC valid)
def _edit_metadata(source, target, record, key, value):
    """A copy of `source` with metadata `record`'s `key` set to the JSON text `value`, written
    by the `mcap` writer: every CRC is valid, so only rrnn's own checks of the content can tell."""

    def edit(name, values):
        if name == record:
            values[key] = value
        return values

    return _copy_log(source, target, edit=edit)


@pytest.fixture(scope="module")
def line_logs(tmp_path_factory):
    """Logs of a 0.3 s line (1 ms samples): at the path's own timing (governor off), and re-timed
    by the governor (the default for the strict RRNN: the desired point follows the path's
    geometry at another pace)."""
    d = tmp_path_factory.mktemp("edits")
    own = rrnn.simulate(rrnn.Scenario.preset("line", size=0.02, duration=0.3, governor=False))
    retimed = rrnn.simulate(rrnn.Scenario.preset("line", size=0.02, duration=0.3))
    assert retimed.metrics["end_lag_s"] > 0  # the governor did re-time it
    return log.write(own, d / "own.mcap"), log.write(retimed, d / "retimed.mcap")


R, S = "rrnn.run", "rrnn.scenario"
NAMES7 = json.dumps([f"j{i}" for i in range(1, 8)])
#: (record, key, new JSON text, what the error says)
METADATA_EDITS = [
    (R, "dt", '"x"', "field 'dt' is \"x\"; expected the control step in s, a finite number > 0"),
    (R, "dt", "0", "field 'dt' is 0; expected the control step in s, a finite number > 0"),
    (R, "dt", "-0.001", "field 'dt' is -0.001; expected"),
    (R, "dt", "0.002", "field 'sample_period_s' is 0.00100000000000000"),  # + round-off
    (
        R,
        "dt",
        "0.002",
        (
            "; expected sample_stride · a whole number of control steps of dt = "
            "0.002 s (sample_stride 1; the ratio is 0.5)"
        ),
    ),
    (R, "dt", "0.0005", "field 'dt' is 0.0005; expected 0.001, the 'dt_s' of the /metrics"),
    (R, "method", '"foo"', "field 'method' is \"foo\"; expected one of rrnn, pinv, rnn"),
    (
        R,
        "method",
        '"pinv"',
        ("field 'method' is \"pinv\"; expected \"rrnn\", the 'method' of the /metrics message"),
    ),
    (R, "orders", "true", "field 'orders' is true; expected a whole number of orders from 1 to 8"),
    (R, "orders", "9", "field 'orders' is 9; expected a whole number of orders from 1 to 8"),
    (
        R,
        "orders",
        "4",
        (
            "field 'top_derivative_order' is 5; expected the controller's top "
            "derivative order, a whole number from 1 to orders = 4"
        ),
    ),
    (R, "bound_order", "4", "field 'bound_order' is 4; expected the orders of the run, 5"),
    (R, "top_derivative_order", "1.0", "field 'top_derivative_order' is 1.0"),
    (
        R,
        "top_derivative_order",
        "4",
        (
            "/joint_state: message 0 has 217 bytes, not the 187 of "
            "this layout (the layout metadata 'rrnn.run' gives: "
            "top_derivative_order 4, n_joints 7"
        ),
    ),
    (R, "precision", '"float64"', "of this layout (the layout metadata 'rrnn.run' gives: "),
    (R, "n_joints", "6", "field 'joint_names' is [\"iiwa_joint_1\""),
    (R, "n_joints", "true", "field 'n_joints' is true; expected the number of joints"),
    (
        R,
        "joint_names",
        "[1]",
        ("field 'joint_names' is [1]; expected a list of n_joints = 7 joint names (strings)"),
    ),
    (R, "joint_names", NAMES7, "field 'joint_names' is [\"j1\""),
    (R, "link_names", '["a"]', "field 'link_names' is [\"a\"]; expected ['iiwa_link_0'"),
    (
        R,
        "has_scenario",
        "false",
        ("field 'has_scenario' is false; expected true: the log holds 'rrnn.scenario' metadata"),
    ),
    (R, "has_scenario", "1", "field 'has_scenario' is 1; expected true or false"),
    (R, "precision", '"float16"', "field 'precision' is \"float16\"; expected one of float64"),
    (R, "rate_hz", "500", "field 'rate_hz' is 500; expected 1 / sample_period_s = 1000 Hz"),
    (R, "rate_hz", "0", "field 'rate_hz' is 0; expected null (every sample) or the logging rate"),
    (
        R,
        "sample_stride",
        "2",
        ("field 'sample_stride' is 2; expected a whole number ≥ 1, and 1 when rate_hz is null"),
    ),
    (
        R,
        "sample_period_s",
        "0.002",
        (
            "field 'sample_period_s' is 0.002; expected the spacing of "
            "the logged times: /joint_state messages"
        ),
    ),
    (R, "sample_period_s", '"1 ms"', "field 'sample_period_s' is \"1 ms\"; expected the spacing"),
    (R, "tip_link", "5", "field 'tip_link' is 5; expected a link name (a string)"),
    (
        S,
        "orders",
        "3",
        ("'rrnn.scenario' field 'orders' is 3; expected 5, the 'orders' of 'rrnn.run'"),
    ),
    (S, "method", '"pinv"', "'rrnn.scenario' field 'method' is \"pinv\"; expected \"rrnn\""),
    (S, "dt", "0.002", "'rrnn.scenario' field 'dt' is 0.002; expected 0.001, the 'dt' of"),
    (
        S,
        "bounds",
        "[2.0, 0.3, 0.1, 0.1, 0.2, 0.2]",
        (
            "'rrnn.scenario' field 'bounds' is [2.0, 0.3, 0.1, 0.1, 0.2, 0.2]; expected the lower "
            "bounds "
            "logged on /bounds (order 1, joint 1: -0.3 against -0.1 logged)"
        ),
    ),
    (
        S,
        "duration",
        "0.4",
        (
            "'rrnn.scenario' field 'duration' is 0.4; expected the run's length "
            "0.3 s less the end lag 0.0 s of its metrics"
        ),
    ),
    (S, "path", '"circle"', 'metadata \'rrnn.scenario\' describes a path ("path": "circle"'),
    (S, "size", "0.03", "is 0.01 m from where the path puts it at that time (expected within"),
    (S, "timing", '"sin2"', '"timing": "sin2"'),
    (S, "q0", "[0.1, 0.5, 0.0, -1.2, 0.0, 1.0, 0.0]", '"q0": [0.1, 0.5, 0.0, -1.2'),
]


@pytest.mark.parametrize(
    "record, key, value, expected",
    METADATA_EDITS,
    ids=[f"{r}.{k}={v}"[:60] for r, k, v, _ in METADATA_EDITS],
)
def test_edited_metadata_is_refused(line_logs, tmp_path, record, key, value, expected):
    own, _ = line_logs
    edited = _edit_metadata(own, tmp_path / "edited.mcap", record, key, value)
    message = _expect_clean_failure(edited, f"{record}.{key}")
    assert expected in message, message


def test_metadata_edit_helper_is_faithful(line_logs, tmp_path):
    # The same value written back: the copy reads as the original, so each refusal above is
    # the edit's doing, not the rewrite's.
    for source in line_logs:
        with open(source, "rb") as f:
            dt = {m.name: m.metadata for m in make_reader(f).iter_metadata()}[R]["dt"]
        copy = _edit_metadata(source, tmp_path / "copy.mcap", R, "dt", dt)
        assert _same(log.read(copy), log.read(source))


def test_edited_path_of_a_retimed_run_is_refused(line_logs, tmp_path):
    # The governor re-timed the line: its desired points are on the line, at another pace, so
    # the check is geometric; a circle through the same start is not the line.
    _, retimed = line_logs
    edited = _edit_metadata(retimed, tmp_path / "circle.mcap", S, "path", '"circle"')
    message = _expect_clean_failure(edited, "retimed path")
    assert "m from the path (expected within 1e-09 m)" in message, message
    edited = _edit_metadata(retimed, tmp_path / "long.mcap", S, "duration", "0.5")
    assert "field 'duration' is 0.5" in _expect_clean_failure(edited, "retimed duration")


def test_checked_logs_of_every_kind_still_read(tmp_path):
    # What the checks must accept: a reference step (desired points off the path after it), a
    # subsampled float32 log, a baseline (top derivative order 1) and record_every > 1.
    cases = {
        "step": (
            rrnn.Scenario.preset(
                "line",
                size=0.02,
                duration=0.3,
                governor=False,
                reference_step=(0.1, (0.0, 0.001, 0.0)),
            ),
            {},
        ),
        "rate32": (
            rrnn.Scenario.preset("line", size=0.02, duration=0.3),
            {"rate_hz": 100, "precision": "float32"},
        ),
        "rnn": (
            rrnn.Scenario.preset(
                "line", size=0.02, duration=0.3, method="rnn", options={"record_every": 3}
            ),
            {},
        ),
    }
    for name, (scenario, kwargs) in cases.items():
        trace = rrnn.simulate(scenario)
        back = log.read(log.write(trace, tmp_path / f"{name}.mcap", **kwargs))
        assert back.scenario.to_dict() == scenario.to_dict(), name
        assert len(back.t) == len(trace.t[:: 10 if "rate_hz" in kwargs else 1]), name


# ------------------------------------------------------------- the schema file, the old logs
PROTO = pathlib.Path(__file__).resolve().parents[2] / "python" / "rrnn" / "proto" / "rrnn.proto"
FIXTURES = pathlib.Path(__file__).resolve().parents[1] / "fixtures" / "logs"
#: Logs written by rrnn 0.1.0 in log format 2 (before the protobuf runtime wrote the rrnn.*
#: messages and the foxglove-sdk's classes /tf), with the precision each was written in.
OLD_LOGS = {"format2-line-rrnn.mcap": "mixed", "format2-line-pinv-float64-lz4.mcap": "float64"}


def _proto_lines(file) -> list:
    """A FileDescriptorProto as the lines of a .proto file (no comments, no blank lines)."""
    F = descriptor_pb2.FieldDescriptorProto
    types = {F.TYPE_DOUBLE: "double", F.TYPE_FLOAT: "float", F.TYPE_STRING: "string"}
    lines = [f'syntax = "{file.syntax}";', f"package {file.package};"]
    for message in file.message_type:
        lines.append(f"message {message.name} {{")
        for f in message.field:
            assert f.json_name == f.name  # Foxglove shows the snake_case names
            kind = f.type_name.rsplit(".", 1)[1] if f.type == F.TYPE_MESSAGE else types[f.type]
            repeated = "repeated " if f.label == F.LABEL_REPEATED else ""
            lines.append(f"{repeated}{kind} {f.name} = {f.number};")
        lines.append("}")
    return lines


def test_proto_file_is_the_schema_the_logs_carry():
    # The checked-in .proto is the readable schema: the same messages, fields, numbers and types
    # as the descriptor every log stores at the default precision.
    text = [line.split("//")[0].strip() for line in PROTO.read_text().splitlines()]
    assert [line for line in text if line] == _proto_lines(fg.file_descriptor("mixed"))
    # The other precisions change the types of their value groups only.
    mixed = _proto_lines(fg.file_descriptor("mixed"))
    for precision, floats in (
        ("float64", set()),
        ("float32", {"x", "y", "z", "position", *fg.ORDER_FIELDS[1:], "error_norm"}),
    ):
        lines = _proto_lines(fg.file_descriptor(precision))
        assert len(lines) == len(mixed)
        for ours, theirs in zip(lines, mixed):
            if ours != theirs:
                assert ours.replace("float", "double") == theirs.replace("float", "double")
            name = ours.split(" = ")[0].split()[-1] if " = " in ours else None
            if "float" in ours:
                assert name in floats, (precision, ours)
        parsed = descriptor_pb2.FileDescriptorSet.FromString(fg.descriptor_set(precision))
        assert list(parsed.file) == [fg.file_descriptor(precision)]


@pytest.mark.parametrize("name", sorted(OLD_LOGS))
def test_logs_of_format_2_still_read(name):
    # A log of an earlier rrnn reads to what the official reader and the protobuf runtime decode
    # from it, and today's encoders write its rrnn.* schemas and messages byte for byte.
    path, precision = FIXTURES / name, OLD_LOGS[name]
    back = log.read(path)
    joint = _messages(path, "/joint_state")
    assert len(back.t) == len(joint) >= 10
    for i, (message, decoded) in enumerate(joint):
        assert decoded.t == back.t[i] and message.log_time == round(back.t[i] * 1e9)
        for k in range(back.derivatives.shape[0]):
            np.testing.assert_array_equal(
                getattr(decoded, fg.ORDER_FIELDS[k]), back.derivatives[k, i]
            )
    np.testing.assert_array_equal(back.q, back.derivatives[0])
    tool = [d for _, d in _messages(path, "/tool")]
    np.testing.assert_array_equal(
        [[d.desired.x, d.desired.y, d.desired.z] for d in tool], back.ee_desired
    )
    np.testing.assert_array_equal([d.error_norm for d in tool], back.error)
    (_, bounds), *_ = _messages(path, "/bounds")
    np.testing.assert_array_equal(bounds.velocity_upper, back.upper[1])
    ((_, metrics),) = _messages(path, "/metrics")
    assert json.loads(metrics.metrics_json) == back.metrics
    assert back.scenario.to_dict()["path"] == "line"

    summary = _summary(path)
    for channel in summary.channels.values():
        if channel.topic in RRNN:
            assert summary.schemas[channel.schema_id].data == fg.descriptor_set(precision)
    with open(path, "rb") as f:
        stored = {}
        for _, channel, message in make_reader(f).iter_messages(log_time_order=False):
            stored.setdefault(channel.topic, []).append(message.data)
    assert fg.encode_joint_states(back.t, back.derivatives, precision) == stored["/joint_state"]
    assert (
        fg.encode_tool_points(back.t, back.ee, back.ee_desired, back.error, precision)
        == stored["/tool"]
    )
    assert fg.encode_bounds(back.robot.joint_names, back.lower, back.upper) == stored["/bounds"][0]
    assert fg.decode_metrics(fg.encode_metrics(back.metrics, back.gains))[0] == back.metrics


# --------------------------------------------------- the own MCAP reader against `mcap`'s
def _official(path) -> dict:
    """What the `mcap` package's reader, every CRC it knows validated, finds in `path`."""
    from mcap.reader import NonSeekingReader

    def reader(f):
        return NonSeekingReader(f, validate_crcs=True)

    with open(path, "rb") as f:
        messages = {}
        for _, channel, message in reader(f).iter_messages(log_time_order=False):
            messages.setdefault(channel.topic, []).append(message.data)
    with open(path, "rb") as f:
        metadata = {m.name: dict(m.metadata) for m in reader(f).iter_metadata()}
    with open(path, "rb") as f:
        attachments = {a.name: a.data for a in reader(f).iter_attachments()}
    return {"messages": messages, "metadata": metadata, "attachments": attachments}


def _own(path) -> dict:
    mcap = mcap_reader.McapFile(pathlib.Path(path).read_bytes(), repr(str(path)))
    topics = set(mcap.channels.values())
    messages = {t: [bytes(m) for m in mcap.messages_of(t)] for t in topics}
    for topic, payloads in messages.items():  # the array views agree with the payloads
        np.testing.assert_array_equal(mcap.sizes_of(topic), [len(m) for m in payloads])
        if len(set(map(len, payloads))) == 1:
            assert mcap.rows_of(topic, len(payloads[0])).tobytes() == b"".join(payloads)
    return {
        "messages": {t: m for t, m in messages.items() if m},
        "metadata": mcap.metadata,
        "attachments": {k: bytes(v) for k, v in mcap.attachments.items()},
    }


def test_own_reader_reads_what_the_mcap_package_reads(circle, circle_log, short_log, tmp_path):
    # The verifying reader is rrnn's own (the official one costs ~8x as much, see its module):
    # on the same files, both find the same messages per topic in the same order, the same
    # metadata and the same attachments.
    files_ = [
        circle_log,
        short_log[0],
        *(FIXTURES / n for n in sorted(OLD_LOGS)),
        log.write(circle, tmp_path / "lz4.mcap", compression="lz4"),
        log.write(circle, tmp_path / "plain.mcap", compression=None, rate_hz=250),
        _copy_log(short_log[0], tmp_path / "copy.mcap"),
    ]  # the `mcap` writer's layout
    for path in files_:
        ours, theirs = _own(path), _official(path)
        assert ours == theirs, path
        assert sum(map(len, ours["messages"].values())) >= 40, path
