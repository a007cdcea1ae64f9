"""The ``rrnn`` command line (Click). Wiring only: scenarios, the simulator, logs, figures,
reports and progress live in their own modules.

Errors in what the user gave (options, files, gains proven unstable, output locations) end the
command with ONE line on stderr, ``rrnn <command>: error: <option>: <library message>``, and exit
code 2, before anything is written; output files are written atomically.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
from pathlib import Path
from typing import Optional

import click

import rrnn
from rrnn import files, progress, report
from rrnn.jsonutil import json_safe
from rrnn.scenarios import MAX_ORDERS, PATHS, SECONDS_PER_METRE, TIMINGS, Scenario, methods

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class CliError(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = 2


def _one_line(text) -> str:
    return " ".join(str(text).split()).removeprefix("rrnn: ")


class _PositiveNumber(click.ParamType):
    """A finite number > 0 (click's FloatRange lets nan and inf through)."""

    name = "number"

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(number) and number > 0):
            self.fail(f"{value!r} is not a finite number > 0", param, ctx)
        return number


POSITIVE = _PositiveNumber()


def _fail(message: str):
    exc = CliError(_one_line(message))
    exc.ctx = click.get_current_context(silent=True)
    raise exc


class _Group(click.Group):
    """Runs in non-standalone mode and reports every Click error as one line on stderr."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) else 0
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "rrnn"
            hint = f" (see '{ctx.command_path} --help')" if isinstance(exc, click.UsageError) \
                and ctx is not None else ""
            click.echo(f"{where}: error: {_one_line(exc.format_message())}{hint}", err=True)
            code = exc.exit_code
        except (click.Abort, KeyboardInterrupt):
            click.echo("rrnn: interrupted", err=True)
            code = 130
        if standalone_mode:
            sys.exit(code)
        return code


def _library(option: str, fn, *args, **kwargs):
    """fn(*args), with a library error shown after the option it concerns."""
    try:
        return fn(*args, **kwargs)
    except (rrnn.RrnnError, OSError) as exc:
        detail = getattr(exc, "strerror", None) if isinstance(exc, OSError) else None
        text = str(detail or exc).removeprefix("rrnn: ")
        _fail(f"{option}: {text}" if option else text)


def _parse_floats(text: str, option: str, expected: str) -> list:
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        _fail(f"{option} {text!r}: expected {expected}")
    if not values:
        _fail(f"{option}: empty list; expected {expected}")
    return values


def _parse_offsets(items) -> dict:
    offsets = {}
    for item in items or ():
        joint, sep, rad = item.partition("=")
        if not sep or not joint.strip().isdigit():
            _fail(f"--start-offset {item!r}: expected J=RAD, J the joint (1-based), RAD in rad")
        offsets[int(joint)] = _parse_floats(rad, f"--start-offset {item}", "an angle in rad")[0]
    return offsets


def _build_scenario(path, *, method, orders, timing=None, dt=None, duration=None, size=None,
                    gains=None, feedforward=None, fd_spacing=None, limits_file=None,
                    waypoints_file=None, allow_unstable=False, urdf=None, tip=None, q0=None,
                    seed=None, structure=None, start_offset=(), noise=None,
                    reference_step=None) -> Scenario:
    """The preset named like the path, with the options given on the command line; everything
    simulate() checks before its loop is checked here, before any output is written."""
    from rrnn import limits_file as lf

    fields = {"method": method, "orders": orders, "seed": seed}
    for key, value in (("timing", timing), ("dt", dt), ("duration", duration), ("size", size)):
        if value is not None:
            fields[key] = value
    if gains is not None:
        key = gains.strip().lower()
        fields["gains"] = key if key in ("tuned", "paper") else \
            _parse_floats(gains, "--gains", "'tuned', 'paper' or comma-separated k1,…,kN in 1/s")
    controller = {}
    if structure is not None:
        controller["structure"] = structure
    if feedforward is not None:
        controller["feedforward"] = feedforward
    if allow_unstable:
        controller["allow_unstable"] = True
    fields["controller"] = {k: v for k, v in controller.items()
                            if k in rrnn.scenarios.controller_type(method).fields}
    if fd_spacing is not None:
        fields["options"] = {"fd_spacing": fd_spacing}
    if urdf is not None:
        fields.update(urdf=str(urdf), tip=tip)
    elif tip is not None:
        _fail("--tip needs --urdf")
    if waypoints_file is not None:
        pts = _library(f"--waypoints {waypoints_file}", lf.load_waypoints, waypoints_file)
        fields["waypoints"] = pts
        if duration is None:
            length = lf.polyline_length(pts)
            if not length > 0:
                _fail(f"--waypoints {waypoints_file}: the polyline through the start and its "
                      f"{len(pts)} points has zero length (m)")
            fields["duration"] = SECONDS_PER_METRE * length
    scenario = _library("--urdf" if urdf else "", Scenario.preset, path, **fields)
    if start_offset:
        scenario = scenario.replace(start_offset=_parse_offsets(start_offset))
        _library("--start-offset", scenario._start_offset)
    if noise is not None:
        scenario = scenario.replace(noise=noise)
    if reference_step is not None:
        values = _parse_floats(reference_step, "--reference-step", "T,DX,DY,DZ (s, then m)")
        if len(values) != 4:
            _fail(f"--reference-step {reference_step!r}: expected T,DX,DY,DZ (s, then m)")
        scenario = scenario.replace(reference_step=(values[0], values[1:]))
    if q0 is not None:
        angles = _parse_floats(q0, "--q0", "comma-separated joint angles in rad")
        scenario = scenario.replace(q0=angles)
        _library("--q0", scenario.start)
    if limits_file is not None:
        robot = scenario.robot
        bounds = _library(f"--limits {limits_file}", lf.load_limits, limits_file, robot.n_joints,
                          robot.joint_names)
        scenario = scenario.replace(bounds=bounds)
    # Each check names the option it concerns; the same checks run again inside build().
    shown_gains = f"--gains {gains if gains is not None else 'tuned'}"
    if "gains" in rrnn.scenarios.controller_type(method).fields:
        _library(shown_gains, scenario._gains)
    _library(f"--limits {limits_file}" if limits_file else "--orders", scenario.limits)
    _library(f"--waypoints {waypoints_file}" if waypoints_file else "--path", scenario.make_path)
    spacing = scenario.options.get("fd_spacing", rrnn.SimulationOptions().fd_spacing)
    _library(f"--fd-spacing {spacing:g}", rrnn._core.fd_steps, spacing, scenario.dt)
    setup = _library("", scenario.build)
    built = _library(shown_gains if method == "rrnn" else "--method " + method,
                     setup.controller.make, setup.robot._core)
    check = built.info.get("gain_check")
    if check is not None and not check["stable"] and not allow_unstable:  # pragma: no cover
        _fail(f"{shown_gains}: proven unstable; --allow-unstable runs them anyway")
    return scenario


def _simulate(scenario: Scenario, quiet: bool):
    label = f"simulating {scenario.path} with {scenario.method}, N = {scenario.orders}, " \
            f"{scenario.duration:g} s at dt = {scenario.dt * 1e3:g} ms"
    steps = rrnn.Progress()
    total = max(1, round(scenario.duration / scenario.dt))
    cancel = rrnn.Cancel()
    previous = _on_signals(lambda signum, frame: cancel.set())
    try:
        trace = progress.run_with_progress(
            lambda: _library("", rrnn.simulate, scenario, progress=steps, cancel=cancel), label,
            progress.enabled(quiet), fraction=lambda: steps.steps / total)
    finally:
        _restore_signals(previous)
    if cancel.is_set:
        raise KeyboardInterrupt
    if scenario.seed is not None:
        trace.metrics["seed"] = scenario.seed
    return trace


def _on_signals(handler) -> dict:
    """SIGINT and SIGTERM set the simulator's cancel flag while the C++ loop runs (Python signal
    handlers only run between bytecodes, so the flag is what stops the loop)."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def _restore_signals(previous: dict) -> None:
    for s, h in previous.items():
        signal.signal(s, h)


