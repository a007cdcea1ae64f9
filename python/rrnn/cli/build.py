"""The scenario of `rrnn simulate` (and of each run of `rrnn compare`) built from its options.

The library checks everything once (Scenario.build, the controller, the strict tables); an error
names the field at fault (RrnnError.field) and FIELD_OPTIONS turns it into the option that sets
it, so nothing is checked twice here just to name the option.
"""

from __future__ import annotations

import math

import rrnn
from rrnn import progress
from rrnn.cli.shell import fail, library, refuse
from rrnn.scenarios import SECONDS_PER_METRE, Scenario
from rrnn.simulate import prepare_tables

#: Library field (RrnnError.field) → the options that set it, the first one given wins (else the
#: last is named). Fields absent here are named by the option of the same name, if any.
FIELD_OPTIONS = {
    "bounds": ("limits", "orders"),
    "limits": ("limits", "orders"),
    "waypoints": ("waypoints", "path"),
    "noise_sigma": ("noise",),
    "reference_step_time": ("reference_step",),
    "base": ("urdf",),
    "q": ("q0",),
    "lambda_max": ("urdf", "q0"),
    "fd_spacing": ("fd_spacing", "dt"),
    "gain": ("method",),
    "structure": ("structure", "gains"),
    "size": ("waypoints", "size"),
}


def option_for(field, opts) -> str:
    """The option (as given: '--gains 1,2,3') that sets the library field `field`, or ''."""
    if not field:
        return ""
    names = [n for n in FIELD_OPTIONS.get(field, (field,)) if hasattr(opts, n)]
    if not names:
        return ""
    chosen = next((n for n in names if opts.is_given(n)), names[-1])
    return opts.shown(chosen)


def checked(opts, fn, *args, **kwargs):
    """fn(*args), a library error shown after the option its field names."""
    try:
        return fn(*args, **kwargs)
    except (rrnn.RrnnError, OSError) as exc:
        refuse(option_for(getattr(exc, "field", None), opts), exc)


