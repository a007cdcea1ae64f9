#!/usr/bin/env python3
"""Throughput of `rrnn certify`: cases/s on 1 and 2 local workers and on a 2-worker Dask
`LocalCluster`, each as a ratio to the 1-worker rate measured in the same run (issue 9: a
benchmark runs 10⁶ cases). Also the viability-table build time per (N, h) those runs met, and
its share of the case work (what the bound-set pool is sized by).

Every mode runs the same seeded cases (the same summary, checked), so the ratios compare equal
work. 1 worker runs in this process; 2 workers are a spawn ProcessPoolExecutor; Dask is a
LocalCluster of 2 processes with 1 thread each.

Usage:
    .venv/bin/python benchmarks/certify_speed.py [--cases 1000000] [--seed 0]
        [--modes 1,2,dask] [--json]
At 10⁶ cases expect 30–60 min per mode (measured on 2 cores: 54.5 min on 1 worker, 31.8 on 2,
41.3 on Dask; docs/certify.md); --cases 3000 takes under a minute.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from rrnn import certify as cert


def _run(mode: str, tasks: list):
    t0 = time.perf_counter()
    if mode == "dask":
        import distributed

        with (
            distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            client.run(lambda: None)  # workers up before the clock starts
            t0 = time.perf_counter()
            results = cert.run_dask(tasks, client)
    else:
        results = cert.run_local(tasks, int(mode))
    return results, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=1_000_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", default="1,2,dask", help="comma list of 1, 2, dask")
    ap.add_argument("--json", action="store_true", help="also print the rows as JSON")
    args = ap.parse_args()
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    tasks = cert.plan(args.cases, args.seed)
    rows, summaries, builds = [], {}, {}
    for mode in modes:
        partials, elapsed = _run(mode, tasks)
        s = cert.summarize(partials, args.cases, args.seed, elapsed)
        summaries[mode] = {k: v for k, v in s.items() if k not in cert.TIMING_KEYS}
        for key, b in s["table_builds"].items():
            n, mean, worst = builds.get(key, (0, 0.0, 0.0))
            builds[key] = (
                n + b["builds"],
                (mean * n + b["mean_s"] * b["builds"]) / (n + b["builds"]),
                max(worst, b["max_s"]),
            )
        rows.append(
            {
                "mode": mode,
                "cases": s["cases"],
                "elapsed_s": elapsed,
                "cases_per_s": s["cases"] / elapsed,
                "violations": s["violations"],
                "table_build_share": s["table_build_s"] / max(s["run_s"], 1e-12),
            }
        )
    base = next((r["cases_per_s"] for r in rows if r["mode"] == "1"), rows[0]["cases_per_s"])
    baseline = "1 worker" if any(r["mode"] == "1" for r in rows) else rows[0]["mode"]
    same = len({json.dumps(v, sort_keys=True) for v in summaries.values()}) == 1
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(
        f"rrnn certify throughput: {args.cases} cases, seed {args.seed}, pool "
        f"{cert.pool_size(args.cases)} bound sets per (N, h); {platform.processor() or '?'}, "
        f"{os.cpu_count()} CPUs" + (f", load {load[0]:.1f}" if load else "")
    )
    print(f"every mode gave the same summary: {same}")
    print(
        "| mode | cases/s | ratio to " + baseline + " | elapsed (s) | table builds / case work "
        "| violations |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for r in rows:
        name = {
            "1": "1 local worker (in process)",
            "2": "2 local workers",
            "dask": "Dask LocalCluster, 2 workers",
        }.get(r["mode"], r["mode"])
        print(
            f"| {name} | {r['cases_per_s']:.1f} | {r['cases_per_s'] / base:.2f} | "
            f"{r['elapsed_s']:.1f} | {r['table_build_share'] * 100:.1f} % | "
            f"{r['violations']} |"
        )
    print(
        "\nviability table build per controller (7 joints, one table), s: mean / max "
        "(builds, all modes)"
    )
    print("| N | " + " | ".join(f"h = {h * 1e3:g} ms" for h in cert.STEPS_S) + " |")
    print("|---|" + "---:|" * len(cert.STEPS_S))
    for n in cert.ORDERS:
        cells = []
        for h in cert.STEPS_S:
            b = builds.get(f"N={n} h={h * 1e3:g}ms")
            cells.append(f"{b[1]:.3f} / {b[2]:.3f} ({b[0]})" if b else "–")
        print(f"| {n} | " + " | ".join(cells) + " |")
    if args.json:
        print(json.dumps({"rows": rows, "same_summary": same}, indent=2))
    return 0 if same and all(r["violations"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
