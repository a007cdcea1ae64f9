"""MCAP logs: round trip, Foxglove-readable channels, metadata, atomic writes and errors."""

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import rrnn
from rrnn import log

ARRAYS = ("t", "q", "derivatives", "ee", "ee_desired", "error", "lower", "upper")
FOXGLOVE = {"/tf": "foxglove.FrameTransforms", "/path/desired": "foxglove.PosesInFrame",
            "/path/actual": "foxglove.PosesInFrame", "/scene": "foxglove.SceneUpdate"}


@pytest.fixture(scope="module")
def circle():
    return rrnn.simulate(rrnn.Scenario.preset("circle", duration=2.0), "rrnn", 5)


@pytest.fixture(scope="module")
def circle_log(circle, tmp_path_factory):
    return log.write(circle, tmp_path_factory.mktemp("log") / "circle.mcap")


def _messages(path, topic=None):
    """[(schema, channel, message, decoded JSON)] in log-time order."""
    with open(path, "rb") as f:
        return [(s, c, m, json.loads(m.data))
                for s, c, m in make_reader(f).iter_messages(topics=topic)]


def _assert_same_trace(back, trace):
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(trace, name), err_msg=name)
        assert getattr(back, name).shape == getattr(trace, name).shape, name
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


def test_round_trip_rrnn(circle, circle_log):
    back = log.read(circle_log)
    _assert_same_trace(back, circle)
    _assert_same_scenario(back.scenario, circle.scenario)
    assert len(back.t) == len(circle.t) == 2000  # default rate: every sample


def test_round_trip_baseline_with_array_fields(tmp_path):
    # Waypoints, (2, n) bounds, explicit gains and unbounded orders: every kind of field, and ±inf
    # bounds that must come back from JSON null.
    n = 7
    scenario = rrnn.Scenario.preset(
        "waypoints", duration=0.5, gains=[3.0, 4.0, 5.0],
        bounds=(2.0, np.vstack([-0.3 * np.ones(n), 0.2 * np.ones(n)])), record_every=2)
    trace = rrnn.simulate(scenario, "pinv", 3)
    assert np.isinf(trace.upper[2:]).all()
    back = log.read(log.write(trace, tmp_path / "wp.mcap"))
    _assert_same_trace(back, trace)
    _assert_same_scenario(back.scenario, scenario)
    assert back.gains is None


