"""`rrnn simulate`: one method on one path, an MCAP log, a summary."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

import click

import rrnn
from rrnn import files, progress, report
from rrnn.cli import options as o
from rrnn.cli.build import build_scenario, check_fd_span
from rrnn.cli.shell import (
    EXIT_OK,
    EXIT_VIOLATION,
    emit,
    exit_codes,
    fail,
    in_worker,
    library,
    need_stdout,
    status,
)
from rrnn.jsonutil import json_safe
from rrnn.scenarios import PATHS, Scenario, methods

#: The longest readable part a file name takes from a user's file (URDF, limits, waypoints).
STEM_CHARS = 40
#: A default log name longer than this (far below NAME_MAX) keeps its first three parts and a
#: digest of the rest.
MAX_NAME_CHARS = 200


@dataclass
class SimulateOptions(o.Options):
    path: str | None = o.option(
        "Desired tool path, in the vertical plane through the start tool point: circle (radius "
        "0.15 m), square (side 0.20 m), line (0.20 m) or waypoints (default: circle, or waypoints "
        "with --waypoints); bounds and duration of the preset of that name (§5.1 of the paper).",
        type=click.Choice(PATHS),
    )
    orders: int = o.orders_option()
    method: str = o.option(
        "rrnn: the recursive RNN; pinv: pseudoinverse baseline (no bounds); rnn: projection RNN "
        "baseline (velocity target clamped to the velocity and converted angle boxes).",
        "rrnn",
        type=click.Choice(methods()),
        show_default=True,
    )
    structure: str | None = o.option(
        "RRNN structure: robust (default: exact joint reference with feed-forward at every order, "
        "pole-placement gains) or paper (the published cascade, for the reproduction; --gains "
        "paper implies it).",
        type=click.Choice(["robust", "paper"]),
    )
    gains: str | None = o.option(
        "RRNN gains in 1/s: 'tuned' (default; designed and proven stable at construction), "
        "'paper' (§5.1, N = 5 only; proven unstable) or N numbers.",
        metavar="tuned|paper|k1,…,kN",
    )
    start_offset: tuple = o.option(
        "Start joint J (1-based) RAD rad away from the start pose, the path staying where the "
        "start pose puts it; repeatable, each joint once.",
        metavar="J=RAD",
        multiple=True,
    )
    noise: float | None = o.option(
        "White noise of SIGMA rad on the measured joint angles the controller feeds back, seeded "
        "by --seed.",
        type=click.FloatRange(min=0),
        metavar="SIGMA",
    )
    reference_step: str | None = o.option(
        "At T s (0 ≤ T < the run's duration) the desired position jumps by (DX, DY, DZ) m.",
        metavar="T,DX,DY,DZ",
    )
    timing: str | None = o.timing_option()
    strict: bool | None = o.option(
        "RRNN, robust structure: the viability filter on the top derivative keeps every order of "
        "every joint inside its bound at every sample (default: on when every order 1..N has a "
        "bound for every joint; the paper structure has none).",
        negatable=True,
    )
    governor: bool | None = o.option(
        "Re-time the path so the joint reference uses at most 80 % of every bound and stops "
        "exactly at each corner (default: on for the strict RRNN, off otherwise).",
        negatable=True,
    )
    feedforward: bool | None = o.option(
        "Add J⁺ṙ_d inside the first target (RRNN and RNN; default off).", negatable=True
    )
    dt: float | None = o.dt_option()
    duration: float | None = o.duration_option()
    size: float | None = o.option(
        "Circle radius, square side or line length in m (default: the preset's).",
        type=o.POSITIVE,
        metavar="M",
    )
    fd_spacing: float | None = o.option(
        "Spacing H in s of the finite-difference metrics, a multiple of --dt (default "
        f"{rrnn.SimulationOptions().fd_spacing:g}).",
        type=o.POSITIVE,
        metavar="S",
    )
    limits: Path | None = o.option(
        "YAML or JSON bounds per order (rad/s^k), replacing the preset's: {orders: {0: 2.0, 1: "
        "[7 values], 2: {lower: …, upper: …}}} or a list by order; a number is ±b for every "
        "joint, null is unbounded.",
        type=click.Path(dir_okay=False, path_type=Path),
        metavar="FILE",
    )
    waypoints: Path | None = o.option(
        "CSV of points x,y,z in m, offsets from the start tool point (optional header row, at "
        "least 2 points); implies --path waypoints.",
        type=click.Path(dir_okay=False, path_type=Path),
        metavar="FILE",
    )
    blend: float | None = o.option(
        "Corner tolerance of a waypoints path in mm: each corner is rounded within it and passed "
        "without stopping, except one turning by more than 45° between sides longer than 10 "
        "tolerances; 0 stops exactly at every waypoint (default "
        f"{rrnn.scenarios.DEFAULT_BLEND_M * 1e3:g} mm for a waypoints path).",
        type=o.PositiveNumber(1e3, " mm", zero=True),
        metavar="MM",
    )
    urdf: str | None = o.urdf_option()
    tip: str | None = o.tip_option()
    q0: str | None = o.option(
        "Start configuration in rad (default: the model's home pose).", metavar="Q1,…,Qn"
    )
    out: str | None = o.option(
        "MCAP log to write, or an existing directory ending in / for the default name inside it "
        "(default: <path>-<method>-N<orders>, then what sets the run apart from the plain one: "
        "gains, structure, strict, governor, timing, robot, waypoints, limits, size, duration, "
        "dt, ..., e.g. square-rrnn-N5-const.mcap, circle-rrnn-N5-arm6.mcap).",
        type=click.Path(),
        metavar="FILE.mcap",
    )
    figures: Path | None = o.option(
        "Also write the figures (PNG) into this existing directory.",
        type=click.Path(file_okay=False, path_type=Path),
        metavar="DIR",
    )
    json: bool = o.option(
        "Print the metrics as one JSON object on stdout (units in the key "
        "names) and nothing else on stdout.",
        flag=True,
    )
    verbose: bool = o.option(
        "Also print the controller's configuration, the gains, the pole and "
        "the tracking details (the log and --json hold them too).",
        flag=True,
        short="-v",
    )
    quiet: bool = o.quiet_option()
    allow_unstable: bool = o.option(
        "Run RRNN gains that check_gains proves unstable (they diverge).", flag=True
    )
    seed: int | None = o.option(
        "Recorded with the run (metrics and log); seeds --noise.",
        type=click.IntRange(0, 2**64 - 1),
        metavar="N",
    )
    live: bool = o.option(
        "After the run, serve it to the Foxglove app over a WebSocket (ws://HOST:PORT, open it "
        "with 'Open connection' in Foxglove), paced at real time × --speed; Ctrl-C ends it. The "
        "log is written too.",
        flag=True,
    )
    speed: float = o.option(
        "Playback rate of --live: simulated seconds per wall-clock second.",
        1.0,
        type=o.PositiveNumber(1e6),
        metavar="X",
        show_default=True,
    )
    port: int = o.option(
        "TCP port of --live (0: any free port).",
        8765,
        type=click.IntRange(0, 65535),
        show_default=True,
    )
    log_rate: float | None = o.option(
        "Sample rate of the joint states in the log in Hz (default: every recorded step).",
        type=o.POSITIVE,
        metavar="HZ",
    )


def _stem(path) -> str:
    """A file's stem, kept to characters safe in a file name."""
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", Path(str(path)).stem)[:STEM_CHARS] or "file"


