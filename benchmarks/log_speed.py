#!/usr/bin/env python3
"""Cost and size of the MCAP log of the 40 s square (`rrnn simulate --path square --orders 5`).

Everything is timed in this one run and reported as a ratio to the simulation itself
(rrnn.simulate of the same scenario, the baseline), and as absolute wall time against the
targets: end to end simulate + log < 1 s, log <= 10 MB, read back < 1 s, `rrnn plot` <= 1.5 s.

Measured (median of --repeat rounds, each round times every variant once, interleaved):

* simulate        rrnn.simulate(Scenario.preset("square", orders=5))             the baseline
* write           rrnn.log.write: protobuf messages through the foxglove-sdk's compiled MCAP writer,
                  default precision "mixed" (positions and tool points float64, derivatives and
                  error_norm float32 rounded toward zero)
* write (float64)  the same with precision="float64": every value exact
* write (lz4)      the same as write with lz4 chunks
* write (float32)  the same with precision="float32" (positions and tool points float32 too)
* py-mcap writer  the same message bytes through the pure-Python `mcap` Writer (zstd chunks):
                  what the compiled writer saves
* json encode     only json.dumps of the /joint_state and /tool messages as the old JSON log
                  wrote them (no MCAP at all): why JSON cannot meet the target
* read            rrnn.log.read (every CRC and the URDF hash verified) back to a Trace
* own MCAP parse  rrnn.log.mcap_reader.McapFile alone: the part of read that parses and verifies
                  the MCAP structure (messages per channel, metadata, attachments)
* mcap reader     the same through the official `mcap` package: its StreamReader with every CRC
                  it knows validated, messages collected per channel with the metadata and
                  attachments. read would cost (mcap reader - own MCAP parse) more through it;
                  the project reads through `mcap` only while that is <= 0.3 s
* CLI simulate    `rrnn simulate --path square --orders 5 --quiet`, a fresh process (imports too)
* script          a fresh `python -c "import rrnn; simulate; log.write"`: the same work without
                  the CLI's own imports
* CLI plot        `rrnn plot <log> --out DIR`, a fresh process (read + matplotlib figures)

Usage:
    .venv/bin/python benchmarks/log_speed.py [--repeat 3] [--no-json] [--no-cli]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import pathlib
import subprocess
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
VENV_BIN = REPO / ".venv" / "bin"
TARGET_END_TO_END_S = 1.0
TARGET_SIZE_MB = 10.0
TARGET_READ_S = 1.0
TARGET_PLOT_S = 1.5
#: The official reader is used while it costs at most this much more than the own one (s).
MCAP_READER_BUDGET_S = 0.3


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return time.perf_counter() - start, out


def _py_mcap_write(streams, path):
    from mcap.writer import CompressionType, Writer

    from rrnn import foxglove as fg

    which, index, times = fg.merged_order(streams)
    with open(path, "wb") as f:
        writer = Writer(f, compression=CompressionType.ZSTD)
        writer.start()
        ids = []
        schemas = {}
        for s in streams:
            key = (s.schema.name, s.schema.data)
            if key not in schemas:
                schemas[key] = writer.register_schema(
                    s.schema.name, s.schema.encoding, s.schema.data
                )
            ids.append(writer.register_channel(s.topic, "protobuf", schemas[key]))
        payloads = [s.payloads for s in streams]
        for w, i, ns in zip(which.tolist(), index.tolist(), times.tolist()):
            writer.add_message(ids[w], ns, payloads[w][i], ns)
        writer.finish()


def _json_encode(trace):
    """The old log's per-sample JSON (joint state + tool), encoded only."""
    total = 0
    for i in range(len(trace.t)):
        t = float(trace.t[i])
        stamp = {"sec": int(t), "nsec": int(round((t - int(t)) * 1e9))}
        joint = {
            "timestamp": stamp,
            "t": t,
            "position": trace.q[i].tolist(),
            "derivatives": trace.derivatives[:, i, :].tolist(),
            "top_derivative": trace.derivatives[-1, i, :].tolist(),
        }
        e, d = trace.ee[i], trace.ee_desired[i]
        tool = {
            "timestamp": stamp,
            "t": t,
            "actual": {"x": float(e[0]), "y": float(e[1]), "z": float(e[2])},
            "desired": {"x": float(d[0]), "y": float(d[1]), "z": float(d[2])},
            "error_norm": float(trace.error[i]),
        }
        total += len(json.dumps(joint, separators=(",", ":")))
        total += len(json.dumps(tool, separators=(",", ":")))
    return total


