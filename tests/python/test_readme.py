"""The README's code is code: every fenced Python block runs as written (in order, each in a
fresh namespace, in an empty working directory) and does what its comments say where that is
checkable; the C++ snippet is built and run by ctest (`readme_cpp_snippet`, extracted by
tests/cpp/CMakeLists.txt at configure time)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def _blocks(language: str) -> list:
    return re.findall(rf"^```{language}\n(.*?)^```$", README, flags=re.M | re.S)


PYTHON = _blocks("python")


def test_the_readme_has_python_blocks_and_one_cpp_program():
    assert PYTHON, "no ```python block found"
    cpp = _blocks("cpp")
    # tests/cpp/CMakeLists.txt builds the first ```cpp block as a program: a second one would
    # go untested.
    assert len(cpp) == 1, f"{len(cpp)} ```cpp blocks; the ctest builds the first only"
    assert "int main()" in cpp[0]
    cmake = (ROOT / "tests" / "cpp" / "CMakeLists.txt").read_text()
    assert "readme_cpp_snippet" in cmake and '"```cpp\\n"' in cmake


@pytest.mark.parametrize("index", range(len(PYTHON)), ids=lambda i: f"python-block-{i + 1}")
def test_python_block_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = compile(PYTHON[index], f"README.md python block {index + 1}", "exec")
    namespace = {"__name__": "__readme__"}
    exec(code, namespace)
    printed = capsys.readouterr().out
    if "paper-circle" in PYTHON[index]:
        # The block catches the one error it shows: the paper's gains are refused.
        assert "unstable" in printed, printed
    if "trace = rrnn.simulate(" in PYTHON[index]:
        # The comments' claims about the first run.
        trace = namespace["trace"]
        assert trace.derivatives.shape == (6, 30000, 7)
        assert trace.metrics["max_error_m"] < 1e-8
        assert all(o["states"]["max_ratio"] < 1 for o in trace.metrics["per_order"])
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # the blocks write no files


def test_readme_says_how_to_install_for_find_package_and_build_the_examples():
    assert "cmake --install" in README and "--prefix" in README
    assert "CMAKE_PREFIX_PATH" in README
    assert "find_package(rrnn REQUIRED)" in README
    assert "-DBUILD_TESTING=ON" in README and "01_track_circle" in README
