"""The one place numbers, ratios and labels of a run are formatted: the CLI summary, the
`metrics.md` table of `rrnn compare` and benchmarks/reproduce.py all use it. No matplotlib here,
so a text summary does not pay for importing it."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from rrnn import _core

METHOD_NAMES = {"rrnn": "RRNN", "pinv": "pseudoinverse", "rnn": "RNN"}
#: What a value that does not exist (an unbounded order's ratio, a method's missing state) shows.
NOT_AVAILABLE = "n/a"


#: The error a run counts as settled below (mm): the simulator's default settle_error.
SETTLED_MM = _core.SimulationOptions().settle_error * 1e3


def _g(x) -> str:
    return NOT_AVAILABLE if x is None else f"{x:.4g}"


def format_ratio(ratio: float | None, violations: int = 0, unbounded: bool = False) -> str:
    """max |θ^(k)|/bound as text: 3 significant digits, but a violated ratio never reads as 1
    or below (1.000763 → "1.0008"); "n/a" for an order without a bound, "inf" for a zero bound
    left."""
    if ratio is None:
        return NOT_AVAILABLE if unbounded else "inf"
    text = f"{ratio:.3g}"
    digits = 3
    while violations and float(text) <= 1.0 and digits < 17:
        digits += 1
        text = f"{ratio:.{digits}g}"
    return text


# ------------------------------------------------------------------------------- labels


def _paper_structure_only(trace) -> bool:
    """The RRNN in the paper's structure with gains that are not the paper's (those imply it)."""
    return (
        trace.method == "rrnn"
        and (trace.metrics or {}).get("structure") == "paper"
        and gains_kind(trace) != "paper"
    )


def _robust_not_strict(trace) -> bool:
    """The robust RRNN run with strict mode (the viability filter) turned off."""
    m = trace.metrics or {}
    return trace.method == "rrnn" and m.get("structure") == "robust" and m.get("strict") is False


def gains_kind(trace) -> str | None:
    """ "tuned", "paper" or "custom" for the RRNN; None for the baselines."""
    if trace.method != "rrnn":
        return None
    g = trace.scenario.gains if trace.scenario is not None else "custom"
    return g if isinstance(g, str) else "custom"


def is_unstable(trace) -> bool:
    """True if check_gains proved the run's gains unstable (it was run with allow_unstable)."""
    check = (trace.metrics or {}).get("gain_check")
    return bool(check) and check.get("stable") is False


def trace_label(trace) -> str:
    """A short human label: method, orders, gains, and UNSTABLE if check_gains says so."""
    name = METHOD_NAMES.get(trace.method, trace.method)
    if trace.method == "rrnn":
        label = f"{name} N={trace.orders}, {gains_kind(trace)} gains"
        if _paper_structure_only(trace):
            label += ", paper structure"
        if _robust_not_strict(trace):
            label += ", not strict"
    else:
        label = name
    if is_unstable(trace):
        label += " (UNSTABLE)"
    return label


def trace_stem(trace) -> str:
    """A file-name stem: <path>-<method>-N<orders>[-<gains>] (gains when not tuned)."""
    task = trace.scenario.path if trace.scenario is not None else "run"
    stem = f"{task}-{trace.method}-N{trace.orders}"
    if _paper_structure_only(trace):
        stem += "-paper-structure"
    if _robust_not_strict(trace):
        stem += "-no-strict"
    kind = gains_kind(trace)
    if kind not in (None, "tuned"):
        stem += f"-{kind}"
    return stem


def order_unit(k: int) -> str:
    return "rad" if k == 0 else ("rad/s" if k == 1 else f"rad/s^{k}")


def format_bound(lower, upper) -> str:
    """Bounds of one order over the joints, compactly: "±0.2", "[-0.1, 0.3]", "per joint",
    "none"."""
    lo = np.asarray([-math.inf if v is None else v for v in lower], dtype=float)
    hi = np.asarray([math.inf if v is None else v for v in upper], dtype=float)
    if np.all(np.isinf(lo)) and np.all(np.isinf(hi)):
        return "none"
    if np.all(lo == lo[0]) and np.all(hi == hi[0]):
        if lo[0] == -hi[0]:
            return f"±{hi[0]:g}"
        return f"[{lo[0]:g}, {hi[0]:g}]"
    return "per joint"


