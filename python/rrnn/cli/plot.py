"""`rrnn plot`: the figures and summaries of logs written by `rrnn simulate`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import click

import rrnn
from rrnn import files, report
from rrnn.cli import options as o
from rrnn.cli.shell import emit, exit_codes, fail, library, need_stdout, one_line, status
from rrnn.cli.simulate import save_figures

#: What a log whose records were edited by hand (CRCs recomputed) can make the reader or the
#: figures raise, beyond the LogError of a damaged file.
EDITED_LOG_ERRORS = (
    KeyError,
    TypeError,
    IndexError,
    ValueError,
    AttributeError,
    ZeroDivisionError,
    OverflowError,
)


@dataclass
class PlotOptions(o.Options):
    logs: tuple = o.argument(
        nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path)
    )
    out: Path = o.option(
        "Existing directory for the figures (PNG).",
        Path("."),
        type=click.Path(file_okay=False, path_type=Path),
        metavar="DIR",
        show_default=True,
    )
    verbose: bool = o.option(
        "Also print each run's controller configuration, gains and pole.", flag=True, short="-v"
    )
    quiet: bool = o.quiet_option()


def read_log(path: Path):
    from rrnn import log

    try:
        return log.read(path)
    except rrnn.RrnnError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"cannot read log {files.shown(path)}: {exc.strerror or exc}")
    except EDITED_LOG_ERRORS as exc:
        fail(
            f"{files.shown(path)}: its records do not fit together (edited by hand?): "
            f"{type(exc).__name__}: {one_line(exc)}"
        )


def _drawn(logs, fn, *args):
    """fn(*args) on traces read from `logs`; an inconsistency the reader let through (a
    hand-edited log) is one error line naming the logs."""
    try:
        return fn(*args)
    except EDITED_LOG_ERRORS as exc:
        if isinstance(exc, rrnn.RrnnError):
            raise
        names = ", ".join(files.shown(f) for f in logs)
        fail(
            f"{names}: the log's records do not fit together (edited by hand?): "
            f"{type(exc).__name__}: {one_line(exc)}"
        )


@o.command(PlotOptions)
def plot(opts: PlotOptions) -> None:
    """Draw the figures of one or more MCAP logs written by `rrnn simulate` (tool path in m,
    error in mm, joint variables of orders 0..N in rad/s^k with their bounds) and print each
    log's summary."""
    library("--out", files.check_directory, opts.out)
    if not opts.quiet:
        need_stdout("print the summary")
    traces = [read_log(f) for f in opts.logs]
    with files.all_or_none():
        written = _drawn(opts.logs, lambda: save_figures(traces, opts.out, "--out"))
        if not opts.quiet:
            emit(
                "\n".join(
                    f"{f}:\n{_drawn(opts.logs, report.summary_text, tr, opts.verbose)}"
                    for f, tr in zip(opts.logs, traces)
                )
            )
    for f in written:
        status(f"wrote {f}", opts.quiet)


plot.help += exit_codes(" (whether or not the logged runs held their bounds)")
