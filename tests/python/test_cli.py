"""The `rrnn` command line: every command, every bad input, and one real subprocess run."""

import io
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import rrnn
from rrnn import files, limits_file, log, progress
from rrnn.cli import main
from rrnn.scenarios import SECONDS_PER_METRE, Scenario

PNG = b"\x89PNG\r\n\x1a\n"
#: A short, feasible task for tests that need a run but not the paper's: a 2 cm line in 2 s.
QUICK = ["--path", "line", "--size", "0.02", "--duration", "2"]


def invoke(args, cwd=None):
    runner = CliRunner()
    if cwd is None:
        return runner.invoke(main, args, prog_name="rrnn")
    old = os.getcwd()
    os.chdir(cwd)
    try:
        return runner.invoke(main, args, prog_name="rrnn")
    finally:
        os.chdir(old)


def ran(out) -> int:
    """simulate's exit code for the run logged at `out`: 0 every bound held, 1 some bound
    (states or finite differences) violated."""
    m = log.read(out).metrics
    return 0 if m["within_bounds_states"] and m["within_bounds_finite_differences"] else 1


def assert_png(path, min_kb=20):
    data = Path(path).read_bytes()
    assert data[:8] == PNG, path
    assert len(data) > min_kb * 1024, (path, len(data))


# ------------------------------------------------------------------- one real subprocess run


@pytest.fixture(scope="module")
def square_log(tmp_path_factory):
    """`rrnn simulate --path square --orders 5` run by the installed entry point in a tmp dir."""
    work = tmp_path_factory.mktemp("square")
    exe = Path(sys.executable).with_name("rrnn")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rrnn.cli"]
    proc = subprocess.run(
        cmd + ["simulate", "--path", "square", "--orders", "5"],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=300,
    )
    return work, proc


def test_real_run_writes_the_default_log_and_prints_the_summary(square_log):
    work, proc = square_log
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in work.iterdir()) == ["square-rrnn-N5.mcap"]
    out = proc.stdout
    assert "tool-point error: max" in out and "mm, RMS" in out
    for k, name in enumerate(["angle", "velocity", "acceleration", "jerk", "snap", "crackle"]):
        assert any(line.startswith(f"{k}  {name}") for line in out.splitlines()), out
    assert "max |FD| (H=10 ms)" in out and "±0.15" in out and "rad/s^5" in out
    assert "all bounds met" in out and "VIOLATED" not in out
    assert "Traceback" not in proc.stderr
    assert "wrote square-rrnn-N5.mcap" in proc.stderr  # status on stderr, not stdout
    assert "\r" not in proc.stderr  # not a terminal: no progress indicator


