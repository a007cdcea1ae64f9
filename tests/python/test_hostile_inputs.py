"""Hostile inputs to the library (issue 20), one table per class, several variants each:

1. every input bounded before it is read: devices, pipes, huge files, CSV fields over the csv
   module's limit, numbers of thousands of digits or beyond a double are refused in one line
   naming the file (and the cap), quickly, without reading them;
2. nothing silently replaced: a key given twice in a limits file (YAML or JSON), a URDF link with
   two parents, a loop through the chain to the tip, a ring of links; units by joint type;
3. `rrnn.certify`'s bad arguments are RrnnErrors, and its workers end with their parent, SIGKILL
   included;
5. a viability cache folder that cannot be used: the run goes on without it, with one warning.

Every refusal is an `rrnn.RrnnError` whose message is one line; through the command line, exit
code 2 with one line on stderr and no traceback.
"""

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

import rrnn
from rrnn import certify as cert
from rrnn import files, limits_file, log
from rrnn.robot import Robot

EXE = str(Path(sys.executable).with_name("rrnn"))
QUICK = ["--path", "line", "--size", "0.02", "--duration", "0.5"]
#: A refusal of an input that is never read must not take longer than this (s); the unbounded
#: reads it replaces ran for 52 s (/dev/zero) or for ever (a FIFO, a URDF loop).
PROMPT_S = 5.0


def _one_line(exc) -> str:
    text = str(exc)
    assert "\n" not in text, text
    return text


def _refused(fn, *says):
    """fn() raises an RrnnError of one line, promptly, containing every string of `says`."""
    start = time.monotonic()
    with pytest.raises(rrnn.RrnnError) as info:
        fn()
    elapsed = time.monotonic() - start
    text = _one_line(info.value)
    for s in says:
        assert s in text, f"{s!r} not in {text!r}"
    assert elapsed < PROMPT_S, f"{elapsed:.1f} s to refuse: {text}"
    return text


def _cli(args, cwd, timeout=120, env=None):
    start = time.monotonic()
    proc = subprocess.run(
        [EXE, *args], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env
    )
    return proc, time.monotonic() - start


def _sparse(path: Path, size: int) -> Path:
    with open(path, "wb") as f:
        f.truncate(size)  # no data blocks: a file of GiB that costs no disk
    return path


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "pipe"
    os.mkfifo(path)
    return path


# ------------------------------------------------------------- 1. bounded before it is read

LIMITS = "orders:\n  0: 2.0\n  1: 0.5\n"
WAYPOINTS = "x,y,z\n0,0.01,0\n0,0.01,0.01\n"


def _big_cell(_tmp):
    return "x,y,z\n0," + "1" * 200_000 + ",0\n0,0.01,0.01\n"


#: name -> (make the input in tmp, the reader, what the one line says)
BOUNDED = {
    "limits /dev/zero": (
        lambda t: Path("/dev/zero"),
        lambda p: limits_file.load_limits(p, 7),
        ["/dev/zero: limits file is not a regular file"],
    ),
    "limits /dev/null": (
        lambda t: Path("/dev/null"),
        lambda p: limits_file.load_limits(p, 7),
        ["not a regular file"],
    ),
    "limits directory": (
        lambda t: t,
        lambda p: limits_file.load_limits(p, 7),
        ["limits file is a directory"],
    ),
    "limits 1 MiB + 1": (
        lambda t: _sparse(t / "huge.yaml", (1 << 20) + 1),
        lambda p: limits_file.load_limits(p, 7),
        ["limits file is 1 MiB (1048577 bytes), above the limit of 1 MiB (1048576 bytes)"],
    ),
    "limits 8 GiB sparse": (
        lambda t: _sparse(t / "sparse.yaml", 8 << 30),
        lambda p: limits_file.load_limits(p, 7),
        ["limits file is 8 GiB", "above the limit of 1 MiB"],
    ),
    "limits not UTF-8": (
        lambda t: _write(t / "latin.yaml", b"orders:\n  0: 2.0 # \xe9\n"),
        lambda p: limits_file.load_limits(p, 7),
        ["limits file is not UTF-8 text (byte 19)"],
    ),
    "waypoints /dev/zero": (
        lambda t: Path("/dev/zero"),
        limits_file.load_waypoints,
        ["/dev/zero: waypoints file is not a regular file"],
    ),
    "waypoints 16 MiB + 1": (
        lambda t: _sparse(t / "huge.csv", (16 << 20) + 1),
        limits_file.load_waypoints,
        ["waypoints file is 16 MiB (16777217 bytes), above the limit of 16 MiB (16777216 bytes)"],
    ),
    "waypoints field over the csv limit": (
        lambda t: _write(t / "cell.csv", _big_cell(t).encode()),
        limits_file.load_waypoints,
        ["cell.csv: line 2: not CSV: field larger than field limit"],
    ),
    "waypoints quoted field over the csv limit": (
        lambda t: _write(t / "quoted.csv", ('x,y,z\n"' + "0" * 140_000 + '",0,0\n').encode()),
        limits_file.load_waypoints,
        ["quoted.csv: line 2: not CSV"],
    ),
    "log /dev/zero": (
        lambda t: Path("/dev/zero"),
        log.read,
        ["'/dev/zero': log is not a regular file"],
    ),
    "log 16 GiB + 1 sparse": (
        lambda t: _sparse(t / "huge.mcap", (16 << 30) + 1),
        log.read,
        ["log is 16 GiB (17179869185 bytes), above the limit of 16 GiB"],
    ),
    "URDF /dev/zero": (
        lambda t: Path("/dev/zero"),
        Robot.from_urdf,
        ["/dev/zero: URDF file is not a regular file"],
    ),
    "URDF 64 MiB + 1": (
        lambda t: _sparse(t / "huge.urdf", (64 << 20) + 1),
        Robot.from_urdf,
        ["67108865 bytes, above the limit of 67108864 bytes (64 MiB)"],
    ),
    "URDF directory": (lambda t: t, Robot.from_urdf, ["URDF file is a directory"]),
}


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