def _digest(values) -> str:
    return hashlib.sha256(repr(values).encode()).hexdigest()[:6]


def default_log_name(opts: SimulateOptions, scenario: Scenario) -> str:
    """<path>-<method>-N<orders>, then what sets the run apart from the plain default run, so
    that two different runs never share a default log (the plain run keeps the short name)."""
    parts = [opts.path, opts.method, f"N{opts.orders}"]
    rrnn_method = opts.method == "rrnn"
    if rrnn_method and scenario.gains == "paper":
        parts.append("paper")
    if not isinstance(scenario.gains, str):
        # Gains given by value: a short digest of them, so the name stays far below NAME_MAX.
        parts.append("gains-" + _digest([float(g) for g in scenario.gains]))
    if rrnn_method and opts.structure == "paper" and scenario.gains != "paper":
        parts.append("paper-structure")
    if rrnn_method and opts.strict is False:
        parts.append("no-strict")
    if opts.governor is not None:
        parts.append("governor" if opts.governor else "no-governor")
    if scenario.timing != Scenario.timing:
        parts.append(scenario.timing)
    if opts.urdf is not None:
        parts.append(_stem(opts.urdf) + (f"-{_stem(opts.tip)}" if opts.tip else ""))
    if opts.waypoints is not None:
        parts.append(_stem(opts.waypoints))
    if opts.blend is not None:
        parts.append(f"blend{opts.blend:g}mm")
    if opts.limits is not None:
        parts.append("limits-" + _stem(opts.limits))
    # The other choices that change the run or its log, readable where a number says it.
    preset = Scenario.preset(opts.path, robot=scenario.robot)
    for name, unit, scale in (("size", "m", 1), ("duration", "s", 1), ("dt", "ms", 1e3)):
        value = getattr(scenario, name)
        if opts.is_given(name) and value != getattr(preset, name):
            parts.append(f"{'dt' if name == 'dt' else ''}{value * scale:g}{unit}")
    if opts.fd_spacing is not None:
        parts.append(f"H{opts.fd_spacing * 1e3:g}ms")
    for name in ("q0", "start_offset", "reference_step"):
        if getattr(opts, name):
            parts.append(f"{name.split('_')[-1]}-{_digest(getattr(opts, name))}")
    if opts.noise is not None:
        parts.append(f"noise{opts.noise:g}rad")
    if opts.feedforward is not None:
        parts.append("ff" if opts.feedforward else "no-ff")
    if opts.seed is not None:
        parts.append(f"seed{opts.seed}")
    if opts.log_rate is not None:
        parts.append(f"{opts.log_rate:g}Hz")
    if len("-".join(parts)) > MAX_NAME_CHARS:
        parts = parts[:3] + [_digest(parts[3:])]
    return "-".join(parts) + ".mcap"