def test_json_has_no_nan_or_infinity(tmp_path):
    trace = rrnn.simulate(rrnn.Scenario.preset("line", duration=0.3, bounds=(2.0, 0.2)), "pinv")
    path = log.write(trace, tmp_path / "line.mcap")
    for _, _, message, _ in _messages(path):
        # strict parsing: Python's json accepts NaN/Infinity unless told otherwise
        json.loads(message.data, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    (_, _, _, bounds), = _messages(path, "/bounds")
    assert bounds["upper"][2] == [None] * 7 and bounds["lower"][1] == [-0.2] * 7


def test_channels_schemas_and_encodings(circle_log):
    with open(circle_log, "rb") as f:
        summary = make_reader(f).get_summary()
    by_topic = {c.topic: c for c in summary.channels.values()}
    assert set(by_topic) == {"/joint_state", "/tool", "/bounds", "/metrics", *FOXGLOVE}
    for topic, channel in by_topic.items():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json", topic
        assert schema.encoding == "jsonschema", topic
        assert json.loads(schema.data)["title"] == schema.name, topic
    for topic, name in FOXGLOVE.items():
        assert summary.schemas[by_topic[topic].schema_id].name == name
    # each schema and channel registered once
    assert len(summary.channels) == 8 and len(summary.schemas) == 7
    counts = summary.statistics.channel_message_counts
    ids = {t: c.id for t, c in by_topic.items()}
    assert counts[ids["/bounds"]] == counts[ids["/metrics"]] == counts[ids["/path/desired"]] == 1
    assert counts[ids["/joint_state"]] == counts[ids["/tool"]] == 2000


def test_times_are_simulated_nanoseconds(circle, circle_log):
    msgs = _messages(circle_log, "/joint_state")
    for (_, _, m, d), t in zip(msgs, circle.t):
        assert m.log_time == m.publish_time == round(t * 1e9)
        assert d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"] == m.log_time
        assert 0 <= d["timestamp"]["nsec"] < 10**9
    assert msgs[-1][3]["timestamp"] == {"sec": 1, "nsec": 999000000}
    np.testing.assert_array_equal(msgs[7][3]["top_derivative"], circle.derivatives[-1, 7])
    assert len(msgs[7][3]["derivatives"]) == 6


def _to_matrix(tf):
    x, y, z, w = (tf["rotation"][k] for k in "xyzw")
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = [tf["translation"][k] for k in "xyz"]
    return T


def test_tf_chains_to_forward_kinematics(circle, circle_log):
    robot = circle.scenario.robot
    msgs = _messages(circle_log, "/tf")
    assert len(msgs) == 200  # 1 kHz samples, /tf decimated to 100 Hz
    times_ns = np.round(circle.t * 1e9).astype(np.int64)
    for _, _, message, d in msgs[::37] + [msgs[-1]]:
        transforms = d["transforms"]
        # One transform per link; the base link is the root frame, not a child of anything.
        assert [tf["child_frame_id"] for tf in transforms] == robot.link_names[1:]
        assert [tf["parent_frame_id"] for tf in transforms] == robot.link_names[:-1]
        i = int(np.searchsorted(times_ns, message.log_time))
        assert times_ns[i] == message.log_time
        T = np.eye(4)
        for tf, (name, pose) in zip(transforms, list(robot.link_poses(circle.q[i]).items())[1:]):
            T = T @ _to_matrix(tf)
            np.testing.assert_allclose(T, pose, atol=1e-9, err_msg=name)
        np.testing.assert_allclose(T, robot.forward_kinematics(circle.q[i]), atol=1e-9)


def test_paths_and_scene(circle, circle_log):
    base = circle.scenario.robot.base_link
    (_, _, _, desired), = _messages(circle_log, "/path/desired")
    assert desired["frame_id"] == base
    pts = np.array([[p["position"][k] for k in "xyz"] for p in desired["poses"]])
    np.testing.assert_array_equal(pts[0], circle.ee_desired[0])
    np.testing.assert_array_equal(pts[-1], circle.ee_desired[-1])
    actual = _messages(circle_log, "/path/actual")
    assert len(actual) >= 2 and all(d["frame_id"] == base for *_, d in actual)
    assert len(actual[-1][3]["poses"]) == len(desired["poses"])  # full path at the end

    first, last = (d for *_, d in _messages(circle_log, "/scene"))
    ids = [e["id"] for e in first["entities"]]
    assert "desired_path" in ids and any(i.startswith("arm/") for i in ids)
    line = first["entities"][ids.index("desired_path")]["lines"][0]
    assert line["type"] == 0 and len(line["points"]) == len(desired["poses"])
    assert [e["id"] for e in last["entities"]] == ["actual_path"]
    end = last["entities"][0]["lines"][0]["points"][-1]
    np.testing.assert_allclose([end[k] for k in "xyz"], circle.ee[-1], atol=1e-12)


def test_metadata(circle, circle_log):
    with open(circle_log, "rb") as f:
        metadata = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    scenario = metadata["rrnn.scenario"]
    assert all(isinstance(v, str) for v in scenario.values())
    assert {k: json.loads(v) for k, v in scenario.items()} == circle.scenario.to_dict()
    run = {k: json.loads(v) for k, v in metadata["rrnn.run"].items()}
    assert run["rrnn_version"] == rrnn.__version__
    assert (run["method"], run["orders"], run["dt"]) == ("rrnn", 5, circle.dt)


def test_urdf_attachment(circle, circle_log):
    with open(circle_log, "rb") as f:
        attachments = list(make_reader(f).iter_attachments())
    assert [(a.name, a.media_type) for a in attachments] == [("robot.urdf", "application/xml")]
    assert attachments[0].data.decode() == circle.scenario.robot.urdf


def test_rate_hz_subsamples(circle, tmp_path):
    back = log.read(log.write(circle, tmp_path / "c100.mcap", rate_hz=100))
    assert len(back.t) == 200  # 1/10 of the 2000 samples
    for name in ("t", "q", "ee", "ee_desired", "error"):
        np.testing.assert_array_equal(getattr(back, name), getattr(circle, name)[::10])
    np.testing.assert_array_equal(back.derivatives, circle.derivatives[:, ::10])
    assert back.metrics == circle.metrics
    assert len(_messages(tmp_path / "c100.mcap", "/tf")) == 200


@pytest.mark.parametrize("rate", [0, -5.0, math.nan, math.inf, "100"])
def test_bad_rate_raises(circle, tmp_path, rate):
    with pytest.raises(ValueError, match="rate_hz"):
        log.write(circle, tmp_path / "x.mcap", rate_hz=rate)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("error", [RuntimeError("boom"), KeyboardInterrupt()])
def test_failed_write_leaves_nothing(circle, tmp_path, monkeypatch, error):
    calls = []
    real = log._frame_transforms

    def failing(*args):
        calls.append(1)
        if len(calls) == 50:  # midway: the file already holds chunks of messages
            raise error
        return real(*args)

    monkeypatch.setattr(log, "_frame_transforms", failing)
    with pytest.raises(type(error)):
        log.write(circle, tmp_path / "run.mcap")
    assert len(calls) == 50
    assert list(tmp_path.iterdir()) == []


def test_failed_write_keeps_existing_file(circle, tmp_path, monkeypatch):
    target = tmp_path / "run.mcap"
    target.write_bytes(b"previous")

    def failing(*args):
        raise RuntimeError("boom")

    monkeypatch.setattr(log, "_arm_entities", failing)
    with pytest.raises(RuntimeError):
        log.write(circle, target)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["run.mcap"]


def test_missing_directory_raises(circle, tmp_path):
    missing = tmp_path / "no" / "such"
    with pytest.raises(ValueError, match="does not exist") as info:
        log.write(circle, missing / "run.mcap")
    assert str(missing) in str(info.value)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    with pytest.raises(ValueError, match="does not exist") as info:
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
            monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if str(p) == str(locked)
                                else real_access(p, mode, **kw))
        with pytest.raises(ValueError, match="not writable") as info:
            log.write(circle, locked / "run.mcap")
        assert str(locked) in str(info.value)
        assert list(locked.iterdir()) == []
    finally:
        locked.chmod(0o700)


def test_read_rejects_other_files(tmp_path, circle_log):
    text = tmp_path / "notes.txt"
    text.write_text("not an MCAP file\n")
    truncated = tmp_path / "truncated.mcap"
    truncated.write_bytes(circle_log.read_bytes()[:5000])
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    foreign = tmp_path / "foreign.mcap"  # a valid MCAP, but not one of ours
    with open(foreign, "wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema("x", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        writer.add_message(channel, 0, b"{}", 0)
        writer.finish()
    for path in (text, truncated, empty, foreign):
        with pytest.raises(ValueError, match="not an rrnn MCAP log") as info:
            log.read(path)
        assert str(path) in str(info.value)
    with pytest.raises(ValueError, match="cannot read") as info:
        log.read(tmp_path / "absent.mcap")
    assert "absent.mcap" in str(info.value)
