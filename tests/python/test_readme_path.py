"""The README as the path a newcomer walks top to bottom: every command of its "Commands" block
runs, in README order, in one temporary directory, and does what its comment says where that is
checkable; its C++ program builds as a downstream project with exactly the README's
CMakeLists.txt against the installed package, and runs."""

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
BIN = Path(sys.executable).parent


def _section(title: str) -> str:
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", README, flags=re.M | re.S)
    assert match, f"README has no section '## {title}'"
    return match.group(1)


def _block(language: str, text: str) -> str:
    blocks = re.findall(rf"^```{language}\n(.*?)^```$", text, flags=re.M | re.S)
    assert len(blocks) == 1, f"{len(blocks)} ```{language} blocks"
    return blocks[0]


# (command, its comment) in README order.
COMMANDS = [
    (line.split("  #")[0].strip(), line.partition("#")[2].strip())
    for line in _block("sh", _section("Commands")).splitlines()
    if line.strip()
]


def _tool(name: str) -> str:
    """The venv's copy first (scripts/setup.sh puts rrnn, cmake and ninja there)."""
    local = BIN / name
    found = str(local) if local.exists() else shutil.which(name)
    assert found, f"{name} not found"
    return found


def _files(directory: Path) -> dict:
    return {
        p.relative_to(directory): p.stat().st_mtime_ns for p in directory.rglob("*") if p.is_file()
    }


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """Run the commands one after the other in one empty directory, as a newcomer would."""
    work = tmp_path_factory.mktemp("readme-path")
    steps = []
    for command, comment in COMMANDS:
        argv = shlex.split(command)
        before = _files(work)
        proc = subprocess.run(
            [_tool(argv[0]), *argv[1:]],
            cwd=work,
            capture_output=True,
            text=True,
            timeout=900,
            stdin=subprocess.DEVNULL,
        )
        steps.append(
            {
                "command": command,
                "comment": comment,
                "proc": proc,
                "before": before,
                "after": _files(work),
            }
        )
    return work, steps


def test_the_readme_shows_the_main_job_first_and_only_rrnn_commands():
    programs = [shlex.split(c)[0] for c, _ in COMMANDS]
    assert set(programs) <= {"rrnn", "mkdir"}, programs
    assert COMMANDS[0][0] == "rrnn simulate --path square --orders 5"
    # A command given twice would be run twice by a newcomer for nothing.
    assert len({c for c, _ in COMMANDS}) == len(COMMANDS)


@pytest.mark.slow
def test_every_readme_command_runs_in_readme_order(walk):
    work, steps = walk
    for step in steps:
        proc, command = step["proc"], step["command"]
        shown = f"{command}: exit {proc.returncode}\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}"
        assert "Traceback" not in proc.stderr, shown
        # 0: ran and every bound held; 1: ran and says a bound was violated (the paper's gains).
        assert proc.returncode == 0 or (
            proc.returncode == 1 and "VIOLATED" in proc.stdout + proc.stderr
        ), shown
        new = sorted(str(p) for p in set(step["after"]) - set(step["before"]))
        # What the comments promise, checked.
        named = re.findall(r"writes (\S+\.mcap)", step["comment"])
        for name in named:
            assert name in new, (command, new)
        if command.startswith("rrnn plot"):
            log = shlex.split(command)[2]
            assert Path(log) in step["before"], f"{command}: plots a log no earlier command wrote"
            assert any(p.endswith(".png") for p in new), (command, new)
        if command.startswith("rrnn compare"):
            assert "figures/metrics.md" in new, (command, new)
            assert sum(p.endswith(".png") for p in new) >= 7, (command, new)  # Fig. 2–8
        if "--no-strict" in command and "55 mm" in step["comment"]:
            error_mm = float(re.search(r"tool-point error: max (\S+) mm", proc.stdout).group(1))
            assert 54.5 <= error_mm < 55.5, proc.stdout
        if command.startswith("rrnn certify"):
            assert re.search(r"^violations: 0$", proc.stdout, flags=re.M), proc.stdout
    assert (work / "square-rrnn-N5.mcap").is_file()


@pytest.mark.slow
def test_no_readme_command_overwrites_what_an_earlier_one_wrote(walk):
    _, steps = walk
    for step in steps:
        changed = [p for p, t in step["before"].items() if step["after"].get(p) != t]
        assert not changed, f"{step['command']} overwrote {changed}"


def _prefix(tmp_path_factory) -> Path:
    """rrnn installed as a downstream project finds it: scripts/test.sh installs it into
    build/sdk and says so in RRNN_SDK_PREFIX; run alone, the test builds and installs it."""
    given = os.environ.get("RRNN_SDK_PREFIX")
    if given:
        assert (Path(given) / "lib").is_dir() or (Path(given) / "lib64").is_dir(), given
        return Path(given)
    build = tmp_path_factory.mktemp("rrnn-build")
    prefix = tmp_path_factory.mktemp("rrnn-sdk")
    cmake = _tool("cmake")
    generator = ["-G", "Ninja"] if (BIN / "ninja").exists() or shutil.which("ninja") else []
    subprocess.run(
        [cmake, "-S", str(ROOT), "-B", str(build), *generator, "-DBUILD_TESTING=OFF"],
        check=True,
        capture_output=True,
    )
    subprocess.run([cmake, "--build", str(build), "-j", "2"], check=True, capture_output=True)
    subprocess.run(
        [cmake, "--install", str(build), "--prefix", str(prefix)], check=True, capture_output=True
    )
    return prefix


@pytest.mark.slow
def test_the_readme_cpp_program_builds_downstream_with_the_readme_cmake_lines(tmp_path_factory):
    prefix = _prefix(tmp_path_factory)
    project = tmp_path_factory.mktemp("my_controller")
    cmake_text = _block("cmake", _section("C++"))
    (project / "CMakeLists.txt").write_text(cmake_text)
    (project / "main.cpp").write_text(_block("cpp", _section("C++")))
    assert "main.cpp" in cmake_text and "add_executable(my_controller" in cmake_text
    build = project / "build"
    cmake = _tool("cmake")
    generator = ["-G", "Ninja"] if (BIN / "ninja").exists() or shutil.which("ninja") else []
    configure = subprocess.run(
        [cmake, "-S", str(project), "-B", str(build), *generator, f"-DCMAKE_PREFIX_PATH={prefix}"],
        capture_output=True,
        text=True,
    )
    assert configure.returncode == 0, configure.stdout + configure.stderr
    compiled = subprocess.run(
        [cmake, "--build", str(build)], capture_output=True, text=True, timeout=900
    )
    assert compiled.returncode == 0, compiled.stdout + compiled.stderr
    run = subprocess.run(
        [str(build / "my_controller")], capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stdout + run.stderr
    error_m = float(re.search(r"tool-point error at the end: (\S+) m", run.stdout).group(1))
    assert 0 <= error_m < 1e-3  # the program's own stop criterion: 1 mm