@pytest.mark.parametrize("name", BOUNDED)
def test_an_input_is_bounded_before_it_is_read(name, tmp_path):
    make, read, says = BOUNDED[name]
    path = make(tmp_path)
    _refused(lambda: read(path), *says)


@pytest.mark.parametrize(
    "reader, what",
    [
        (lambda p: limits_file.load_limits(p, 7), "limits file"),
        (limits_file.load_waypoints, "waypoints file"),
        (log.read, "log"),
        (Robot.from_urdf, "URDF file"),
    ],
)
def test_a_fifo_without_a_writer_is_refused_at_once(reader, what, fifo):
    # Opening it for reading would wait for a writer for ever.
    _refused(lambda: reader(fifo), f"{what} is not a regular file")


def test_files_read_input_reads_a_file_up_to_its_cap_exactly(tmp_path):
    p = _write(tmp_path / "x", b"a" * 100)
    assert files.read_input(p, "thing", 100) == b"a" * 100
    _refused(
        lambda: files.read_input(p, "thing", 99),
        "thing is 100 bytes (100 bytes), above the limit of 99 bytes (99 bytes) for a thing",
    )
    _refused(lambda: files.read_input(tmp_path / "absent", "thing", 10), "thing not found")


#: name -> (limits file text, suffix, what the one line says): numbers that would overflow or
#: cost a quadratic conversion, each refused naming what is wrong.
NUMBERS = {
    "YAML integer of 5000 digits": (
        "orders:\n  0: " + "9" * 5000 + "\n",
        ".yaml",
        ["line 2: the number 999", "has more than 400 characters"],
    ),
    "YAML order key of 5000 digits": (
        "orders:\n  " + "1" * 5000 + ": 2.0\n",
        ".yaml",
        ["not valid YAML or JSON"],
    ),  # keys end at 1024
    "YAML order key of 401 digits": (
        "orders:\n  " + "1" * 401 + ": 2.0\n",
        ".yaml",
        ["line 2: the key 111", "more than 400 characters"],
    ),
    "YAML 1.0e+400": (
        "orders:\n  0: 1.0e+400\n",
        ".yaml",
        ["line 2: the number 1.0e+400 overflows a double"],
    ),
    "YAML 1.0e400 (a string to YAML 1.1)": (
        "orders:\n  0: 1.0e400\n",
        ".yaml",
        ["order 0: '1.0e400' overflows a double"],
    ),
    "YAML integer above a double": (
        "orders:\n  1: " + "9" * 320 + "\n",
        ".yaml",
        ["order 1: 9999", "(320 characters) overflows a double"],
    ),
    "YAML quoted 1e999": (
        "orders:\n  1: '1e999'\n",
        ".yaml",
        ["order 1: '1e999' overflows a double"],
    ),
    "JSON 1e999": (
        '{"orders": {"0": 2.0, "1": 1e999}}',
        ".json",
        ["the number 1e999 overflows a double"],
    ),
    "JSON integer of 5000 digits": (
        '{"orders": {"0": ' + "7" * 5000 + "}}",
        ".json",
        ["has more than 400 characters"],
    ),
}


