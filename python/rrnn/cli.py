"""The ``rrnn`` command line (Click). Wiring only: scenarios, the simulator, logs, figures,
reports and progress live in their own modules.

Errors in what the user gave (options, files, gains proven unstable, output locations) end the
command with ONE line on stderr, ``rrnn <command>: error: <option>: <library message>``, and exit
code 2, before anything is written; output files are written atomically.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import signal
import sys
import threading
import warnings
from pathlib import Path
from typing import Optional

import click

import rrnn
from rrnn import files, progress, report
from rrnn.cli_input import (CONTEXT, CliError, _build_scenario, _dt_option, _duration_option,
                            _fail, _library, _one_line, _orders_option, _quiet_option,
                            _timing_option, _tip_option, _urdf_option, simulate_options)
from rrnn.jsonutil import json_safe
from rrnn.scenarios import Scenario, methods

class _Group(click.Group):
    """Runs in non-standalone mode and reports every Click error as one line on stderr."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        _guard_standard_descriptors()
        given = sys.argv[1:] if args is None else list(args)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            code = self._run(given, prog_name, complete_var, **extra)
        if code == 0:
            _report_warnings(caught, given)
        if standalone_mode:
            sys.exit(code)
        return code

    def _run(self, given, prog_name, complete_var, **extra) -> int:
        try:
            if "--version" in given:
                _need_stdout("print the version")
            elif not given or any(a in ("-h", "--help") for a in given):
                _need_stdout("print the usage")
            if not given:
                # No command: the usage where a person reads it, one line of error, exit 2.
                with click.Context(self, info_name=prog_name or "rrnn") as ctx:
                    click.echo(ctx.get_help())
                _fail_stdout_if_broken()
                click.echo("rrnn: error: missing command (see 'rrnn --help')", err=True)
                return 2
            rv = super().main(args=given, prog_name=prog_name, complete_var=complete_var,
                              standalone_mode=False, **extra)
            _fail_stdout_if_broken()
            return rv if isinstance(rv, int) else 0
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "rrnn"
            hint = f" (see '{ctx.command_path} --help')" if isinstance(exc, click.UsageError) \
                and ctx is not None else ""
            click.echo(f"{where}: error: {_one_line(exc.format_message())}{hint}", err=True)
            return exc.exit_code
        except (click.Abort, KeyboardInterrupt):
            click.echo("rrnn: interrupted", err=True)
            return 130
        except OSError as exc:
            # An OS error no check foresaw (stdout on a full device or a closed pipe while
            # Click prints help, a file vanishing under us): one line, not a traceback.
            _silence_stdout()
            command = next((a for a in given if a in self.commands), None)
            where = f"rrnn {command}" if command else "rrnn"
            if getattr(exc, "filename", None) is None:
                what = "cannot write to standard output"
            else:
                what = f"{files.shown(exc.filename)}"
            click.echo(f"{where}: error: {what}: {exc.strerror or exc}", err=True)
            return 2


def _guard_standard_descriptors() -> None:
    """Open /dev/null on a closed fd 0, 1 or 2 (``>&-``): else the first file this process opens
    (a log's temporary) would get that number, and anything printed to it would land inside."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def _need_stdout(what: str) -> None:
    """Fail before anything runs when the command has to print and stdout is closed."""
    if sys.stdout is None:
        _fail(f"cannot {what}: standard output is closed; redirect it (e.g. > /dev/null)"
              + (" or pass --quiet" if "summary" in what else ""))


def _silence_stdout() -> None:
    """After a failed write to stdout, point fd 1 at /dev/null: what is still buffered then
    goes nowhere at exit instead of failing a second time with a traceback."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, fd)
    os.close(null)


def _fail_stdout_if_broken() -> None:
    """Flush stdout now, so a full device or a closed pipe is reported as one error line."""
    if sys.stdout is None:
        return
    try:
        sys.stdout.flush()
    except OSError as exc:
        _silence_stdout()
        _fail(f"cannot write to standard output: {exc.strerror or exc}")


def _emit(text: str) -> None:
    """Print `text` and flush: inside files.all_or_none() a failure to print (full device,
    closed pipe) keeps every file of the command from being written."""
    try:
        click.echo(text)
    except OSError as exc:
        _silence_stdout()
        _fail(f"cannot write to standard output: {exc.strerror or exc}")
    _fail_stdout_if_broken()


def _report_warnings(caught, given) -> None:
    """Warnings of a command that succeeded, one line each (repeats dropped), without the file
    and source line of the dependency that raised them."""
    command = next((a for a in given if a in main.commands), None)
    where = f"rrnn {command}" if command else "rrnn"
    seen = set()
    for w in caught:
        line = f"{where}: warning: {w.category.__name__}: {_one_line(w.message)}"
        if line not in seen:
            seen.add(line)
            click.echo(line, err=True)


@contextlib.contextmanager
def _harmless_warnings_silenced():
    """Drawing figures of a diverged run (inf and NaN samples) makes numpy and matplotlib warn
    about values they then leave out of the plot, which is what a figure of such a run should
    show; nothing for the user to act on."""
    import numpy as np

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", UserWarning)
        yield