def _own_parse(path):
    from rrnn.log.mcap_reader import McapFile

    return McapFile(pathlib.Path(path).read_bytes(), repr(str(path)))


def _mcap_read(path):
    """What McapFile finds, through the official reader: messages per channel, metadata and
    attachments, every chunk and the data section checked against their CRCs."""
    from mcap.records import Attachment, Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    topics, messages, metadata, attachments = {}, {}, {}, {}
    with open(path, "rb") as f:
        for record in StreamReader(io.BytesIO(f.read()), validate_crcs=True).records:
            if isinstance(record, Message):
                messages.setdefault(topics[record.channel_id], []).append(record.data)
            elif isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Metadata):
                metadata[record.name] = record.metadata
            elif isinstance(record, Attachment):
                attachments[record.name] = record.data
    return messages, metadata, attachments


def _run(cmd, cwd):
    start = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, cmd))} failed:\n{proc.stderr}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-json", action="store_true", help="skip the JSON encoding (~10 s)")
    parser.add_argument("--no-cli", action="store_true", help="skip the fresh-process timings")
    args = parser.parse_args()

    import rrnn
    from rrnn import foxglove as fg
    from rrnn import log

    work = pathlib.Path(tempfile.mkdtemp(prefix="rrnn-logbench-"))
    scenario = rrnn.Scenario.preset("square", method="rrnn", orders=5)
    python = VENV_BIN / "python" if (VENV_BIN / "python").exists() else pathlib.Path(sys.executable)
    cli = VENV_BIN / "rrnn"
    script = (
        "import rrnn; from rrnn import log; "
        "t = rrnn.simulate(rrnn.Scenario.preset('square', orders=5)); "
        f"log.write(t, {str(work / 'script.mcap')!r})"
    )
    rows = {}

    def record(name, seconds):
        rows.setdefault(name, []).append(seconds)

    trace = None
    target = work / "square.mcap"
    for _ in range(args.repeat):
        seconds, trace = _timed(lambda: rrnn.simulate(scenario))
        record("simulate", seconds)
        run = trace
        record("write", _timed(lambda run=run: log.write(run, target))[0])
        record(
            "write (float64)",
            _timed(lambda run=run: log.write(run, work / "f64.mcap", precision="float64"))[0],
        )
        record(
            "write (lz4)",
            _timed(lambda run=run: log.write(run, work / "lz4.mcap", compression="lz4"))[0],
        )
        record(
            "write (float32)",
            _timed(lambda run=run: log.write(run, work / "f32.mcap", precision="float32"))[0],
        )
        streams = fg.streams(run)
        record(
            "py-mcap writer",
            _timed(lambda streams=streams: _py_mcap_write(streams, work / "py.mcap"))[0],
        )
        if not args.no_json:
            record("json encode", _timed(lambda run=run: _json_encode(run))[0])
        record("read", _timed(lambda: log.read(target))[0])
        record("own MCAP parse", _timed(lambda: _own_parse(target))[0])
        record("mcap reader", _timed(lambda: _mcap_read(target))[0])
        if not args.no_cli:
            record(
                "CLI simulate",
                _run(
                    [
                        cli,
                        "simulate",
                        "--path",
                        "square",
                        "--orders",
                        "5",
                        "--quiet",
                        "--out",
                        work / "cli.mcap",
                    ],
                    work,
                ),
            )
            record("script", _run([python, "-c", script], work))
            (work / "figs").mkdir(exist_ok=True)
            record("CLI plot", _run([cli, "plot", work / "cli.mcap", "--out", work / "figs"], work))
            record("python -c 'import rrnn'", _run([python, "-c", "import rrnn"], work))

    median = {k: float(np.median(v)) for k, v in rows.items()}
    base = median["simulate"]
    size_mb = (work / "square.mcap").stat().st_size / 1e6
    n_messages = sum(len(s.times_ns) for s in fg.streams(trace))
    out = io.StringIO()
    out.write(f"# MCAP log of the 40 s square ({len(trace.t)} samples, {n_messages} messages)\n\n")
    out.write(f"median of {args.repeat} rounds; ratio = time / simulate of the same round set\n\n")
    out.write("| step | wall (s) | ratio to simulate |\n|---|---:|---:|\n")
    for name, seconds in median.items():
        out.write(f"| {name} | {seconds:.3f} | {seconds / base:.2f} |\n")
    sim_write = median["simulate"] + median["write"]
    out.write("\n| target | measured | met |\n|---|---:|---|\n")
    out.write(
        f"| simulate + write < {TARGET_END_TO_END_S} s (in process) | {sim_write:.3f} s | "
        f"{'yes' if sim_write < TARGET_END_TO_END_S else 'no'} |\n"
    )
    if "script" in median:
        out.write(
            f"| same in a fresh process, imports included | {median['script']:.3f} s | "
            f"{'yes' if median['script'] < TARGET_END_TO_END_S else 'no'} |\n"
        )
        out.write(
            f"| `rrnn simulate` end to end < {TARGET_END_TO_END_S} s | "
            f"{median['CLI simulate']:.3f} s | "
            f"{'yes' if median['CLI simulate'] < TARGET_END_TO_END_S else 'no'} |\n"
        )
    out.write(
        f"| log <= {TARGET_SIZE_MB} MB | {size_mb:.2f} MB | "
        f"{'yes' if size_mb <= TARGET_SIZE_MB else 'no'} |\n"
    )
    f64_mb = (work / "f64.mcap").stat().st_size / 1e6
    out.write(
        f"| log <= {TARGET_SIZE_MB} MB, precision float64 | {f64_mb:.2f} MB | "
        f"{'yes' if f64_mb <= TARGET_SIZE_MB else 'no'} |\n"
    )
    f32_mb = (work / "f32.mcap").stat().st_size / 1e6
    out.write(
        f"| log <= {TARGET_SIZE_MB} MB, precision float32 | {f32_mb:.2f} MB | "
        f"{'yes' if f32_mb <= TARGET_SIZE_MB else 'no'} |\n"
    )
    out.write(
        f"| read < {TARGET_READ_S} s | {median['read']:.3f} s | "
        f"{'yes' if median['read'] < TARGET_READ_S else 'no'} |\n"
    )
    extra = median["mcap reader"] - median["own MCAP parse"]
    out.write(
        f"| read through `mcap` costs <= {MCAP_READER_BUDGET_S} s more | {extra:.3f} s more "
        f"| {'yes' if extra <= MCAP_READER_BUDGET_S else 'no: the own reader stays'} |\n"
    )
    if "CLI plot" in median:
        out.write(
            f"| `rrnn plot` end to end <= {TARGET_PLOT_S} s | {median['CLI plot']:.3f} s | "
            f"{'yes' if median['CLI plot'] <= TARGET_PLOT_S else 'no'} |\n"
        )
    raw = len(trace.t) * trace.derivatives.shape[0] * trace.q.shape[1] * 8 / 1e6
    out.write(
        f"\nfloat64 joint state of every order alone: {raw:.1f} MB before compression; "
        f"lz4 file {(work / 'lz4.mcap').stat().st_size / 1e6:.2f} MB\n"
    )
    sys.stdout.write(out.getvalue())
    for p in work.rglob("*"):
        if p.is_file():
            p.unlink()
    for p in sorted(work.rglob("*"), reverse=True):
        p.rmdir()
    work.rmdir()


if __name__ == "__main__":
    os.environ.setdefault("PYTHONWARNINGS", "ignore")
    main()
