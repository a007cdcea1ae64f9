#!/usr/bin/env python3
"""Reproduction table for Li & Li (2022), §5: RRNN with the paper's gains, with tuned gains,
with feed-forward, with very low gains, and the two baselines, on the circle and the square, each
with the smooth (degree-11 smoothstep) and the sin² timing law.

For every run it reports the peak tool-point error and, per derivative order k = 0..5, the
largest max_t |θ^(k)| / bound over the joints, (a) from the controller's own states (where the
method has a state of that order) and (b) from finite differences of the interval-mean velocity
at spacing H (the same measure for every method). It also prints the check_gains verdict of
every gain set and a step-size sweep of the paper's gains.

    python benchmarks/reproduce.py            # Markdown on stdout (≈ 30 s)
    python benchmarks/reproduce.py --quick    # skip the 10 µs runs of the step-size sweep (≈ 5 s)
    python benchmarks/reproduce.py --json     # the same numbers as one JSON document
    python benchmarks/reproduce.py --details  # also rrnn.report's metrics table of every block

Only the public API is used: rrnn.Scenario (method, orders, gains, dt, controller fields),
rrnn.simulate, rrnn.check_gains, rrnn.design_gains, rrnn._core.task_lambda_max and the C++
defaults of rrnn.Rrnn / rrnn.Pseudoinverse / rrnn.ProjectionRnn / rrnn.SimulationOptions. Every
number is formatted by rrnn.report, the project's one formatter.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import rrnn
from rrnn import _core, report

ORDERS = 5
TASKS = ("circle", "square")
TIMINGS = ("smooth", "sin2", "const")
DT = 1e-3  # s, default control step
DT_COARSE = 1e-2  # s, the coarse-step rows (gains designed for that step)
LOW_GAINS = (1.0, 2.0, 4.0, 8.0, 16.0)
#: The square's k1..k6 read as k1, k3..k6 (i.e. k2..k5 := 1500, 2000, 2500, 3000 × k1).
PAPER_SQUARE_ALT = (100.0, 1500 * 100.0, 2000 * 100.0, 2500 * 100.0, 3000 * 100.0)
SWEEP_DTS = (1e-5, 1e-4, 1e-3, 1e-2)

# Every default below is the C++ struct's, read once.
_RRNN = rrnn.Rrnn()
_PINV = rrnn.Pseudoinverse()
_RNN = rrnn.ProjectionRnn()
_OPTIONS = rrnn.SimulationOptions()
LAMBDA_MARGIN = _RRNN.lambda_margin  # the check covers this much more λ than λmax(q0)
TUNED_RATIO = _RRNN.design_ratio  # ratio of consecutive designed ("tuned") gains


def _n(x) -> str:
    """A number as rrnn.report prints it (3 significant digits; "n/a" for None)."""
    return report.format_ratio(x, unbounded=True)


# ----------------------------------------------------------------------------------- rows
def _lambda_max() -> float:
    """λmax(J Jᵀ) of the position Jacobian at the presets' start (the robot's home)."""
    s = rrnn.Scenario.preset("circle")
    return float(_core.task_lambda_max(s.robot._core, s.start()))


def rows() -> list:
    """Each row: key, label, method, and per task the preset name and the Scenario overrides
    (None = skip). Controller fields (feedforward, allow_unstable) go in `controller`."""
    lam = _lambda_max()
    r15 = [float(x) for x in rrnn.design_gains(ORDERS, DT, 1.5, lam)]
    both = lambda **kw: {t: (t, dict(kw)) for t in TASKS}  # noqa: E731
    unstable = dict(allow_unstable=True)
    ff = dict(feedforward=True)
    robust = dict(structure="robust")
    plain = dict(structure="robust", strict=False)
    return [
        dict(
            key="robust",
            label="RRNN, robust, strict (the default: filter + governor, §11–12)",
            method="rrnn",
            cases=both(controller=robust),
        ),
        dict(
            key="robust_10ms",
            label="RRNN, robust, strict, dt = 10 ms",
            method="rrnn",
            cases=both(dt=DT_COARSE, controller=robust),
        ),
        dict(
            key="robust_plain",
            label="RRNN, robust, not strict (no filter, no governor)",
            method="rrnn",
            cases=both(controller=plain),
        ),
        dict(
            key="robust_plain_10ms",
            label="RRNN, robust, not strict, dt = 10 ms",
            method="rrnn",
            cases=both(dt=DT_COARSE, controller=plain),
        ),
        dict(
            key="paper",
            label="RRNN, paper gains (§5.1)",
            method="rrnn",
            cases={t: ("paper-" + t, dict(controller=unstable)) for t in TASKS},
        ),
        dict(
            key="paper_alt",
            label="RRNN, paper square gains read k1,k3..k6",
            method="rrnn",
            cases={
                "circle": None,
                "square": ("paper-square", dict(gains=list(PAPER_SQUARE_ALT), controller=unstable)),
            },
        ),
        dict(key="tuned", label="RRNN, tuned (ratio 2)", method="rrnn", cases=both()),
        dict(
            key="tuned_ff",
            label="RRNN, tuned + feed-forward",
            method="rrnn",
            cases=both(controller=ff),
        ),
        dict(
            key="low_ff",
            label="RRNN, k = (1,2,4,8,16) + feed-forward",
            method="rrnn",
            cases=both(gains=list(LOW_GAINS), controller=ff),
        ),
        dict(
            key="ratio15",
            label="RRNN, ratio 1.5 (fails λ margin)",
            method="rrnn",
            cases=both(gains=r15, controller=unstable),
        ),
        dict(
            key="tuned_10ms",
            label="RRNN, tuned, dt = 10 ms",
            method="rrnn",
            cases=both(dt=DT_COARSE),
        ),
        dict(
            key="tuned_ff_10ms",
            label="RRNN, tuned + ff, dt = 10 ms",
            method="rrnn",
            cases=both(dt=DT_COARSE, controller=ff),
        ),
        dict(key="pinv", label=f"pseudoinverse, K = {_n(_PINV.gain)}", method="pinv", cases=both()),
        dict(key="rnn", label="projection RNN (eq. 2–3)", method="rnn", cases=both()),
    ]


def gain_sets() -> list:
    """(label, gains, dt) for the check_gains table."""
    lam = _lambda_max()
    g = lambda ratio, dt: [float(x) for x in rrnn.design_gains(ORDERS, dt, ratio, lam)]  # noqa: E731
    return [
        ("paper circle k1..k5", list(rrnn.paper.circle_gains), DT),
        ("paper square k1..k5 (our reading)", list(rrnn.paper.square_gains), DT),
        ("paper square k1,k3..k6 (alternative)", list(PAPER_SQUARE_ALT), DT),
        ("tuned, ratio 2, dt = 1 ms (presets)", g(TUNED_RATIO, DT), DT),
        ("tuned, ratio 2, dt = 10 ms", g(TUNED_RATIO, DT_COARSE), DT_COARSE),
        ("ratio 1.5, dt = 1 ms (docs/method.md §6.3)", g(1.5, DT), DT),
        ("low k = (1,2,4,8,16)", list(LOW_GAINS), DT),
    ]


# ------------------------------------------------------------------------------- running
def _order_summary(per_order: list, kind: str) -> list:
    out = []
    for o in per_order:
        s = o[kind]
        if not s["available"]:
            out.append(None)
        else:
            entry = dict(
                max_ratio=s["max_ratio"],
                violations=s["violations_total"],
                unbounded=report.format_bound(o["lower"], o["upper"]) == "none",
            )
            if any(s.get("resolution") or []):  # round-off floor of the FD (rad/s^k)
                entry["resolution"] = max(s["resolution"])
            out.append(entry)
    return out


def run_case(
    preset: str, overrides: dict, method: str, timing: str, traces: list | None = None
) -> dict:
    if method == "rrnn":  # the reproduction rows are the paper's structure unless they say not
        controller = dict(overrides.get("controller", {}))
        controller.setdefault("structure", "paper")
        overrides = dict(overrides, controller=controller)
    scenario = rrnn.Scenario.preset(
        preset, timing=timing, method=method, orders=ORDERS, **overrides
    )
    t0 = time.perf_counter()
    try:
        tr = rrnn.simulate(scenario)
    except rrnn.RrnnError as exc:
        return dict(ok=False, error=str(exc), seconds=time.perf_counter() - t0)
    if traces is not None:
        traces.append(tr)
    m = tr.metrics
    gc = m["gain_check"]
    return dict(
        ok=True,
        run=report.trace_label(tr),
        seconds=time.perf_counter() - t0,
        dt_s=m["dt_s"],
        fd_spacing_s=m["fd_spacing_s"],
        controller=m["controller"],
        controller_orders=m["controller_orders"],
        gains=m["gains"],
        feedforward=bool(scenario.controller.get("feedforward", False)),
        max_error_mm=1e3 * m["max_error_m"],
        contour_error_mm=1e3 * m["contour_error_m"],
        end_lag_s=m["end_lag_s"],
        filter_active_steps=m["filter_active_steps"],
        rms_error_mm=1e3 * m["rms_error_m"],
        bound_active_steps=m["bound_active_steps"],
        states=_order_summary(m["per_order"], "states"),
        finite_differences=_order_summary(m["per_order"], "finite_differences"),
        within_bounds_states=m["within_bounds_states"],
        within_bounds_finite_differences=m["within_bounds_finite_differences"],
        gain_check=None
        if gc is None
        else dict(
            stable=gc["stable"],
            max_real_part=gc["max_real_part"],
            spectral_radius=gc["spectral_radius"],
        ),
    )


def run_gain_checks() -> list:
    lam_check = LAMBDA_MARGIN * _lambda_max()
    out = []
    for label, k, dt in gain_sets():
        r = dict(rrnn.check_gains(k, dt, lam_check))
        out.append(
            dict(
                label=label,
                gains=k,
                dt_s=dt,
                lambda_checked=lam_check,
                stable=r["stable"],
                continuous_stable=r["continuous_stable"],
                discrete_stable=r["discrete_stable"],
                max_real_part=r["max_real_part"],
                inner_max_real_part=r["inner_max_real_part"],
                spectral_radius=r["spectral_radius"],
                inner_spectral_radius=r["inner_spectral_radius"],
                worst_lambda=r["worst_lambda"],
                routh_sign_changes=r["routh_sign_changes"],
            )
        )
    return out


def run_sweep(quick: bool) -> list:
    """The paper's gains at several step sizes (smooth timing): check_gains and a simulation."""
    lam_check = LAMBDA_MARGIN * _lambda_max()
    out = []
    for task in TASKS:
        for dt in SWEEP_DTS:
            s = rrnn.Scenario.preset("paper-" + task, dt=dt, orders=ORDERS)
            k = list(s.controller_config().gains)  # the paper's k1..k5 for this task
            r = dict(rrnn.check_gains(k, dt, lam_check))
            row = dict(
                task=task,
                dt_s=dt,
                spectral_radius=r["spectral_radius"],
                max_real_part=r["max_real_part"],
                simulated=False,
            )
            if not (quick and dt < 1e-4):
                res = run_case(
                    "paper-" + task,
                    dict(dt=dt, controller=dict(allow_unstable=True)),
                    "rrnn",
                    "smooth",
                )
                row.update(simulated=True, run=res)
            out.append(row)
    return out


