#!/usr/bin/env python3
"""Cost of one control step, as ratios measured in one run (see benchmarks/README.md).

Runs the Google Benchmark binaries (bench_controllers, and any other bench_* given) with
--benchmark_format=json --benchmark_repetitions=5, takes the median of the repetitions and prints
Markdown tables:

* every step divided by the pseudoinverse step (BM_Step_Pinv) of the same run, and the fraction
  of a 1 ms (1 kHz) control period it uses (step time / 1 ms);
* every whole-circle simulate() divided by the pseudoinverse's, and per step divided by the
  matching step benchmark (what recording the trace and the metrics add);
* the Python-level rrnn.simulate(Scenario.preset("circle", method="rrnn", orders=5)), and the
  bare _core.simulate(controller, path, options) binding call, divided by the C++
  BM_Simulate_Rrnn (binding overhead). These are paired: rounds of one C++ run then one Python
  call, the ratio taken per round, then the median.

Absolute times are printed for reference only: the machine is shared and noisy, so read the
ratios. Every number is formatted by rrnn.report (format_ratio: 3 significant digits), the
project's one formatter. Needs numpy and the rrnn package (the Python rows run in a child,
--python).

Usage:
    python3 benchmarks/step_cost.py [BINARY_OR_DIR ...] [--python .venv/bin/python]

Without a binary it takes the newest bench_controllers under build/.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from rrnn import report

NA = report.NOT_AVAILABLE
REPO = Path(__file__).resolve().parent.parent
PERIOD_NS = 1e6  # one 1 kHz control period, 1 ms
BASELINE_STEP = "BM_Step_Pinv"
BASELINE_SIMULATE = "BM_Simulate_Pinv"
CXX_SIMULATE_RRNN = "BM_Simulate_Rrnn"
# simulate() benchmark -> the step benchmark of the same controller
SIMULATE_TO_STEP = {
    "BM_Simulate_Pinv": "BM_Step_Pinv",
    "BM_Simulate_ProjectionRnn": "BM_Step_ProjectionRnn",
    "BM_Simulate_Rrnn": "BM_Step_Rrnn/N:5/ff:0",
}
CIRCLE_STEPS = 30_000
# The project's venv (scripts/setup.sh), else whatever runs this script.
_VENV_PYTHON = Path(__file__).resolve().parents[1] / ".venv" / "bin" / "python"
DEFAULT_PYTHON = str(_VENV_PYTHON) if _VENV_PYTHON.exists() else sys.executable
UNIT_NS = {"ns": 1.0, "us": 1e3, "ms": 1e6, "s": 1e9}

# A persistent child with the venv's interpreter. After one warm-up it answers each "sim" or
# "core" line on stdin with one JSON line [wall_s, cpu_s] of one call, so the Python timings can be
# interleaved with C++ runs.
PYTHON_PROBE = r"""
import json, sys, time
import rrnn
sc = rrnn.Scenario.preset("circle", method="rrnn", orders=5)
calls = {"sim": lambda: rrnn.simulate(sc)}
info = {"module": rrnn.__file__, "python": sys.version.split()[0]}
# The bare binding call, controller, path and options built once outside the timing: separates
# the wrapper's Python work (Scenario.build, gain design and check, metrics dict) from the C++
# loop plus array conversion.
try:
    from rrnn import _core
    setup = sc.build()
    ctrl = rrnn.make_controller(setup.robot, setup.controller)
    calls["core"] = lambda: _core.simulate(ctrl, setup.path, setup.options)
except Exception as e:  # internal API: report, do not fail
    info["core_error"] = repr(e)
for f in calls.values():
    f()  # warm-up (imports, first allocations)
print(json.dumps(info), flush=True)
for line in sys.stdin:
    f = calls.get(line.strip())
    if f is None:
        print("null", flush=True)
        continue
    w, c = time.perf_counter(), time.process_time()
    f()
    print(json.dumps([time.perf_counter() - w, time.process_time() - c]), flush=True)
