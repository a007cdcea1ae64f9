#!/usr/bin/env python3
"""The planner's first part (issue 18 items 1 and 4), measured in one run: a smooth arc given as
a dense polyline, with its corners rounded (the default 1 mm tolerance) against the exact stops
of blend 0, and the paths the arm cannot follow, refused before the run.

Every case is the iiwa 14, N = 5, the paper's circle bounds, dt = 1 ms, the default strict
robust RRNN with its governor. The arc: 0.13 m (radius 65 mm, 2 rad) in the y-z plane through
the home tool point, over 6.7 s at its own (smooth) timing, sampled as n points.

Printed per case: the end lag (s) and its share of the path's duration, the contour error (m,
from the given polyline), the steps the filter acted, the largest state ratio over orders 0..5,
and the wall time of planning (the scenario's build) and of the run. The blend-0 arcs stop at
every sample; they are run only up to --exact-max points (300 points took 562 s of motion).
Refusals: the wall time from Scenario to the RrnnError, and the first words of its message.

    python benchmarks/planner.py [--points 20,200,300] [--exact-max 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import rrnn
from rrnn import _core


def arc(n: int, radius: float = 0.065, angle: float = 2.0) -> np.ndarray:
    phi = np.linspace(0.0, angle, n)
    return np.stack([np.zeros(n), radius * (np.cos(phi) - 1.0), radius * np.sin(phi)], axis=1)


def run_arc(n: int, blend):
    sc = rrnn.Scenario(
        name=f"arc{n}",
        path="waypoints",
        waypoints=arc(n),
        duration=6.7,
        bounds=tuple(_core.paper.circle_bounds),
        blend=blend,
    )
    label = f"arc n={n:<4} blend={'default' if blend is None else f'{blend * 1e3:g} mm':<8}"
    t0 = time.perf_counter()
    try:
        sc.build()
    except rrnn.RrnnError as exc:  # a stop-and-go plan past the cap is refused
        return f"{label} refused in {time.perf_counter() - t0:.2f} s: {str(exc)[16:170]}"
    plan_s = time.perf_counter() - t0
    t1 = time.perf_counter()
    m = rrnn.simulate(sc).metrics
    run_s = time.perf_counter() - t1
    worst = max(o["states"]["max_ratio"] for o in m["per_order"])
    return (
        f"{label} end lag {m['end_lag_s']:8.3f} s ({m['end_lag_s'] / sc.duration:6.1%} of 6.7 s)"
        f"  contour {m['contour_error_m'] * 1e3:.3g} mm  filter {m['filter_active_steps']}"
        f"  max ratio {worst:.3f}  plan {plan_s:.2f} s  run {run_s:.2f} s"
    )


def refusals():
    b = list(_core.paper.circle_bounds)
    tight = tuple([1.21] + b[1:])
    cases = {
        "circle, |θ| <= 1.21 rad": dict(path="circle", bounds=tight),
        "line across the base": dict(
            path="waypoints", waypoints=np.array([[-0.69, 0, 0]]), duration=10.0
        ),
        "line to the workspace's edge": dict(
            path="waypoints", waypoints=np.array([[0.5, 0, 0]]), duration=10.0
        ),
        "prismatic4.urdf line, sin2, 10 ms": dict(
            path="line", urdf="tests/fixtures/prismatic4.urdf", timing="sin2", dt=0.01
        ),
    }
    for name, fields in cases.items():
        t0 = time.perf_counter()
        try:
            rrnn.Scenario(name="x", **fields).build()
            print(f"{name:<36} NOT refused ({time.perf_counter() - t0:.2f} s)")
        except rrnn.RrnnError as exc:
            text = str(exc).replace("rrnn: governor: the path cannot be followed ", "")
            print(f"{name:<36} refused in {time.perf_counter() - t0:.3f} s: {text[:150]}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--points", default="20,200,300")
    ap.add_argument("--exact-max", type=int, default=20)
    args = ap.parse_args()
    for n in (int(x) for x in args.points.split(",")):
        print(run_arc(n, None), flush=True)
        if n <= args.exact_max:
            print(run_arc(n, 0.0), flush=True)
    refusals()


if __name__ == "__main__":
    main()
