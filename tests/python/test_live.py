"""Live view: a WebSocket client speaking the Foxglove protocol receives every channel.

Protocol (https://github.com/foxglove/ws-protocol/blob/main/docs/spec.md): the server sends JSON
text frames "serverInfo" and "advertise" (channels with id, topic, encoding, schemaName, schema);
the client sends {"op": "subscribe", "subscriptions": [{"id", "channelId"}]}; the server answers
with binary frames, opcode 0x01 = message data: u32 subscription id, u64 log time (ns), payload;
opcode 0x02 = time: u64 ns. Everything stays on loopback and is bounded in time.
"""

import asyncio
import json
import os
import re
import signal
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import websockets

import rrnn
from rrnn import foxglove as fg
from rrnn import live

TOPICS = {
    "/joint_state",
    "/tool",
    "/bounds",
    "/metrics",
    "/tf",
    "/path/desired",
    "/path/actual",
    "/scene",
}
TIMEOUT_S = 20.0


@pytest.fixture(scope="module")
def trace():
    # No re-timing: a 1.5 s circle would become a 14 s run, longer than the client listens.
    return rrnn.simulate(rrnn.Scenario.preset("circle", duration=1.5, orders=5, governor=False))


def _start(trace, **options):
    """Run live.serve in a thread; return (port, thread, stop event, result holder)."""
    ready, stop, result = threading.Event(), threading.Event(), {}
    ports = []

    def run():
        try:
            result["sent"] = live.serve(
                trace,
                port=0,
                on_start=lambda p: (ports.append(p), ready.set()),
                stop=stop,
                **options,
            )
        except BaseException as exc:  # surfaced by the test, not lost in the thread
            result["error"] = exc
            ready.set()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    assert ready.wait(TIMEOUT_S), "server did not start"
    if "error" in result:
        raise result["error"]
    return ports[0], thread, stop, result