@pytest.mark.parametrize("name", NUMBERS)
def test_numbers_that_overflow_are_refused(name, tmp_path):
    text, suffix, says = NUMBERS[name]
    path = tmp_path / f"limits{suffix}"
    path.write_text(text)
    _refused(lambda: limits_file.load_limits(path, 7), str(path), *says)


def test_quoted_inf_and_null_still_mean_unbounded(tmp_path):
    path = tmp_path / "limits.yaml"
    path.write_text("orders:\n  0: 2.0\n  1: .inf\n  2: 'inf'\n  3: null\n")
    assert limits_file.load_limits(path, 7)[1:] == (float("inf"),) * 3


@pytest.mark.parametrize(
    "args, make, says",
    [
        (
            ["simulate", *QUICK, "--limits", "/dev/zero"],
            None,
            "--limits /dev/zero: limits file is not a regular file",
        ),
        (
            ["simulate", "--path", "waypoints", "--waypoints", "/dev/zero"],
            None,
            "--waypoints /dev/zero: waypoints file is not a regular file",
        ),
        (
            ["simulate", "--path", "waypoints", "--waypoints", "cell.csv"],
            ("cell.csv", _big_cell(None)),
            "line 2: not CSV: field larger than field limit",
        ),
        (["plot", "/dev/zero"], None, "log is not a regular file"),
        (["info", "--urdf", "/dev/zero"], None, "URDF file is not a regular file"),
        (
            ["simulate", *QUICK, "--limits", "dup.yaml"],
            ("dup.yaml", "orders:\n  0: 2\n  0: 3\n"),
            "key 0 is given twice (lines 2 and 3)",
        ),
    ],
)
def test_the_command_line_refuses_them_in_one_line(args, make, says, tmp_path):
    if make is not None:
        (tmp_path / make[0]).write_text(make[1])
    before = sorted(p.name for p in tmp_path.iterdir())
    proc, elapsed = _cli(args, tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert says in lines[0], lines[0]
    assert elapsed < 60, elapsed  # start-up included; the /dev/zero read used to take 52 s
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


# ------------------------------------------------------------- 2. nothing silently replaced

#: name -> (file name, text, what the one line says)
DUPLICATES = {
    "YAML order twice": (
        "l.yaml",
        "orders:\n  0: 2.0\n  1: 0.5\n  1: 0.7\n",
        ["key 1 is given twice (lines 3 and 4)"],
    ),
    "YAML orders twice": (
        "l.yaml",
        "orders:\n  0: 2.0\norders:\n  0: 1.0\n",
        ["key 'orders' is given twice (lines 1 and 3)"],
    ),
    "YAML lower twice": (
        "l.yaml",
        "orders:\n  0: {lower: -1, upper: 1, lower: -2}\n",
        ["key 'lower' is given twice (lines 2 and 2)"],
    ),
    "YAML plain mapping of orders": (
        "l.yaml",
        "0: 2.0\n2: 0.1\n0: 1.5\n",
        ["key 0 is given twice (lines 1 and 3)"],
    ),
    "JSON order twice": (
        "l.json",
        '{"orders": {\n "0": 2.0,\n "1": 0.5,\n "1": 0.7}}',
        ["key '1' is given twice (lines 3 and 4)"],
    ),
    "JSON orders twice": (
        "l.json",
        '{"orders": {"0": 2.0},\n"orders": {"0": 1.0}}',
        ["key 'orders' is given twice (lines 1 and 2)"],
    ),
    "JSON upper twice": (
        "l.json",
        '{"orders": {"0": {"lower": -1, "upper": 1, "upper": 3}}}',
        ["key 'upper' is given twice (lines 1)"],
    ),
    "an order as 1 and as '1'": (
        "l.yaml",
        "orders:\n  0: 2.0\n  1: 0.5\n  '1': 0.7\n",
        ["order 1 is given twice"],
    ),
}


@pytest.mark.parametrize("name", DUPLICATES)
def test_a_key_given_twice_is_refused_naming_it_and_its_lines(name, tmp_path):
    file, text, says = DUPLICATES[name]
    path = tmp_path / file
    path.write_text(text)
    _refused(lambda: limits_file.load_limits(path, 7), str(path), *says)


def test_a_limits_file_without_duplicates_still_reads(tmp_path):
    path = tmp_path / "l.yaml"
    path.write_text(
        "orders:\n  0: 2.0\n  1: {lower: -0.5, upper: 0.4}\n"
        "  2: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.2]\n"
    )
    bounds = limits_file.load_limits(path, 7)
    assert bounds[0] == 2.0 and bounds[1][0][0] == -0.5 and bounds[2][6] == 0.2


IIWA = Path(rrnn.__file__).with_name("urdf") / "iiwa14.urdf"


def _iiwa_with(extra: str) -> str:
    """The shipped iiwa with a `tool0` below its flange, plus `extra` joints."""
    xml = IIWA.read_text()
    tool = (
        '<link name="tool0"/><joint name="tool0_joint" type="fixed">'
        '<parent link="iiwa_link_ee"/><child link="tool0"/></joint>'
    )
    return xml.replace("</robot>", tool + extra + "</robot>")


def _fixed(name, parent, child):
    return (
        f'<joint name="{name}" type="fixed"><parent link="{parent}"/>'
        f'<child link="{child}"/></joint>'
    )


#: name -> (extra joints, tip, what the one line says)
NOT_A_TREE = {
    "tool0 back to link 3 (the loop of issue 20)": (
        _fixed("loop", "tool0", "iiwa_link_3"),
        "tool0",
        [
            "link 'iiwa_link_3' has 2 parents",
            "joint 'loop' from link 'tool0'",
            "joint 'iiwa_joint_3' from link 'iiwa_link_2'",
        ],
    ),
    "tool0 back to link 3, no tip given": (
        _fixed("loop", "tool0", "iiwa_link_3"),
        None,
        ["link 'iiwa_link_3' has 2 parents"],
    ),
    "flange from two links": (
        _fixed("again", "iiwa_link_5", "iiwa_link_ee"),
        "tool0",
        ["link 'iiwa_link_ee' has 2 parents", "joint 'again' from link 'iiwa_link_5'"],
    ),
    "tool0 from two links": (
        _fixed("second", "iiwa_link_2", "tool0"),
        "tool0",
        ["link 'tool0' has 2 parents"],
    ),
    "a ring of links beside the arm": (
        '<link name="p"/><link name="q"/>' + _fixed("pq", "p", "q") + _fixed("qp", "q", "p"),
        "tool0",
        ["is its own ancestor", "'p'", "'q'"],
    ),
}


@pytest.mark.parametrize("name", NOT_A_TREE)
def test_a_urdf_that_is_not_a_tree_is_refused_at_once_naming_the_link(name):
    extra, tip, says = NOT_A_TREE[name]
    _refused(lambda: Robot.from_urdf_string(_iiwa_with(extra), tip=tip), *says)


def test_rrnn_info_of_a_looping_urdf_ends_at_once(tmp_path):
    # It used to run without end, its memory growing to 3.3 GB in 12 s.
    urdf = tmp_path / "loop.urdf"
    urdf.write_text(_iiwa_with(_fixed("loop", "tool0", "iiwa_link_3")))
    proc, elapsed = _cli(["info", "--urdf", str(urdf), "--tip", "tool0"], tmp_path, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and "link 'iiwa_link_3' has 2 parents" in proc.stderr
    assert elapsed < 30


def test_a_tree_with_tool0_still_loads():
    robot = Robot.from_urdf_string(_iiwa_with(""), tip="tool0")
    assert robot.n_joints == 7 and robot.tip_link == "tool0"


PRISMATIC = """<robot name="slide">
  <link name="base"/><link name="carriage"/><link name="arm"/><link name="wheel"/>
  <joint name="rail" type="prismatic"><parent link="base"/><child link="carriage"/>
    <axis xyz="1 0 0"/><limit lower="-0.25" upper="0.5" velocity="0.3" effort="1"/></joint>
  <joint name="shoulder" type="revolute"><parent link="carriage"/><child link="arm"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1.5" effort="1"/></joint>
  <joint name="spin" type="continuous"><parent link="arm"/><child link="wheel"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/></joint>
</robot>"""


def test_joint_types_give_each_joint_its_units():
    robot = Robot.from_urdf_string(PRISMATIC)
    assert robot.joint_types == ["prismatic", "revolute", "continuous"]
    assert [robot.joint_unit(j) for j in range(3)] == ["m", "rad", "rad"]
    assert [robot.joint_unit(0, k) for k in range(4)] == ["m", "m/s", "m/s^2", "m/s^3"]
    assert robot.joint_unit(1, 2) == "rad/s^2"
    assert robot.position_limits[:, 0].tolist() == [-0.25, 0.5]  # m
    assert Robot.iiwa14().joint_types == ["revolute"] * 7
    _refused(lambda: robot.joint_unit(3), "joint index 3 is not an integer 0..2")
    _refused(lambda: robot.joint_unit(0, -1), "order -1 is not an integer >= 0")


# ------------------------------------------------------------- 3. certify's Python API

#: name -> (call, what the one line says)
CERTIFY = {
    "seed -1": (
        lambda: cert.certify(5, -1, workers=1),
        "seed must be an integer 0..2^64 - 1, got -1",
    ),
    "seed 1.5": (lambda: cert.certify(5, 1.5, workers=1), "got 1.5"),
    "seed True": (lambda: cert.certify(5, True, workers=1), "seed must be an integer"),
    "seed 2^64": (lambda: cert.certify(5, 2**64, workers=1), "seed must be an integer"),
    "seed '7'": (lambda: cert.generate(3, "7"), "seed must be an integer"),
    "cases 0": (lambda: cert.certify(0, 1, workers=1), "cases must be an integer 1..10^8"),
    "cases 10^12": (lambda: cert.certify(10**12, 1, workers=1), "got 1000000000000"),
    "cases 2.0": (lambda: cert.plan(2.0, 1), "cases must be an integer"),
    "workers 0": (lambda: cert.certify(5, 1, workers=0), "workers must be an integer 1..256"),
    "workers 10^20": (lambda: cert.certify(5, 1, workers=10**20), "workers must be"),
    "workers '2'": (lambda: cert.run_local([], "2"), "workers must be an integer"),
    "pool 0": (lambda: cert.certify(5, 1, workers=1, pool=0), "pool (bound sets per N and h)"),
    "pool 10^30": (
        lambda: cert.plan(5, 1, pool=10**30),
        "pool (bound sets per N and h) must be an integer 1..10^6",
    ),
    "scheduler 42": (lambda: cert.certify(5, 1, scheduler=42), "scheduler must be an address"),
    "scheduler and workers": (
        lambda: cert.certify(5, 1, workers=2, scheduler="tcp://x:1"),
        "workers and scheduler exclude each other",
    ),
    "on_batch not callable": (
        lambda: cert.certify(5, 1, workers=1, on_batch="x"),
        "on_batch must be callable or None, got str",
    ),
    "governor 'yes'": (
        lambda: cert.certify(5, 1, workers=1, governor="yes"),
        "governor must be True or False",
    ),
    "start -1": (lambda: cert.generate(3, 1, start=-1), "start (first case index)"),
    "indices of text": (
        lambda: cert.generate_indices(["a"], 1, 1),
        "case index must be an integer 0..2^63 - 1, got 'a'",
    ),
    "indices not iterable": (lambda: cert.generate_indices(5, 1, 1), "indices must be an"),
    "bound_set dt 3 ms": (lambda: cert.bound_set(1, 5, 3e-3, 0), "dt 0.003 s is not one of"),
    "bound_set orders 9": (lambda: cert.bound_set(1, 9, 1e-3, 0), "orders must be an integer 1..8"),
    "run_task of a list": (lambda: cert.run_task([1, 2]), "a task must be a dict"),
    "size 0": (lambda: cert.plan(5, 1, size=0), "size (cases per task)"),
}


@pytest.mark.parametrize("name", CERTIFY)
def test_every_bad_certify_argument_is_an_rrnn_error(name):
    call, says = CERTIFY[name]
    _refused(call, says)


def test_a_malformed_scheduler_address_is_an_rrnn_error():
    pytest.importorskip("distributed")
    _refused(
        lambda: cert.certify(5, 1, scheduler="not an address ::"),
        "cannot connect to the Dask scheduler 'not an address ::'",
    )


def test_good_certify_arguments_still_run():
    summary = cert.certify(3, 0, workers=1, pool=1)
    assert summary["cases"] == 3 and summary["seed"] == 0
    big = cert.generate(1, 2**64 - 1)  # the largest seed numpy takes
    assert len(big) == 1


def _children(pid: int) -> list:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rpartition(")")[2].split()[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"  # a zombie has ended


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["api", "cli"])
def test_certify_workers_end_with_their_parent_even_on_sigkill(how, tmp_path):
    # Enough cases that the workers are busy for minutes: before, they ran on 10-60 s after
    # their parent was killed.
    if how == "api":
        cmd = [sys.executable, "-c", "import rrnn.certify as c; c.certify(20000, 3, workers=2)"]
    else:
        cmd = [EXE, "certify", "--cases", "20000", "--seed", "3", "--workers", "2", "--quiet"]
    parent = subprocess.Popen(
        cmd, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 120
        workers = []
        while time.monotonic() < deadline:
            # the spawned workers, not multiprocessing's resource tracker
            workers = [
                p
                for p in _children(parent.pid)
                if "resource_tracker"
                not in Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")
            ]
            if len(workers) >= 2:
                break
            time.sleep(0.2)
        assert len(workers) >= 2, "the workers did not start"
        time.sleep(1.0)  # past the initializer: they are running cases now
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        killed = time.monotonic()
        while time.monotonic() - killed < 5 and any(_alive(p) for p in workers):
            time.sleep(0.05)
        left = [p for p in workers if _alive(p)]
        assert not left, f"workers {left} outlived their parent by 5 s"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()


# ------------------------------------------------------------- 5. an unusable cache folder

CACHE_RUN = textwrap.dedent("""
    import warnings, rrnn
    warnings.simplefilter("always")
    with warnings.catch_warnings(record=True) as seen:
        for dt in (0.01, 0.01, 0.005):
            trace = rrnn.simulate(rrnn.Scenario.preset("line", size=0.02, duration=0.3, dt=dt))
            assert trace.derivatives.shape[1] > 0
    cache = [str(w.message) for w in seen if "viability cache" in str(w.message)]
    print(len(cache))
    print(cache[0] if cache else "")
""")


def _strict_runs(env) -> tuple:
    proc = subprocess.run(
        [sys.executable, "-c", CACHE_RUN], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    count, message = proc.stdout.splitlines()[-2:]
    return int(count), message


def test_a_cache_folder_below_a_file_falls_back_with_one_warning(tmp_path):
    (tmp_path / "file").write_text("x")
    folder = tmp_path / "file" / "rrnn"
    env = dict(os.environ, RRNN_CACHE_DIR=str(folder))
    count, message = _strict_runs(env)
    assert count == 1, message
    assert message.startswith(f"rrnn: viability cache '{folder}' is not usable (")
    assert "RRNN_CACHE_DIR" in message and "\n" not in message


def _as_nobody() -> list:
    if os.geteuid() != 0:
        return []
    if not Path("/usr/bin/setpriv").exists():
        pytest.skip("root without setpriv: file modes cannot stop this process")
    return ["/usr/bin/setpriv", "--reuid=65534", "--regid=65534", "--clear-groups"]


def test_an_unreadable_cache_folder_of_a_non_root_user_falls_back_with_one_warning():
    # The case: every strict simulate failed with a 43-line "filesystem error". pytest's
    # tmp_path is private to root, so the user's home is made where nobody can reach it.
    prefix = _as_nobody()
    base = Path(tempfile.mkdtemp(prefix="rrnn-cache-user-"))
    home, work = base / "home", base / "work"
    try:
        base.chmod(0o755)
        (home / ".cache").mkdir(parents=True)
        work.mkdir()
        work.chmod(0o777)
        (home / ".cache").chmod(0)
        env = {k: v for k, v in os.environ.items() if k not in ("RRNN_CACHE_DIR", "XDG_CACHE_HOME")}
        env["HOME"] = str(home)
        proc = subprocess.run(
            prefix + [EXE, "simulate", *QUICK], capture_output=True, env=env, timeout=300, cwd=work
        )
        stderr = proc.stderr.decode(errors="replace")
        assert "Traceback" not in stderr and "filesystem error" not in stderr, stderr
        assert stderr.count("viability cache") == 1, stderr
        assert f"'{home}/.cache/rrnn' is not usable" in stderr, stderr
        assert proc.returncode in (0, 1), stderr  # it ran: 0 bounds held, 1 a bound violated

        # The library API as that user: one warning over three runs.
        proc = subprocess.run(
            prefix + [sys.executable, "-c", CACHE_RUN],
            capture_output=True,
            text=True,
            env=env,
            timeout=300,
            cwd=work,
        )
        assert proc.returncode == 0, proc.stderr
        count, message = proc.stdout.splitlines()[-2:]
        assert int(count) == 1 and "Permission denied" in message, message
    finally:
        (home / ".cache").chmod(0o755)
        shutil.rmtree(base, ignore_errors=True)
