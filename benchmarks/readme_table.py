#!/usr/bin/env python3
"""One run, one Markdown table for the top-level README: every figure a ratio to a baseline timed
in the same run (plus the absolute median, for reference only), each target "met" / "not met".

    .venv/bin/python benchmarks/readme_table.py [BENCH_DIR] [--min-time 0.2] [--repetitions 3]

BENCH_DIR holds bench_kinematics and bench_controllers (default: build/me/cpp/benchmarks).
C++ rows: Google Benchmark JSON read from --benchmark_out, median of the repetitions, CPU time.
Python rows: CPU time (time.process_time) over loops, median of repeats. End-to-end rows: wall time
of whole processes (interpreter start included), median of --runs, in a temporary directory.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PY = Path(sys.executable)


def fmt(x: float) -> str:
    return f"{x:.3g}"


def fmt_time(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("µs", 1e-6), ("ns", 1e-9)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.3g} s"


def verdict(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


# ------------------------------------------------------------------------------ machine


def machine() -> str:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f'CPU "{model}", {cores} cores'


def load() -> str:
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


# ------------------------------------------------------------------------------ C++ benchmarks


def run_bench(
    binary: Path, pattern: str, min_time: str, reps: int, work: Path, counters: dict | None = None
) -> dict:
    """Median CPU time (s) per benchmark name (aggregates dropped). With `counters`, also the
    median of every user counter per name into counters[name][counter]."""
    out = work / (binary.name + ".json")
    cmd = [
        str(binary),
        f"--benchmark_filter={pattern}",
        f"--benchmark_min_time={min_time}",
        f"--benchmark_repetitions={reps}",
        "--benchmark_format=json",
        f"--benchmark_out={out}",
        "--benchmark_out_format=json",
        "--benchmark_report_aggregates_only=false",
    ]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    data = json.loads(out.read_text())
    times: dict[str, list[float]] = {}
    extra: dict[str, dict[str, list[float]]] = {}
    scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}
    standard = {
        "name",
        "family_index",
        "per_family_instance_index",
        "run_name",
        "run_type",
        "repetitions",
        "repetition_index",
        "threads",
        "iterations",
        "real_time",
        "cpu_time",
        "time_unit",
        "items_per_second",
        "bytes_per_second",
        "label",
        "error_occurred",
        "error_message",
        "aggregate_name",
        "aggregate_unit",
    }
    for b in data["benchmarks"]:
        if b.get("run_type", "iteration") != "iteration":
            continue
        name = b.get("run_name", b["name"])
        times.setdefault(name, []).append(b["cpu_time"] * scale[b.get("time_unit", "ns")])
        for key, value in b.items():
            if key not in standard and isinstance(value, (int, float)):
                extra.setdefault(name, {}).setdefault(key, []).append(float(value))
    if counters is not None:
        for name, cs in extra.items():
            counters[name] = {k: statistics.median(v) for k, v in cs.items()}
    return {k: statistics.median(v) for k, v in times.items()}


# ------------------------------------------------------------------------------ numpy cascade


class NumpyPaperCascade:
    """One paper-structure cascade step (Cascade<N>::step in cpp/include/rrnn/cascade.hpp), plain
    numpy, N orders, n joints; FK and Jacobian from rrnn's Robot (robot.forward_kinematics,
    robot.jacobian), everything else (targets, clamps, zero-order-hold integration, Kahan sum)
    here."""

    def __init__(self, robot, gains, limits, dt: float, kappa: float = 1.0, kinematics=None):
        self.robot = robot
        self.kin = kinematics  # NumpyKinematics, or None: rrnn's robot.forward_kinematics/jacobian
        self.k = np.asarray(gains, float)
        self.N = len(self.k)
        self.lower = np.array(limits.lower, float)  # (N+1, n)
        self.upper = np.array(limits.upper, float)
        self.kappa = kappa
        N = self.N
        p = np.ones(N + 1)
        for m in range(1, N + 1):
            p[m] = p[m - 1] * dt / m
        self.phi = np.zeros((N, N))
        self.gamma = np.zeros(N)
        for i in range(N):
            for j in range(i, N):
                self.phi[i, j] = p[j - i]
            self.gamma[i] = p[N - i]

    def step(self, r_d, x, comp):
        """x: (N+1, n) derivatives θ..θ^(N); comp: (n,) Kahan residuals. Returns the new pair."""
        N, k, lo_, hi_ = self.N, self.k, self.lower, self.upper
        q = x[0]
        if self.kin is None:
            e = self.robot.forward_kinematics(q)[:3, 3] - r_d
            drive = -k[0] * (self.robot.jacobian(q)[:3].T @ e)
        else:
            p, J = self.kin.position_jacobian(q)
            e = p - r_d
            drive = -k[0] * (J.T @ e)
        lo = np.minimum(np.maximum(lo_[1], self.kappa * (lo_[0] - q)), hi_[1])
        hi = np.maximum(np.minimum(hi_[1], self.kappa * (hi_[0] - q)), lo_[1])
        w = np.clip(drive, lo, hi)
        for i in range(1, N):
            w = np.clip(-k[i] * (x[i] - w), lo_[i + 1], hi_[i + 1])
        xs = x[:N]
        y = self.phi @ xs + np.outer(self.gamma, w)
        delta = self.gamma[0] * w + self.phi[0, 1:] @ xs[1:]
        t = q + (delta - comp)
        new_comp = (t - q) - (delta - comp)
        nxt = np.empty_like(x)
        nxt[0] = t
        nxt[1:N] = y[1:N]
        nxt[N] = w
        return nxt, new_comp


class NumpyKinematics:
    """Tip position and 3×n position Jacobian of a serial chain in plain numpy, from the robot's
    URDF (joint origins xyz/rpy, revolute axes; fixed joints folded in): the "numpy FK of your
    own" variant, so that the numpy step calls nothing of rrnn."""

    def __init__(self, robot):
        import xml.etree.ElementTree as ET

        root = ET.fromstring(robot.urdf)
        by_child = {j.find("child").get("link"): j for j in root.findall("joint")}
        chain, link = [], robot.tip_link
        while link != robot.base_link:
            j = by_child[link]
            chain.append(j)
            link = j.find("parent").get("link")
        chain.reverse()
        self.steps = []  # (4×4 origin, axis or None)
        for j in chain:
            o = j.find("origin")
            xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            T = np.eye(4)
            T[:3, :3] = self._rpy(*rpy)
            T[:3, 3] = xyz
            ax = j.find("axis")
            axis = None
            if j.get("type") in ("revolute", "continuous"):
                axis = np.array(
                    [float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()]
                )
                axis /= np.linalg.norm(axis)
            self.steps.append((T, axis))

    @staticmethod
    def _rpy(r, p, y):
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        return np.array(
            [
                [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                [-sp, cp * sr, cp * cr],
            ]
        )

    @staticmethod
    def _axis_angle(a, t):
        c, s = np.cos(t), np.sin(t)
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        return np.eye(3) + s * K + (1.0 - c) * (K @ K)

    def position_jacobian(self, q):
        T = np.eye(4)
        origins, axes = [], []
        i = 0
        for origin, axis in self.steps:
            T = T @ origin
            if axis is not None:
                origins.append(T[:3, 3].copy())
                axes.append(T[:3, :3] @ axis)
                R = np.eye(4)
                R[:3, :3] = self._axis_angle(axis, q[i])
                T = T @ R
                i += 1
        p = T[:3, 3]
        J = np.cross(np.array(axes), p - np.array(origins)).T
        return p, J


def cpu_per_call(fn, calls: int, repeats: int) -> float:
    per = []
    for _ in range(repeats):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        per.append((time.process_time() - t0) / calls)
    return statistics.median(per)


def python_steps(calls: int, repeats: int) -> dict:
    import rrnn

    robot = rrnn.Robot.iiwa14()
    limits = rrnn.Limits.symmetric(7, rrnn.paper.circle_bounds)
    config = rrnn.Rrnn(structure="paper", limits=limits)
    config.strict = False  # the paper structure has no viability filter
    ctrl = rrnn.make_controller(robot, config)
    gains = ctrl.info["gains"]
    r0 = robot.forward_kinematics(robot.home)[:3, 3]
    path = rrnn.Path.circle(r0, 0.15, 30.0, "smooth")
    dt = config.dt
    refs = [path.reference(i * dt, dt) for i in range(3000)]
    cas = NumpyPaperCascade(robot, gains, limits, dt, config.kappa)
    nkin = NumpyKinematics(robot)
    cas_np = NumpyPaperCascade(robot, gains, limits, dt, config.kappa, nkin)
    fk_err = 0.0
    for q in [robot.home, *np.random.default_rng(0).uniform(-2.0, 2.0, (5, 7))]:
        p, J = nkin.position_jacobian(q)
        fk_err = max(
            fk_err,
            float(np.max(np.abs(p - robot.forward_kinematics(q)[:3, 3]))),
            float(np.max(np.abs(J - robot.jacobian(q)[:3]))),
        )

    # Agreement check: 3 s of the circle, both from the home pose.
    state = ctrl.initial_state(robot.home)
    x = np.array(state.derivatives, float)
    comp = np.zeros(7)
    x2, comp2 = x.copy(), comp.copy()
    for ref in refs:
        ctrl.step(ref, state)
        x, comp = cas.step(np.asarray(ref.position), x, comp)
        x2, comp2 = cas_np.step(np.asarray(ref.position), x2, comp2)
    agree = float(np.max(np.abs(np.array(state.derivatives) - x)))
    agree2 = float(np.max(np.abs(np.array(state.derivatives) - x2)))
    agree2_q = float(np.max(np.abs(np.array(state.derivatives)[0] - x2[0])))

    # Timing: each steps along the circle from where the check ended (real states, wrapping).
    i = [0]

    def cpp_step():
        ctrl.step(refs[i[0] % 3000], state)
        i[0] += 1

    positions = [np.asarray(r.position) for r in refs]
    j = [0]
    sx = [x, comp]

    def np_step():
        sx[0], sx[1] = cas.step(positions[j[0] % 3000], sx[0], sx[1])
        j[0] += 1

    sx2 = [x2, comp2]

    def np_step2():
        sx2[0], sx2[1] = cas_np.step(positions[j[0] % 3000], sx2[0], sx2[1])
        j[0] += 1

    t_cpp = cpu_per_call(cpp_step, calls * 10, repeats)
    t_np = cpu_per_call(np_step, calls, repeats)
    t_np2 = cpu_per_call(np_step2, calls, repeats)
    return {
        "numpy": t_np,
        "numpy_fk": t_np2,
        "binding": t_cpp,
        "agree": agree,
        "agree_fk": agree2,
        "agree_fk_q": agree2_q,
        "fk_err": fk_err,
    }


# ------------------------------------------------------------------------------ end to end


def wall(cmd, runs: int, cwd: Path) -> float:
    """Median wall time (s) of `runs` runs of `cmd`, after one untimed run. Bytecode caching on
    (PYTHONDONTWRITEBYTECODE dropped), as a user's install has it: otherwise every run would
    compile each module edited since its cache was last written."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    ts = []
    for i in range(runs + 1):
        t0 = time.perf_counter()
        subprocess.run(
            cmd, cwd=cwd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env
        )
        if i:
            ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def end_to_end(runs: int, work: Path) -> dict:
    cli = PY.parent / "rrnn"
    mcap = work / "X.mcap"
    t_sim = wall(
        [str(cli), "simulate", "--path", "square", "--orders", "5", "--quiet", "--out", str(mcap)],
        runs,
        work,
    )
    size = mcap.stat().st_size
    t_nolog = wall(
        [str(PY), "-c", "import rrnn; rrnn.simulate(rrnn.Scenario.preset('square'))"], runs, work
    )
    (work / "plots").mkdir()
    t_plot = wall(
        [str(cli), "plot", str(mcap), "--out", str(work / "plots"), "--quiet"], runs, work
    )
    t_start = wall([str(PY), "-c", "pass"], runs, work)
    t_import = wall([str(PY), "-c", "import rrnn"], runs, work)
    import rrnn

    sim_s = float(rrnn.Scenario.preset("square").duration)  # s, simulated
    return {
        "sim": t_sim,
        "nolog": t_nolog,
        "plot": t_plot,
        "size": size,
        "sim_s": sim_s,
        "start": t_start,
        "import": t_import,
    }


def table(rows: list, e2e: dict | None, args, load_before: str, load_after: str) -> list:
    """The Markdown lines: the machine, then `rows` and the end-to-end rows."""
    steps_measured = bool(rows)
    if e2e is not None:
        rows.append(
            (
                "`rrnn simulate --path square --orders 5 --quiet --out X.mcap` (wall)",
                e2e["sim"],
                f"{fmt(e2e['sim'] / e2e['start'])} × bare `python -c pass`; "
                f"{fmt(e2e['sim'] / e2e['import'])} × `import rrnn`",
                "< 1 s",
                verdict(e2e["sim"] < 1.0),
            )
        )
        rows.append(
            (
                "`python -c \"import rrnn; rrnn.simulate(Scenario.preset('square'))\"` (wall)",
                e2e["nolog"],
                f"{fmt(e2e['nolog'] / e2e['start'])} × bare `python -c pass`; "
                f"{fmt(e2e['nolog'] / e2e['import'])} × `import rrnn`",
                "< 1 s",
                verdict(e2e["nolog"] < 1.0),
            )
        )
        rows.append(
            (
                "`rrnn plot X.mcap --out DIR --quiet` (wall)",
                e2e["plot"],
                f"{fmt(e2e['plot'] / e2e['start'])} × bare `python -c pass`; "
                f"{fmt(e2e['plot'] / e2e['import'])} × `import rrnn`; "
                f"{fmt(e2e['plot'] / e2e['sim'])} × the simulate run",
                "< 1 s",
                verdict(e2e["plot"] < 1.0),
            )
        )
        rows.append(
            (
                '`python -c pass` / `python -c "import rrnn"` — baselines',
                e2e["start"],
                f"import rrnn: {fmt_time(e2e['import'])}",
                "",
                "",
            )
        )
    out = []
    steps = (
        f"C++: Google Benchmark, median of {args.repetitions} repetitions, min time "
        f'{args.min_time} s, CPU time; "paired": BM_Paired, blocks of 256 steps and 256 '
        f"KDL FK + J interleaved in one binary, median per-pair ratio. Python steps: CPU "
        f"time, median of {args.repetitions} loops. "
    )
    out.append(
        f"**Machine:** {machine()}; load average (1/5/15 min) {load_before} before, "
        f"{load_after} after. "
        + (steps if steps_measured else "")
        + (
            f"End to end: wall time, median of {args.runs} runs, each command run once "
            "before, untimed, with bytecode caching on as in a user's install (the "
            "caches written, the file cache warm). "
            if e2e
            else ""
        )
        + "One run of `benchmarks/readme_table.py`; absolute times are for reference "
        "only."
    )
    out.append("")
    out.append("| measured | median | ratio (same run) | target | |")
    out.append("|---|---:|---|---|---|")
    for what, t, ratio, target, ok in rows:
        out.append(f"| {what} | {fmt_time(t)} | {ratio} | {target} | {ok} |")
    if e2e is not None:
        size, sim_s = e2e["size"], e2e["sim_s"]
        out.append(
            f"| MCAP log of the {sim_s:g} s square | {size / 1e6:.3g} MB | "
            f"{size / sim_s / 1e6:.3g} MB per simulated second | ≤ 10 MB | "
            f"{verdict(size <= 10e6)} |"
        )
    return out


# ------------------------------------------------------------------------------ main


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("bench_dir", nargs="?", default=str(ROOT / "build/me/cpp/benchmarks"))
    ap.add_argument("--min-time", default="0.2", help="--benchmark_min_time (s)")
    ap.add_argument("--repetitions", type=int, default=3)
    ap.add_argument("--runs", type=int, default=5, help="end-to-end runs (median)")
    ap.add_argument("--calls", type=int, default=2000, help="numpy steps per Python repeat")
    ap.add_argument(
        "--skip-end-to-end",
        action="store_true",
        help="only the C++ and Python step rows (no CLI runs, no log)",
    )
    ap.add_argument(
        "--end-to-end-only",
        action="store_true",
        help="only the CLI rows and the log size (no C++ build needed)",
    )
    args = ap.parse_args()
    if args.skip_end_to_end and args.end_to_end_only:
        ap.error("--skip-end-to-end and --end-to-end-only leave nothing to measure")
    bench = Path(args.bench_dir)

    load_before = load()
    with tempfile.TemporaryDirectory(prefix="rrnn-readme-") as tmp:
        work = Path(tmp)
        if args.end_to_end_only:
            e2e = end_to_end(args.runs, work)
            load_after = load()
            print("\n".join(table([], e2e, args, load_before, load_after)))
            return 0
        kin = run_bench(
            bench / "bench_kinematics",
            "BM_Kdl_FkJacobian/0$|BM_Rrnn_PositionJacobian<.*kAuto>/0$",
            args.min_time,
            args.repetitions,
            work,
        )
        paired: dict = {}
        ctl = run_bench(
            bench / "bench_controllers",
            "BM_Step_Pinv$|BM_Step_ProjectionRnn$|BM_Step_Rrnn/N:5/ff:[01]$|"
            "BM_Step_Robust/N:5$|BM_Kdl_FkJacobian$|BM_Paired/step:[0123]$",
            args.min_time,
            args.repetitions,
            work,
            paired,
        )
        kin_ctl = run_bench(
            bench / "bench_kinematics",
            "BM_Kdl_FkJacobian/0$",
            args.min_time,
            args.repetitions,
            work,
        )
        py = python_steps(args.calls, args.repetitions)
        e2e = None if args.skip_end_to_end else end_to_end(args.runs, work)
    load_after = load()

    kdl = kin["BM_Kdl_FkJacobian/0"]
    rj = next(v for k, v in kin.items() if k.startswith("BM_Rrnn_PositionJacobian"))
    kdl2 = kin_ctl["BM_Kdl_FkJacobian/0"]  # KDL FK + J timed again right after the controllers
    kdl3 = ctl["BM_Kdl_FkJacobian"]  # and inside bench_controllers, the steps' own binary
    kdl_c = statistics.median([kdl, kdl2, kdl3])
    pinv = ctl["BM_Step_Pinv"]
    step_ff0 = ctl["BM_Step_Rrnn/N:5/ff:0"]
    step_ff1 = ctl["BM_Step_Rrnn/N:5/ff:1"]
    robust = ctl["BM_Step_Robust/N:5"]
    # The step targets against KDL FK + J: BM_Paired, blocks of steps and of KDL FK + J
    # interleaved in one binary (median per-pair ratio), robust to the load changing between
    # two benchmarks; the absolute time is that benchmark's step_ns.
    pair = {k: paired[f"BM_Paired/step:{k}"] for k in (0, 1, 2, 3)}

    def paired_text(k: int) -> str:
        return f"{fmt(pair[k]['x_kdl'])} × KDL FK + J (paired; {fmt(ctl_time(k) / kdl_c)} unpaired)"

    def ctl_time(k: int) -> float:
        return (step_ff0, step_ff1, robust)[k]

    rows = []  # (what, median, ratio text, target, verdict)
    r1 = rj / kdl
    rows.append(
        (
            "rrnn FK + position Jacobian (iiwa)",
            rj,
            f"{fmt(r1)} × KDL FK + J",
            "≤ 0.2× KDL",
            verdict(r1 <= 0.2),
        )
    )
    rows.append(
        (
            "KDL FK + Jacobian (iiwa) — baseline",
            kdl_c,
            f"1 (runs: {fmt_time(kdl)}, {fmt_time(kdl2)}, {fmt_time(kdl3)} in the steps' binary)",
            "",
            "",
        )
    )
    rows.append(
        (
            "pseudoinverse step — baseline",
            pinv,
            f"1 × pinv; {fmt(pinv / kdl_c)} × KDL FK + J",
            "",
            "",
        )
    )
    rows.append(
        (
            "projection RNN step",
            ctl["BM_Step_ProjectionRnn"],
            f"{fmt(ctl['BM_Step_ProjectionRnn'] / pinv)} × pinv; "
            f"{fmt(ctl['BM_Step_ProjectionRnn'] / kdl_c)} × KDL FK + J",
            "",
            "",
        )
    )
    rows.append(
        (
            "RRNN paper step, N = 5, no feed-forward",
            step_ff0,
            f"{fmt(step_ff0 / pinv)} × pinv; {paired_text(0)}",
            "",
            "",
        )
    )
    r2 = pair[1]["x_kdl"]
    t2 = pair[1]["step_ns"] * 1e-9
    rows.append(
        (
            "RRNN paper step, N = 5, feed-forward (full step)",
            step_ff1,
            f"{fmt(step_ff1 / pinv)} × pinv; {paired_text(1)}",
            "≤ 0.5 µs; ≤ 0.2× KDL",
            f"{verdict(step_ff1 <= 0.5e-6 and t2 <= 0.5e-6)}; {verdict(r2 <= 0.2)}",
        )
    )
    rows.append(
        (
            "RRNN robust step (reference + cascade), N = 5",
            robust,
            f"{fmt(robust / pinv)} × pinv; {paired_text(2)}",
            "≤ 10 µs",
            verdict(robust <= 10e-6),
        )
    )
    strict_t = pair[3]["step_ns"] * 1e-9
    rows.append(
        (
            "RRNN robust step, strict mode (viability filter), N = 5",
            strict_t,
            f"{fmt(pair[3]['x_kdl'])} × KDL FK + J (paired; time from the paired blocks)",
            "",
            "",
        )
    )
    r3 = py["numpy"] / step_ff0
    rows.append(
        (
            "numpy paper step, N = 5 (FK, J from rrnn)",
            py["numpy"],
            f"{fmt(r3)} × the C++ step; {fmt(py['numpy'] / py['binding'])} × ctrl.step from Python",
            "≥ 500×",
            verdict(r3 >= 500),
        )
    )
    r3b = py["numpy_fk"] / step_ff0
    rows.append(
        (
            "numpy paper step, N = 5 (FK, J in numpy too)",
            py["numpy_fk"],
            f"{fmt(r3b)} × the C++ step; {fmt(py['numpy_fk'] / py['binding'])} × "
            f"ctrl.step from Python",
            "≥ 500×",
            verdict(r3b >= 500),
        )
    )
    rows.append(
        (
            "`ctrl.step(ref, state)` from Python, paper N = 5",
            py["binding"],
            f"{fmt(py['binding'] / step_ff0)} × the C++ step",
            "",
            "",
        )
    )
    rows.append(("C++ step alone (BM_Step_Rrnn/N:5/ff:0) — baseline", step_ff0, "1", "", ""))
    out = table(rows, e2e, args, load_before, load_after)
    out.append("")
    out.append(
        f"numpy step: FK and Jacobian from `robot.forward_kinematics` / `robot.jacobian` "
        f"(rrnn's C++ kinematics behind them, one binding call each); the targets, "
        f"clamps, zero-order-hold update and Kahan sum in numpy. It agrees with "
        f"`ctrl.step` to "
        f"{py['agree']:.2g} (max over the state θ..θ⁽⁵⁾, 3000 steps of the circle). "
        f'"FK, J in numpy too": the same step with the tip position and position '
        f"Jacobian computed in numpy from the URDF (matches rrnn's to {py['fk_err']:.2g} at "
        f"home and 5 random poses) agrees with `ctrl.step` to {py['agree_fk']:.2g} over all "
        f"orders and {py['agree_fk_q']:.2g} rad in θ: the paper cascade's gains (Π k ≈ "
        f"1e12) amplify round-off-level differences of the kinematics."
    )
    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