def _floats(text: str, option: str, expected: str) -> list:
    parts = [p for p in text.replace(";", ",").replace(" ", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        fail(f"{option} {text!r}: expected {expected}")
    if not values:
        fail(f"{option}: empty list; expected {expected}")
    return values


def _offsets(items) -> dict:
    """{joint: rad} of --start-offset J=RAD ...: each joint at most once."""
    offsets = {}
    for item in items:
        joint, sep, rad = item.partition("=")
        if not sep or not joint.strip().isdigit():
            fail(f"--start-offset {item!r}: expected J=RAD, J the joint (1-based), RAD in rad")
        j = int(joint)
        if j in offsets:
            fail(
                f"--start-offset {item}: joint {j} is given twice ({offsets[j]:g} rad and "
                f"{rad} rad); give each joint once"
            )
        offsets[j] = _floats(rad, f"--start-offset {item}", "an angle in rad")[0]
    return offsets


def _fields(opts) -> dict:
    """Scenario.preset's overrides from the options."""
    from rrnn import limits_file as lf

    fields = {"method": opts.method, "orders": opts.orders, "seed": opts.seed}
    for key in ("timing", "dt", "duration", "size", "governor"):
        if getattr(opts, key) is not None:
            fields[key] = getattr(opts, key)
    if getattr(opts, "blend", None) is not None:
        fields["blend"] = opts.blend / 1e3  # the option is in mm, the scenario in m
    if opts.gains is not None:
        key = opts.gains.strip().lower()
        fields["gains"] = (
            key
            if key in ("tuned", "paper")
            else _floats(
                opts.gains, "--gains", "'tuned', 'paper' or comma-separated k1,…,kN in 1/s"
            )
        )
    controller = {
        k: getattr(opts, k)
        for k in ("structure", "feedforward", "strict")
        if getattr(opts, k) is not None
    }
    if opts.allow_unstable:
        controller["allow_unstable"] = True
    fields["controller"] = {
        k: v
        for k, v in controller.items()
        if k in rrnn.scenarios.controller_type(opts.method).fields
    }
    if opts.fd_spacing is not None:
        fields["options"] = {"fd_spacing": opts.fd_spacing}
    elif opts.dt is not None:
        # The default H (10 ms) must be a whole number of steps: with a --dt it is not a divisor
        # of, H follows as the nearest whole number of steps (at least one), so that no error
        # names an --fd-spacing the user never gave.
        default_h = rrnn.SimulationOptions().fd_spacing
        try:
            rrnn._core.fd_steps(default_h, opts.dt)  # the simulator's own rule
        except rrnn.RrnnError:
            fields["options"] = {"fd_spacing": max(1, round(default_h / opts.dt)) * opts.dt}
    if opts.urdf is not None:
        fields.update(urdf=str(opts.urdf), tip=opts.tip)
    elif opts.tip is not None:
        fail("--tip needs --urdf")
    if opts.waypoints is not None:
        pts = library(f"--waypoints {opts.waypoints}", lf.load_waypoints, opts.waypoints)
        fields["waypoints"] = pts
        if opts.duration is None:
            length = lf.polyline_length(pts)
            if not length > 0:
                fail(
                    f"--waypoints {opts.waypoints}: the polyline through the start and its "
                    f"{len(pts)} points has zero length (m)"
                )
            fields["duration"] = SECONDS_PER_METRE * length
    if opts.start_offset:
        fields["start_offset"] = _offsets(opts.start_offset)
    if opts.noise is not None:
        fields["noise"] = opts.noise
    if opts.reference_step is not None:
        values = _floats(opts.reference_step, "--reference-step", "T,DX,DY,DZ (s, then m)")
        if len(values) != 4:
            fail(f"--reference-step {opts.reference_step!r}: expected T,DX,DY,DZ (s, then m)")
        fields["reference_step"] = (values[0], values[1:])
    if opts.q0 is not None:
        fields["q0"] = _floats(opts.q0, "--q0", "comma-separated joint angles in rad")
    return fields


def _check_reference_step(scenario: Scenario, opts) -> None:
    """A step at a time the run never reaches (or before it starts) would be recorded and never
    applied."""
    if scenario.reference_step is None:
        return
    when = scenario.reference_step[0]
    if not (math.isfinite(when) and 0 <= when < scenario.duration):
        fail(
            f"--reference-step {opts.reference_step}: the step time {when:g} s is outside the "
            f"run, [0, {scenario.duration:g}) s; give 0 ≤ T < --duration"
        )


def build_scenario(opts) -> Scenario:
    """The preset named like the path, with the options given; everything simulate() checks
    before its loop is checked here, before any output is written."""
    from rrnn import limits_file as lf

    scenario = checked(opts, Scenario.preset, opts.path, **_fields(opts))
    if opts.limits is not None:
        robot = scenario.robot
        bounds = library(
            f"--limits {opts.limits}",
            lf.load_limits,
            opts.limits,
            robot.n_joints,
            robot.joint_names,
        )
        scenario = scenario.replace(bounds=bounds)
    _check_reference_step(scenario, opts)
    spacing = scenario.options.get("fd_spacing", rrnn.SimulationOptions().fd_spacing)
    checked(opts, rrnn._core.fd_steps, spacing, scenario.dt)  # build() leaves it to the run
    setup = checked(opts, scenario.build, profile=False)  # the run itself profiles the path
    _prepare_tables(setup.controller, scenario, opts)
    built = checked(opts, setup.controller.make, setup.robot._core)
    check = built.info.get("gain_check")
    if check is not None and not check["stable"] and not opts.allow_unstable:  # pragma: no cover
        fail(f"{opts.shown('gains')}: proven unstable; --allow-unstable runs them anyway")
    return scenario


def _prepare_tables(config, scenario: Scenario, opts) -> None:
    """Strict tables are built without the GIL, so Ctrl-C ends even a long build at once; a
    build of more than a second shows a bar (a cached table loads in milliseconds)."""
    built_share = {"fraction": 0.0}

    def tables():
        try:
            return prepare_tables(config, progress=lambda f: built_share.update(fraction=f))
        except rrnn.RrnnError as exc:  # name the CLI's options, not the C++ ones
            raise rrnn.RrnnError(
                str(exc).removeprefix("rrnn: ").replace("between_samples = false", "--no-strict")
            ) from None

    library(
        f"strict mode at --dt {scenario.dt:g}",
        progress.run_with_progress,
        tables,
        "building the strict filter's viability tables",
        progress.enabled(opts.quiet),
        fraction=lambda: built_share["fraction"],
    )


def check_fd_span(scenario: Scenario, given: bool, has_option: bool = True) -> None:
    """The finite difference of order N needs N + 1 samples H apart: a run shorter than N·H has
    no finite-difference value for order N, which would print as a measured 0."""
    spacing = scenario.options.get("fd_spacing", rrnn.SimulationOptions().fd_spacing)
    span = scenario.orders * spacing
    if span > scenario.duration:
        option = f"--fd-spacing {spacing:g}" if given else f"--duration {scenario.duration:g}"
        fail(
            f"{option}: the finite difference of order N = {scenario.orders} at spacing "
            f"H = {spacing:g} s spans N·H = {span:g} s, longer than the {scenario.duration:g} s "
            "run; give "
            + (
                f"--fd-spacing ≤ {scenario.duration / scenario.orders:g} s or "
                if has_option
                else ""
            )
            + f"--duration ≥ {span:g} s"
        )
