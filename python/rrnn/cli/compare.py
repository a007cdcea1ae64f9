"""`rrnn compare`: every method on one of the paper's tasks, its figures and metrics.md."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import click

import rrnn
from rrnn import files, report
from rrnn.cli import options as o
from rrnn.cli.build import build_scenario, check_fd_span
from rrnn.cli.shell import CliError, emit, exit_codes, library, need_stdout, status
from rrnn.cli.simulate import SimulateOptions, run_simulation, save_figures, within_bounds
from rrnn.scenarios import methods


@dataclass
class CompareOptions(o.Options):
    path: str = o.option(
        "The paper's task: circle (radius 0.15 m, 30 s) or square (side "
        "0.20 m, 40 s), with §5.1's bounds.",
        "circle",
        type=click.Choice(["circle", "square"]),
        show_default=True,
    )
    timing: str | None = o.timing_option()
    orders: int = o.orders_option()
    dt: float | None = o.dt_option()
    duration: float | None = o.duration_option()
    out: Path = o.option(
        "Existing directory for the figures (PNG) and metrics.md.",
        Path("."),
        type=click.Path(file_okay=False, path_type=Path),
        metavar="DIR",
        show_default=True,
    )
    quiet: bool = o.quiet_option()


def _run(opts: CompareOptions, **choices):
    """The run of one method: the options of `rrnn simulate` these options and `choices` give."""
    shared = {
        f.name: getattr(opts, f.name)
        for f in dataclasses.fields(CompareOptions)
        if f.name not in ("out",)
    }
    return SimulateOptions(**dict(shared, **choices))


@o.command(CompareOptions)
def compare(opts: CompareOptions) -> None:
    """Run every method (RRNN with tuned gains — strict, then not strict —, pseudoinverse, RNN) and
    RRNN with the paper's own gains (run with allow_unstable, flagged UNSTABLE) on one scenario;
    write the paper's figures as PNG — Fig. 2 (tool path and error) and Figs. 3–8 (joint
    variables of orders 0..N with their bounds) — and a Markdown table of the metrics
    (metrics.md)."""
    library("--out", files.check_directory, opts.out)
    if not opts.quiet:
        need_stdout("print the summary")
    check_fd_span(build_scenario(_run(opts, method="pinv")), False, has_option=False)
    traces = [run_simulation(build_scenario(_run(opts, method=m)), opts.quiet) for m in methods()]
    # Strict mode (filter and governor) beside the same cascade without it, then the paper's.
    traces.insert(
        1, run_simulation(build_scenario(_run(opts, method="rrnn", strict=False)), opts.quiet)
    )
    traces.insert(
        2, run_simulation(build_scenario(_run(opts, method="rrnn", structure="paper")), opts.quiet)
    )
    notes = []
    if opts.orders == len(rrnn.paper.circle_gains):
        paper = build_scenario(_run(opts, method="rrnn", gains="paper", allow_unstable=True))
        try:
            traces.append(run_simulation(paper, opts.quiet))
        except CliError as exc:
            notes.append(f"RRNN with the paper's gains: UNSTABLE, the run failed: {exc.message}")
    else:
        notes.append(
            f"RRNN with the paper's gains: skipped (the paper gives gains for N = "
            f"{len(rrnn.paper.circle_gains)}, not {opts.orders})"
        )
    table = report.metrics_table_markdown(traces)
    if notes:
        table += "\n" + "\n".join(f"- {n}" for n in notes) + "\n"
    md = Path(opts.out) / "metrics.md"
    lines = []
    width = max(len(report.trace_label(tr)) for tr in traces)
    for tr in traces:
        m = tr.metrics
        flag = "UNSTABLE gains; " if report.is_unstable(tr) else ""
        lines.append(
            f"{report.trace_label(tr):<{width}} max error {m['max_error_m'] * 1e3:10.4g} "
            f"mm, RMS {m['rms_error_m'] * 1e3:10.4g} mm, {flag}"
            f"{'within bounds' if within_bounds(tr) else 'BOUNDS VIOLATED'}"
        )
    # The figures, metrics.md and the summary: all of them, or no file new or changed.
    with files.all_or_none():
        outputs = save_figures(traces, opts.out, "--out")
        outputs.append(library(f"--out {opts.out}", files.write_text, md, table, "table"))
        if not opts.quiet:
            emit("\n".join(lines + notes))
    for f in outputs:
        status(f"wrote {f}", opts.quiet)


compare.help += exit_codes(" (the baselines violate bounds by design: the table says which)")