def _status(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


def _save_figures(traces, directory: Path, option: str) -> list:
    from rrnn import plots

    return _library(f"{option} {directory}", plots.save_figures, traces, directory)


def _on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


@click.group(cls=_Group, context_settings=CONTEXT)
@click.version_option(rrnn.__version__, prog_name="rrnn")
def main() -> None:
    """Kinematic control of redundant arms under joint limits of every derivative order.

    Simulates the recursive recurrent neural network (RRNN) of Li & Li 2022 and two baselines on
    a KUKA LBR iiwa 14 (or any serial URDF chain), measures every order against its bounds, and
    draws the paper's figures. Units: m, s, rad, rad/s^k; errors are reported in mm; gains in 1/s.
    """
    # SIGTERM unwinds like Ctrl-C, through the writers' clean-up, so a killed run leaves no
    # temporary or partial file behind.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


_urdf_option = click.option("--urdf", type=click.Path(dir_okay=False), default=None,
                            help="URDF file of the robot (default: the bundled KUKA LBR iiwa 14).")
_tip_option = click.option("--tip", default=None, metavar="LINK",
                           help="Tip link of the chain in --urdf (default: its single leaf).")
_q0_option = click.option("--q0", default=None, metavar="Q1,…,Qn",
                          help="Start configuration in rad (default: the model's home pose).")


@main.command()
@_urdf_option
@_tip_option
def info(urdf, tip) -> None:
    """Print the robot (joints, limits in rad and rad/s, tip at its home pose in m) and the
    default scenario of `rrnn simulate`."""
    if tip is not None and urdf is None:
        _fail("--tip needs --urdf")
    s = _library("--urdf", Scenario, urdf=urdf, tip=tip)
    robot = s.robot
    pos, vel = robot.position_limits, robot.velocity_limits
    click.echo(f"robot {robot.name}: {robot.n_joints} joint(s), base {robot.base_link}, "
               f"tip {robot.tip_link}")
    click.echo(f"{'joint':<16}{'lower (rad)':>12}{'upper (rad)':>12}{'|vel| (rad/s)':>15}")
    for j, name in enumerate(robot.joint_names):
        click.echo(f"{name:<16}{pos[0, j]:>12.4f}{pos[1, j]:>12.4f}{vel[1, j]:>15.4f}")
    q0 = robot.home
    tip_point = robot.forward_kinematics(q0)[:3, 3]
    tip_point[abs(tip_point) < 1e-12] = 0.0  # round-off of the kinematics is not worth printing
    click.echo(f"home q0 (rad): {[round(float(v), 4) for v in q0]}")
    click.echo(f"tip at q0 (m): {[round(float(v), 4) for v in tip_point]}")
    limits = _library("", s.limits)
    bounds = ", ".join(f"{report.format_bound(limits.lower[k], limits.upper[k])} "
                       f"{rrnn._core.order_unit(k)}" for k in range(limits.orders + 1))
    click.echo(f"\ndefault scenario (rrnn simulate): path {s.path}, radius {s.size:g} m in the "
               f"plane x = x0 through the start tool point, {s.duration:g} s, timing {s.timing}")
    click.echo(f"  N = {s.orders} orders, dt = {s.dt * 1e3:g} ms, bounds of orders "
               f"0..{s.orders} (§5.1): {bounds}")
    try:
        info = rrnn.make_controller(s.robot, s.controller_config()).info
        click.echo("  tuned gains k1..k{} (1/s): {} ({} by check_gains)".format(
            s.orders, ", ".join(f"{g:.4g}" for g in info["gains"]),
            "stable" if info["gain_check"]["stable"] else "UNSTABLE"))
    except rrnn.RrnnError as exc:
        click.echo(f"  tuned gains: not available for this robot ({_one_line(exc)})")


_timing_option = click.option(
    "--timing", type=click.Choice(TIMINGS), default=None,
    help="Time law along the path: smooth (degree-11 smoothstep, default), sin2, const.")
_dt_option = click.option("--dt", type=POSITIVE, default=None,
                          metavar="S",
                          help=f"Control step in s (default {rrnn.Rrnn().dt:g}).")
_duration_option = click.option(
    "--duration", type=POSITIVE, default=None, metavar="S",
    help="Duration of the motion in s (default: the preset's, circle 30 s, square 40 s).")
_orders_option = click.option(
    "--orders", "-N", type=click.IntRange(1, MAX_ORDERS), default=rrnn.Rrnn().orders,
    show_default=True,
    help=f"Number N of orders, 1..{MAX_ORDERS}: the RRNN clamps each order's target and holds "
         "order N (N−1 within b_N·dt); orders ≤ N−2 can overshoot when a bound is active. "
         "Every method is measured on orders 0..N.")
_quiet_option = click.option(
    "--quiet", "-q", is_flag=True,
    help="No progress indicator, no summary and no 'wrote FILE' lines: errors only.")


@main.command()
@click.option("--path", "path_name", type=click.Choice(PATHS), default=None,
              help="Desired tool path, in the vertical plane through the start tool point: "
                   "circle (radius 0.15 m), square (side 0.20 m), line (0.20 m) or waypoints "
                   "(default: circle, or waypoints with --waypoints); bounds and duration of the "
                   "preset of that name (§5.1 of the paper).")
@_orders_option
@click.option("--method", type=click.Choice(methods()), default="rrnn", show_default=True,
              help="rrnn: the recursive RNN; pinv: pseudoinverse baseline (no bounds); rnn: "
                   "projection RNN baseline (velocity target clamped to the velocity and "
                   "converted angle boxes).")
@click.option("--structure", type=click.Choice(["robust", "paper"]), default=None,
              help="RRNN structure: robust (default: exact joint reference with feed-forward at "
                   "every order, pole-placement gains) or paper (the published cascade, for the "
                   "reproduction; --gains paper implies it).")
@click.option("--gains", default=None, metavar="tuned|paper|k1,…,kN",
              help="RRNN gains in 1/s: 'tuned' (default; designed and proven stable at "
                   "construction), 'paper' (§5.1, N = 5 only; proven unstable) or N numbers.")
@click.option("--start-offset", multiple=True, metavar="J=RAD",
              help="Start joint J (1-based) RAD rad away from the start pose, the path staying "
                   "where the start pose puts it; repeatable.")
@click.option("--noise", type=click.FloatRange(min=0), default=None, metavar="SIGMA",
              help="White noise of SIGMA rad on the measured joint angles the controller feeds "
                   "back, seeded by --seed.")
@click.option("--reference-step", default=None, metavar="T,DX,DY,DZ",
              help="At T s the desired position jumps by (DX, DY, DZ) m.")
@_timing_option
@click.option("--feedforward/--no-feedforward", default=None,
              help="Add J⁺ṙ_d inside the first target (RRNN and RNN; default off).")
@_dt_option
@_duration_option
@click.option("--size", type=POSITIVE, default=None, metavar="M",
              help="Circle radius, square side or line length in m (default: the preset's).")
@click.option("--fd-spacing", type=POSITIVE, default=None,
              metavar="S", help="Spacing H in s of the finite-difference metrics, a multiple of "
                                f"--dt (default {rrnn.SimulationOptions().fd_spacing:g}).")
@click.option("--limits", "limits_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="FILE",
              help="YAML or JSON bounds per order (rad/s^k), replacing the preset's: "
                   "{orders: {0: 2.0, 1: [7 values], 2: {lower: …, upper: …}}} or a list by "
                   "order; a number is ±b for every joint, null is unbounded.")
@click.option("--waypoints", "waypoints_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="FILE",
              help="CSV of points x,y,z in m, offsets from the start tool point (optional header "
                   "row, at least 2 points); implies --path waypoints.")
@_urdf_option
@_tip_option
@_q0_option
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, metavar="FILE.mcap",
              help="MCAP log to write (default: <path>-<method>-N<orders>[-<gains>].mcap here).")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR", help="Also write the figures (PNG) into this existing "
                                                "directory.")
