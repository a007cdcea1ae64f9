"""`rrnn certify`: randomized certification of strict mode (rrnn.certify), on a local process
pool or a Dask distributed cluster. Exit codes: 0 no violation, 1 some case violated an
invariant, 2 bad input (one line on stderr, as every rrnn command)."""

from __future__ import annotations

import json
import threading

import click

from rrnn import certify as cert
from rrnn import progress
from rrnn.cli_input import CONTEXT, _library
from rrnn.jsonutil import json_safe

#: Failing cases whose reproduction the text summary prints (--json lists every one).
SHOWN_FAILURES = 10
#: Exit code when some case broke an invariant.
EXIT_VIOLATION = 1


@click.command(context_settings=CONTEXT)
@click.option("--cases", type=click.IntRange(min=1), default=1000, show_default=True,
              help="Random scenarios to run.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the generator: the same seed and count give the same cases.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes [default: the CPU count; 1 runs in this process].")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run on the Dask distributed cluster at ADDRESS (e.g. tcp://host:8786) "
                   "instead of locally; needs the optional extra rrnn[dask].")
@click.option("--pool", type=click.IntRange(min=1), default=None,
              help="Bound sets per (N, h) [default: one per 2500 cases, 1..32]; each costs one "
                   "viability table build per worker that meets it.")
@click.option("--governor", is_flag=True,
              help="Keep the reference governor on in every case (strict mode's default); "
                   "without it the filter alone is certified, since planning the governor costs "
                   "0.1-4.5 s per case (N = 8 at 0.5 ms the slowest).")
@click.option("--json", "as_json", is_flag=True,
              help="Print the summary as JSON (keys cases, violations, …).")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress indicator and no text summary (the exit code tells); --json "
                   "still prints.")
def certify(cases, seed, workers, scheduler, pool, governor, as_json, quiet):
    """Certify strict mode on CASES random scenarios: every order 0..N of every joint inside its
    bound at every sample (1e-9 relative), no NaN/Inf, finite tracking error. Scenarios: start
    within the limits, offsets up to 0.1 rad, noise on θ, circle / square / line / waypoints of
    0.02–0.3 m, feasible and infeasible durations, N = 1..8, every timing law,
    h = 0.5, 1, 2, 5, 10 ms (docs/certify.md). Exit 1 when any case violates."""
    if scheduler is not None:
        _library("--scheduler", cert._distributed)
    done = [0]
    lock = threading.Lock()

    def on_batch(n):
        with lock:
            done[0] += n

    where = f"on {scheduler}" if scheduler else f"on {workers or 'all'} worker(s)"
    summary = progress.run_with_progress(
        lambda: _library("", cert.certify, cases, seed, workers=workers, scheduler=scheduler,
                         pool=pool, on_batch=on_batch, governor=governor),
        f"certifying {cases} cases {where}", progress.enabled(quiet),
        fraction=lambda: done[0] / cases)
    if as_json:
        click.echo(json.dumps(json_safe(summary), indent=2, allow_nan=False))
    elif not quiet:
        click.echo(format_summary(summary))
    ctx = click.get_current_context()
    ctx.exit(EXIT_VIOLATION if summary["violations"] else 0)


def format_summary(s: dict) -> str:
    rate = s["cases_per_s"]
    where = f"Dask at {s['scheduler']}" if s["scheduler"] else f"{s['workers']} local worker(s)"
    lines = [
        f"certified {s['cases']} cases (seed {s['seed']}) in {s['elapsed_s']:.1f} s on {where}"
        + (f", {rate:.1f} cases/s" if rate else ""),
        f"violations: {s['violations']}",
        f"filter active in {s['filter_active_cases']} cases, on {s['filter_active_steps']} of "
        f"{s['steps']} steps; {s['feasible_estimate_cases']} cases estimated feasible",
        f"viability table builds: {s['table_build_s']:.1f} s of {s['run_s']:.1f} s of case work",
        "worst |x_k| / b_k per order (all cases; cases where k < N, the filter's state):",
    ]
    for o in s["worst_ratio_per_order"]:
        below = o["max_ratio_below_top"]
        lines.append(f"  order {o['order']} ({o['name']}): {o['max_ratio']:.12g} (case {o['case']})"
                     + ("" if below is None else f"; below the top order {below:.12g}"))
    for f in s["failures"][:SHOWN_FAILURES]:
        lines.append(f"case {f['index']} FAILED: " + "; ".join(f["problems"]))
        lines.append("  reproduce: rrnn.simulate(rrnn.Scenario.from_dict(json.loads(r'''"
                     + cert.scenario_json(f["scenario"]) + "''')))")
    if len(s["failures"]) > SHOWN_FAILURES:
        lines.append(f"… and {len(s['failures']) - SHOWN_FAILURES} more failing cases "
                     "(--json lists every one)")
    return "\n".join(lines)
