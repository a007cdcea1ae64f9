"""The Python example runs and reports what the C++ twin checks (error below 10 mm), and its
own stepping loop reports what rrnn.simulate measures for the same task."""

import re
import runpy
from pathlib import Path

import pytest

import rrnn

EXAMPLE = Path(__file__).resolve().parents[2] / "cpp" / "examples" / "01_track_circle.py"


def test_track_circle_example(capsys):
    runpy.run_path(str(EXAMPLE), run_name="__main__")
    out = capsys.readouterr().out
    error_mm = float(re.search(r"max tool-point error: ([0-9.]+) mm", out).group(1))
    assert error_mm < 10.0
    assert out.count("max |θ^(k)|/bound") == 6
    # The example steps the controller itself; the simulator's loop on the same task (the
    # circle preset: same robot, bounds, N, dt and path) measures the same, to the digits shown.
    m = rrnn.simulate(rrnn.Scenario.preset("circle", method="rrnn", orders=5)).metrics
    assert error_mm == pytest.approx(m["max_error_m"] * 1e3, abs=5e-4)
    ratios = [float(r) for r in re.findall(r"max \|θ\^\(k\)\|/bound = ([0-9.]+)", out)]
    want = [o["states"]["max_ratio"] for o in m["per_order"]]
    assert ratios == pytest.approx(want, abs=5e-4)
