"""The ``rrnn`` command line (Click). Wiring only: the work happens in the library modules.

Errors in what the user gave (options, files, gains proven unstable, output locations) end the
command with ONE line on stderr, ``rrnn <command>: error: …``, and exit code 2, before anything is
written; output files are written atomically.
"""

from __future__ import annotations

import json
import math
import os
import random
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Optional

import click
import numpy as np

import rrnn
from rrnn.jsonutil import json_safe
from rrnn.robot import IIWA14_HOME, Robot
from rrnn.scenarios import MAX_ORDERS, METHODS, PATHS, SECONDS_PER_METRE, TIMINGS, Scenario

#: Runs shorter than this show no progress indicator (s).
PROGRESS_DELAY_S = 1.0
PROGRESS_BAR_WIDTH = 30
SPINNER = "|/-\\"


# ------------------------------------------------------------------------------ errors


class CliError(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = 2


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _library_message(exc: BaseException) -> str:
    msg = _one_line(str(exc))
    msg = msg.removeprefix("rrnn: ")
    for api, option in (("pass allow_unstable to run them anyway",
                         "pass --allow-unstable to run them anyway"),
                        ("use gains='tuned' or give k1..kN", "use --gains tuned or give k1,…,kN")):
        msg = msg.replace(api, option)
    return msg


class _Group(click.Group):
    """Runs in non-standalone mode and reports every Click error as one line on stderr."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            rv = super().main(args=args, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
            code = rv if isinstance(rv, int) else 0
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else _current_command_path()
            hint = f" (see '{ctx.command_path} --help')" if isinstance(exc, click.UsageError) \
                and ctx is not None else ""
            click.echo(f"{where}: error: {_one_line(exc.format_message())}{hint}", err=True)
            code = exc.exit_code
        except click.Abort:
            click.echo("rrnn: aborted", err=True)
            code = 130
        if standalone_mode:
            sys.exit(code)
        return code


def _current_command_path() -> str:
    ctx = click.get_current_context(silent=True)
    return ctx.command_path if ctx is not None else "rrnn"


def _fail(message: str):
    """Raise the one-line bad-input error (reported by `_Group.main` with the command's name)."""
    exc = CliError(_one_line(message))
    exc.ctx = click.get_current_context(silent=True)
    raise exc


# ---------------------------------------------------------------------------- checks


def _positive(value, option: str, unit: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        _fail(f"{option} must be a finite number > 0 ({unit}), got {value:g}")


def _probe_directory(directory: Path, option: str, shown) -> None:
    """The directory exists, is a directory and a file can be created in it."""
    if not directory.exists():
        _fail(f"{option} {shown}: directory {directory} does not exist")
    if not directory.is_dir():
        _fail(f"{option} {shown}: {directory} is not a directory")
    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".rrnn-probe-"):
            pass
    except OSError as exc:
        _fail(f"{option} {shown}: cannot write in directory {directory}: "
              f"{exc.strerror or exc}")


def _check_output_file(path: Path, option: str) -> None:
    if path.is_dir():
        _fail(f"{option} {path}: is a directory; give a file name such as run.mcap")
    if os.path.lexists(path) and not path.is_file():
        # Outputs are renamed into place when complete; that would replace a device such as
        # /dev/null or a pipe with a regular file.
        _fail(f"{option} {path}: exists and is not a regular file (a device, pipe or socket); "
              "give a file name such as run.mcap")
    _probe_directory(path.parent if str(path.parent) else Path("."), option, path)


def _check_output_dir(path: Path, option: str) -> None:
    _probe_directory(path, option, path)


def _parse_gains(text: Optional[str]):
    if text is None:
        return "tuned"
    key = text.strip().lower()
    if key in ("tuned", "paper"):
        return key
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        _fail(f"--gains {text!r}: expected 'tuned', 'paper' or comma-separated numbers "
              "k1,k2,…,kN (1/s)")
    if not values:
        _fail("--gains: empty list; give k1,k2,…,kN (1/s)")
    if not all(math.isfinite(v) for v in values):
        _fail(f"--gains {text!r}: every gain must be a finite number (1/s)")
    return values


def _build_scenario(path, *, method, orders, timing, dt, duration, size, gains, feedforward,
                    fd_spacing, limits_file, waypoints_file, allow_unstable) -> Scenario:
    """The preset named like the path, with the options given on the command line."""
    from rrnn import limits_file as lf

    _positive(dt, "--dt", "s")
    _positive(duration, "--duration", "s")
    _positive(size, "--size", "m")
    _positive(fd_spacing, "--fd-spacing", "s")
    overrides = {"gains": _parse_gains(gains), "allow_unstable": allow_unstable}
    if timing is not None:
        overrides["timing"] = timing
    if dt is not None:
        overrides["dt"] = dt
    if duration is not None:
        overrides["duration"] = duration
    if size is not None:
        overrides["size"] = size
    if feedforward is not None:
        overrides["feedforward"] = feedforward
    if fd_spacing is not None:
        overrides["fd_spacing"] = fd_spacing
    try:
        if waypoints_file is not None:
            pts = lf.load_waypoints(waypoints_file)
            overrides["waypoints"] = pts
            if duration is None:
                length = lf.polyline_length(pts)
                if not length > 0:
                    raise ValueError(f"--waypoints {waypoints_file}: the polyline through the "
                                     f"start and its {len(pts)} points has zero length (m)")
                overrides["duration"] = SECONDS_PER_METRE * length
        scenario = Scenario.preset(path, **overrides)
        if limits_file is not None:
            robot = scenario.robot
            bounds = lf.load_limits(limits_file, robot.n_joints, robot.joint_names)
            scenario = scenario.replace(bounds=bounds)
    except (ValueError, rrnn.RrnnError) as exc:
        _fail(_library_message(exc))
    # What simulate() checks before its loop, checked now (before any output is written).
    try:
        scenario.limits(orders)
    except (ValueError, rrnn.RrnnError) as exc:
        where = f"--limits {limits_file}: " if limits_file is not None else ""
        _fail(where + _library_message(exc))
    try:
        scenario.make_path()
    except (ValueError, rrnn.RrnnError) as exc:
        where = f"--waypoints {waypoints_file}: " if waypoints_file is not None else ""
        _fail(where + _library_message(exc))
    ratio = scenario.fd_spacing / scenario.dt
    if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
        _fail(f"the finite-difference spacing H = {scenario.fd_spacing:g} s (--fd-spacing) must "
              f"be a whole multiple of dt = {scenario.dt:g} s (--dt)")
    if method == "rrnn":
        shown = gains if gains is not None else "tuned"
        try:
            scenario.resolved_gains(orders)
            report = scenario.gain_report(orders)
        except (ValueError, rrnn.RrnnError) as exc:
            _fail(f"--gains {shown}: {_library_message(exc)}")
        if not report["stable"] and not allow_unstable:
            _fail(f"--gains {shown}: proven unstable by check_gains at dt = {scenario.dt:g} s "
                  f"(max real part {report['max_real_part']:.4g} 1/s, discrete spectral radius "
                  f"{report['spectral_radius']:.4g}); pass --allow-unstable to run them anyway, "
                  "or use --gains tuned")
    return scenario


# -------------------------------------------------------------------------- progress


def _progress_enabled(quiet: bool) -> bool:
    return not quiet and sys.stdout.isatty() and sys.stderr.isatty()


def run_with_progress(fn, label: str, enabled: bool, stream=None, delay: float = PROGRESS_DELAY_S,
                      interval: float = 0.1, fraction=None):
    """Return `fn()`; if it takes longer than `delay` seconds and `enabled`, a spinner with the
    elapsed time runs on `stream` (default stderr) meanwhile and is erased at the end.

    `fn` runs in the calling thread (so Ctrl-C and the atomic writers' clean-up behave as
    usual); the spinner runs in a daemon thread, which keeps turning while the C++ loop runs
    because the loop releases the GIL. With `fraction` (a callable giving 0..1, e.g. from the
    simulator's step counter) it is a progress bar; without, it says the run is alive and how
    long it has taken."""
    if not enabled:
        return fn()
    stream = stream if stream is not None else sys.stderr
    stop = threading.Event()

    def spin():
        start = time.monotonic()
        if stop.wait(delay):
            return
        tick, width = 0, 0
        while True:
            elapsed = time.monotonic() - start
            if fraction is not None:
                done = min(max(float(fraction()), 0.0), 1.0)
                filled = int(round(done * PROGRESS_BAR_WIDTH))
                bar = "#" * filled + "." * (PROGRESS_BAR_WIDTH - filled)
                text = f"\r{label} [{bar}] {done * 100:3.0f} %  {elapsed:.1f} s"
            else:
                text = f"\r{SPINNER[tick % len(SPINNER)]} {label}: {elapsed:.1f} s elapsed"
            width = max(width, len(text))
            stream.write(text)
            stream.flush()
            tick += 1
            if stop.wait(interval):
                break
        stream.write("\r" + " " * width + "\r")
        stream.flush()

    spinner = threading.Thread(target=spin, name="rrnn-progress", daemon=True)
    spinner.start()
    try:
        return fn()
    finally:
        stop.set()
        spinner.join()


def _simulate(scenario: Scenario, method: str, orders: int, quiet: bool, seed=None):
    label = f"simulating {scenario.path} with {method}, N = {orders}, " \
            f"{scenario.duration:g} s at dt = {scenario.dt * 1e3:g} ms"
    try:
        progress = rrnn._core.Progress()
        total = max(1, round(scenario.duration / scenario.dt))
        trace = run_with_progress(lambda: rrnn.simulate(scenario, method, orders, progress),
                                  label, _progress_enabled(quiet),
                                  fraction=lambda: progress.steps / total)
    except (ValueError, rrnn.RrnnError) as exc:
        _fail(_library_message(exc))
    if seed is not None:
        trace.metrics["seed"] = seed
    return trace


# --------------------------------------------------------------------------- summary


def summary_text(trace) -> str:
    """A short table: max / RMS tool-point error (mm) and, per order k, max |θ^(k)| against its
    bound, for the states and for finite differences at H; violations marked."""
    from rrnn import plots

    m = trace.metrics
    s = trace.scenario
    H = plots.fd_spacing(trace)
    name = f" ({s.name})" if s.name != s.path else ""
    head = f"{s.path}{name}, {plots.trace_label(trace)}, timing {s.timing}, " \
           f"{s.duration:g} s at dt = {trace.dt * 1e3:g} ms"
    lines = [head]
    if m.get("gains"):
        check = m.get("gain_check") or {}
        verdict = "stable" if check.get("stable") else "UNSTABLE (run with --allow-unstable)"
        lines.append("gains k1..k{} (1/s): {}  [check_gains: {}]".format(
            len(m["gains"]), ", ".join(f"{g:.4g}" for g in m["gains"]), verdict))
    if m.get("seed") is not None:
        lines.append(f"seed: {m['seed']} (nothing in this run is random)")
    lines.append(f"tool-point error: max {m['max_error_m'] * 1e3:.4g} mm, "
                 f"RMS {m['rms_error_m'] * 1e3:.4g} mm")
    fd_head = f"max |FD| (H={H * 1e3:g} ms)"
    rows = [("k", "variable", "unit", "bound", "max |state|", "/bound", fd_head, "/bound", "")]
    names = list(s.robot.joint_names)
    violated = []
    for o in m["per_order"]:
        cells = [str(o["order"]), o["name"], o["unit"], plots.format_bound(o["lower"], o["upper"])]
        flags = []
        for kind, tag in (("states", "states"), ("finite_differences", "FD")):
            st = o[kind]
            if not st.get("available"):
                cells += ["—", ""]
                continue
            j = int(np.argmax(st["max_abs"]))
            joint = f" j{j + 1}" if len(names) > 1 else ""
            cells.append(f"{st['max_abs'][j]:.4g}{joint}")
            ratio = st["max_ratio"]
            if ratio is None:
                unbounded = all(v is None for v in o["lower"] + o["upper"])
                cell = "—" if unbounded else "inf"
            else:
                cell = f"{ratio:.2f}" if ratio < 100 else f"{ratio:.3g}"
                if st["violations_total"] and float(cell) <= 1.0:
                    cell = f"{ratio:.10g}"  # a violation must not read as "1.00"
            cells.append(cell)
            if st["violations_total"]:
                flags.append(f"{tag}: {st['violations_total']} samples, "
                             f"{max(st['violation_time_s']):.3g} s")
        if flags:
            violated.append(o["order"])
        cells.append(("<-- VIOLATED (" + "; ".join(flags) + ")") if flags else "")
        rows.append(tuple(cells))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        text = "  ".join(c.rjust(w) if i in (4, 5, 6, 7) else c.ljust(w)
                         for i, (c, w) in enumerate(zip(r, widths)))
        lines.append((text + ("  " + r[-1] if r[-1] else "")).rstrip())
    if violated:
        lines.append("BOUNDS VIOLATED at order(s) " + ", ".join(map(str, violated))
                     + " (/bound > 1)")
    else:
        lines.append(f"all bounds met (states, and finite differences at H = {H * 1e3:g} ms)")
    return "\n".join(lines)




def _status(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


def _save_figures(traces, directory: Path, option: str) -> list:
    from rrnn import plots

    try:
        return plots.save_figures(traces, directory)
    except (OSError, ValueError) as exc:
        _fail(f"{option} {directory}: cannot write the figures: "
              f"{getattr(exc, 'strerror', None) or exc}")


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# ---------------------------------------------------------------------------- commands

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


def _on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


@click.group(cls=_Group, context_settings=CONTEXT)
@click.version_option(rrnn.__version__, prog_name="rrnn")
def main() -> None:
    """Kinematic control of redundant arms under joint limits of every derivative order.

    Simulates the recursive recurrent neural network (RRNN) of Li & Li 2022 and two baselines on
    a KUKA LBR iiwa 14, measures every order against its bounds, and draws the paper's figures.
    Units: m, s, rad, rad/s^k; errors are reported in mm; gains in 1/s.
    """
    # SIGTERM unwinds like Ctrl-C, through the writers' clean-up, so a killed run leaves no
    # temporary or partial file behind.
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _on_sigterm)


def _load_robot(urdf):
    try:
        return Robot.from_urdf(urdf) if urdf else Robot.iiwa14()
    except (rrnn.RrnnError, ValueError, OSError) as exc:
        _fail(_library_message(exc))


@main.command()
@click.option("--urdf", type=click.Path(dir_okay=False), default=None,
              help="URDF file of the robot (default: the bundled KUKA LBR iiwa 14).")
def info(urdf) -> None:
    """Print the robot (joints, limits in rad and rad/s, tip pose at the start θ0 in m) and the
    default scenario of `rrnn simulate`."""
    robot = _load_robot(urdf)
    pos = robot.position_limits
    vel = robot.velocity_limits
    joints = "1 joint" if robot.n_joints == 1 else f"{robot.n_joints} joints"
    click.echo(f"robot {robot.name}: {joints}, base {robot.base_link}, "
               f"tip {robot.tip_link}")
    click.echo(f"{'joint':<16}{'lower (rad)':>12}{'upper (rad)':>12}{'|vel| (rad/s)':>15}")
    for j, name in enumerate(robot.joint_names):
        click.echo(f"{name:<16}{pos[0, j]:>12.4f}{pos[1, j]:>12.4f}{vel[1, j]:>15.4f}")
    q0 = IIWA14_HOME if robot.n_joints == 7 else np.zeros(robot.n_joints)
    tip = robot.forward_kinematics(q0)
    click.echo(f"θ0 (rad): {np.array2string(q0, precision=3)}")
    # Round-off of the kinematics (~1e-17 m) is not a position worth printing.
    position = np.where(np.abs(tip[:3, 3]) < 1e-12, 0.0, tip[:3, 3])
    click.echo(f"tip at θ0 (m): {np.array2string(position, precision=4)}")
    click.echo("")
    click.echo(_scenario_summary(robot, q0))


def _scenario_summary(robot, q0) -> str:
    from rrnn import plots

    s = Scenario.preset("circle", robot=robot, theta0=np.asarray(q0, dtype=float))
    n = s.orders
    lower, upper = s.limits(n)
    bounds = ", ".join(f"{plots.format_bound(lower[k], upper[k])} {plots.order_unit(k)}"
                       for k in range(n + 1))
    lines = [f"default scenario (rrnn simulate): path {s.path}, radius {s.size:g} m in the plane "
             f"x = x0 through the start tool point, {s.duration:g} s, timing {s.timing}",
             f"  N = {n} orders, dt = {s.dt * 1e3:g} ms, finite differences at H = "
             f"{s.fd_spacing * 1e3:g} ms, feedforward {'on' if s.feedforward else 'off'}",
             f"  bounds of orders 0..{n} (§5.1): {bounds}"]
    try:
        k = s.resolved_gains(n)
        stable = s.gain_report(n)["stable"]
        lines.append("  tuned gains k1..k{} (1/s): {} ({} by check_gains)".format(
            n, ", ".join(f"{g:.4g}" for g in k), "stable" if stable else "UNSTABLE"))
    except (ValueError, rrnn.RrnnError) as exc:
        lines.append(f"  tuned gains: not available for this robot ({_library_message(exc)})")
    others = []
    for name in ("square", "line", "waypoints"):
        p = Scenario.preset(name)
        if name == "square":
            what = f"side {p.size:g} m"
        elif name == "line":
            what = f"length {p.size:g} m"
        else:
            what = f"{len(p.waypoints)} points"
        others.append(f"{name} ({what}, {p.duration:g} s)")
    lines.append("  other paths: " + "; ".join(others))
    return "\n".join(lines)


# Options shared by simulate and compare.
_timing_option = click.option(
    "--timing", type=click.Choice(TIMINGS), default=None,
    help="Time law along the path: smooth (degree-11 smoothstep, default), sin2, const.")
_dt_option = click.option("--dt", type=float, default=None, metavar="S",
                          help="Control step in s (default 0.001 = 1 ms).")
_duration_option = click.option(
    "--duration", type=float, default=None, metavar="S",
    help="Duration of the motion in s (default: the preset's, circle 30 s, square 40 s, line "
         "10 s, waypoints 50 s per metre of polyline).")
_quiet_option = click.option(
    "--quiet", "-q", is_flag=True,
    help="No progress indicator, no summary and no 'wrote FILE' lines: errors only.")


@main.command()
@click.option("--path", "path_name", type=click.Choice(PATHS), default=None,
              help="Desired tool path, in the vertical plane through the start tool point: "
                   "circle (radius 0.15 m), square (side 0.20 m), line (0.20 m) or waypoints "
                   "(default: circle, or waypoints with --waypoints). Bounds and duration are the "
                   "preset's of that name (§5.1 of the paper).")
@click.option("--orders", "-N", type=click.IntRange(1, MAX_ORDERS), default=5, show_default=True,
              help=f"Number N of orders of the cascade, 1..{MAX_ORDERS}: bounds of θ..θ^(N) "
                   "are enforced (RRNN) and measured (every method).")
@click.option("--method", type=click.Choice(METHODS), default="rrnn", show_default=True,
              help="rrnn: the recursive RNN; pinv: pseudoinverse baseline (no bounds); rnn: "
                   "projection RNN baseline (bounds of orders 0 and 1 only).")
@click.option("--gains", default=None, metavar="tuned|paper|k1,…,kN",
              help="RRNN gains in 1/s: 'tuned' (default; designed for dt and checked stable), "
                   "'paper' (§5.1, N = 5 only; proven unstable at 1 ms) or N comma-separated "
                   "numbers. Ignored by the baselines.")
@_timing_option
@click.option("--feedforward/--no-feedforward", default=None,
              help="Add the feedforward J⁺ṙ_d inside the first target (RRNN and RNN; default "
                   "off).")
@_dt_option
@_duration_option
@click.option("--size", type=float, default=None, metavar="M",
              help="Circle radius, square side or line length in m (default: the preset's).")
@click.option("--fd-spacing", type=float, default=None, metavar="S",
              help="Spacing H in s of the finite-difference metrics, a multiple of --dt "
                   "(default 0.01 = 10 ms).")
@click.option("--limits", "limits_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="FILE",
              help="YAML or JSON bounds per order (rad/s^k), replacing the preset's: "
                   "{orders: {0: 2.0, 1: [7 values], 2: {lower: …, upper: …}}} or a list by "
                   "order; a number is ±b for every joint, null is unbounded.")
@click.option("--waypoints", "waypoints_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, metavar="FILE",
              help="CSV of points x,y,z in m, offsets from the start tool point (optional header "
                   "row, at least 2 points); implies --path waypoints.")
@click.option("--out", "out", type=click.Path(path_type=Path), default=None, metavar="FILE.mcap",
              help="MCAP log to write (default: <path>-<method>-N<orders>.mcap in the current "
                   "directory).")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False, path_type=Path),
              default=None, metavar="DIR",
              help="Also write the figures (PNG) into this existing directory.")
