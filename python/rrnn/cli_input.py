"""What the `rrnn` commands share: the one-line error, the option types and declarations, and
the scenario built from the options (everything simulate() would refuse, refused here first with
the option at fault)."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import click

import rrnn
from rrnn.scenarios import MAX_ORDERS, PATHS, SECONDS_PER_METRE, TIMINGS, Scenario, methods
from rrnn import progress
from rrnn.simulate import prepare_tables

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


def _library(option: str, fn, *args, **kwargs):
    """fn(*args), with a library error shown after the option it concerns."""
    try:
        return fn(*args, **kwargs)
    except (rrnn.RrnnError, OSError) as exc:
        detail = getattr(exc, "strerror", None) if isinstance(exc, OSError) else None
        text = str(detail or exc).removeprefix("rrnn: ")
        # A file's own error starts with its name, which the option already shows.
        value = option.partition(" ")[2]
        if value and text.startswith(value + ": "):
            text = text[len(value) + 2:]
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
                    reference_step=None, strict=None, governor=None,
                    quiet: bool = False) -> Scenario:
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
    if strict is not None:
        controller["strict"] = strict
    if governor is not None:
        fields["governor"] = governor
    if allow_unstable:
        controller["allow_unstable"] = True
    fields["controller"] = {k: v for k, v in controller.items()
                            if k in rrnn.scenarios.controller_type(method).fields}
    if fd_spacing is not None:
        fields["options"] = {"fd_spacing": fd_spacing}
    elif dt is not None:
        # The default H (10 ms) must be a whole number of steps: with a --dt it is not a divisor
        # of, H follows as the nearest whole number of steps (at least one), so that no error
        # names an --fd-spacing the user never gave.
        default_h = rrnn.SimulationOptions().fd_spacing
        try:
            rrnn._core.fd_steps(default_h, dt)  # the simulator's own rule
        except rrnn.RrnnError:
            fields["options"] = {"fd_spacing": max(1, round(default_h / dt)) * dt}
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
    setup = _library("", scenario.build, profile=False)  # the run itself profiles the path
    # Strict tables are built without the GIL, so Ctrl-C ends even a long build at once; a
    # build of more than a second shows a bar (a cached table loads in milliseconds).
    built_share = {"fraction": 0.0}

    def tables():
        try:
            return prepare_tables(setup.controller,
                                  progress=lambda f: built_share.update(fraction=f))
        except rrnn.RrnnError as exc:  # name the CLI's options, not the C++ ones
            raise rrnn.RrnnError(str(exc).removeprefix("rrnn: ").replace(
                "between_samples = false", "--no-strict")) from None

    _library(f"strict mode at --dt {scenario.dt:g}", progress.run_with_progress, tables,
             "building the strict filter's viability tables", progress.enabled(quiet),
             fraction=lambda: built_share["fraction"])
    built = _library(shown_gains if method == "rrnn" else "--method " + method,
                     setup.controller.make, setup.robot._core)
    check = built.info.get("gain_check")
    if check is not None and not check["stable"] and not allow_unstable:  # pragma: no cover
        _fail(f"{shown_gains}: proven unstable; --allow-unstable runs them anyway")
    return scenario


_urdf_option = click.option("--urdf", type=click.Path(dir_okay=False), default=None,
                            help="URDF file of the robot (default: the bundled KUKA LBR iiwa 14).")
_tip_option = click.option("--tip", default=None, metavar="LINK",
                           help="Tip link of the chain in --urdf (default: its single leaf).")
_q0_option = click.option("--q0", default=None, metavar="Q1,…,Qn",
                          help="Start configuration in rad (default: the model's home pose).")


_timing_option = click.option(
    "--timing", type=click.Choice(TIMINGS), default=None,
    help="Time law along the path: smooth (degree-11 smoothstep, default), sin2, const.")
_dt_option = click.option("--dt", type=POSITIVE, default=None,
                          metavar="S",
                          help=f"Control step in s (default {rrnn.Rrnn().dt:g}).")
_duration_option = click.option(
    "--duration", type=POSITIVE, default=None, metavar="S",
    help="Duration of the motion in s at the path's own timing (default: the preset's: circle "
         "30 s, square 40 s, line 10 s, waypoints 40 s, or 50 s per metre of a --waypoints file's "
         "polyline); the governor "
         "can make the run longer.")
_orders_option = click.option(
    "--orders", "-N", type=click.IntRange(1, MAX_ORDERS), default=rrnn.Rrnn().orders,
    show_default=True,
    help=f"Number N of orders, 1..{MAX_ORDERS}: the RRNN clamps each order's target and holds "
         "order N (N−1 within b_N·dt); orders ≤ N−2 can overshoot when a bound is active. "
         "Every method is measured on orders 0..N.")
_quiet_option = click.option(
    "--quiet", "-q", is_flag=True,
    help="No progress indicator, no summary and no 'wrote FILE' lines: errors only.")


def simulate_options(command):
    """The options of `rrnn simulate`, in --help order."""
    decorators = [
        click.option("--path", "path_name", type=click.Choice(PATHS), default=None,
                  help="Desired tool path, in the vertical plane through the start tool point: "
                       "circle (radius 0.15 m), square (side 0.20 m), line (0.20 m) or waypoints "
                       "(default: circle, or waypoints with --waypoints); bounds and duration of the "
                       "preset of that name (§5.1 of the paper)."),
        _orders_option,
        click.option("--method", type=click.Choice(methods()), default="rrnn", show_default=True,
                  help="rrnn: the recursive RNN; pinv: pseudoinverse baseline (no bounds); rnn: "
                       "projection RNN baseline (velocity target clamped to the velocity and "
                       "converted angle boxes)."),
        click.option("--structure", type=click.Choice(["robust", "paper"]), default=None,
                  help="RRNN structure: robust (default: exact joint reference with feed-forward at "
                       "every order, pole-placement gains) or paper (the published cascade, for the "
                       "reproduction; --gains paper implies it)."),
        click.option("--gains", default=None, metavar="tuned|paper|k1,…,kN",
                  help="RRNN gains in 1/s: 'tuned' (default; designed and proven stable at "
                       "construction), 'paper' (§5.1, N = 5 only; proven unstable) or N numbers."),
        click.option("--start-offset", multiple=True, metavar="J=RAD",
                  help="Start joint J (1-based) RAD rad away from the start pose, the path staying "
                       "where the start pose puts it; repeatable."),
        click.option("--noise", type=click.FloatRange(min=0), default=None, metavar="SIGMA",
                  help="White noise of SIGMA rad on the measured joint angles the controller feeds "
                       "back, seeded by --seed."),
        click.option("--reference-step", default=None, metavar="T,DX,DY,DZ",
                  help="At T s the desired position jumps by (DX, DY, DZ) m."),
        _timing_option,
        click.option("--strict/--no-strict", default=None,
                  help="RRNN, robust structure: the viability filter on the top derivative keeps "
                       "every order of every joint inside its bound at every sample (default: on "
                       "when every order 1..N has a bound for every joint; the paper structure "
                       "has none)."),
        click.option("--governor/--no-governor", default=None,
                  help="Re-time the path so the joint reference uses at most 80 % of every bound "
                       "and stops exactly at each corner (default: on for the strict RRNN, off "
                       "otherwise)."),
        click.option("--feedforward/--no-feedforward", default=None,
                  help="Add J⁺ṙ_d inside the first target (RRNN and RNN; default off)."),
        _dt_option,
        _duration_option,
        click.option("--size", type=POSITIVE, default=None, metavar="M",
                  help="Circle radius, square side or line length in m (default: the preset's)."),
        click.option("--fd-spacing", type=POSITIVE, default=None,
                  metavar="S", help="Spacing H in s of the finite-difference metrics, a multiple of "
                                    f"--dt (default {rrnn.SimulationOptions().fd_spacing:g})."),
        click.option("--limits", "limits_file", type=click.Path(dir_okay=False, path_type=Path),
                  default=None, metavar="FILE",
                  help="YAML or JSON bounds per order (rad/s^k), replacing the preset's: "
                       "{orders: {0: 2.0, 1: [7 values], 2: {lower: …, upper: …}}} or a list by "
                       "order; a number is ±b for every joint, null is unbounded."),
        click.option("--waypoints", "waypoints_file", type=click.Path(dir_okay=False, path_type=Path),
                  default=None, metavar="FILE",
                  help="CSV of points x,y,z in m, offsets from the start tool point (optional header "
                       "row, at least 2 points); implies --path waypoints."),
        _urdf_option,
        _tip_option,
        _q0_option,
        click.option("--out", "out", type=click.Path(), default=None, metavar="FILE.mcap",
                  help="MCAP log to write (default: <path>-<method>-N<orders>[-<gains>].mcap here)."),
        click.option("--figures", "figures_dir", type=click.Path(file_okay=False, path_type=Path),
                  default=None, metavar="DIR", help="Also write the figures (PNG) into this existing "
                                                    "directory."),
        click.option("--json", "as_json", is_flag=True,
                  help="Print the metrics as one JSON object on stdout (units in the key names) and "
                       "nothing else on stdout."),
        _quiet_option,
        click.option("--allow-unstable", is_flag=True,
                  help="Run RRNN gains that check_gains proves unstable (they diverge)."),
        click.option("--seed", type=int, default=None, metavar="N",
                  help="Recorded with the run (metrics and log); nothing in a run is random."),
        click.option("--live", is_flag=True,
                  help="After the run, serve it to the Foxglove app over a WebSocket (ws://HOST:PORT, "
                       "open it with 'Open connection' in Foxglove), paced at real time × --speed; "
                       "Ctrl-C ends it. The log is written too."),
        click.option("--speed", type=POSITIVE, default=1.0, show_default=True, metavar="X",
                  help="Playback rate of --live: simulated seconds per wall-clock second."),
        click.option("--port", type=click.IntRange(0, 65535), default=8765, show_default=True,
                  help="TCP port of --live (0: any free port)."),
        click.option("--log-rate", type=POSITIVE, default=None,
                  metavar="HZ", help="Sample rate of the joint states in the log in Hz (default: "
                                     "every recorded step)."),
    ]
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)