def run_all(quick: bool = False, details: bool = False) -> dict:
    t0 = time.perf_counter()
    s = rrnn.Scenario.preset("circle")
    meta = dict(
        date_utc=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        rrnn_version=rrnn.__version__,
        git_commit=_git_commit(),
        q0_rad=[float(x) for x in s.start()],
        start_point_m=[float(x) for x in s.start_position()],
        lambda_max_q0=_lambda_max(),
        lambda_margin=LAMBDA_MARGIN,
        tuned_ratio=TUNED_RATIO,
        dt_s=DT,
        fd_spacing_s=_OPTIONS.fd_spacing,
        violation_tolerance_rel=_OPTIONS.tolerance,
        pinv_gain=_PINV.gain,
        rnn_gain=_RNN.gain,
        rnn_epsilon=_RNN.epsilon,
        kappa=_RRNN.kappa,
        bounds={t: _bounds_text(rrnn.Scenario.preset(t).limits(ORDERS)) for t in TASKS},
    )
    blocks = {}
    tables = {}
    row_defs = rows()
    for task in TASKS:
        for timing in TIMINGS:
            block = {}
            traces = [] if details else None
            for r in row_defs:
                case = r["cases"][task]
                if case is None:
                    continue
                preset, overrides = case
                block[r["key"]] = run_case(preset, overrides, r["method"], timing, traces)
            blocks[f"{task}/{timing}"] = block
            if traces:
                tables[f"{task}/{timing}"] = report.metrics_table_markdown(traces)
    meta["fd_resolution_reported"] = any(
        "resolution" in (o or {})
        for blk in blocks.values()
        for e in blk.values()
        if e["ok"]
        for o in e["finite_differences"]
    )
    result = dict(
        meta=meta,
        rows=[dict(key=r["key"], label=r["label"], method=r["method"]) for r in row_defs],
        blocks=blocks,
        gain_checks=run_gain_checks(),
        paper_dt_sweep=run_sweep(quick),
    )
    if details:
        result["metrics_tables"] = tables
    result["meta"]["runtime_s"] = time.perf_counter() - t0
    return result


