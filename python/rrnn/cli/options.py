"""Options declared once: a command's options are the fields of one dataclass, each field's name
its option's name (``fd_spacing`` → ``--fd-spacing``), its metadata the help and type. The
command receives one options object, and knows which options were given on the command line.

A single-valued option given twice is refused naming it (Click would keep the last); a
``multiple`` one is the documented way to give several values.
"""

from __future__ import annotations

import dataclasses
import inspect
import math

import click
from click.core import ParameterSource

from rrnn.cli.shell import CONTEXT, fail


class PositiveNumber(click.ParamType):
    """A finite number > 0, at most `maximum` (click's FloatRange lets nan and inf through)."""

    name = "number"

    def __init__(self, maximum: float | None = None, unit: str = "", zero: bool = False):
        self.maximum, self.unit, self.zero = maximum, unit, zero

    def convert(self, value, param, ctx):
        try:
            number = float(value)
        except (TypeError, ValueError):
            self.fail(f"{value!r} is not a number", param, ctx)
        if not (math.isfinite(number) and (number > 0 or (self.zero and number == 0))):
            self.fail(
                f"{value!r} is not a finite number {'>=' if self.zero else '>'} 0", param, ctx
            )
        if self.maximum is not None and number > self.maximum:
            self.fail(
                f"{value!r} is above the largest accepted value, {self.maximum:g}{self.unit}",
                param,
                ctx,
            )
        return number


POSITIVE = PositiveNumber()


def option(
    help: str,
    default=None,
    *,
    type=None,
    metavar=None,
    flag: bool = False,
    negatable: bool = False,
    multiple: bool = False,
    short: str | None = None,
    show_default: bool = False,
    name: str | None = None,
):
    """A dataclass field that is a command-line option named after the field."""
    spec = dict(
        help=help,
        type=type,
        metavar=metavar,
        flag=flag,
        negatable=negatable,
        multiple=multiple,
        short=short,
        show_default=show_default,
        name=name,
    )
    if multiple:
        return dataclasses.field(default=tuple(default or ()), metadata={"option": spec})
    return dataclasses.field(default=default, metadata={"option": spec})


def argument(**kwargs):
    """A dataclass field that is a positional argument."""
    return dataclasses.field(default=(), metadata={"argument": kwargs})


def option_name(field_name: str, cls=None) -> str:
    """'--fd-spacing' for the field 'fd_spacing' (or the name its metadata gives)."""
    if cls is not None:
        f = {f.name: f for f in dataclasses.fields(cls)}.get(field_name)
        if f is not None and f.metadata.get("option", {}).get("name"):
            return f.metadata["option"]["name"]
    return "--" + field_name.replace("_", "-")


@dataclasses.dataclass
class Options:
    """Base of every command's options: which of them the command line gave."""

    given: frozenset = dataclasses.field(default=frozenset(), repr=False, compare=False)

    def is_given(self, name: str) -> bool:
        return name in self.given

    def shown(self, name: str) -> str:
        """The option as the user wrote it: '--gains 1,2,3', or '--gains' if not given."""
        opt = option_name(name, type(self))
        value = getattr(self, name, None)
        if not self.is_given(name) or isinstance(value, (bool, tuple)) or value is None:
            return opt
        return f"{opt} {value}"


def _param(f: dataclasses.Field) -> click.Parameter:
    if "argument" in f.metadata:
        return click.Argument([f.name], **f.metadata["argument"])
    spec = f.metadata["option"]
    long = spec["name"] or option_name(f.name)
    decls = [long + "/--no-" + long[2:]] if spec["negatable"] else [long]
    if spec["short"]:
        decls.append(spec["short"])
    kwargs = dict(help=spec["help"], show_default=spec["show_default"])
    if spec["flag"] and not spec["negatable"]:
        kwargs["is_flag"] = True
    else:
        kwargs["default"] = f.default
    for key in ("type", "metavar"):
        if spec[key] is not None:
            kwargs[key] = spec[key]
    if spec["multiple"]:
        kwargs["multiple"] = True
    return click.Option([*decls, f.name], **kwargs)


class Command(click.Command):
    """A command whose single-valued options may be given once only."""

    def parse_args(self, ctx, args):
        parser = self.make_parser(ctx)
        try:
            _, _, order = parser.parse_args(args=list(args))
        except click.UsageError:
            order = []  # Click reports it below, as usual
        seen = set()
        for param in order:
            if isinstance(param, click.Option) and not param.multiple and not param.is_eager:
                if param in seen:
                    fail(
                        f"{param.opts[0]} given more than once; give it once (the last "
                        "would silently win)"
                    )
                seen.add(param)
        return super().parse_args(ctx, args)


def command(options_cls, name: str | None = None):
    """A Click command of the function `fn(options)`, its options the fields of options_cls."""

    def decorate(fn):
        params = [_param(f) for f in dataclasses.fields(options_cls) if f.name != "given"]

        def callback(**values):
            ctx = click.get_current_context()
            given = frozenset(
                k
                for k in values
                if ctx.get_parameter_source(k)
                in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)
            )
            code = fn(options_cls(given=given, **values))
            if code:  # an exit code, also when the command is run on its own (not via `rrnn`)
                ctx.exit(code)

        return Command(
            name or fn.__name__,
            callback=callback,
            params=params,
            help=inspect.cleandoc(fn.__doc__ or ""),
            context_settings=CONTEXT,
        )

    return decorate


# ------------------------------------------------------------------- options several commands share
def orders_option():
    from rrnn import Rrnn
    from rrnn.scenarios import MAX_ORDERS

    return option(
        f"Number N of orders, 1..{MAX_ORDERS}: the RRNN clamps each order's target and "
        "holds order N (N−1 within b_N·dt); orders ≤ N−2 can overshoot when a bound is "
        "active. Every method is measured on orders 0..N.",
        Rrnn().orders,
        type=click.IntRange(1, MAX_ORDERS),
        short="-N",
        show_default=True,
    )


def timing_option():
    from rrnn.scenarios import TIMINGS

    return option(
        "Time law along the path: smooth (degree-11 smoothstep, default), sin2, const.",
        type=click.Choice(TIMINGS),
    )


#: s: the longest motion (and step) accepted, a year; longer would overflow step counts later.
MAX_DURATION_S = 3.2e7


def dt_option():
    from rrnn import Rrnn

    return option(
        f"Control step in s (default {Rrnn().dt:g}).",
        type=PositiveNumber(MAX_DURATION_S, " s"),
        metavar="S",
    )


def duration_option():
    return option(
        "Duration of the motion in s at the path's own timing (default: the preset's: "
        "circle 30 s, square 40 s, line 10 s, waypoints 40 s, or 50 s per metre of a "
        "--waypoints file's polyline); the governor can make the run longer.",
        type=PositiveNumber(MAX_DURATION_S, " s"),
        metavar="S",
    )


def quiet_option():
    return option(
        "No progress indicator, no summary and no 'wrote FILE' lines: errors only.",
        flag=True,
        short="-q",
    )


def urdf_option():
    return option(
        "URDF file of the robot (default: the bundled KUKA LBR iiwa 14).",
        type=click.Path(dir_okay=False),
    )


def tip_option():
    return option("Tip link of the chain in --urdf (default: its single leaf).", metavar="LINK")