@click.option("--json", "as_json", is_flag=True,
              help="Print the metrics as one JSON object on stdout (units in the key names) and "
                   "nothing else on stdout.")
@_quiet_option
@click.option("--allow-unstable", is_flag=True,
              help="Run RRNN gains that check_gains proves unstable (they diverge).")
@click.option("--seed", type=int, default=None, metavar="N",
              help="Recorded with the run (metrics and log); nothing in a run is random.")
@click.option("--live", is_flag=True,
              help="After the run, serve it to the Foxglove app over a WebSocket (ws://HOST:PORT, "
                   "open it with 'Open connection' in Foxglove), paced at real time × --speed; "
                   "Ctrl-C ends it. The log is written too.")
@click.option("--speed", type=POSITIVE, default=1.0, show_default=True, metavar="X",
              help="Playback rate of --live: simulated seconds per wall-clock second.")
@click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
              help="TCP port of --live (0: any free port).")
@click.option("--log-rate", type=POSITIVE, default=None,
              metavar="HZ", help="Sample rate of the joint states in the log in Hz (default: "
                                 "every recorded step).")
def simulate(path_name, orders, method, structure, gains, start_offset, noise, reference_step,
             timing, feedforward, dt, duration, size,
             fd_spacing, limits_file, waypoints_file, urdf, tip, q0, out, figures_dir, as_json,
             quiet, allow_unstable, seed, live, speed, port, log_rate) -> None:
    """Simulate one method on one path and write an MCAP log.

    The defaults reproduce the paper's task (§5.1: bounds, path size and duration of the preset
    named like the path) with tuned gains at dt = 1 ms. Prints the max and RMS tool-point error
    (mm) and, per order k, max |θ^(k)| against its bound (rad/s^k), for the controller's states
    and for finite differences at spacing H, marking violations.
    """
    if path_name is None:
        path_name = "waypoints" if waypoints_file is not None else "circle"
    if waypoints_file is not None and path_name != "waypoints":
        _fail(f"--waypoints needs --path waypoints, not --path {path_name}")
    scenario = _build_scenario(path_name, method=method, orders=orders, timing=timing, dt=dt,
                               duration=duration, size=size, gains=gains, feedforward=feedforward,
                               fd_spacing=fd_spacing, limits_file=limits_file,
                               waypoints_file=waypoints_file, allow_unstable=allow_unstable,
                               urdf=urdf, tip=tip, q0=q0, seed=seed, structure=structure,
                               start_offset=start_offset, noise=noise,
                               reference_step=reference_step)
    suffix = f"-{scenario.gains}" if method == "rrnn" and scenario.gains == "paper" else ""
    if method == "rrnn" and structure == "paper" and scenario.gains != "paper":
        suffix += "-paper-structure"
    out = out if out is not None else Path(f"{path_name}-{method}-N{orders}{suffix}.mcap")
    _library("--out", files.check_target, out, "log")
    if figures_dir is not None:
        _library("--figures", files.check_directory, figures_dir, "figure")
    trace = _simulate(scenario, quiet)

    from rrnn import log

    done = [0.0]
    written = _library(f"--out {out}", progress.run_with_progress,
                       lambda: log.write(trace, out, rate_hz=log_rate,
                                         progress=lambda f: done.__setitem__(0, f)),
                       f"writing {out}", progress.enabled(quiet), fraction=lambda: done[0])
    outputs = [Path(written)]
    if figures_dir is not None:
        outputs += _save_figures([trace], figures_dir, "--figures")
    if as_json:
        click.echo(json.dumps(json_safe(trace.metrics), indent=2, allow_nan=False))
    elif not quiet:
        click.echo(report.summary_text(trace))
    for f in outputs:
        _status(f"wrote {f}", quiet)
    if live:
        from rrnn import live as live_view

        _library("--live", live_view.serve, trace, speed=speed, port=port, rate_hz=log_rate,
                 wait_for_client=True, linger_s=None,
                 on_start=lambda p: _status(f"live view: ws://127.0.0.1:{p} (Ctrl-C ends it)",
                                            False))