@click.option("--json", "as_json", is_flag=True,
              help="Print the metrics as one JSON object on stdout (units in the key names: _m, "
                   "_s; per order in rad/s^k) and nothing else on stdout.")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress indicator, no summary and no 'wrote FILE' lines: errors only "
                   "(--json output is still printed).")
@click.option("--allow-unstable", is_flag=True,
              help="Run RRNN gains that check_gains proves unstable (they diverge).")
@click.option("--seed", type=int, default=None, metavar="N",
              help="Seed numpy's and Python's random generators. A default run uses no "
                   "randomness; the seed is only recorded (metrics['seed'], and the log).")
@click.option("--log-rate", type=float, default=None, metavar="HZ",
              help="Sample rate of the log in Hz (default: every recorded step, 1 kHz).")
def simulate(path_name, orders, method, gains, timing, feedforward, dt, duration, size,
             fd_spacing, limits_file, waypoints_file, out, figures_dir, as_json, quiet,
             allow_unstable, seed, log_rate) -> None:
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
    _positive(log_rate, "--log-rate", "Hz")
    out = out if out is not None else Path(f"{path_name}-{method}-N{orders}.mcap")
    _check_output_file(out, "--out")
    if figures_dir is not None:
        _check_output_dir(figures_dir, "--figures")
    scenario = _build_scenario(path_name, method=method, orders=orders, timing=timing, dt=dt,
                               duration=duration, size=size, gains=gains, feedforward=feedforward,
                               fd_spacing=fd_spacing, limits_file=limits_file,
                               waypoints_file=waypoints_file, allow_unstable=allow_unstable)
    if seed is not None:
        random.seed(seed)
        np.random.seed(seed % 2**32)
        scenario = scenario.replace(seed=seed)
    trace = _simulate(scenario, method, orders, quiet, seed)

    from rrnn import log

    try:
        written = run_with_progress(lambda: log.write(trace, out, rate_hz=log_rate),
                                    f"writing {out}", _progress_enabled(quiet))
    except (ValueError, OSError) as exc:
        _fail(f"--out {out}: {_library_message(exc)}")
    files = [Path(written)]
    if figures_dir is not None:
        files += _save_figures([trace], figures_dir, "--figures")
    if as_json:
        click.echo(json.dumps(json_safe(trace.metrics), indent=2, allow_nan=False))
    elif not quiet:
        click.echo(summary_text(trace))
    for f in files:
        _status(f"wrote {f}", quiet)