def _bounds_text(limits) -> list:
    """rrnn.report.format_bound of every order of an rrnn.Limits."""
    return [report.format_bound(lo, hi) for lo, hi in zip(limits.lower, limits.upper)]


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


# ---------------------------------------------------------------------------- formatting
def _ratio(entry) -> str:
    """One order's max ratio: rrnn.report.format_ratio (a violation never reads as 1), bold
    when some sample is beyond the bound; n/a when the method has no state of that order."""
    if entry is None:
        return report.NOT_AVAILABLE
    s = report.format_ratio(entry["max_ratio"], entry["violations"], entry["unbounded"])
    return f"**{s}**" if entry["violations"] > 0 else s


def _ms(seconds: float) -> str:
    return f"{_n(1e3 * seconds)} ms"


def markdown(res: dict) -> str:
    m = res["meta"]
    H = _ms(m["fd_spacing_s"])
    na = report.NOT_AVAILABLE
    lines = []
    w = lines.append
    w(
        f"Reproduction table — {m['date_utc']}, rrnn {m['rrnn_version']}"
        + (f", commit {m['git_commit']} (+ working tree)" if m["git_commit"] else "")
        + f", {_n(m['runtime_s'])} s."
    )
    w("")
    fd_rule = (
        " (finite differences: plus their round-off floor `resolution`)"
        if m.get("fd_resolution_reported")
        else ""
    )
    w(
        f"q0 = ({', '.join(_n(x) for x in m['q0_rad'])}) rad (the model's home), tool point at q0 "
        "= "
        f"({', '.join(_n(x) for x in m['start_point_m'])}) m, λmax(J Jᵀ at q0) = "
        f"{_n(m['lambda_max_q0'])}; dt = {_ms(m['dt_s'])} unless stated; "
        f"**finite differences at H = {H}**; violation = beyond "
        f"bound·(1 + {_n(m['violation_tolerance_rel'])}){fd_rule}. "
        f"Bounds of orders 0..{ORDERS} (rad/s^k): circle {', '.join(m['bounds']['circle'])}; "
        f"square {', '.join(m['bounds']['square'])}. "
        f"Baselines: pseudoinverse K = {_n(m['pinv_gain'])} 1/s; RNN k = {_n(m['rnn_gain'])} 1/s, "
        f"ε = {_n(m['rnn_epsilon'])} s, κ = {_n(m['kappa'])} 1/s."
    )
    w("")
    w(
        "Cells of order k: max over joints and time of θ^(k)/bound, **states / finite "
        "differences** "
        f"({na}: the method has no state of that order). Bold: at least one sample beyond the "
        "bound "
        f"({_n(m['violation_tolerance_rel'])} relative tolerance). Numbers: rrnn.report "
        "(3 significant digits; a violated ratio never reads as 1)."
    )
    labels = {r["key"]: r["label"] for r in res["rows"]}

    # summary of errors
    w("")
    w("### Peak tool-point error (mm)")
    w("")
    keys = list(res["blocks"].keys())
    w("| row | " + " | ".join(k.replace("/", ", ") for k in keys) + " |")
    w("|---|" + "---:|" * len(keys))
    for r in res["rows"]:
        cells = []
        for k in keys:
            e = res["blocks"][k].get(r["key"])
            if e is None:
                cells.append(na)
            elif not e["ok"]:
                cells.append("diverged")
            else:
                ok = e["within_bounds_states"] and e["within_bounds_finite_differences"]
                cells.append(_n(e["max_error_mm"]) + ("" if ok else " ✗"))
        w(f"| {labels[r['key']]} | " + " | ".join(cells) + " |")
    w("")
    w("✗: some order beyond its bound (states or finite differences), see the blocks below.")

    # strict mode: the distance from the geometric path, the re-timing's lag, the filter
    w("")
    w("### Strict mode: contour error (mm) / end lag (s) / steps the filter acted")
    w("")
    w("| row | " + " | ".join(k.replace("/", ", ") for k in keys) + " |")
    w("|---|" + "---:|" * len(keys))
    for r in res["rows"]:
        if not r["key"].startswith("robust"):
            continue
        cells = []
        for k in keys:
            e = res["blocks"][k].get(r["key"])
            if e is None or not e["ok"]:
                cells.append(na if e is None else "diverged")
                continue
            ok = e["within_bounds_states"] and e["within_bounds_finite_differences"]
            cells.append(
                f"{_n(e['contour_error_mm'])} / {_n(e['end_lag_s'])} / "
                f"{e['filter_active_steps']}" + ("" if ok else " ✗")
            )
        w(f"| {labels[r['key']]} | " + " | ".join(cells) + " |")

    for k in keys:
        task, timing = k.split("/")
        w("")
        w(f"### {task}, {timing} timing (H = {H})")
        w("")
        w(
            "| row | run | max err (mm) | rms (mm) | "
            + " | ".join(f"θ^({i})" for i in range(ORDERS + 1))
            + " |"
        )
        w("|---|---|---:|---:|" + "---:|" * (ORDERS + 1))
        for r in res["rows"]:
            e = res["blocks"][k].get(r["key"])
            if e is None:
                continue
            if not e["ok"]:
                w(
                    f"| {labels[r['key']]} | | diverged ({e['error'][:60]}) | |"
                    + " |" * (ORDERS + 1)
                )
                continue
            cells = [
                f"{_ratio(st)} / {_ratio(fd)}"
                for st, fd in zip(e["states"], e["finite_differences"])
            ]
            w(
                f"| {labels[r['key']]} | {e['run']} | {_n(e['max_error_mm'])} | "
                f"{_n(e['rms_error_mm'])} | " + " | ".join(cells) + " |"
            )

    w("")
    w(
        f"### check_gains (linearised loop, λ ∈ [0, {_n(m['lambda_margin'])}·λmax(q0)] = "
        f"[0, {_n(m['lambda_margin'] * m['lambda_max_q0'])}], 64-point grid)"
    )
    w("")
    w(
        "| gain set | k1..k5 (1/s) | dt | verdict | max Re s (1/s) | inner loop max Re s (1/s) | "
        "spectral radius | inner spectral radius |"
    )
    w("|---|---|---:|---|---:|---:|---:|---:|")
    for g in res["gain_checks"]:
        verdict = (
            "stable"
            if g["stable"]
            else (
                "UNSTABLE ("
                + (
                    "discrete"
                    if g["continuous_stable"]
                    else "continuous"
                    if g["discrete_stable"]
                    else "both"
                )
                + ")"
            )
        )
        ks = ", ".join(_n(x) for x in g["gains"])
        # A spectral radius is a ratio to 1: beyond 1 (unstable) it never prints as 1.
        rho = report.format_ratio(g["spectral_radius"], int(g["spectral_radius"] > 1))
        rho_in = report.format_ratio(
            g["inner_spectral_radius"], int(g["inner_spectral_radius"] > 1)
        )
        w(
            f"| {g['label']} | {ks} | {_ms(g['dt_s'])} | {verdict} | "
            f"{_n(g['max_real_part'])} | {_n(g['inner_max_real_part'])} | {rho} | {rho_in} |"
        )

    w("")
    w("### Paper gains vs step size (smooth timing)")
    w("")
    w("| task | dt | spectral radius | max Re s (1/s) | max err (mm) | max θ̇/bound | max θ/bound |")
    w("|---|---:|---:|---:|---:|---:|---:|")
    for s in res["paper_dt_sweep"]:
        if s["simulated"] and s["run"]["ok"]:
            run = s["run"]
            err, vel, ang = (
                _n(run["max_error_mm"]),
                _ratio(run["states"][1]),
                _ratio(run["states"][0]),
            )
        elif s["simulated"]:
            err, vel, ang = "diverged", "", ""
        else:
            err, vel, ang = "(not run: --quick)", "", ""
        rho = report.format_ratio(s["spectral_radius"], int(s["spectral_radius"] > 1))
        w(
            f"| {s['task']} | {_ms(s['dt_s'])} | {rho} | {_n(s['max_real_part'])} | {err} | "
            f"{vel} | {ang} |"
        )

    for k, table in res.get("metrics_tables", {}).items():
        w("")
        w(f"### rrnn.report metrics table: {k.replace('/', ', ')}")
        w("")
        table = table.rstrip("\n")
        w("#### " + table[2:] if table.startswith("# ") else table)
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of Markdown")
    ap.add_argument(
        "--quick", action="store_true", help="skip the 10 µs simulations of the step-size sweep"
    )
    ap.add_argument(
        "--details",
        action="store_true",
        help="append rrnn.report.metrics_table_markdown of every task/timing block",
    )
    args = ap.parse_args(argv)
    res = run_all(quick=args.quick, details=args.details)
    if args.json:
        json.dump(
            res,
            sys.stdout,
            indent=1,
            default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o),
        )
        sys.stdout.write("\n")
    else:
        sys.stdout.write(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