@main.command()
@click.option("--path", "path_name", type=click.Choice(["circle", "square"]), default="circle",
              show_default=True, help="The paper's task: circle (radius 0.15 m, 30 s) or square "
                                      "(side 0.20 m, 40 s), with §5.1's bounds.")
@_timing_option
@_orders_option
@_dt_option
@_duration_option
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=".",
              show_default=True, metavar="DIR",
              help="Existing directory for the figures (PNG) and metrics.md.")
@_quiet_option
def compare(path_name, timing, orders, dt, duration, out_dir, quiet) -> None:
    """Run every method (RRNN with tuned gains, pseudoinverse, RNN) and RRNN with the paper's own
    gains (run with allow_unstable, flagged UNSTABLE) on one scenario; write the paper's figures
    as PNG — Fig. 2 (tool path and error) and Figs. 3–8 (joint variables of orders 0..N with
    their bounds) — and a Markdown table of the metrics (metrics.md)."""
    _library("--out", files.check_directory, out_dir)
    common = dict(orders=orders, timing=timing, dt=dt, duration=duration)
    traces = [_simulate(_build_scenario(path_name, method=m, **common), quiet)
              for m in methods()]
    traces.insert(1, _simulate(_build_scenario(path_name, method="rrnn", structure="paper",
                                               **common), quiet))
    notes = []
    if orders == len(rrnn.paper.circle_gains):
        paper = _build_scenario(path_name, method="rrnn", gains="paper", allow_unstable=True,
                                **common)
        try:
            traces.append(_simulate(paper, quiet))
        except CliError as exc:
            notes.append(f"RRNN with the paper's gains: UNSTABLE, the run failed: {exc.message}")
    else:
        notes.append(f"RRNN with the paper's gains: skipped (the paper gives gains for N = "
                     f"{len(rrnn.paper.circle_gains)}, not {orders})")
    outputs = _save_figures(traces, out_dir, "--out")
    table = report.metrics_table_markdown(traces)
    if notes:
        table += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    md = Path(out_dir) / "metrics.md"
    outputs.append(_library(f"--out {out_dir}", files.write_text, md, table, "table"))
    if not quiet:
        for tr in traces:
            m = tr.metrics
            ok = m["within_bounds_states"] and m["within_bounds_finite_differences"]
            flag = "UNSTABLE gains; " if report.is_unstable(tr) else ""
            click.echo(f"{report.trace_label(tr):<36} max error {m['max_error_m'] * 1e3:10.4g} "
                       f"mm, RMS {m['rms_error_m'] * 1e3:10.4g} mm, {flag}"
                       f"{'within bounds' if ok else 'BOUNDS VIOLATED'}")
        for n in notes:
            click.echo(n)
    for f in outputs:
        _status(f"wrote {f}", quiet)


@main.command()
@click.argument("logs", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=".",
              show_default=True, metavar="DIR", help="Existing directory for the figures (PNG).")
@_quiet_option
def plot(logs, out_dir, quiet) -> None:
    """Draw the figures of one or more MCAP logs written by `rrnn simulate` (tool path in m,
    error in mm, joint variables of orders 0..N in rad/s^k with their bounds) and print each
    log's summary."""
    from rrnn import log

    _library("--out", files.check_directory, out_dir)
    traces = [_library(str(f), log.read, f) for f in logs]
    written = _save_figures(traces, out_dir, "--out")
    if not quiet:
        for f, tr in zip(logs, traces):
            click.echo(f"{f}:\n{report.summary_text(tr)}")
    for f in written:
        _status(f"wrote {f}", quiet)


def run(argv: Optional[list] = None) -> int:
    """main() without sys.exit, for tests."""
    return main.main(args=argv, standalone_mode=False)


if __name__ == "__main__":  # pragma: no cover
    main()
