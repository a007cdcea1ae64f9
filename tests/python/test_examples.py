"""The Python example runs and reports what the C++ twin checks (error below 10 mm)."""

import re
import runpy
from pathlib import Path

EXAMPLE = Path(__file__).resolve().parents[2] / "cpp" / "examples" / "01_track_circle.py"


def test_track_circle_example(capsys):
    runpy.run_path(str(EXAMPLE), run_name="__main__")
    out = capsys.readouterr().out
    error_mm = float(re.search(r"max tool-point error: ([0-9.]+) mm", out).group(1))
    assert error_mm < 10.0
    assert out.count("max |θ^(k)|/bound") == 6