def _simulate(scenario: Scenario, quiet: bool):
    label = f"simulating {scenario.path} with {scenario.method}, N = {scenario.orders}, " \
            f"{scenario.duration:g} s at dt = {scenario.dt * 1e3:g} ms"
    steps = rrnn.Progress()
    total = max(1, round(scenario.duration / scenario.dt))
    cancel = rrnn.Cancel()
    outcome = {}

    def work():
        try:
            outcome["trace"] = rrnn.simulate(scenario, progress=steps, cancel=cancel)
        except BaseException as exc:  # handed to the main thread
            outcome["error"] = exc

    # The run steps in a worker thread (the C++ loop releases the GIL) so that the main thread
    # stays in Python, where signal handlers run: Ctrl-C and SIGTERM then end the command at
    # once, and the cancel flag stops the loop within 256 steps.
    worker = threading.Thread(target=work, name="rrnn-simulate", daemon=True)

    def wait():
        worker.start()
        while worker.is_alive():
            worker.join(0.02)
        if "error" in outcome:
            raise outcome["error"]
        return outcome["trace"]

    def on_signal(signum, frame):
        # Nothing is written yet, so there is nothing to clean up; leave at once rather than
        # unwinding past a worker still inside the C++ loop (it sees the flag and stops too).
        cancel.set()
        click.echo("rrnn: interrupted", err=True)
        sys.stderr.flush()
        os._exit(128 + signum)

    previous = _on_signals(on_signal)
    try:
        trace = progress.run_with_progress(lambda: _library("", wait), label,
                                           progress.enabled(quiet),
                                           fraction=lambda: steps.steps / total)
    finally:
        _restore_signals(previous)
    if scenario.seed is not None:
        trace.metrics["seed"] = scenario.seed
    return trace


def _check_fd_span(scenario: Scenario, given: bool, has_option: bool = True) -> None:
    """The finite difference of order N needs N + 1 samples H apart: a run shorter than N·H has
    no finite-difference value for order N, which would print as a measured 0."""
    spacing = scenario.options.get("fd_spacing", rrnn.SimulationOptions().fd_spacing)
    span = scenario.orders * spacing
    if span > scenario.duration:
        option = f"--fd-spacing {spacing:g}" if given else \
            f"--duration {scenario.duration:g}"
        _fail(f"{option}: the finite difference of order N = {scenario.orders} at spacing "
              f"H = {spacing:g} s spans N·H = {span:g} s, longer than the {scenario.duration:g} s "
              "run; give " + (f"--fd-spacing ≤ {scenario.duration / scenario.orders:g} s or "
                              if has_option else "") + f"--duration ≥ {span:g} s")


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

    with _harmless_warnings_silenced():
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


@main.command()
@_urdf_option
@_tip_option
def info(urdf, tip) -> None:
    """Print the robot (joints, limits in rad and rad/s, tip at its home pose in m) and the
    default scenario of `rrnn simulate`."""
    _need_stdout("print the robot")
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