def _target(opts: SimulateOptions, default_name: str) -> Path:
    out = opts.out
    if out is not None and out.endswith(os.sep):
        if not library(f"--out {out}", lambda: Path(out).is_dir()):
            fail(f"--out {out}: directory {files.shown(out)} does not exist")
        return Path(out) / default_name  # a directory: the default name inside it
    return Path(out) if out is not None else Path(default_name)


def run_simulation(scenario: Scenario, quiet: bool):
    """rrnn.simulate(scenario) with a progress bar, in a worker thread (the C++ loop releases
    the GIL) that SIGINT / SIGTERM cancel at once (the loop sees the flag within 256 steps)."""
    label = (
        f"simulating {scenario.path} with {scenario.method}, N = {scenario.orders}, "
        f"{scenario.duration:g} s at dt = {scenario.dt * 1e3:g} ms"
    )
    steps = rrnn.Progress()
    total = max(1, round(scenario.duration / scenario.dt))
    cancel = rrnn.Cancel()

    def work():
        return in_worker(
            lambda: rrnn.simulate(scenario, progress=steps, cancel=cancel),
            on_cancel=cancel.set,
            name="rrnn-simulate",
        )

    trace = progress.run_with_progress(
        lambda: library("", work),
        label,
        progress.enabled(quiet),
        fraction=lambda: steps.steps / total,
    )
    if scenario.seed is not None:
        trace.metrics["seed"] = scenario.seed
    return trace


def within_bounds(trace) -> bool:
    m = trace.metrics
    return bool(m["within_bounds_states"] and m["within_bounds_finite_differences"])


def save_figures(traces, directory: Path, option: str) -> list:
    from rrnn import plots
    from rrnn.cli.shell import harmless_warnings_silenced

    with harmless_warnings_silenced():
        return library(f"{option} {directory}", plots.save_figures, traces, directory)


@o.command(SimulateOptions)
def simulate(opts: SimulateOptions) -> int:
    """Simulate one method on one path and write an MCAP log.

    The defaults reproduce the paper's task (§5.1: bounds, path size and duration of the preset
    named like the path) with tuned gains at dt = 1 ms. Prints the max and RMS tool-point error
    (mm) and, per order k, max |θ^(k)| against its bound (rad/s^k), for the controller's states
    and for finite differences at spacing H, marking violations."""
    if opts.path is None:
        opts = dataclasses.replace(opts, path="waypoints" if opts.waypoints else "circle")
    if opts.waypoints is not None and opts.path != "waypoints":
        fail(f"--waypoints needs --path waypoints, not --path {opts.path}")
    scenario = build_scenario(opts)
    check_fd_span(scenario, opts.fd_spacing is not None)
    if opts.log_rate is not None:
        # Refused before the run, not after it (the governor can only lengthen the run).
        from rrnn import foxglove

        rate = rrnn.scenarios.TRACE_RATE_HZ
        every = scenario.options.get("record_every", max(1, round(1.0 / (rate * scenario.dt))))
        library(
            "--log-rate",
            foxglove.check_log_rate,
            opts.log_rate,
            every * scenario.dt,
            scenario.duration,
        )
    if opts.json:
        need_stdout("print the JSON metrics")
    elif not opts.quiet:
        need_stdout("print the summary")
    out = _target(opts, default_log_name(opts, scenario))
    library("--out", files.check_target, out, "log")
    if opts.figures is not None:
        library("--figures", files.check_directory, opts.figures, "figure")
    trace = run_simulation(scenario, opts.quiet)

    from rrnn import log

    done = [0.0]
    # The log, the figures and what is printed succeed together or leave nothing new behind.
    with files.all_or_none():
        written = library(
            f"--out {out}",
            progress.run_with_progress,
            lambda: log.write(
                trace, out, rate_hz=opts.log_rate, progress=lambda f: done.__setitem__(0, f)
            ),
            f"writing {out}",
            progress.enabled(opts.quiet),
            fraction=lambda: done[0],
        )
        outputs = [Path(written)]
        if opts.figures is not None:
            outputs += save_figures([trace], opts.figures, "--figures")
        if opts.json:
            emit(json.dumps(json_safe(trace.metrics), indent=2, allow_nan=False))
        elif not opts.quiet:
            emit(report.summary_text(trace, verbose=opts.verbose))
    for f in outputs:
        status(f"wrote {f}", opts.quiet)
    if opts.live:
        from rrnn import live as live_view

        library(
            "--live",
            live_view.serve,
            trace,
            speed=opts.speed,
            port=opts.port,
            rate_hz=opts.log_rate,
            wait_for_client=True,
            linger_s=None,
            on_start=lambda p: status(f"live view: ws://127.0.0.1:{p} (Ctrl-C ends it)", False),
        )
    return EXIT_OK if within_bounds(trace) else EXIT_VIOLATION


simulate.help += exit_codes(
    " and every bound held (states and finite differences)",
    "the run finished and some bound was violated (log written)",
)
