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

Only the public API is used: rrnn.Scenario, rrnn.simulate, rrnn.check_gains, rrnn.design_gains.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import rrnn
from rrnn import scenarios as _sc

ORDERS = 5
TASKS = ("circle", "square")
TIMINGS = ("smooth", "sin2")
DT = 1e-3            # s, default control step
DT_COARSE = 1e-2     # s, the coarse-step rows (gains designed for that step)
LOW_GAINS = (1.0, 2.0, 4.0, 8.0, 16.0)
#: The square's k1..k6 read as k1, k3..k6 (i.e. k2..k5 := 1500, 2000, 2500, 3000 × k1).
PAPER_SQUARE_ALT = (100.0, 1500 * 100.0, 2000 * 100.0, 2500 * 100.0, 3000 * 100.0)
SWEEP_DTS = (1e-5, 1e-4, 1e-3, 1e-2)


# ----------------------------------------------------------------------------------- rows
def _lambda_max() -> float:
    return rrnn.Scenario.preset("circle").lambda_max()


def rows() -> list:
    """Each row: key, label, method, and per task the preset name and overrides (None = skip)."""
    lam = _lambda_max()
    r15 = [float(x) for x in rrnn.design_gains(ORDERS, DT, 1.5, lam)]
    both = lambda **kw: {t: (t, dict(kw)) for t in TASKS}  # noqa: E731
    return [
        dict(key="paper", label="RRNN, paper gains (§5.1)", method="rrnn",
             cases={t: ("paper-" + t, dict(allow_unstable=True)) for t in TASKS}),
        dict(key="paper_alt", label="RRNN, paper square gains read k1,k3..k6", method="rrnn",
             cases={"circle": None,
                    "square": ("paper-square", dict(gains=list(PAPER_SQUARE_ALT),
                                                     allow_unstable=True))}),
        dict(key="tuned", label="RRNN, tuned (ratio 2)", method="rrnn", cases=both()),
        dict(key="tuned_ff", label="RRNN, tuned + feed-forward", method="rrnn",
             cases=both(feedforward=True)),
        dict(key="low_ff", label="RRNN, k = (1,2,4,8,16) + feed-forward", method="rrnn",
             cases=both(gains=list(LOW_GAINS), feedforward=True)),
        dict(key="ratio15", label="RRNN, ratio 1.5 (fails λ margin)", method="rrnn",
             cases=both(gains=r15, allow_unstable=True)),
        dict(key="tuned_10ms", label="RRNN, tuned, dt = 10 ms", method="rrnn",
             cases=both(dt=DT_COARSE)),
        dict(key="tuned_ff_10ms", label="RRNN, tuned + ff, dt = 10 ms", method="rrnn",
             cases=both(dt=DT_COARSE, feedforward=True)),
        dict(key="pinv", label="pseudoinverse, K = 100", method="pinv", cases=both()),
        dict(key="rnn", label="projection RNN (eq. 2–3)", method="rnn", cases=both()),
    ]