def fd_spacing(trace) -> float:
    """H (s) of the finite-difference metrics of the trace."""
    return float((trace.metrics or {})["fd_spacing_s"])


# ------------------------------------------------------------------------------- metrics


def _fmt(x, spec=".4g") -> str:
    return NOT_AVAILABLE if not _is_number(x) else format(x, spec)


def _largest(values):
    """(index, value) of the largest number in values (None entries are values that are not
    numbers); (None, None) if there is none."""
    best = None
    for i, v in enumerate(values or ()):
        if _is_number(v) and (best is None or v > best[1]):
            best = (i, v)
    return best or (None, None)


def _order_rows(trace) -> Iterable[dict]:
    """Per order: bound text, max |state| and ratio, max |FD| and ratio, violation counts."""
    for o in (trace.metrics or {}).get("per_order", []):
        row = {
            "order": o["order"],
            "name": o["name"],
            "unit": o["unit"],
            "bound": format_bound(o["lower"], o["upper"]),
        }
        for kind in ("states", "finite_differences"):
            s = o[kind]
            if s.get("available"):
                row[kind] = (
                    _largest(s.get("max_abs"))[1],
                    s.get("max_ratio"),
                    s.get("violations_total") or 0,
                    _largest(s.get("violation_time_s"))[1] or 0.0,
                )
            else:
                row[kind] = None
        yield row


def metrics_table_markdown(traces) -> str:
    """Markdown: a summary table (one row per trace) and a per-order table of max |θ^(k)|
    against its bound, for the states and for finite differences at H."""
    traces = list(traces) if isinstance(traces, (list, tuple)) else [traces]
    out = []
    if traces:
        s = traces[0].scenario
        if s is not None:
            out.append(
                f"# {s.path}: {traces[0].orders} orders, timing {s.timing}, "
                f"{s.duration:g} s, dt = {s.dt * 1e3:g} ms\n"
            )
    out.append(
        "Ratio = max over joints and time of θ^(k) / bound on its side; above 1 is a "
        "violation (**bold**). FD: finite differences of θ at spacing H.\n"
    )
    out.append(
        "| run | gains (1/s) | stable | max error (mm) | RMS error (mm) | "
        "within bounds (states) | within bounds (FD) |"
    )
    out.append("|---|---|---|---|---|---|---|")
    for tr in traces:
        m = tr.metrics or {}
        gains = m.get("gains")
        gtxt = NOT_AVAILABLE if not gains else ", ".join(f"{g:.4g}" for g in gains)
        check = m.get("gain_check")
        stable = NOT_AVAILABLE if not check else ("yes" if check.get("stable") else "**UNSTABLE**")
        out.append(
            f"| {trace_label(tr)} | {gtxt} | {stable} | {_mm(m.get('max_error_m'))} | "
            f"{_mm(m.get('rms_error_m'))} | "
            f"{_yes(m.get('within_bounds_states'))} | "
            f"{_yes(m.get('within_bounds_finite_differences'))} |"
        )
    out.append("")
    h = {f"{fd_spacing(tr) * 1e3:g} ms" for tr in traces}
    out.append(f"FD spacing H = {', '.join(sorted(h))}.\n")
    out.append(
        "| run | order | bound | max \\|state\\| | ratio | violations | max \\|FD\\| | "
        "ratio | violations |"
    )
    out.append("|---|---|---|---|---|---|---|---|---|")
    for tr in traces:
        for row in _order_rows(tr):
            cells = [trace_label(tr), f"{row['order']} {row['name']} ({row['unit']})", row["bound"]]
            for kind in ("states", "finite_differences"):
                v = row[kind]
                if v is None:
                    cells += [NOT_AVAILABLE] * 3
                    continue
                mx, ratio, nviol, _ = v
                rtxt = (
                    NOT_AVAILABLE
                    if mx is None
                    else format_ratio(ratio, nviol, unbounded=row["bound"] == "none")
                )
                if nviol:
                    rtxt = f"**{rtxt}**"
                cells += [_fmt(mx), rtxt, f"**{nviol}**" if nviol else "0"]
            out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def _mm(metres, spec=".4g") -> str:
    return NOT_AVAILABLE if not _is_number(metres) else format(metres * 1e3, spec)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def settle_mm(trace) -> float:
    """The error (mm) below which the run counts as settled: the scenario's settle_error option
    where it sets one, else the simulator's default."""
    options = trace.scenario.options if trace.scenario is not None else {}
    value = (options or {}).get("settle_error")
    return float(value) * 1e3 if _is_number(value) else SETTLED_MM