@main.command()
@click.option("--path", "path_name", type=click.Choice(["circle", "square"]), default="circle",
              show_default=True, help="The paper's task: circle (radius 0.15 m, 30 s) or square "
                                      "(side 0.20 m, 40 s), with §5.1's bounds.")
@_timing_option
@click.option("--orders", "-N", type=click.IntRange(1, MAX_ORDERS), default=5, show_default=True,
              help=f"Number N of orders, 1..{MAX_ORDERS} (the paper's gains exist for N = 5 "
                   "only; otherwise that run is skipped).")
@_dt_option
@_duration_option
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=".",
              show_default=True, metavar="DIR",
              help="Existing directory for the figures (PNG) and metrics.md.")
@_quiet_option
def compare(path_name, timing, orders, dt, duration, out_dir, quiet) -> None:
    """Run RRNN (tuned gains), pseudoinverse and RNN, and RRNN with the paper's own gains (run
    with allow_unstable, flagged UNSTABLE), on one scenario; write the paper's figures as PNG —
    Fig. 2 (tool path against the desired path in 3D, error in mm over time) and Figs. 3–8
    (joint variables of orders 0..N, bounds dashed, one figure per run; finite differences at H
    where a method has no state of that order) — and a Markdown table of the metrics
    (metrics.md)."""
    from rrnn import plots

    _check_output_dir(out_dir, "--out")
    common = dict(orders=orders, timing=timing, dt=dt, duration=duration, size=None,
                  feedforward=None, fd_spacing=None, limits_file=None, waypoints_file=None)
    scenario = _build_scenario(path_name, method="rrnn", gains=None, allow_unstable=False,
                               **common)
    traces = [_simulate(scenario, method, orders, quiet) for method in METHODS]
    notes = []
    if orders == 5:
        paper = _build_scenario(path_name, method="rrnn", gains="paper", allow_unstable=True,
                                **common)
        try:
            traces.append(run_with_progress(
                lambda: rrnn.simulate(paper, "rrnn", orders),
                "simulating the paper's gains", _progress_enabled(quiet)))
        except (ValueError, rrnn.RrnnError) as exc:
            notes.append(f"RRNN with the paper's gains: UNSTABLE, the run failed: "
                         f"{_library_message(exc)}")
    else:
        notes.append(f"RRNN with the paper's gains: skipped (the paper gives gains for N = 5, "
                     f"not {orders})")
    files = _save_figures(traces, out_dir, "--out")
    table = plots.metrics_table_markdown(traces)
    if notes:
        table += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    md = Path(out_dir) / "metrics.md"
    try:
        _write_text_atomic(md, table)
    except OSError as exc:
        _fail(f"--out {out_dir}: cannot write {md.name}: {exc.strerror or exc}")
    files.append(md)
    if not quiet:
        for tr in traces:
            m = tr.metrics
            ok = m["within_bounds_states"] and m["within_bounds_finite_differences"]
            flag = "UNSTABLE gains; " if plots.is_unstable(tr) else ""
            click.echo(f"{plots.trace_label(tr):<36} max error {m['max_error_m'] * 1e3:10.4g} mm, "
                       f"RMS {m['rms_error_m'] * 1e3:10.4g} mm, {flag}"
                       f"{'within bounds' if ok else 'BOUNDS VIOLATED'}")
        for n in notes:
            click.echo(n)
    for f in files:
        _status(f"wrote {f}", quiet)


@main.command()
@click.argument("files", nargs=-1, required=True,
                type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=".",
              show_default=True, metavar="DIR", help="Existing directory for the figures (PNG).")
@_quiet_option
def plot(files, out_dir, quiet) -> None:
    """Draw the figures of one or more MCAP logs written by `rrnn simulate`: the tracking figure
    (tool path in m, error in mm) and the joint variables of orders 0..N (rad/s^k) with their
    bounds, and print each log's summary."""
    from rrnn import log

    _check_output_dir(out_dir, "--out")
    traces = []
    for f in files:
        try:
            traces.append(log.read(f))
        except (ValueError, rrnn.RrnnError, OSError, KeyError) as exc:
            _fail(f"{f}: cannot read the log: {_library_message(exc)}")
    written = _save_figures(traces, out_dir, "--out")
    if not quiet:
        for f, tr in zip(files, traces):
            click.echo(f"{f}:")
            click.echo(summary_text(tr))
    for f in written:
        _status(f"wrote {f}", quiet)


if __name__ == "__main__":  # pragma: no cover
    main()
