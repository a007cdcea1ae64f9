"""`rrnn certify`: randomized certification of strict mode (rrnn.certify), on a local process
pool or a Dask distributed cluster."""

from __future__ import annotations

import json
import re
import threading
from dataclasses import dataclass

import click

from rrnn import certify as cert
from rrnn import progress
from rrnn.cli import options as o
from rrnn.cli.shell import EXIT_OK, EXIT_VIOLATION, exit_codes, library
from rrnn.jsonutil import json_safe

#: Failing cases whose reproduction the text summary prints (--json lists every one).
SHOWN_FAILURES = 10
#: Largest accepted --cases (10^7 cases take days even on a cluster) and --workers.
MAX_CASES, MAX_WORKERS, MAX_POOL = 10**7, 1024, 1000
#: Dask scheduler addresses: [protocol://]host:port.
ADDRESS = re.compile(
    r"^(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
    r":(\d{1,5})$"
)


class Address(click.ParamType):
    name = "address"

    def convert(self, value, param, ctx):
        match = ADDRESS.match(str(value))
        if match is None or not 1 <= int(match.group(1)) <= 65535:
            self.fail(
                f"{value!r} is not a scheduler address [PROTOCOL://]HOST:PORT (protocol "
                "tcp, tls, ucx, ws or wss; port 1..65535), e.g. tcp://10.0.0.5:8786",
                param,
                ctx,
            )
        return value


@dataclass
class CertifyOptions(o.Options):
    cases: int = o.option(
        f"Random scenarios to run, 1..{MAX_CASES}.",
        1000,
        type=click.IntRange(1, MAX_CASES),
        show_default=True,
    )
    seed: int = o.option(
        "Seed of the generator (0..2^64-1): the same seed and count give the same cases.",
        0,
        type=click.IntRange(0, 2**64 - 1),
        show_default=True,
    )
    workers: int | None = o.option(
        f"Local worker processes, 1..{MAX_WORKERS} [default: the CPU count; 1 runs in this "
        "process].",
        type=click.IntRange(1, MAX_WORKERS),
    )
    scheduler: str | None = o.option(
        "Run on the Dask distributed cluster at ADDRESS (e.g. tcp://host:8786) instead of "
        "locally; needs the optional extra rrnn[dask].",
        type=Address(),
        metavar="ADDRESS",
    )
    pool: int | None = o.option(
        f"Bound sets per (N, h), 1..{MAX_POOL} [default: one per 2500 cases, 1..32]; each costs "
        "one viability table build per worker that meets it.",
        type=click.IntRange(1, MAX_POOL),
    )
    governor: bool = o.option(
        "Keep the reference governor on in every case (strict mode's default); without it the "
        "filter alone is certified, since planning the governor costs 0.1-4.5 s per case "
        "(N = 8 at 0.5 ms the slowest).",
        flag=True,
    )
    json: bool = o.option("Print the summary as JSON (keys cases, violations, …).", flag=True)
    quiet: bool = o.option(
        "No progress indicator and no text summary (the exit code tells); --json still prints.",
        flag=True,
        short="-q",
    )


@o.command(CertifyOptions)
def certify(opts: CertifyOptions) -> int:
    """Certify strict mode on CASES random scenarios: every order 0..N of every joint inside its
    bound at every sample (1e-9 relative), no NaN/Inf, finite tracking error. Scenarios: start
    within the limits, offsets up to 0.1 rad, noise on θ, circle / square / line / waypoints of
    0.02–0.3 m, feasible and infeasible durations, N = 1..8, every timing law,
    h = 0.5, 1, 2, 5, 10 ms (docs/certify.md)."""
    if opts.scheduler is not None:
        library("--scheduler", cert._distributed)
    done = [0]
    lock = threading.Lock()

    def on_batch(n):
        with lock:
            done[0] += n

    where = f"on {opts.scheduler}" if opts.scheduler else f"on {opts.workers or 'all'} worker(s)"
    summary = progress.run_with_progress(
        lambda: library(
            "",
            cert.certify,
            opts.cases,
            opts.seed,
            workers=opts.workers,
            scheduler=opts.scheduler,
            pool=opts.pool,
            on_batch=on_batch,
            governor=opts.governor,
        ),
        f"certifying {opts.cases} cases {where}",
        progress.enabled(opts.quiet),
        fraction=lambda: done[0] / opts.cases,
    )
    if opts.json:
        click.echo(json.dumps(json_safe(summary), indent=2, allow_nan=False))
    elif not opts.quiet:
        click.echo(format_summary(summary))
    return EXIT_VIOLATION if summary["violations"] else EXIT_OK


certify.help += exit_codes(" and no case violated an invariant", "some case violated an invariant")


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
    for w in s["worst_ratio_per_order"]:
        below = w["max_ratio_below_top"]
        lines.append(
            f"  order {w['order']} ({w['name']}): {w['max_ratio']:.12g} (case {w['case']})"
            + ("" if below is None else f"; below the top order {below:.12g}")
        )
    for f in s["failures"][:SHOWN_FAILURES]:
        lines.append(f"case {f['index']} FAILED: " + "; ".join(f["problems"]))
        lines.append(
            "  reproduce: rrnn.simulate(rrnn.Scenario.from_dict(json.loads(r'''"
            + cert.scenario_json(f["scenario"])
            + "''')))"
        )
    if len(s["failures"]) > SHOWN_FAILURES:
        lines.append(
            f"… and {len(s['failures']) - SHOWN_FAILURES} more failing cases "
            "(--json lists every one)"
        )
    return "\n".join(lines)