def settle_text(trace) -> str:
    """Whether and when the tool-point error settled below settle_mm(trace), as the metrics say:
    settle_time_s is when the error went below it for good, so a run whose final error is not
    below it (or is not a number) never settled, whatever settle_time_s holds."""
    m = trace.metrics or {}
    limit = settle_mm(trace)
    final, when, length = m.get("final_error_m"), m.get("settle_time_s"), m.get("duration_s")
    if not (
        _is_number(final)
        and final * 1e3 < limit
        and _is_number(when)
        and (not _is_number(length) or when < length)
    ):
        why = (
            "at or above it at the end" if _is_number(final) else "the final error is not a number"
        )
        return f"never settled below {limit:g} mm ({why})"
    if when == 0:
        return f"below {limit:g} mm throughout"
    return f"below {limit:g} mm from t = {when:.4g} s to the end"


def _yes(v) -> str:
    return NOT_AVAILABLE if v is None else ("yes" if v else "**no**")


def strict_line(m: dict) -> str:
    """Contour error, the governor's re-timing and the strict filter's activity of a run."""
    text = f"contour error (distance from the path): max {_mm(m.get('contour_error_m'))} mm"
    governor = m.get("governor")
    if governor is None:
        text += "; path at its own timing (no governor)"
    elif governor["identity"]:
        text += "; governor: the path's own timing needs no re-timing"
    else:
        text += (
            f"; governor: re-timed, end lag {m['end_lag_s']:.4g} s over "
            f"{governor['pieces']} rest-to-rest piece(s)"
        )
    if m.get("strict"):
        infeasible = m.get("filter_infeasible_steps", 0)
        text += f"; strict filter acted on {m['filter_active_steps']} step(s)" + (
            f", {infeasible} WITHOUT an admissible u" if infeasible else ""
        )
    elif m.get("method") == "rrnn" and m.get("structure") == "robust":
        text += "; strict mode off"
        # Off by default when an order has no bound: say which, or the run looks filtered.
        open_orders = [
            o["order"]
            for o in m.get("per_order", [])
            if 1 <= o["order"] <= (m.get("controller_orders") or 0)
            and not all(
                v is not None and math.isfinite(v) for v in list(o["lower"]) + list(o["upper"])
            )
        ]
        if open_orders:
            text += (
                f" (order{'s' if len(open_orders) > 1 else ''} "
                f"{', '.join(map(str, open_orders))} unbounded: the filter needs a bound "
                "on every order 1..N, e.g. from --limits)"
            )
    return text


def summary_text(trace, verbose: bool = False) -> str:
    """What a run did, first what a robotics engineer reads first: the headline, the tool-point
    error, the bounds table (max |θ^(k)| against its bound per order k, for the states and for
    finite differences at H, violations marked) and the verdict. `verbose` adds the controller's
    configuration, the gains, the pole and the tracking details (--json and the log hold them
    too)."""
    m = trace.metrics
    s = trace.scenario
    H = fd_spacing(trace)
    if s is not None:
        name = f" ({s.name})" if s.name != s.path else ""
        head = (
            f"{s.path}{name}, {trace_label(trace)}, timing {s.timing}, "
            f"{m['duration_s']:g} s at dt = {trace.dt * 1e3:g} ms"
        )
    else:
        head = f"{trace_label(trace)}, {m['duration_s']:g} s at dt = {trace.dt * 1e3:g} ms"
    lines = [
        head,
        f"tool-point error: max {_mm(m.get('max_error_m'))} mm, "
        f"RMS {_mm(m.get('rms_error_m'))} mm, "
        f"final {_mm(m.get('final_error_m'), '.3g')} mm, {settle_text(trace)}",
    ]
    lines += _bounds_table(trace, m, H)
    lines.append(strict_line(m))
    if verbose:
        lines += _details(trace, m, s)
    return "\n".join(lines)