@main.command()
@simulate_options
def simulate(path_name, orders, method, structure, gains, start_offset, noise, reference_step,
             timing, strict, governor, feedforward, dt, duration, size,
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
                               reference_step=reference_step, strict=strict, governor=governor,
                               quiet=quiet)
    _check_fd_span(scenario, fd_spacing is not None)
    if log_rate is not None:
        # Refused before the run, not after it (the governor can only lengthen the run).
        from rrnn import foxglove
        rate = rrnn.scenarios.TRACE_RATE_HZ
        every = scenario.options.get("record_every", max(1, round(1.0 / (rate * scenario.dt))))
        _library("--log-rate", foxglove.check_log_rate, log_rate, every * scenario.dt,
                 scenario.duration)
    suffix = f"-{scenario.gains}" if method == "rrnn" and scenario.gains == "paper" else ""
    if not isinstance(scenario.gains, str):
        # Gains given by value: a short digest of them, so runs with different gains keep
        # their own logs (and the name stays far below NAME_MAX whatever was given).
        digest = hashlib.sha256(repr([float(g) for g in scenario.gains]).encode()).hexdigest()
        suffix += f"-gains-{digest[:6]}"
    if method == "rrnn" and structure == "paper" and scenario.gains != "paper":
        suffix += "-paper-structure"
    if method == "rrnn" and strict is False:
        suffix += "-no-strict"
    if governor is not None:
        suffix += "-governor" if governor else "-no-governor"
    default_name = f"{path_name}-{method}-N{orders}{suffix}.mcap"
    if as_json:
        _need_stdout("print the JSON metrics")
    elif not quiet:
        _need_stdout("print the summary")
    if out is not None and out.endswith(os.sep):
        if not _library(f"--out {out}", lambda: Path(out).is_dir()):
            _fail(f"--out {out}: directory {files.shown(out)} does not exist")
        out = Path(out) / default_name  # a directory: the default name inside it
    out = Path(out) if out is not None else Path(default_name)
    _library("--out", files.check_target, out, "log")
    if figures_dir is not None:
        _library("--figures", files.check_directory, figures_dir, "figure")
    trace = _simulate(scenario, quiet)

    from rrnn import log

    done = [0.0]
    # The log, the figures and what is printed succeed together or leave nothing new behind.
    with files.all_or_none():
        written = _library(f"--out {out}", progress.run_with_progress,
                           lambda: log.write(trace, out, rate_hz=log_rate,
                                             progress=lambda f: done.__setitem__(0, f)),
                           f"writing {out}", progress.enabled(quiet), fraction=lambda: done[0])
        outputs = [Path(written)]
        if figures_dir is not None:
            outputs += _save_figures([trace], figures_dir, "--figures")
        if as_json:
            _emit(json.dumps(json_safe(trace.metrics), indent=2, allow_nan=False))
        elif not quiet:
            _emit(report.summary_text(trace))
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
    """Run every method (RRNN with tuned gains — strict, then not strict —, pseudoinverse, RNN) and
    RRNN with the paper's own gains (run with allow_unstable, flagged UNSTABLE) on one scenario;
    write the paper's figures as PNG — Fig. 2 (tool path and error) and Figs. 3–8 (joint
    variables of orders 0..N with their bounds) — and a Markdown table of the metrics
    (metrics.md)."""
    _library("--out", files.check_directory, out_dir)
    if not quiet:
        _need_stdout("print the summary")
    common = dict(orders=orders, timing=timing, dt=dt, duration=duration)
    _check_fd_span(_build_scenario(path_name, method="pinv", **common), False, has_option=False)
    traces = [_simulate(_build_scenario(path_name, method=m, **common), quiet)
              for m in methods()]
    # Strict mode (filter and governor) beside the same cascade without it, then the paper's.
    traces.insert(1, _simulate(_build_scenario(path_name, method="rrnn", strict=False, **common),
                               quiet))
    traces.insert(2, _simulate(_build_scenario(path_name, method="rrnn", structure="paper",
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
    table = report.metrics_table_markdown(traces)
    if notes:
        table += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    md = Path(out_dir) / "metrics.md"
    lines = []
    width = max(len(report.trace_label(tr)) for tr in traces)
    for tr in traces:
        m = tr.metrics
        ok = m["within_bounds_states"] and m["within_bounds_finite_differences"]
        flag = "UNSTABLE gains; " if report.is_unstable(tr) else ""
        lines.append(f"{report.trace_label(tr):<{width}} max error {m['max_error_m'] * 1e3:10.4g} "
                     f"mm, RMS {m['rms_error_m'] * 1e3:10.4g} mm, {flag}"
                     f"{'within bounds' if ok else 'BOUNDS VIOLATED'}")
    # The figures, metrics.md and the summary: all of them, or no file new or changed.
    with files.all_or_none():
        outputs = _save_figures(traces, out_dir, "--out")
        outputs.append(_library(f"--out {out_dir}", files.write_text, md, table, "table"))
        if not quiet:
            _emit("\n".join(lines + notes))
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
    if not quiet:
        _need_stdout("print the summary")
    traces = [_read_log(f) for f in logs]
    with files.all_or_none():
        written = _drawn(logs, lambda: _save_figures(traces, out_dir, "--out"))
        if not quiet:
            _emit("\n".join(f"{f}:\n{_drawn(logs, report.summary_text, tr)}"
                             for f, tr in zip(logs, traces)))
    for f in written:
        _status(f"wrote {f}", quiet)


#: What a log whose records were edited by hand (CRCs recomputed) can make the reader or the
#: figures raise, beyond the LogError of a damaged file.
_EDITED_LOG_ERRORS = (KeyError, TypeError, IndexError, ValueError, AttributeError,
                      ZeroDivisionError, OverflowError)


def _read_log(path: Path):
    from rrnn import log

    try:
        return log.read(path)
    except rrnn.RrnnError as exc:
        _fail(str(exc))
    except OSError as exc:
        _fail(f"cannot read log {files.shown(path)}: {exc.strerror or exc}")
    except _EDITED_LOG_ERRORS as exc:
        _fail(f"{files.shown(path)}: its records do not fit together (edited by hand?): "
              f"{type(exc).__name__}: {_one_line(exc)}")


def _drawn(logs, fn, *args):
    """fn(*args) on traces read from `logs`; an inconsistency the reader let through (a
    hand-edited log) is one error line naming the logs."""
    try:
        return fn(*args)
    except _EDITED_LOG_ERRORS as exc:
        if isinstance(exc, rrnn.RrnnError):
            raise
        names = ", ".join(files.shown(f) for f in logs)
        _fail(f"{names}: the log's records do not fit together (edited by hand?): "
              f"{type(exc).__name__}: {_one_line(exc)}")


from rrnn.cli_certify import certify  # noqa: E402  (a command of its own module)

main.add_command(certify)


def run(argv: Optional[list] = None) -> int:
    """main() without sys.exit, for tests."""
    return main.main(args=argv, standalone_mode=False)


if __name__ == "__main__":  # pragma: no cover
    main()
