"""Live view: replay a run to Foxglove over its WebSocket protocol, paced at real time × speed.

In Foxglove: *Open connection…* → *Foxglove WebSocket* → ws://127.0.0.1:8765. The channels and
message bytes are those of the MCAP log (`rrnn.foxglove`), so a layout made for the file works
live too.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable

from rrnn import _core
from rrnn import foxglove as fg

#: While waiting for the next message the loop sleeps at most this long (s), so `stop` and
#: Ctrl-C take effect promptly.
_TICK_S = 0.02
#: The server announces the simulated time to viewers this often (wall s).
_TIME_PERIOD_S = 0.05


class LiveError(_core.RrnnError):
    """The live view cannot start (bad argument, port in use)."""


def serve(
    trace,
    *,
    speed: float = 1.0,
    port: int = 8765,
    host: str = "127.0.0.1",
    rate_hz: float | None = None,
    wait_for_client: bool = False,
    linger_s: float | None = 0.0,
    on_start: Callable[[int], None] | None = None,
    progress: Callable[[float], None] | None = None,
    stop: threading.Event | None = None,
    name: str = "rrnn",
) -> int:
    """Serve `trace` to Foxglove over the foxglove-sdk WebSocket server; return the number of
    messages sent.

    speed: playback rate (simulated s per wall s), > 0. rate_hz: as for `rrnn.log.write`.
    port: TCP port (0 = any free port; `on_start` receives the one bound). host: interface to
    listen on (default loopback only; "0.0.0.0" exposes the run to the network).
    wait_for_client: start the clock when the first viewer subscribes, so it sees the run from
    the start. linger_s: keep serving this long (s) after the last message so the viewer can
    look at the end state; None = until `stop` is set or Ctrl-C. progress: called with the
    fraction of the run's simulated time sent. stop: set it to end the playback early.

    One-off messages (bounds, desired path, scene, metrics) are sent again to each viewer that
    subscribes later, so a viewer that connects midway still draws them.

    Raises LiveError for a bad speed, port or host, or if the server cannot start.
    """
    import foxglove
    from foxglove.websocket import Capability

    if isinstance(speed, bool) or not (
        isinstance(speed, (int, float)) and math.isfinite(speed) and speed > 0
    ):
        raise LiveError(
            f"speed (simulated s per wall s) must be a finite number > 0, got {speed!r}"
        )
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise LiveError(f"port must be an integer in 0..65535, got {port!r}")
    if linger_s is not None and not (isinstance(linger_s, (int, float)) and linger_s >= 0):
        raise LiveError(f"linger_s (s) must be >= 0 or None, got {linger_s!r}")
    try:
        all_streams = fg.streams(trace, fg.sample_stride(trace, rate_hz))
    except _core.RrnnError as exc:
        raise LiveError(f"cannot serve the run: {exc}") from None
    stop = stop if stop is not None else threading.Event()

    context = foxglove.Context()
    channels = fg.open_channels(all_streams, context)
    by_id = {c.id(): i for i, c in enumerate(channels)}
    listener = _Listener()
    try:
        server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            context=context,
            server_listener=listener,
            capabilities=[Capability.Time],
        )
    except Exception as exc:  # the SDK raises its own error types for bind failures
        raise LiveError(f"cannot start the live view on {host}:{port}: {exc}") from None
    sent = 0
    try:
        if on_start is not None:
            on_start(server.port)
        if wait_for_client:
            while not listener.subscribed.wait(_TICK_S):
                if stop.is_set():
                    return 0
        sent = _play(all_streams, channels, by_id, listener, server, speed, progress, stop)
        end = time.monotonic()
        while not stop.is_set() and (linger_s is None or time.monotonic() - end < linger_s):
            _resend_latched(all_streams, channels, by_id, listener, None)
            stop.wait(_TICK_S)
    finally:
        server.stop()
    return sent


class _Listener:
    """Collects subscriptions from the server's threads for the playback loop."""

    def __init__(self):
        self.subscribed = threading.Event()
        self.new = queue.SimpleQueue()  # channel ids subscribed since the loop last looked

    def on_subscribe(self, client, channel) -> None:
        self.new.put(channel.id)
        self.subscribed.set()

    def on_unsubscribe(self, client, channel) -> None:
        pass


def _play(all_streams, channels, by_id, listener, server, speed, progress, stop) -> int:
    which, index, times = fg.merged_order(all_streams)
    which, index, times = which.tolist(), index.tolist(), times.tolist()
    logs = [c.base.log for c in channels]
    payloads = [s.payloads for s in all_streams]
    last_sent = [None] * len(all_streams)  # index of each stream's latest message sent
    start_ns, span = times[0], max(times[-1] - times[0], 1)
    wall0 = time.monotonic()
    next_time_broadcast = 0.0
    k, total = 0, len(times)
    while k < total:
        if stop.is_set():
            break
        _resend_latched(all_streams, channels, by_id, listener, last_sent)
        elapsed = time.monotonic() - wall0
        sim_ns = start_ns + int(elapsed * speed * 1e9)
        if times[k] > sim_ns:
            stop.wait(min(_TICK_S, (times[k] - sim_ns) / 1e9 / speed))
            continue
        while k < total and times[k] <= sim_ns:  # everything due by now, in log-time order
            w, i = which[k], index[k]
            logs[w](payloads[w][i], times[k])
            last_sent[w] = i
            k += 1
        if elapsed >= next_time_broadcast:
            server.broadcast_time(min(sim_ns, times[k - 1]))
            next_time_broadcast = elapsed + _TIME_PERIOD_S
            if progress is not None:
                progress((times[k - 1] - start_ns) / span)
    if k == total:
        server.broadcast_time(times[-1])
        if progress is not None:
            progress(1.0)
    return k


def _resend_latched(all_streams, channels, by_id, listener, last_sent) -> None:
    """Send the latest one-off message of each newly subscribed latched channel again."""
    while True:
        try:
            channel_id = listener.new.get_nowait()
        except queue.Empty:
            return
        w = by_id.get(channel_id)
        if w is None or not all_streams[w].latched:
            continue
        stream = all_streams[w]
        i = len(stream.payloads) - 1 if last_sent is None else last_sent[w]
        if i is not None:
            channels[w].base.log(stream.payloads[i], int(stream.times_ns[i]))
