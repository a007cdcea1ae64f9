"""Writing a Trace as an MCAP log (the foxglove-sdk's compiled MCAP writer)."""

from __future__ import annotations

import hashlib
import json
import pathlib
from collections.abc import Callable

from rrnn import _core, files
from rrnn import foxglove as fg
from rrnn.jsonutil import json_safe as _json_safe
from rrnn.log.format import LOG_FORMAT, RUN_METADATA, SCENARIO_METADATA, URDF_ATTACHMENT, LogError
from rrnn.simulate import Trace

#: Target uncompressed size (bytes) of an MCAP chunk.
CHUNK_SIZE = 16 << 20
#: Messages between two progress callbacks (the 40 s square has ~82 000).
_PROGRESS_EVERY = 1024


def write(
    trace: Trace,
    path,
    *,
    rate_hz: float | None = None,
    progress: Callable[[float], None] | None = None,
    compression: str | None = "zstd",
    precision: str = "mixed",
) -> pathlib.Path:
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
    run = {
        "rrnn_version": _core.__version__,
        "log_format": LOG_FORMAT,
        "method": trace.method,
        "orders": trace.orders,
        "dt": trace.dt,
        "top_derivative_order": int(trace.derivatives.shape[0] - 1),
        "bound_order": int(len(trace.lower) - 1),
        "n_joints": int(trace.q.shape[1]),
        "joint_names": robot.joint_names,
        "link_names": robot.link_names,
        "base_link": robot.base_link,
        "tip_link": robot.tip_link,
        "has_scenario": trace.scenario is not None,
        "rate_hz": rate_hz,
        "sample_stride": stride,
        "precision": precision,
        "sample_period_s": stride * fg.sample_period(trace),
        "urdf_sha256": hashlib.sha256(urdf).hexdigest(),
    }

    with files.atomic_output(target, "log") as stream:
        context = foxglove.Context()  # a private context: no other sink sees these channels
        # 16 MB chunks (uncompressed): the 40 s square's log is 9.91 MB against 9.98 MB with 4
        # MB and 10.19 MB with 1 MB chunks, and a seek in Foxglove still decompresses one chunk.
        # zstd at its default level 3: level 5 saves 2 % more but costs 0.2 s of a 0.8 s run.
        options = MCAPWriteOptions(
            compression=codecs[compression],
            profile="",
            chunk_size=CHUNK_SIZE,
            compression_threads=0,
        )
        with foxglove.open_mcap(stream, context=context, writer_options=options) as writer:
            if trace.scenario is not None:
                writer.write_metadata(SCENARIO_METADATA, _json_values(trace.scenario.to_dict()))
            writer.write_metadata(RUN_METADATA, _json_values(run))
            # Times 0 keep the file a function of the trace alone (no wall clock).
            writer.attach(
                log_time=0,
                create_time=0,
                name=URDF_ATTACHMENT,
                media_type="application/xml",
                data=urdf,
            )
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