async def _client(port, until_ns=None):
    """Connect, subscribe to every advertised channel; return (subprotocol, channels by id,
    first message per channel id, time frames seen) once every channel has sent a message and a
    time frame arrived (one at or after until_ns, if given)."""
    uri = f"ws://127.0.0.1:{port}"
    async with websockets.connect(
        uri,
        subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
        max_size=None,
        open_timeout=TIMEOUT_S,
    ) as ws:
        channels, first, times = {}, {}, []
        subscriptions = {}
        loop = asyncio.get_running_loop()
        deadline = loop.time() + TIMEOUT_S
        while loop.time() < deadline:
            frame = await asyncio.wait_for(ws.recv(), deadline - loop.time())
            if isinstance(frame, str):
                message = json.loads(frame)
                if message["op"] == "advertise":
                    new = []
                    for channel in message["channels"]:
                        channels[channel["id"]] = channel
                        sub = len(subscriptions) + 1
                        subscriptions[sub] = channel["id"]
                        new.append({"id": sub, "channelId": channel["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if frame[0] == 0x01:
                sub, log_time = struct.unpack_from("<IQ", frame, 1)
                first.setdefault(subscriptions[sub], (log_time, bytes(frame[13:])))
            elif frame[0] == 0x02:
                times.append(struct.unpack_from("<Q", frame, 1)[0])
            if (
                channels
                and set(first) == set(channels)
                and times
                and (until_ns is None or times[-1] >= until_ns)
            ):
                return ws.subprotocol, channels, first, times
        return ws.subprotocol, channels, first, times


def test_live_view_advertises_and_sends_every_channel(trace):
    port, thread, stop, result = _start(trace, speed=1.0, wait_for_client=True, linger_s=None)
    try:
        subprotocol, channels, first, times = asyncio.run(_client(port))
    finally:
        stop.set()
        thread.join(TIMEOUT_S)
    assert not thread.is_alive()
    assert "error" not in result, result.get("error")
    assert subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
    by_topic = {c["topic"]: c for c in channels.values()}
    assert set(by_topic) == TOPICS
    for topic, channel in by_topic.items():
        assert channel["encoding"] == "protobuf", topic
        assert channel["schemaEncoding"] == "protobuf", topic
    assert by_topic["/joint_state"]["schemaName"] == "rrnn.JointState"
    assert by_topic["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert set(first) == set(channels)  # at least one message on every channel
    assert times, "no time frames"

    # The live bytes are the log's: the first joint state decodes to a sample of the trace.
    log_time, payload = first[by_topic["/joint_state"]["id"]]
    table = fg.joint_state_layout(5, 7).decode([payload])
    i = int(np.searchsorted(np.round(trace.t * 1e9).astype(np.int64), log_time))
    assert table["t"][0] == trace.t[i]
    np.testing.assert_array_equal(table["velocity"][0], trace.derivatives[1, i])


def test_playback_is_paced(trace):
    # 1.5 s of simulated time at speed 3 takes 0.5 s of wall time, not less.
    import time

    started = time.monotonic()
    _, thread, _, result = _start(trace, speed=3.0)
    thread.join(TIMEOUT_S)
    elapsed = time.monotonic() - started
    assert not thread.is_alive() and "error" not in result
    assert elapsed >= trace.t[-1] / 3.0
    assert result["sent"] == sum(len(s.payloads) for s in fg.streams(trace))


@pytest.mark.parametrize(
    "options, match",
    [
        ({"speed": 0}, "speed"),
        ({"speed": float("nan")}, "speed"),
        ({"port": 70000}, "port"),
        ({"linger_s": -1.0}, "linger_s"),
    ],
)
def test_bad_arguments(trace, options, match):
    with pytest.raises(rrnn.RrnnError, match=match):
        live.serve(trace, **options)


def test_cli_live_end_to_end(tmp_path):
    # `rrnn simulate --live --speed 4` as a user runs it: a separate process writes its log,
    # announces the port, serves the whole run to a Foxglove client at 4× real time, and ends
    # on Ctrl-C with the exit status of an interrupt and nothing left behind but the log.
    out = tmp_path / "live.mcap"
    duration = 2.0
    with subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rrnn.cli",
            "simulate",
            "--path",
            "circle",
            "--orders",
            "3",
            "--duration",
            str(duration),
            "--live",
            "--speed",
            "4",
            "--port",
            "0",
            "--quiet",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    ) as proc:
        try:
            port, deadline = None, time.monotonic() + TIMEOUT_S
            while port is None and time.monotonic() < deadline:
                line = proc.stderr.readline()
                if not line:
                    break
                found = re.search(r"live view: ws://127\.0\.0\.1:(\d+)", line)
                port = int(found.group(1)) if found else None
            assert port, f"no live view announced; exit {proc.poll()}"
            back = rrnn.log.read(out)  # the log is written before the live view starts
            started = time.monotonic()
            end_ns = int(np.round(back.t[-1] * 1e9))
            subprotocol, channels, first, times = asyncio.run(_client(port, until_ns=end_ns))
            played = time.monotonic() - started
            assert proc.poll() is None  # still serving after the end, until Ctrl-C
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(TIMEOUT_S)
            stderr = proc.stderr.read()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert rc == 130, stderr
    assert "Traceback" not in stderr
    assert {c["topic"] for c in channels.values()} == TOPICS
    assert set(first) == set(channels)
    assert times[-1] == end_ns  # the whole run was played
    # Paced: 2 s of simulated time at 4× take at least 0.5 s (the client subscribed first).
    assert back.t[-1] > 0.99 * duration and played >= back.t[-1] / 4
    by_topic = {c["topic"]: c for c in channels.values()}
    log_time, payload = first[by_topic["/joint_state"]["id"]]
    table = fg.joint_state_layout(3, 7).decode([payload])
    i = int(np.searchsorted(np.round(back.t * 1e9).astype(np.int64), log_time))
    assert table["t"][0] == back.t[i]
    np.testing.assert_array_equal(table["position"][0], back.q[i])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["live.mcap"]