def _details(trace, m: dict, s) -> list:
    """The --verbose lines: configuration, gains, seed, pole, relay share."""
    lines = [f"controller: {m['controller']}"]
    if m.get("gains"):
        check = m.get("gain_check") or {}
        verdict = "stable" if check.get("stable") else "UNSTABLE (run with allow unstable)"
        lines.append(
            "gains k1..k{} (1/s): {}  [check_gains: {}]".format(
                len(m["gains"]), ", ".join(f"{g:.4g}" for g in m["gains"]), verdict
            )
        )
    if m.get("seed") is not None:
        noisy = s is not None and s.noise > 0
        lines.append(
            f"seed: {m['seed']} ("
            + ("seeds the measurement noise)" if noisy else "nothing in this run is random)")
        )
    if m.get("pole"):
        pole = m["pole"]
        lines.append(
            f"structure {m.get('structure')}: every pole at -{pole['p']:.4g} 1/s "
            f"(bound by {pole['binding']}; p_lin {_g(pole['p_lin'])}, "
            f"p_max {_g(pole['p_max'])}, 0.1/dt {_g(pole['p_dt'])} 1/s)"
        )
    elif m.get("structure"):
        lines.append(f"structure {m['structure']}")
    relay = m.get("relay_fraction")
    lines.append(
        f"top-order command at its bound in "
        f"{_fmt(None if relay is None else relay * 100, '.3g')} % of the last 30 % of "
        "steps (near 100 %: a relay limit cycle; 0 when tracking)"
    )
    return lines


def _bounds_table(trace, m: dict, H: float) -> list:
    """Per order: bound, max |state| and max |FD| against it, and the verdict line."""
    lines = []
    fd_head = f"max |FD| (H={H * 1e3:g} ms)"
    rows = [("k", "variable", "unit", "bound", "max |state|", "/bound", fd_head, "/bound", "")]
    names = list(trace.robot.joint_names) if trace.robot is not None else []
    violated = []
    for o in m["per_order"]:
        bound = format_bound(o["lower"], o["upper"])
        cells = [str(o["order"]), o["name"], o["unit"], bound]
        flags = []
        for kind, tag in (("states", "states"), ("finite_differences", "FD")):
            st = o[kind]
            if not st.get("available"):
                cells += [NOT_AVAILABLE, ""]
                continue
            j, largest = _largest(st.get("max_abs"))
            joint = f" j{j + 1}" if j is not None and len(names) > 1 else ""
            cells.append(f"{_fmt(largest)}{joint}")
            violations = st.get("violations_total") or 0
            # No number to compare with the bound (no samples, or none finite): no ratio either.
            cells.append(
                NOT_AVAILABLE
                if largest is None
                else format_ratio(st.get("max_ratio"), violations, bound == "none")
            )
            if violations:
                flags.append(
                    f"{tag}: {violations} samples, "
                    f"{_fmt(_largest(st.get('violation_time_s'))[1], '.3g')} s"
                )
        if flags:
            violated.append(o["order"])
        cells.append(("<-- VIOLATED (" + "; ".join(flags) + ")") if flags else "")
        rows.append(tuple(cells))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]) - 1)]
    for r in rows:
        text = "  ".join(
            c.rjust(w) if i in (4, 5, 6, 7) else c.ljust(w)
            for i, (c, w) in enumerate(zip(r, widths))
        )
        lines.append((text + ("  " + r[-1] if r[-1] else "")).rstrip())
    if violated:
        lines.append(
            "BOUNDS VIOLATED at order(s) " + ", ".join(map(str, violated)) + " (/bound > 1)"
        )
    else:
        lines.append(f"all bounds met (states, and finite differences at H = {H * 1e3:g} ms)")
    return lines
