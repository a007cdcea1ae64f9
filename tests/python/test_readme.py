"""The README's code is code: every fenced Python block of the README and of docs/python.md runs
as written (in order, each in a fresh namespace, in an empty working directory) and does what its
comments say where that is checkable; the C++ snippet is built and run by ctest
(`readme_cpp_snippet`, extracted by tests/cpp/CMakeLists.txt at configure time) and, with the
README's CMakeLists.txt against the installed package, by tests/python/test_readme_path.py.
The README stays a page a newcomer finishes: its set-up commands are the ones CI runs, it is short,
and every link in it and in docs/ leads somewhere."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = {p.name: p.read_text(encoding="utf-8") for p in sorted((ROOT / "docs").glob("*.md"))}


def _blocks(language: str, text: str = README) -> list:
    return re.findall(rf"^```{language}\n(.*?)^```$", text, flags=re.M | re.S)


def _section(title: str, text: str = README) -> str:
    match = re.search(rf"^## {re.escape(title)}\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, f"no section '## {title}'"
    return match.group(1)


PYTHON = [("README.md", b) for b in _blocks("python")] + [
    ("docs/python.md", b) for b in _blocks("python", DOCS["python.md"])
]


def test_the_readme_has_python_blocks_and_one_cpp_program():
    assert _blocks("python"), "no ```python block found in the README"
    assert _blocks("python", DOCS["python.md"]), "no ```python block found in docs/python.md"
    cpp = _blocks("cpp")
    # tests/cpp/CMakeLists.txt builds the first ```cpp block as a program: a second one would
    # go untested.
    assert len(cpp) == 1, f"{len(cpp)} ```cpp blocks; the ctest builds the first only"
    assert "int main()" in cpp[0]
    cmake = (ROOT / "tests" / "cpp" / "CMakeLists.txt").read_text()
    assert "readme_cpp_snippet" in cmake and '"```cpp\\n"' in cmake
    # No other page carries a C++ program that nothing builds.
    assert all(not _blocks("cpp", text) for text in DOCS.values())


@pytest.mark.parametrize(
    "index", range(len(PYTHON)), ids=lambda i: f"{PYTHON[i][0]}-python-block-{i + 1}"
)
def test_python_block_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    where, block = PYTHON[index]
    code = compile(block, f"{where} python block {index + 1}", "exec")
    namespace = {"__name__": "__readme__"}
    exec(code, namespace)
    printed = capsys.readouterr().out
    if "paper-circle" in block:
        # The block catches the one error it shows: the paper's gains are refused.
        assert "unstable" in printed, printed
    if "trace = rrnn.simulate(" in block:
        # The comments' claims about the first run.
        trace = namespace["trace"]
        assert trace.derivatives.shape == (6, 30000, 7)
        assert trace.metrics["max_error_m"] < 1e-8
        assert all(o["states"]["max_ratio"] < 1 for o in trace.metrics["per_order"])
    if "settle_time_s" in block:
        # "≈ 14 s" after a 0.1 rad start offset on joint 1.
        scenario = namespace["scenario"]
        settle = namespace["rrnn"].simulate(scenario.replace(start_offset={1: 0.1}))
        assert 13.0 <= settle.metrics["settle_time_s"] <= 15.0
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # the blocks write no files


def test_readme_says_how_to_install_for_find_package_and_build_the_examples():
    assert "cmake --install" in README and "--prefix" in README
    assert "CMAKE_PREFIX_PATH" in README
    assert "find_package(rrnn REQUIRED)" in README
    # The longer how-to moved to docs/cpp.md, which the README links.
    assert "(docs/cpp.md)" in README
    cpp = DOCS["cpp.md"]
    assert "cmake --install" in cpp and "CMAKE_PREFIX_PATH" in cpp
    assert "-DBUILD_TESTING=ON" in cpp and "01_track_circle" in cpp


def test_ci_runs_exactly_the_readme_set_up_commands():
    setup = _blocks("sh", _section("Set-up (Debian 12, as root)"))
    assert len(setup) == 1
    commands = [line.split("#")[0].strip() for line in setup[0].splitlines() if line.strip()]
    assert commands == ["bash scripts/setup.sh", "bash scripts/test.sh"]
    ci = (ROOT / ".ci" / "run").read_text()
    ci_commands = [
        line.strip()
        for line in ci.splitlines()
        if line.strip() and not line.startswith("#") and line.startswith("bash ")
    ]
    assert ci_commands == commands


def test_the_test_command_runs_the_slow_tests_too():
    # `-m "not slow"` is for iterating; CI runs scripts/test.sh without arguments.
    test_sh = (ROOT / "scripts" / "test.sh").read_text()
    assert 'python -m pytest "$@"' in test_sh
    assert "not slow" not in (ROOT / ".ci" / "run").read_text()
    assert "not slow" not in test_sh.split('python -m pytest "$@"')[1]


def test_the_readme_is_a_page_a_newcomer_finishes():
    lines = README.splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines"
    # Set-up comes before any code or measured figure.
    titles = [line[3:] for line in lines if line.startswith("## ")]
    assert titles[0] == "Set-up (Debian 12, as root)", titles
    # The guarantees stay a short list whose numbers link to where they are measured.
    guaranteed = [line for line in _section("What is guaranteed").splitlines() if line.strip()]
    assert len(guaranteed) <= 10, f"'What is guaranteed' has {len(guaranteed)} lines"
    for item in "\n".join(guaranteed).split("\n- "):
        if re.search(r"\d", item.replace("0…N", "")):
            assert "](docs/" in item or "allocation" in item, f"a figure without a link: {item}"
    # The measured test time is stated, with the load it was measured under.
    setup = _section("Set-up (Debian 12, as root)")
    assert re.search(r"took \d+ min \d+ s .*load", setup, flags=re.S), setup


def _links(text: str) -> list:
    return re.findall(r"\]\(([^)\s]+)\)", text)


def _anchors(text: str) -> set:
    # GitHub's slugs: lower case, punctuation dropped, spaces to hyphens.
    return {
        re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
        for h in re.findall(r"^#+ (.*)$", text, flags=re.M)
    }


@pytest.mark.parametrize("page", ["README.md"] + [f"docs/{name}" for name in DOCS])
def test_every_relative_link_resolves(page):
    text = (ROOT / page).read_text(encoding="utf-8")
    base = (ROOT / page).parent
    for link in _links(text):
        if re.match(r"[a-z]+:", link):
            continue  # an absolute URL: not followed (no network in the tests)
        target, _, anchor = link.partition("#")
        path = (base / target) if target else ROOT / page
        assert path.exists(), f"{page}: link to {link}: {path} does not exist"
        if anchor:
            assert anchor in _anchors(path.read_text(encoding="utf-8")), f"{page}: {link}"