"""


def find_binaries(args: list[str]) -> list[Path]:
    if not args:
        found = [
            p
            for p in (REPO / "build").rglob("bench_controllers")
            if p.is_file() and os.access(p, os.X_OK)
        ]
        if not found:
            sys.exit(
                "step_cost.py: no bench_controllers under build/; build it with\n"
                "  cmake -S . -B build/bench -G Ninja -DRRNN_BUILD_BENCHMARKS=ON "
                "-DCMAKE_BUILD_TYPE=Release && cmake --build build/bench "
                "--target bench_controllers\nor pass the binary's path"
            )
        return [max(found, key=lambda p: p.stat().st_mtime)]
    out = []
    for a in args:
        p = Path(a)
        if p.is_dir():
            out += sorted(q for q in p.glob("bench_*") if q.is_file() and os.access(q, os.X_OK))
        elif p.is_file():
            out.append(p)
        else:
            sys.exit(f"step_cost.py: {a}: no such file or directory")
    if not out:
        sys.exit("step_cost.py: no benchmark binaries found in " + " ".join(args))
    return out


def run_binary(
    path: Path,
    repetitions: int,
    interleave: bool,
    min_time: str | None,
    bench_filter: str | None = None,
    quiet: bool = False,
) -> dict:
    """The binary's Google Benchmark JSON. It is read from --benchmark_out, not stdout: binaries
    with their own console reporter (bench_kinematics, bench_reference print a ratio table)
    ignore --benchmark_format but still honour --benchmark_out."""
    with tempfile.TemporaryDirectory(prefix="step_cost-") as tmp:
        out = Path(tmp) / "benchmark.json"
        cmd = [
            str(path),
            f"--benchmark_out={out}",
            "--benchmark_out_format=json",
            "--benchmark_format=json",
            f"--benchmark_repetitions={repetitions}",
        ]
        if bench_filter:
            cmd.append(f"--benchmark_filter={bench_filter}")
        if interleave:
            cmd.append("--benchmark_enable_random_interleaving=true")
        if min_time:
            cmd.append(f"--benchmark_min_time={min_time}")
        if not quiet:
            print(f"running {' '.join(cmd)}", file=sys.stderr, flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"step_cost.py: {path} exited with {proc.returncode}:\n{proc.stderr}")
        try:
            return json.loads(out.read_text())
        except (OSError, ValueError) as exc:
            sys.exit(f"step_cost.py: {path} wrote no benchmark JSON ({exc}):\n{proc.stderr}")


def collect(report: dict, clock: str) -> tuple[dict, list[str]]:
    """name -> {"median_ns", "spread", "n", "error"}; names in first-seen order."""
    key = "cpu_time" if clock == "cpu" else "real_time"
    samples: dict[str, list[float]] = {}
    errors: dict[str, str] = {}
    counters: dict[str, dict] = {}
    order: list[str] = []
    # Registration order (random interleaving shuffles the output).
    runs = sorted(
        report.get("benchmarks", []),
        key=lambda b: (b.get("family_index", 0), b.get("per_family_instance_index", 0)),
    )
    for b in runs:
        if b.get("run_type", "iteration") != "iteration":
            continue  # recompute the median from the repetitions ourselves
        name = b.get("run_name", b["name"])
        if name not in samples:
            samples[name] = []
            order.append(name)
        for c in ("circle_max_err_mm", "angle_box_ratio"):
            if c in b:
                counters.setdefault(name, {})[c] = b[c]
        if b.get("error_occurred"):
            errors[name] = b.get("error_message", "error")
            continue
        samples[name].append(b[key] * UNIT_NS[b.get("time_unit", "ns")])
    stats = {}
    for name in order:
        x = np.asarray(samples[name])
        if name in errors or x.size == 0:
            stats[name] = {"error": errors.get(name, "no samples")}
            continue
        med = float(np.median(x))
        stats[name] = {
            "median_ns": med,
            "spread": float((x.max() - x.min()) / med),
            "n": x.size,
            **counters.get(name, {}),
        }
    return stats, order


def num(x: float | None) -> str:
    """A number as rrnn.report prints it (3 significant digits; n/a for None)."""
    return report.format_ratio(x, unbounded=True)


def fmt_time(ns: float) -> str:
    """A time in the unit that keeps it between 1 and 1000, its digits by rrnn.report."""
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{num(ns / scale)} {unit}"
    return f"{num(ns)} ns"


def percent(fraction: float) -> str:
    return f"{num(100 * fraction)} %"


def ratio(a: dict | None, b: dict | None) -> str:
    if not a or not b or "median_ns" not in a or "median_ns" not in b:
        return NA
    return num(a["median_ns"] / b["median_ns"])


def step_table(stats: dict, order: list[str]) -> list[str]:
    base = stats.get(BASELINE_STEP)
    rows = [
        "| step benchmark | median (noisy, reference only) | spread | ÷ pinv step | "
        "÷ 1 ms period | one circle: max error | max abs(θ) ÷ 2 rad |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    diverged = []
    for name in order:
        if name.startswith("BM_Simulate"):
            continue
        s = stats[name]
        if "error" in s:
            rows.append(f"| {name} | error: {s['error']} | | | | | |")
            continue
        err = f"{num(s['circle_max_err_mm'])} mm" if "circle_max_err_mm" in s else NA
        box = NA
        if "angle_box_ratio" in s:
            # A ratio to the ±2 rad box: beyond it never reads as 1 (rrnn.report.format_ratio).
            box = report.format_ratio(s["angle_box_ratio"], int(s["angle_box_ratio"] > 1))
            if s["angle_box_ratio"] > 1:
                box = f"**{box} (diverged)**"
                diverged.append(name)
        rows.append(
            f"| {name} | {fmt_time(s['median_ns'])} | {percent(s['spread'])} | "
            f"{ratio(s, base)} | {num(s['median_ns'] / PERIOD_NS)} | {err} "
            f"| {box} |"
        )
    if diverged:
        rows += [
            "",
            "**Diverged** (θ left its ±2 rad box on the untimed check circle): "
            + ", ".join(f"`{n}`" for n in diverged)
            + ". Their step cost is not the "
            "controller's normal cost (huge angles take libm's slow sin/cos argument "
            "reduction inside KDL); compare the sane variant instead.",
        ]
    return rows


def simulate_table(stats: dict, order: list[str], py: dict | None, clock: str) -> list[str]:
    base = stats.get(BASELINE_SIMULATE)
    cxx = stats.get(CXX_SIMULATE_RRNN)
    rows = [
        "| whole circle (30 000 steps) | median (noisy) | spread | ÷ C++ pinv simulate | "
        "per step ÷ its step benchmark | ÷ C++ rrnn simulate |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name in order:
        if not name.startswith("BM_Simulate"):
            continue
        s = stats[name]
        if "error" in s:
            rows.append(f"| {name} | error: {s['error']} | | | | |")
            continue
        step = stats.get(SIMULATE_TO_STEP.get(name, ""))
        per_step = (
            NA
            if not step or "median_ns" not in step
            else num(s["median_ns"] / CIRCLE_STEPS / step["median_ns"])
        )
        rows.append(
            f"| {name} | {fmt_time(s['median_ns'])} | {percent(s['spread'])} | "
            f"{ratio(s, base)} | {per_step} | {ratio(s, cxx)} |"
        )
    if py:
        cxx_pair = np.asarray(py["cxx_ns"])
        for key, label in (
            (
                "sim_ns",
                'Python `rrnn.simulate(Scenario.preset("circle", method="rrnn", orders=5))`',
            ),
            ("core_ns", "Python `_core.simulate(controller, path, options)` (bare binding call)"),
        ):
            if not py[key]:
                continue
            x = np.asarray(py[key])
            med = float(np.median(x))
            paired = float(np.median(x / cxx_pair))
            rows.append(
                f"| {label} | {fmt_time(med)} | {percent((x.max() - x.min()) / med)} "
                f"| {NA} | {NA} | {num(paired)} (paired) |"
            )
    return rows


def other_table(name: str, stats: dict, order: list[str]) -> list[str]:
    """Every row over the binary's first benchmark; when that one takes an argument (".../0"),
    over the same family with the row's own argument (bench_kinematics: the same arm)."""
    good = [n for n in order if "median_ns" in stats[n]]
    if not good:
        return [f"{name}: no successful benchmarks"]
    family = good[0].rsplit("/", 1)[0] if "/" in good[0] else good[0]

    def base_of(n: str) -> str:
        same_arg = f"{family}/{n.rsplit('/', 1)[1]}" if "/" in n else None
        return same_arg if same_arg in good else good[0]

    head = f"{family} (same argument)" if "/" in good[0] else good[0]
    rows = [f"| {name} benchmark | median (noisy) | spread | ÷ {head} |", "|---|---:|---:|---:|"]
    for n in order:
        s = stats[n]
        if "error" in s:
            rows.append(f"| {n} | error: {s['error']} | | |")
        else:
            rows.append(
                f"| {n} | {fmt_time(s['median_ns'])} | {percent(s['spread'])} | "
                f"{ratio(s, stats[base_of(n)])} |"
            )
    return rows


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def paired_python(binary: Path, python: str, rounds: int, clock: str) -> dict | None:
    """Alternates one C++ BM_Simulate_Rrnn measurement (its own process) with one Python
    rrnn.simulate and one bare _core.simulate call, `rounds` times; the ratio of each round is
    taken, then the median, so load changes during the run hit both sides alike."""
    print(
        f"pairing {python} rrnn.simulate with {binary.name} {CXX_SIMULATE_RRNN}, {rounds} rounds",
        file=sys.stderr,
        flush=True,
    )
    child = subprocess.Popen(
        [python, "-c", PYTHON_PROBE],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = child.stdout.readline()
    if not first:
        print(
            f"step_cost.py: Python probe failed ({python}):\n{child.stderr.read()}", file=sys.stderr
        )
        child.wait()
        return None
    info = json.loads(first)
    col = 0 if clock == "real" else 1
    res = {"info": info, "cxx_ns": [], "sim_ns": [], "core_ns": []}
    try:
        for _ in range(rounds):
            rep = run_binary(binary, 1, False, None, f"^{CXX_SIMULATE_RRNN}$", quiet=True)
            st, _order = collect(rep, clock)
            if "median_ns" not in st.get(CXX_SIMULATE_RRNN, {}):
                print(f"step_cost.py: {CXX_SIMULATE_RRNN} failed", file=sys.stderr)
                return None
            res["cxx_ns"].append(st[CXX_SIMULATE_RRNN]["median_ns"])
            for cmd in ("sim", "core") if "core_error" not in info else ("sim",):
                child.stdin.write(cmd + "\n")
                child.stdin.flush()
                res[f"{cmd}_ns"].append(json.loads(child.stdout.readline())[col] * 1e9)
    finally:
        child.stdin.close()
        child.wait()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "binaries",
        nargs="*",
        help="benchmark binaries or directories holding "
        "bench_* (default: newest bench_controllers under build/)",
    )
    ap.add_argument("--repetitions", type=int, default=5, help="default 5; medians are taken")
    ap.add_argument(
        "--clock",
        choices=("cpu", "real"),
        default="cpu",
        help="cpu time (default: less sensitive to being descheduled on a shared "
        "machine) or wall time, for C++ and Python alike",
    )
    ap.add_argument("--min-time", help="passed as --benchmark_min_time")
    ap.add_argument(
        "--no-interleave",
        action="store_true",
        help="do not pass --benchmark_enable_random_interleaving=true",
    )
    ap.add_argument(
        "--python",
        default=DEFAULT_PYTHON if Path(DEFAULT_PYTHON).exists() else sys.executable,
        help=f"interpreter with rrnn installed (default {DEFAULT_PYTHON} if present)",
    )
    ap.add_argument(
        "--python-runs",
        type=int,
        default=5,
        help="rounds of C++ simulate / Python simulate pairs (default 5)",
    )
    ap.add_argument("--no-python", action="store_true", help="skip the Python simulate timing")
    ap.add_argument("--json", help="also write the raw benchmark JSON and Python timings here")
    a = ap.parse_args()

    binaries = find_binaries(a.binaries)
    reports = {
        str(b): run_binary(b, a.repetitions, not a.no_interleave, a.min_time) for b in binaries
    }
    main_binary = next((b for b in binaries if b.name == "bench_controllers"), binaries[0])
    py = None if a.no_python else paired_python(main_binary, a.python, a.python_runs, a.clock)

    first = next(iter(reports.values()))
    ctx = first.get("context", {})
    out = [
        f"# Step cost, {datetime.date.today().isoformat()}",
        "",
        f"Host: {os.cpu_count()} CPUs (`nproc` {len(os.sched_getaffinity(0))}), "
        f"{cpu_model()}, {ctx.get('mhz_per_cpu', '?')} MHz; load average at start "
        f"{', '.join(num(x) for x in ctx.get('load_avg', [])) or '?'}. "
        f"Clock: {a.clock} time; median of {a.repetitions} repetitions"
        f"{', randomly interleaved' if not a.no_interleave else ''}. "
        "Spread = (max − min) / median over the repetitions. "
        "One noisy shared machine: read the ratios, not the times.",
        "",
    ]
    for path, rep in reports.items():
        stats, order = collect(rep, a.clock)
        out.append(f"`{path}`")
        out.append("")
        if BASELINE_STEP in stats:
            out += step_table(stats, order)
            out.append("")
            if any(n.startswith("BM_Simulate") for n in order):
                out += simulate_table(stats, order, py, a.clock)
                out.append("")
        else:
            out += other_table(Path(path).name, stats, order)
            out.append("")
    if py:
        info = py["info"]
        out.append(
            f"Python rows: Python {info['python']}, module `{info['module']}`, one warm-up "
            f"then {a.python_runs} rounds, each one C++ `{CXX_SIMULATE_RRNN}` run (own "
            "process, 1 repetition) followed by one call of each Python row; "
            '"(paired)" = median over rounds of Python ÷ that round\'s C++.'
        )
        if "core_error" in info:
            out.append(f"(bare `_core.simulate` not timed: {info['core_error']})")
    print("\n".join(out))
    if a.json:
        Path(a.json).write_text(json.dumps({"benchmarks": reports, "python": py}, indent=1))


if __name__ == "__main__":
    main()