def test_plot_from_the_log_written_by_simulate(square_log, tmp_path):
    work, proc = square_log
    assert proc.returncode == 0, proc.stderr
    result = invoke(["plot", str(work / "square-rrnn-N5.mcap"), "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["joints-square-rrnn-N5.png", "tracking-square-rrnn-N5.png"]
    for name in names:
        assert_png(tmp_path / name)
    # The summary printed from the log is the one printed by the run.
    assert "tool-point error: max" in result.stdout
    table = [line for line in proc.stdout.splitlines() if line[:1].isdigit()]
    assert table and all(line in result.stdout for line in table)


# -------------------------------------------------------------------------------- --json


def test_json_equals_the_python_api(tmp_path):
    result = invoke(
        [
            "simulate",
            "--path",
            "square",
            "--orders",
            "5",
            "--json",
            "--log-rate",
            "10",
            "--out",
            str(tmp_path / "sq.mcap"),
        ]
    )
    assert result.exit_code == 0, result.stderr
    got = json.loads(result.stdout)  # stdout holds the JSON object and nothing else
    assert isinstance(got, dict)
    want = rrnn.simulate(Scenario.preset("square", method="rrnn", orders=5)).metrics
    assert got == json.loads(json.dumps(want))  # exactly: every float round-trips
    assert got["per_order"][3]["states"]["max_abs"] == want["per_order"][3]["states"]["max_abs"]
    assert (tmp_path / "sq.mcap").is_file()


def test_json_of_a_baseline_and_the_seed_is_recorded(tmp_path):
    out = tmp_path / "p.mcap"
    result = invoke(
        ["simulate", *QUICK, "--method", "pinv", "--json", "--seed", "7", "--out", str(out)]
    )
    # The pseudoinverse knows no bounds: it violates some, so the run ends with exit code 1.
    assert result.exit_code == ran(out) == 1, result.stderr
    got = json.loads(result.stdout)
    assert got["method"] == "pinv" and got["seed"] == 7 and got["gains"] is None
    assert got["per_order"][2]["states"] == {"available": False}
    assert log.read(out).metrics["seed"] == 7


# ------------------------------------------------------------------------- other options


def test_quiet_prints_nothing(tmp_path):
    result = invoke(["simulate", *QUICK, "--quiet", "--out", str(tmp_path / "q.mcap")])
    assert result.exit_code == 0, result.stderr
    assert result.stdout == "" and result.stderr == ""
    assert (tmp_path / "q.mcap").is_file()


def test_default_output_name_in_the_current_directory(tmp_path):
    result = invoke(["simulate", *QUICK, "--method", "rnn", "--orders", "3", "-q"], cwd=tmp_path)
    # The name carries what sets the run apart from the plain line run: its size and duration.
    assert [p.name for p in tmp_path.iterdir()] == ["line-rnn-N3-0.02m-2s.mcap"]
    assert result.exit_code == ran(tmp_path / "line-rnn-N3-0.02m-2s.mcap"), result.stderr


def test_default_names_of_runs_that_differ_in_gains_differ(tmp_path):
    for gains in (None, "paper", "0.2,0.5,1,2,5", "0.2,0.5,1,2,6"):
        args = ["simulate", *QUICK, "-q"] + (
            ["--gains", gains, "--allow-unstable"] if gains else []
        )
        result = invoke(args, cwd=tmp_path)
        assert result.exit_code in (0, 1), result.stderr
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 4, names
    assert "line-rrnn-N5-0.02m-2s.mcap" in names and "line-rrnn-N5-paper-0.02m-2s.mcap" in names
    assert sum(n.startswith("line-rrnn-N5-gains-") for n in names) == 2


def test_figures_and_log_rate(tmp_path):
    out = tmp_path / "run.mcap"
    result = invoke(
        [
            "simulate",
            *QUICK,
            "--method",
            "pinv",
            "--figures",
            str(tmp_path),
            "--log-rate",
            "100",
            "--out",
            str(out),
        ]
    )
    assert result.exit_code == ran(out), result.stderr
    assert_png(tmp_path / "tracking-line-pinv-N5.png")
    assert_png(tmp_path / "joints-line-pinv-N5.png")
    trace = log.read(out)
    assert len(trace.t) == 200 and trace.t[1] - trace.t[0] == pytest.approx(0.01)
    assert f"wrote {tmp_path / 'joints-line-pinv-N5.png'}" in result.stderr


def test_options_reach_the_scenario(tmp_path):
    out = tmp_path / "o.mcap"
    result = invoke(
        [
            "simulate",
            "--path",
            "circle",
            "--size",
            "0.01",
            "--duration",
            "1.5",
            "--timing",
            "sin2",
            "--feedforward",
            "--dt",
            "0.002",
            "--fd-spacing",
            "0.02",
            "--orders",
            "3",
            "--gains",
            "tuned",
            "--out",
            str(out),
            "--json",
            "-q",
        ]
    )
    assert result.exit_code == 0, result.stderr
    m = json.loads(result.stdout)
    # --duration is the path's; the governor's re-timing (sin2 starts with an acceleration jump)
    # makes the run longer by exactly its end lag.
    assert m["dt_s"] == 0.002 and m["fd_spacing_s"] == 0.02 and m["end_lag_s"] > 0
    assert m["duration_s"] == pytest.approx(1.5 + m["end_lag_s"], abs=0.002)
    assert "feedforward=true" in m["controller"] and m["orders"] == 3
    s = log.read(out).scenario
    assert (s.path, s.size, s.timing, s.controller["feedforward"], s.duration) == (
        "circle",
        0.01,
        "sin2",
        True,
        1.5,
    )


def test_explicit_gains(tmp_path):
    result = invoke(
        [
            "simulate",
            *QUICK,
            "--orders",
            "2",
            "--gains",
            "40, 100",
            "--json",
            "-q",
            "--out",
            str(tmp_path / "g.mcap"),
        ]
    )
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["gains"] == [40.0, 100.0]


def test_unstable_gains_run_with_allow_unstable(tmp_path):
    result = invoke(
        [
            "simulate",
            "--path",
            "square",
            "--gains",
            "paper",
            "--allow-unstable",
            "--duration",
            "1",
            "--verbose",
            "--out",
            str(tmp_path / "u.mcap"),
        ]
    )
    assert result.exit_code == ran(tmp_path / "u.mcap") == 1, result.stderr
    assert "paper gains (UNSTABLE)" in result.stdout
    assert "check_gains: UNSTABLE" in result.stdout  # a --verbose line


def test_summary_marks_violations(tmp_path):
    # The pseudoinverse with a constant-speed time law jumps in velocity at the start.
    result = invoke(
        [
            "simulate",
            *QUICK,
            "--timing",
            "const",
            "--method",
            "pinv",
            "--out",
            str(tmp_path / "v.mcap"),
        ]
    )
    assert result.exit_code == 1, result.stderr  # ran, and a bound was violated
    lines = result.stdout.splitlines()
    accel = next(line for line in lines if line.startswith("2  acceleration"))
    assert "<-- VIOLATED (FD:" in accel
    assert "BOUNDS VIOLATED at order(s) 2" in result.stdout


def test_summary_says_why_strict_mode_is_off_by_default(tmp_path):
    # The preset bounds orders 0..5 only, so N = 7 runs without the filter unless asked: the
    # summary names the unbounded orders; with every order bounded it stays on.
    result = invoke(["simulate", *QUICK, "-N", "7", "--out", str(tmp_path / "a.mcap")])
    assert result.exit_code == ran(tmp_path / "a.mcap"), result.stderr
    assert "strict mode off (orders 6, 7 unbounded: the filter needs a bound" in result.stdout
    result = invoke(["simulate", *QUICK, "--no-strict", "--out", str(tmp_path / "b.mcap")])
    assert result.exit_code == ran(tmp_path / "b.mcap"), result.stderr
    assert "strict mode off\n" in result.stdout and "unbounded" not in result.stdout
    result = invoke(["simulate", *QUICK, "--out", str(tmp_path / "c.mcap")])
    assert result.exit_code == 0, result.stderr
    assert "strict filter acted on" in result.stdout and "strict mode off" not in result.stdout


def test_limits_yaml_and_json(tmp_path):
    yaml_file = tmp_path / "lim.yaml"
    yaml_file.write_text(
        "orders:\n  0: 2.0\n  1: [0.2, 0.2, 0.2, 0.2, 0.3, 0.3, 0.3]\n"
        "  2: {lower: -0.1, upper: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.2]}\n"
        "  3: null\n"
    )
    json_file = tmp_path / "lim.json"
    json_file.write_text(json.dumps([2.0, 0.25, 0.5]))
    for f, upper1 in ((yaml_file, [0.2] * 4 + [0.3] * 3), (json_file, [0.25] * 7)):
        result = invoke(
            [
                "simulate",
                *QUICK,
                "--orders",
                "3",
                "--limits",
                str(f),
                "--json",
                "-q",
                "--out",
                str(tmp_path / "l.mcap"),
            ]
        )
        assert result.exit_code == 0, result.stderr
        per_order = json.loads(result.stdout)["per_order"]
        assert per_order[1]["upper"] == upper1
        assert per_order[3]["upper"] == [None] * 7  # unbounded
    assert per_order[2]["lower"] == [-0.5] * 7


def test_waypoints_file(tmp_path):
    csv = tmp_path / "wp.csv"
    csv.write_text("x,y,z\n# a comment\n0, 0.01, 0\n\n0, 0.01, 0.01\n")
    out = tmp_path / "w.mcap"
    result = invoke(
        ["simulate", "--waypoints", str(csv), "--orders", "3", "--out", str(out), "--json", "-q"]
    )
    assert result.exit_code == 0, result.stderr
    m = json.loads(result.stdout)
    # The path takes SECONDS_PER_METRE per metre; the run adds the governor's end lag.
    assert m["duration_s"] == pytest.approx(0.02 * SECONDS_PER_METRE + m["end_lag_s"], abs=2e-3)
    s = log.read(out).scenario
    assert s.path == "waypoints" and s.duration == pytest.approx(0.02 * SECONDS_PER_METRE)
    np.testing.assert_array_equal(s.waypoints, [[0, 0.01, 0], [0, 0.01, 0.01]])


def test_orders_are_recorded_in_the_logged_scenario(tmp_path):
    """-N reaches the scenario in the log: re-running it runs the same N = 3 cascade."""
    out = tmp_path / "x.mcap"
    result = invoke(["simulate", "-N", "3", "--out", str(out), "-q"])
    assert result.exit_code == 0, result.stderr
    logged = log.read(out)
    assert logged.scenario.orders == 3
    again = rrnn.simulate(logged.scenario)
    assert again.metrics["controller_orders"] == 3 and again.metrics["orders"] == 3
    assert again.metrics["max_error_m"] == logged.metrics["max_error_m"]  # the same run


ARM6 = Path(__file__).resolve().parents[1] / "fixtures" / "arm6.urdf"


def test_simulate_a_six_joint_arm_from_its_urdf(tmp_path):
    """--urdf/--tip: a 6-joint arm from its home pose (the URDF's rrnn:home comment), bounds
    from --limits that the home holds (|q| <= 1.57 rad at home, bound 2 rad)."""
    home = np.array([0, -1.2, 1.5, -0.3, 1.57, 0])
    limits = tmp_path / "arm6.yaml"
    limits.write_text("orders: {0: 2.0, 1: 0.2, 2: 0.1, 3: 0.1, 4: 0.2, 5: 0.2}\n")
    assert np.all(np.abs(home) < 2.0)
    out = tmp_path / "arm6.mcap"
    result = invoke(
        [
            "simulate",
            "--urdf",
            str(ARM6),
            "--tip",
            "tool0",
            "--path",
            "circle",
            "--size",
            "0.05",
            "--limits",
            str(limits),
            "--out",
            str(out),
        ]
    )
    assert result.exit_code == 0, result.stderr
    assert "all bounds met" in result.stdout and "VIOLATED" not in result.stdout
    trace = log.read(out)
    assert trace.robot.n_joints == 6 and trace.robot.tip_link == "tool0"
    np.testing.assert_allclose(trace.q[0], home)  # started at the model's home
    np.testing.assert_allclose(rrnn.Robot.from_urdf(str(ARM6), tip="tool0").home, home)
    m = trace.metrics
    assert m["within_bounds_states"] and m["within_bounds_finite_differences"]
    assert m["controller_orders"] == 5
    assert all(
        o["upper"] == [b] * 6 for o, b in zip(m["per_order"], (2.0, 0.2, 0.1, 0.1, 0.2, 0.2))
    )
    assert m["max_error_m"] < 0.01


# ----------------------------------------------------------------------------- compare


@pytest.mark.slow
def test_compare_writes_the_figures_and_the_table(tmp_path):
    result = invoke(["compare", "--path", "circle", "--duration", "3", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [
        "joints-circle-pinv-N5.png",
        "joints-circle-rnn-N5.png",
        "joints-circle-rrnn-N5-no-strict.png",
        "joints-circle-rrnn-N5-paper-structure.png",
        "joints-circle-rrnn-N5-paper.png",
        "joints-circle-rrnn-N5.png",
        "metrics.md",
        "tracking-circle.png",
    ]
    for name in names[:-2] + names[-1:]:
        assert_png(tmp_path / name)
    md = (tmp_path / "metrics.md").read_text()
    assert "| RRNN N=5, paper gains (UNSTABLE) |" in md and "**UNSTABLE**" in md
    for label in (
        "RRNN N=5, tuned gains",
        "RRNN N=5, tuned gains, not strict",
        "RRNN N=5, tuned gains, paper structure",
        "pseudoinverse",
        "RNN",
    ):
        assert f"| {label} |" in md
    assert "UNSTABLE" in result.stdout
    rows = [line for line in result.stdout.splitlines() if "max error" in line]
    assert len(rows) == 6
    # One column for every label, the longest ("…, paper structure") included.
    assert len({line.index(" max error") for line in rows}) == 1, rows


def test_compare_skips_the_paper_gains_for_other_orders(tmp_path):
    result = invoke(
        [
            "compare",
            "--path",
            "square",
            "--orders",
            "2",
            "--duration",
            "2",
            "--timing",
            "sin2",
            "--out",
            str(tmp_path),
            "-q",
        ]
    )
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    md = (tmp_path / "metrics.md").read_text()
    assert "skipped (the paper gives gains for N = 5, not 2)" in md
    assert not (tmp_path / "joints-square-rrnn-N2-paper.png").exists()
    assert (tmp_path / "joints-square-rnn-N2.png").exists()


# -------------------------------------------------------------------------------- info


def test_info_prints_the_robot_and_the_default_scenario():
    result = invoke(["info"])
    assert result.exit_code == 0, result.output
    assert "iiwa_joint_7" in result.output
    assert "tip at q0 (m)" in result.output
    assert "default scenario (rrnn simulate): path circle, radius 0.15 m" in result.output
    assert "±0.2 rad/s, ±0.1 rad/s^2" in result.output
    assert "tuned gains k1..k5 (1/s)" in result.output and "stable by check_gains" in result.output


def test_info_bad_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot")
    result = invoke(["info", "--urdf", str(bad)])
    assert result.exit_code == 2
    assert "bad.urdf" in result.stderr and "Traceback" not in result.output
    assert len(result.stderr.strip().splitlines()) == 1


# ------------------------------------------------------------------------------- help


@pytest.mark.parametrize(
    "command, needles",
    [
        ([], ["simulate", "compare", "plot", "info", "rad/s^k", "mm", "1/s"]),
        (
            ["simulate"],
            [
                "in s",
                "1 ms",
                "in m",
                "(mm)",
                "rad/s^k",
                "in Hz",
                "1/s",
                "--seed",
                "--allow-unstable",
                "--json",
                "--figures",
                "--limits",
                "--waypoints",
                "--quiet",
                "--log-rate",
                "--feedforward",
            ],
        ),
        (["compare"], ["in s", "PNG", "metrics.md", "UNSTABLE", "0.15 m", "mm"]),
        (["plot"], ["MCAP", "PNG", "mm", "rad/s^k"]),
        (["info"], ["rad", "rad/s", "URDF"]),
    ],
)
def test_help_mentions_units(command, needles):
    result = invoke(command + ["--help"])
    assert result.exit_code == 0
    text = " ".join(result.output.split())
    for needle in needles:
        assert needle in text, needle


# -------------------------------------------------------------------------- bad input


def _files(tmp_path):
    """Input files for the bad-input cases, in their own directory."""
    d = tmp_path / "inputs"
    d.mkdir()
    contents = {
        "bad_yaml": "orders: [1, 2\n",
        "bad_json.json": '{"orders": {"0": 2.0,, }}',
        "count.yaml": "orders:\n  0: 2\n  1: [0.1, 0.2, 0.3]\n",
        "lohi.json": json.dumps(
            {
                "orders": {
                    "0": 2,
                    "1": {"lower": [-0.1] * 7, "upper": [0.1, 0.1, 0.5, 0.1, 0.1, 0.1, 0.1]},
                    "2": {"lower": 0.5, "upper": 0.1},
                }
            }
        ),
        "scalar.yaml": "just text\n",
        "negative.yaml": "orders: {0: 2, 1: -0.1}\n",
        "key.yaml": "orders: {zero: 2}\n",
        "nozero.yaml": "orders: {0: 2, 1: {lower: 0.05, upper: 0.1}}\n",
        "one.csv": "x,y,z\n0,0.1,0\n",
        "nan.csv": "0,0.1,0\n0,abc,0.1\n",
        "cols.csv": "0,0.1\n0,0.2\n",
        "ok.csv": "0,0.01,0\n0,0.01,0.01\n",
        "dup.csv": "0,0,0\n0.05,0,0\n0.05,0,0\n",
        "a_file": "not a directory\n",
    }
    for name, text in contents.items():
        (d / name).write_text(text)
    return d


BAD = [
    (["simulate", "--path", "spiral"], "'spiral' is not one of 'circle', 'square', 'line'"),
    (["simulate", "--method", "lqr"], "Invalid value for '--method'"),
    (["simulate", "--orders", "9"], "9 is not in the range 1<=x<=8"),
    (["simulate", "--orders", "0"], "0 is not in the range 1<=x<=8"),
    (["simulate", "--orders", "two"], "'two' is not a valid integer"),
    (["simulate", "--limits", "{in}/bad_yaml"], "not valid YAML or JSON"),
    (["simulate", "--limits", "{in}/bad_json.json"], "not valid JSON"),
    (["simulate", "--limits", "{in}/count.yaml"], "order 1: 3 values for 7 joints"),
    (
        ["simulate", "--limits", "{in}/lohi.json"],
        "order 2 (acceleration), joint 1 (iiwa_joint_1): lower bound 0.5 rad/s^2 is above the "
        "upper "
        "bound 0.1 rad/s^2",
    ),
    (["simulate", "--limits", "{in}/scalar.yaml"], "expected a mapping"),
    (["simulate", "--limits", "{in}/negative.yaml"], "needs b >= 0"),
    (["simulate", "--limits", "{in}/key.yaml"], "order 'zero' is not an integer"),
    (["simulate", "--limits", "{in}/nozero.yaml"], "a box without 0 cannot be held at rest"),
    (["simulate", "--limits", "{in}/missing.yaml"], "limits file not found"),
    (["simulate", "--dt", "0"], "Invalid value for '--dt': '0' is not a finite number > 0"),
    (
        ["simulate", "--dt", "-0.001"],
        "Invalid value for '--dt': '-0.001' is not a finite number > 0",
    ),
    (
        ["simulate", "--dt", "0.003", "--fd-spacing", "0.01"],
        "must be a positive multiple of dt = 0.003 s",
    ),
    (
        ["simulate", "--duration", "0"],
        "Invalid value for '--duration': '0' is not a finite number > 0",
    ),
    (
        ["simulate", "--duration", "-5"],
        "Invalid value for '--duration': '-5' is not a finite number > 0",
    ),
    (["simulate", "--gains", "1,2,3"], "--gains 1,2,3: 5 orders need 5 gains k1..k5, got 3"),
    (["simulate", "--gains", "fast"], "--gains 'fast': expected 'tuned', 'paper' or"),
    (
        ["simulate", "--gains", "paper"],
        "--gains paper: cascade: gains k1..k5 = [100, 10000, "
        "20000, 20000, 20000] are proven unstable at dt = 0.001 s (they run only if unstable gains "
        "are allowed)",
    ),
    (["simulate", "--gains", "1,1,1,1,1000"], "proven unstable"),
    (["simulate", "--gains", "paper", "--orders", "3"], "gives gains for 5 orders only"),
    (["simulate", "--waypoints", "{in}/one.csv"], "1 point(s); a waypoints path needs at least 2"),
    (["simulate", "--waypoints", "{in}/nan.csv"], "line 2: 'abc' is not a number"),
    (["simulate", "--waypoints", "{in}/cols.csv"], "2 columns; expected 3"),
    (
        ["simulate", "--waypoints", "{in}/dup.csv"],
        "dup.csv: line 3 repeats the point of line 2 (0.05, 0, 0 m)",
    ),
    (
        ["simulate", "--waypoints", "{in}/ok.csv", "--path", "circle"],
        "--waypoints needs --path waypoints",
    ),
    (["simulate", "--out", "{out}/nowhere/run.mcap"], "nowhere' does not exist"),
    (["simulate", "--out", "{in}/a_file/run.mcap"], "a_file' is not a directory"),
    (["simulate", "--out", "{out}"], "is a directory"),
    (["simulate", "--figures", "{out}/nowhere"], "--figures"),
    (
        ["simulate", "--log-rate", "0"],
        "Invalid value for '--log-rate': '0' is not a finite number > 0",
    ),
    (["simulate", "--size", "-1"], "Invalid value for '--size': '-1' is not a finite number > 0"),
    (["info", "--urdf", "{in}/a_file"], "a_file"),
    (["plot", "{in}/a_file"], "is not an rrnn MCAP log"),
    (["plot", "{in}/missing.mcap"], "does not exist"),
    (["compare", "--path", "line"], "'line' is not one of 'circle', 'square'"),
    (["compare", "--out", "{out}/nowhere"], "nowhere' does not exist"),
    (["simulate", "--bogus"], "No such option '--bogus'"),
]


def test_the_default_fd_spacing_follows_dt(tmp_path):
    """Without --fd-spacing, H is the whole number of steps nearest 10 ms (at least one step):
    --dt 0.003 measures at 9 ms instead of refusing an H the user never gave."""
    result = invoke(
        [
            "simulate",
            "--path",
            "line",
            "--duration",
            "2",
            "--dt",
            "0.003",
            "--json",
            "-q",
            "--out",
            str(tmp_path / "l.mcap"),
        ]
    )
    assert result.exit_code == 0, result.stderr
    assert json.loads(result.stdout)["fd_spacing_s"] == pytest.approx(0.009)


@pytest.mark.parametrize("args, message", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input(tmp_path, args, message):
    inputs = _files(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    args = [a.format(**{"in": inputs, "out": out}) for a in args]
    before = sorted(p.name for p in inputs.iterdir())
    result = invoke(args, cwd=out)
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert message in lines[0], lines[0]
    assert lines[0].startswith(f"rrnn {args[0]}: error: ")
    for a in args:  # a file named once, after its option, not again by its own error
        if os.sep in a:
            assert lines[0].count(a) <= 1, lines[0]
    assert "Traceback" not in result.output
    assert list(out.iterdir()) == []  # no partial file, nothing written
    assert sorted(p.name for p in inputs.iterdir()) == before


def test_unwritable_output_directory_is_found_before_simulating(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    simulated = []
    monkeypatch.setattr(rrnn, "simulate", lambda *a, **k: simulated.append(1))
    if os.geteuid() != 0:
        ro.chmod(0o500)
    else:  # root writes anywhere: make the access check answer as for a read-only directory
        access = os.access

        def refuse(path, mode, *args, **kwargs):
            if Path(path) == ro and mode & os.W_OK:
                return False
            return access(path, mode, *args, **kwargs)

        monkeypatch.setattr(files.os, "access", refuse)
    try:
        for args in (
            ["simulate", "--out", str(ro / "x.mcap")],
            ["simulate", "--figures", str(ro), "--out", str(tmp_path / "y.mcap")],
            ["compare", "--out", str(ro)],
            ["plot", __file__, "--out", str(ro)],
        ):
            result = invoke(args)
            assert result.exit_code == 2, result.output
            assert f"directory '{ro}' is not writable" in result.stderr, result.stderr
    finally:
        ro.chmod(0o700)
    assert simulated == [] and list(ro.iterdir()) == []


def test_a_run_that_diverges_is_one_line_exit_2(tmp_path, monkeypatch):
    def diverge(*args, **kwargs):
        raise rrnn.RrnnError("rrnn: controller Cascade<5> stopped at t = 0.5 s: non-finite state")

    monkeypatch.setattr(rrnn, "simulate", diverge)
    result = invoke(["simulate", *QUICK, "--out", str(tmp_path / "d.mcap")])
    assert result.exit_code == 2
    assert result.stderr == (
        "rrnn simulate: error: controller Cascade<5> stopped at t = 0.5 s: non-finite state\n"
    )
    assert list(tmp_path.iterdir()) == []


# -------------------------------------------------------------------------- progress


def test_progress_indicator_shows_elapsed_time_and_erases_itself():
    stream = io.StringIO()
    value = progress.run_with_progress(
        lambda: time.sleep(0.35) or 42, "simulating", True, stream=stream, delay=0.1, interval=0.05
    )
    assert value == 42
    text = stream.getvalue()
    assert "simulating: 0." in text and "s elapsed" in text
    assert text.endswith("\r") and text.rstrip("\r").split("\r")[-1].strip() == ""


def test_progress_indicator_is_silent_when_off_or_fast():
    stream = io.StringIO()
    assert progress.run_with_progress(lambda: 1, "x", False, stream=stream) == 1
    assert progress.run_with_progress(lambda: 2, "x", True, stream=stream, delay=5) == 2
    assert stream.getvalue() == ""
    with pytest.raises(ValueError, match="boom"):
        progress.run_with_progress(
            lambda: (_ for _ in ()).throw(ValueError("boom")), "x", True, stream=stream, delay=0
        )


def test_progress_bar_follows_the_simulators_step_counter():
    """A real run, a real counter: the C++ loop stores its step count, the bar reads it."""
    scenario = Scenario.preset("circle", duration=30.0, method="rrnn", orders=5)
    steps = rrnn.Progress()
    total = round(scenario.duration / scenario.dt)
    stream = io.StringIO()
    trace = progress.run_with_progress(
        lambda: rrnn.simulate(scenario, progress=steps),
        "simulating",
        True,
        stream=stream,
        delay=0.0,
        interval=0.001,
        fraction=lambda: steps.steps / total,
    )
    assert steps.steps == total == len(trace.t)
    text = stream.getvalue()
    assert "simulating [" in text and "%" in text
    assert "s elapsed" not in text  # a bar, not the spinner


@pytest.mark.slow
def test_sigterm_during_the_log_write_leaves_no_file(tmp_path):
    """SIGTERM unwinds through the atomic writer like Ctrl-C: no temporary, no partial log."""
    import signal

    exe = Path(sys.executable).with_name("rrnn")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rrnn.cli"]
    # 400 s of motion: a log write of several seconds, so the signal lands inside it.
    proc = subprocess.Popen(
        cmd
        + [
            "simulate",
            "--path",
            "square",
            "--orders",
            "5",
            "--quiet",
            "--duration",
            "400",
            "--out",
            "run.mcap",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if any(p.name.endswith(".tmp") for p in tmp_path.iterdir()):
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before its log write could be interrupted"
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    assert list(tmp_path.iterdir()) == []


def test_unbounded_orders_have_no_ratio_and_violations_never_read_as_one(tmp_path):
    result = invoke(["simulate", *QUICK, "--orders", "6", "--out", str(tmp_path / "a.mcap")])
    assert result.exit_code == ran(tmp_path / "a.mcap"), result.output
    row6 = [line for line in result.output.splitlines() if line.startswith("6 ")][0]
    assert "n/a" in row6 and "0.00" not in row6
    paper = invoke(
        [
            "simulate",
            "--path",
            "circle",
            "--gains",
            "paper",
            "--allow-unstable",
            "--log-rate",
            "10",
            "--out",
            str(tmp_path / "b.mcap"),
        ]
    )
    assert paper.exit_code == 1, paper.output  # the paper's gains diverge
    rows = [line for line in paper.output.splitlines() if "<-- VIOLATED" in line]
    assert rows
    for line in rows:
        cells = line.split("<--")[0].split()
        # each /bound cell follows the "jN" that names the joint of the max
        ratios = [float(cells[i + 1]) for i, c in enumerate(cells) if re.fullmatch(r"j\d+", c)]
        assert max(ratios) > 1.0, line


def test_an_output_that_is_not_a_regular_file_is_refused_not_replaced(tmp_path):
    """Logs are renamed into place when complete; over a device or a pipe that rename would put
    a regular file where /dev/null was. A FIFO stands in for the device here."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    result = invoke(["simulate", *QUICK, "--out", str(fifo)])
    assert result.exit_code == 2
    assert "not a regular file" in result.stderr
    assert fifo.is_fifo()
    trace = rrnn.simulate(Scenario.preset("line", size=0.02, duration=0.5))
    with pytest.raises(ValueError, match="not a regular file"):
        log.write(trace, fifo)
    assert fifo.is_fifo()


def test_progress_is_off_when_not_a_terminal():
    assert not progress.enabled(False)  # pytest captures stdout: not a TTY
    assert not progress.enabled(True)


# ---------------------------------------------------------------------- limits_file


def test_parse_limits_forms():
    names = [f"j{i}" for i in range(1, 4)]
    b = limits_file.parse_limits(
        {"orders": {"0": 2, 1: [0.1, 0.2, 0.3], "3": {"lower": -1, "upper": [1, 2, None]}}},
        3,
        names,
    )
    assert len(b) == 4 and b[0] == 2.0 and math.isinf(b[2])
    np.testing.assert_array_equal(b[1], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(b[3], [[-1, -1, -1], [1, 2, np.inf]])
    assert limits_file.parse_limits([2, 0.5], 3) == (2.0, 0.5)
    assert limits_file.parse_limits({0: 2, 2: ".inf"}, 3) == (2.0, math.inf, math.inf)
    s = Scenario.preset("square", bounds=limits_file.parse_limits([2, [0.1] * 7], 7))
    limits = s.limits(2)
    np.testing.assert_array_equal(limits.upper[1], [0.1] * 7)


@pytest.mark.parametrize(
    "data, message",
    [
        ({}, "no orders given"),
        (None, "the file is empty"),
        ({"orders": [1], "units": "rad"}, "unknown key(s) 'units'"),
        ({"orders": {9: 1}}, "order 9 is outside 0..8"),
        ({"orders": {"1": 1, 1: 2}}, "order 1 is given twice"),
        ([2, True], "order 1: True is not a number"),
        ([2, "fast"], "order 1: 'fast' is not a number"),
        ([2, [0.1, 0.2]], "order 1: 2 values for 3 joints"),
        ([2, [0.1, 0.2]], "for a [lower, upper] pair write {lower: ..., upper: ...}"),
        ([2, [0.1, 0.2, -0.3]], "order 1, joint 3: a symmetric bound ±b needs b >= 0"),
        ([2, {"lower": -1}], "missing upper"),
        ([2, {"lower": -1, "upper": 1, "mid": 0}], "unknown key(s) mid"),
        ([2, float("nan")], "NaN is not a bound"),
    ],
)
def test_parse_limits_errors(data, message):
    with pytest.raises(limits_file.InputFileError) as err:
        limits_file.parse_limits(data, 3, source="lim.yaml")
    assert message in str(err.value) and str(err.value).startswith("lim.yaml: ")
    assert "\n" not in str(err.value)


def test_parse_waypoints():
    pts = limits_file.parse_waypoints("X (m), Y (m), Z (m)\n0,0.1,0\n  0.0 , 0.1, 0.2 \n")
    np.testing.assert_array_equal(pts, [[0, 0.1, 0], [0, 0.1, 0.2]])
    assert limits_file.polyline_length(pts) == pytest.approx(0.3)
    for text, message in (
        ("", "0 point(s)"),
        ("0,0,0\n0,0,inf\n", "not a finite number"),
        ("a,b\n1,2,3\n", "the header has 2 columns"),
        ("1,2,3\nx,y,z\n", "line 2: 'x' is not a number"),
        (
            "x,y,z\n0,0,0\n0.05,0,0\n\n0.05,0,0\n",
            "line 5 repeats the point of line 3 (0.05, 0, 0 m)",
        ),
    ):
        with pytest.raises(limits_file.InputFileError, match=None) as err:
            limits_file.parse_waypoints(text, source="w.csv")
        assert message in str(err.value)


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_a_long_simulation_within_a_fifth_of_a_second(tmp_path, signum, code):
    """The C++ loop polls the cancel flag the handler sets: no waiting for the run to end."""
    exe = Path(sys.executable).with_name("rrnn")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rrnn.cli"]
    # 2 000 s of motion at 1 kHz: tens of seconds of stepping, far longer than the test waits.
    proc = subprocess.Popen(
        cmd
        + ["simulate", "--path", "circle", "--duration", "2000", "--quiet", "--out", "run.mcap"],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    time.sleep(2.0)  # start-up and the reference profile, then the loop
    assert proc.poll() is None, "the run ended before it could be interrupted"
    sent = time.monotonic()
    proc.send_signal(signum)
    proc.wait(timeout=30)
    elapsed = time.monotonic() - sent
    stderr = proc.stderr.read().decode()
    proc.stderr.close()
    assert proc.returncode == code, stderr
    assert elapsed < 0.2, elapsed
    assert list(tmp_path.iterdir()) == []


def test_no_command_prints_the_usage_and_one_error_line():
    result = CliRunner().invoke(main, [])
    assert result.exit_code == 2
    assert result.stdout.startswith("Usage: ")
    assert result.stderr.splitlines() == ["rrnn: error: missing command (see 'rrnn --help')"]


@pytest.mark.parametrize(
    "args,message",
    [
        (["--q0", "0,3,0,0,0,0,0"], "q0 of joint 2 (iiwa_joint_2) is 3 rad, outside the model's"),
        (["--q0", "0,0,0,0,0,0,0"], "the start q0 is singular"),
        (["--size", "5"], "beyond the arm's reach of 1.306 m"),
        (["--limits", "zero_velocity.yaml"], "no motion is possible"),
    ],
)
def test_implausible_runs_are_refused_before_they_start(tmp_path, args, message):
    (tmp_path / "zero_velocity.yaml").write_text("orders: {0: 2.0, 1: 0.0}\n")
    before = sorted(p.name for p in tmp_path.iterdir())
    result = invoke(["simulate", *args], cwd=tmp_path)
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_out_ending_in_a_separator_writes_into_that_directory(tmp_path):
    (tmp_path / "logs").mkdir()
    result = invoke(["simulate", *QUICK, "--out", "logs" + os.sep], cwd=tmp_path)
    assert result.exit_code == 0, result.output
    assert [p.name for p in (tmp_path / "logs").iterdir()] == ["line-rrnn-N5-0.02m-2s.mcap"]