def gain_sets() -> list:
    """(label, gains, dt) for the check_gains table."""
    lam = _lambda_max()
    g = lambda ratio, dt: [float(x) for x in rrnn.design_gains(ORDERS, dt, ratio, lam)]  # noqa: E731
    return [
        ("paper circle k1..k5", list(_sc.PAPER_CIRCLE_GAINS), DT),
        ("paper square k1..k5 (our reading)", list(_sc.PAPER_SQUARE_GAINS), DT),
        ("paper square k1,k3..k6 (alternative)", list(PAPER_SQUARE_ALT), DT),
        ("tuned, ratio 2, dt = 1 ms (presets)", g(_sc.TUNED_RATIO, DT), DT),
        ("tuned, ratio 2, dt = 10 ms", g(_sc.TUNED_RATIO, DT_COARSE), DT_COARSE),
        ("ratio 1.5, dt = 1 ms (METHOD-NOTES §2)", g(1.5, DT), DT),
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
            entry = dict(max_ratio=s["max_ratio"], violations=s["violations_total"])
            if "resolution" in s:  # round-off floor of the finite differences (rad/s^k)
                entry["resolution"] = max(s["resolution"])
            out.append(entry)
    return out


def run_case(preset: str, overrides: dict, method: str, timing: str) -> dict:
    scenario = rrnn.Scenario.preset(preset, timing=timing, **overrides)
    t0 = time.perf_counter()
    try:
        tr = rrnn.simulate(scenario, method=method, orders=ORDERS)
    except (rrnn.RrnnError, ValueError) as exc:
        return dict(ok=False, error=str(exc), seconds=time.perf_counter() - t0)
    m = tr.metrics
    gc = m["gain_check"]
    return dict(
        ok=True,
        seconds=time.perf_counter() - t0,
        dt_s=m["dt_s"],
        fd_spacing_s=m["fd_spacing_s"],
        gains=m["gains"],
        feedforward=bool(scenario.feedforward),
        max_error_mm=1e3 * m["max_error_m"],
        rms_error_mm=1e3 * m["rms_error_m"],
        states=_order_summary(m["per_order"], "states"),
        finite_differences=_order_summary(m["per_order"], "finite_differences"),
        within_bounds_states=m["within_bounds_states"],
        within_bounds_finite_differences=m["within_bounds_finite_differences"],
        gain_check=None if gc is None else dict(
            stable=gc["stable"], max_real_part=gc["max_real_part"],
            spectral_radius=gc["spectral_radius"]),
    )


def run_gain_checks() -> list:
    lam_check = _sc.LAMBDA_MARGIN * _lambda_max()
    out = []
    for label, k, dt in gain_sets():
        r = dict(rrnn.check_gains(k, dt, lam_check))
        out.append(dict(label=label, gains=k, dt_s=dt, lambda_checked=lam_check,
                        stable=r["stable"], continuous_stable=r["continuous_stable"],
                        discrete_stable=r["discrete_stable"],
                        max_real_part=r["max_real_part"],
                        inner_max_real_part=r["inner_max_real_part"],
                        spectral_radius=r["spectral_radius"],
                        inner_spectral_radius=r["inner_spectral_radius"],
                        worst_lambda=r["worst_lambda"],
                        routh_sign_changes=r["routh_sign_changes"]))
    return out


def run_sweep(quick: bool) -> list:
    """The paper's gains at several step sizes (smooth timing): check_gains and a simulation."""
    lam_check = _sc.LAMBDA_MARGIN * _lambda_max()
    out = []
    for task in TASKS:
        for dt in SWEEP_DTS:
            s = rrnn.Scenario.preset("paper-" + task, dt=dt, allow_unstable=True)
            k = list(s.resolved_gains(ORDERS))
            r = dict(rrnn.check_gains(k, dt, lam_check))
            row = dict(task=task, dt_s=dt, spectral_radius=r["spectral_radius"],
                       max_real_part=r["max_real_part"], simulated=False)
            if not (quick and dt < 1e-4):
                res = run_case("paper-" + task, dict(dt=dt, allow_unstable=True), "rrnn",
                               "smooth")
                row.update(simulated=True, run=res)
            out.append(row)
    return out


def run_all(quick: bool = False) -> dict:
    t0 = time.perf_counter()
    s = rrnn.Scenario.preset("circle")
    meta = dict(
        date_utc=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        rrnn_version=rrnn.__version__,
        git_commit=_git_commit(),
        theta0_rad=[float(x) for x in s.theta0],
        start_point_m=[float(x) for x in s.start_position()],
        lambda_max_theta0=s.lambda_max(),
        lambda_margin=_sc.LAMBDA_MARGIN,
        tuned_ratio=_sc.TUNED_RATIO,
        dt_s=DT,
        fd_spacing_s=s.fd_spacing,
        violation_tolerance_rel=1e-9,
        pinv_gain=s.pinv_gain,
        rnn_gain=s.rnn_gain,
        rnn_epsilon=s.rnn_epsilon,
        kappa=s.kappa,
        bounds=dict(circle=list(_sc.PAPER_CIRCLE_BOUNDS), square=list(_sc.PAPER_SQUARE_BOUNDS)),
    )
    blocks = {}
    row_defs = rows()
    for task in TASKS:
        for timing in TIMINGS:
            block = {}
            for r in row_defs:
                case = r["cases"][task]
                if case is None:
                    continue
                preset, overrides = case
                block[r["key"]] = run_case(preset, overrides, r["method"], timing)
            blocks[f"{task}/{timing}"] = block
    meta["fd_resolution_reported"] = any(
        "resolution" in (o or {}) for blk in blocks.values() for e in blk.values() if e["ok"]
        for o in e["finite_differences"])
    result = dict(meta=meta,
                  rows=[dict(key=r["key"], label=r["label"], method=r["method"]) for r in row_defs],
                  blocks=blocks, gain_checks=run_gain_checks(), paper_dt_sweep=run_sweep(quick))
    result["meta"]["runtime_s"] = time.perf_counter() - t0
    return result


def _git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parent.parent
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


# ---------------------------------------------------------------------------- formatting
def _num(x, digits=3) -> str:
    if x is None:
        return "—"
    if isinstance(x, float) and not math.isfinite(x):
        return "∞" if x > 0 else "−∞"
    ax = abs(x)
    if ax != 0 and (ax >= 1e4 or ax < 1e-3):
        mant, exp = f"{x:.{digits - 1}e}".split("e")
        return f"{mant}e{int(exp)}"
    if ax >= 10 ** digits:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _near_one(r: float) -> str:
    """A ratio within 1e-2 of 1 (a bound that is active): 1, or 1 ± the excess."""
    if r == 1.0:
        return "1"
    d = r - 1.0
    return ("1+" if d > 0 else "1−") + f"{abs(d):.1e}".replace("e-0", "e-")


def _ratio(entry) -> str:
    if entry is None:
        return "—"
    r = entry["max_ratio"]
    s = _near_one(r) if r is not None and abs(r - 1.0) < 1e-2 else _num(r)
    return f"**{s}**" if entry["violations"] > 0 else s


def _err(x) -> str:
    if x >= 100:
        return f"{x:.0f}"
    return _num(x)


def markdown(res: dict) -> str:
    m = res["meta"]
    H_ms = 1e3 * m["fd_spacing_s"]
    lines = []
    w = lines.append
    w(f"Reproduction table — {m['date_utc']}, rrnn {m['rrnn_version']}"
      + (f", commit {m['git_commit']} (+ working tree)" if m["git_commit"] else "")
      + f", {m['runtime_s']:.0f} s.")
    w("")
    fd_rule = (" (finite differences: plus their round-off floor `resolution`)"
               if m.get("fd_resolution_reported") else "")
    w(f"θ0 = {m['theta0_rad']} rad, tool point at θ0 = "
      f"({', '.join(f'{x:.4f}' for x in m['start_point_m'])}) m, λmax(J Jᵀ at θ0) = "
      f"{m['lambda_max_theta0']:.4f}; dt = {1e3 * m['dt_s']:g} ms unless stated; "
      f"**finite differences at H = {H_ms:g} ms**; violation = beyond bound·(1 + 1e-9)"
      f"{fd_rule}. "
      f"Bounds of orders 0..5: circle ±{m['bounds']['circle']}, square ±{m['bounds']['square']}. "
      f"Baselines: pseudoinverse K = {m['pinv_gain']:g} 1/s; RNN k = {m['rnn_gain']:g}, "
      f"ε = {m['rnn_epsilon']:g} s, κ = {m['kappa']:g} 1/s.")
    w("")
    w("Cells of order k: max over joints and time of θ^(k)/bound, **states / finite differences** "
      "(— : the method has no state of that order). Bold: at least one sample beyond the bound "
      "(1e-9 relative tolerance).")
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
                cells.append("—")
            elif not e["ok"]:
                cells.append("diverged")
            else:
                ok = e["within_bounds_states"] and e["within_bounds_finite_differences"]
                cells.append(_err(e["max_error_mm"]) + ("" if ok else " ✗"))
        w(f"| {labels[r['key']]} | " + " | ".join(cells) + " |")
    w("")
    w("✗: some order beyond its bound (states or finite differences), see the blocks below.")

    for k in keys:
        task, timing = k.split("/")
        w("")
        w(f"### {task}, {timing} timing (H = {H_ms:g} ms)")
        w("")
        w("| row | max err (mm) | rms (mm) | " + " | ".join(f"θ^({i})" for i in range(ORDERS + 1))
          + " |")
        w("|---|---:|---:|" + "---:|" * (ORDERS + 1))
        for r in res["rows"]:
            e = res["blocks"][k].get(r["key"])
            if e is None:
                continue
            if not e["ok"]:
                w(f"| {labels[r['key']]} | diverged ({e['error'][:60]}) | |"
                  + " |" * (ORDERS + 1))
                continue
            cells = [f"{_ratio(st)} / {_ratio(fd)}"
                     for st, fd in zip(e["states"], e["finite_differences"])]
            w(f"| {labels[r['key']]} | {_err(e['max_error_mm'])} | {_err(e['rms_error_mm'])} | "
              + " | ".join(cells) + " |")

    w("")
    w(f"### check_gains (linearised loop, λ ∈ [0, {m['lambda_margin']:g}·λmax(θ0)] = "
      f"[0, {m['lambda_margin'] * m['lambda_max_theta0']:.4f}], 64-point grid)")
    w("")
    w("| gain set | k1..k5 (1/s) | dt | verdict | max Re s (1/s) | inner loop max Re s (1/s) | "
      "spectral radius | inner spectral radius |")
    w("|---|---|---:|---|---:|---:|---:|---:|")
    for g in res["gain_checks"]:
        verdict = "stable" if g["stable"] else (
            "UNSTABLE (" + ("discrete" if g["continuous_stable"] else
                            "continuous" if g["discrete_stable"] else "both") + ")")
        ks = ", ".join(_num(x, 4) for x in g["gains"])
        w(f"| {g['label']} | {ks} | {1e3 * g['dt_s']:g} ms | {verdict} | "
          f"{g['max_real_part']:+.5g} | {g['inner_max_real_part']:+.5g} | "
          f"{_num(g['spectral_radius'], 7)} | {_num(g['inner_spectral_radius'], 4)} |")

    w("")
    w("### Paper gains vs step size (smooth timing)")
    w("")
    w("| task | dt | spectral radius | max Re s (1/s) | max err (mm) | max θ̇/bound | "
      "max θ/bound |")
    w("|---|---:|---:|---:|---:|---:|---:|")
    for s in res["paper_dt_sweep"]:
        if s["simulated"] and s["run"]["ok"]:
            run = s["run"]
            err, vel, ang = (_err(run["max_error_mm"]), _num(run["states"][1]["max_ratio"]),
                             _num(run["states"][0]["max_ratio"]))
        elif s["simulated"]:
            err, vel, ang = "diverged", "", ""
        else:
            err, vel, ang = "(not run: --quick)", "", ""
        w(f"| {s['task']} | {1e3 * s['dt_s']:g} ms | {_num(s['spectral_radius'], 4)} | "
          f"{s['max_real_part']:+.5g} | {err} | {vel} | {ang} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print JSON instead of Markdown")
    ap.add_argument("--quick", action="store_true",
                    help="skip the 10 µs simulations of the step-size sweep")
    args = ap.parse_args(argv)
    res = run_all(quick=args.quick)
    if args.json:
        json.dump(res, sys.stdout, indent=1, default=lambda o: o.tolist()
                  if isinstance(o, np.ndarray) else str(o))
        sys.stdout.write("\n")
    else:
        sys.stdout.write(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
