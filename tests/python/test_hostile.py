"""Hostile use of the command line, through the installed entry point in a real process (real
file descriptors: a full device, a closed stdout): for every case the exit code is 2, stderr is
exactly one line, there is no traceback, and no file below the working directory is new or
changed — including the outputs a command writes as a set (a log and its figures, compare's
figures and metrics.md), which are all written or none.

Also here: a writer killed with SIGKILL leaves a temporary that the next write removes; a signal
during a multi-file write leaves nothing new; symbolic links are written through."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import rrnn
from rrnn import files, log

EXE = str(Path(sys.executable).with_name("rrnn"))
QUICK = ["--path", "line", "--size", "0.02", "--duration", "2"]
LONG = "n" * 300  # above NAME_MAX (255 bytes) on every Linux file system
#: The default log of a QUICK run: the line's name, then the size and duration it changes.
DEFAULT_LOG = "line-rrnn-N5-0.02m-2s.mcap"
FIXTURE_DIR = Path(__file__).resolve().parents[1] / "fixtures"
#: compare on a short, coarse run: every method, every figure, in a few seconds.
FAST_COMPARE = ["compare", "--duration", "0.2", "--dt", "0.01"]


# ---------------------------------------------------------------------- damaged and edited logs


def _rewrite(src: Path, dst: Path, record=None, key=None, value=None, attachment=None):
    """Rewrite the MCAP log `src` as `dst` with one metadata value or the attachment changed;
    the mcap writer recomputes every CRC, so only rrnn's own checks can tell."""
    from mcap.reader import make_reader
    from mcap.writer import CompressionType, Writer

    with open(src, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
        messages = list(reader.iter_messages())
    if record is not None:
        if value is None:
            meta[record].pop(key)
        else:
            meta[record][key] = value
    with open(dst, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD)
        w.start(profile="", library="hostile-test")
        schemas, channels = {}, {}
        for schema, channel, message in messages:
            if schema.id not in schemas:
                schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = w.register_channel(
                    channel.topic, channel.message_encoding, schemas[schema.id], channel.metadata
                )
            w.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
        for name, m in meta.items():
            w.add_metadata(name, m)
        for a in attachments:
            data = attachment(a.data) if attachment is not None else a.data
            w.add_attachment(a.create_time, a.log_time, a.name, a.media_type, data)
        w.finish()


#: name -> (metadata record, key, new JSON text or None to delete it)
EDITS = {
    "orders9.mcap": ("rrnn.run", "orders", "9"),
    "orders_text.mcap": ("rrnn.run", "orders", '"x"'),
    "top_null.mcap": ("rrnn.run", "top_derivative_order", "null"),
    "bound_order2.mcap": ("rrnn.run", "bound_order", "2"),
    "no_base.mcap": ("rrnn.run", "base_link", None),
    "no_scenario_flag.mcap": ("rrnn.run", "has_scenario", "false"),
    "joints6.mcap": ("rrnn.run", "n_joints", "6"),
    "bogus_field.mcap": ("rrnn.scenario", "bogus", "1"),
    "not_json.mcap": ("rrnn.run", "dt", "{"),
    # values of the right kind that contradict the data (rrnn.log.read checks them against it)
    "dt_text.mcap": ("rrnn.run", "dt", '"x"'),
    "dt_zero.mcap": ("rrnn.run", "dt", "0"),
    "dt_double.mcap": ("rrnn.run", "dt", "0.002"),
    "method_foo.mcap": ("rrnn.run", "method", '"foo"'),
    "joint_names_1.mcap": ("rrnn.run", "joint_names", "[1]"),
    "scenario_orders.mcap": ("rrnn.scenario", "orders", "3"),
    "scenario_path.mcap": ("rrnn.scenario", "path", '"circle"'),
    "scenario_bounds.mcap": ("rrnn.scenario", "bounds", "[2.0, 0.3, 0.1, 0.1, 0.2, 0.2]"),
}
#: What the one stderr line says of an edit, beyond naming the file.
EDIT_SAYS = {
    "dt_text.mcap": "'dt_text.mcap': metadata 'rrnn.run' field 'dt' is \"x\"; expected the "
    "control step in s, a finite number > 0",
    "dt_zero.mcap": "'dt_zero.mcap': metadata 'rrnn.run' field 'dt' is 0; expected the control "
    "step in s",
    "dt_double.mcap": "expected sample_stride · a whole number of control steps of dt = 0.002 s",
    "method_foo.mcap": "'method_foo.mcap': metadata 'rrnn.run' field 'method' is \"foo\"; "
    "expected one of rrnn, pinv, rnn",
    "joint_names_1.mcap": "'joint_names_1.mcap': metadata 'rrnn.run' field 'joint_names' is [1]; "
    "expected a list of n_joints = 7",
    "scenario_orders.mcap": "'scenario_orders.mcap': metadata 'rrnn.scenario' field 'orders' is "
    "3; expected 5",
    "scenario_path.mcap": "'scenario_path.mcap': metadata 'rrnn.scenario' describes a path "
    '("path": "circle"',
    "scenario_bounds.mcap": "'scenario_bounds.mcap': metadata 'rrnn.scenario' field 'bounds' is "
    "[2.0, 0.3, 0.1, 0.1, 0.2, 0.2]",
}


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Every input file the cases name, made once."""
    d = tmp_path_factory.mktemp("hostile-inputs")
    trace = rrnn.simulate(rrnn.Scenario.preset("line", size=0.02, duration=0.5))
    good = log.write(trace, d / "good.mcap")
    data = good.read_bytes()
    (d / "truncated.mcap").write_bytes(data[: len(data) * 2 // 3])
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0x10  # inside the compressed chunk
    (d / "flipped.mcap").write_bytes(bytes(flipped))
    for name, (record, key, value) in EDITS.items():
        _rewrite(good, d / name, record, key, value)
    _rewrite(
        good,
        d / "urdf_edited.mcap",
        attachment=lambda urdf: (
            urdf.replace(b'xyz="0 0 0.42"', b'xyz="0 0 0.43"', 1)
            if b'xyz="0 0 0.42"' in urdf
            else urdf + b" "
        ),
    )
    return d


@pytest.fixture
def cwd(tmp_path, inputs):
    """A working directory with the inputs, an old log where the default name points, a figure
    directory and an output directory that each block one file of a set."""
    for p in inputs.iterdir():
        shutil.copy(p, tmp_path / p.name)
    (tmp_path / DEFAULT_LOG).write_bytes(b"the previous run's log")
    (tmp_path / "figs").mkdir()
    (tmp_path / "figs_blocked").mkdir()
    (tmp_path / "figs_blocked" / "joints-line-rrnn-N5.png").mkdir()  # the 2nd figure fails
    (tmp_path / "out_blocked").mkdir()
    (tmp_path / "out_blocked" / "metrics.md").mkdir()  # compare's last file fails
    (tmp_path / "out_blocked" / "tracking-circle.png").write_bytes(b"an old figure")
    (tmp_path / "a_file").write_text("not a directory")
    os.symlink("missing_dir/x.mcap", tmp_path / "dangling.mcap")
    os.symlink("loop.mcap", tmp_path / "loop.mcap")
    os.symlink(os.devnull, tmp_path / "null.mcap")
    os.mkfifo(tmp_path / "fifo.mcap")
    return tmp_path


def _snapshot(root: Path) -> dict:
    """Every entry below root: kind, size, mtime and content hash (links by their target)."""
    import hashlib

    snap = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        if p.is_symlink():
            what = ("link", os.readlink(p))
        elif p.is_file():
            what = ("file", st.st_size, st.st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        else:
            what = ("other", st.st_mode)
        snap[str(p.relative_to(root))] = what
    return snap


def _run(args, stdout="pipe", cwd=None, timeout=300):
    """Run `rrnn args` with stdout a pipe, the full device (/dev/full) or closed (>&-)."""
    cmd = [EXE, *args]
    if stdout == "closed":
        cmd = ["bash", "-c", 'exec "$0" "$@" >&-', *cmd]
    out = {"pipe": subprocess.PIPE, "full": None, "closed": None}[stdout]
    sink = open("/dev/full", "w") if stdout == "full" else None
    try:
        proc = subprocess.run(
            cmd,
            stdout=sink if sink else out,
            stderr=subprocess.PIPE,
            text=True,
            timeout=timeout,
            cwd=cwd,
            env=dict(os.environ, COLUMNS="100"),
        )
    finally:
        if sink:
            sink.close()
    return proc.returncode, proc.stdout or "", proc.stderr


def xfail(reason):
    return pytest.mark.xfail(strict=True, reason=reason)


#: (args, stdout, substring of the one stderr line, marks...). Paths are relative to the cwd.
CASES = [
    # --- names longer than the file system allows, in every option that names a file
    (["simulate", *QUICK, "--out", LONG + ".mcap"], "pipe", "above the file system's limit"),
    (["simulate", *QUICK, "--out", LONG + "/"], "pipe", "File name too long"),
    (["simulate", *QUICK, "--out", f"figs/{LONG}/x.mcap"], "pipe", "File name too long"),
    (["simulate", *QUICK, "--figures", LONG], "pipe", "File name too long"),
    (["plot", "good.mcap", "--out", LONG], "pipe", "File name too long"),
    (["compare", "--out", LONG], "pipe", "File name too long"),
    (["simulate", "--limits", LONG + ".yaml"], "pipe", "--limits"),
    (["simulate", "--path", "waypoints", "--waypoints", LONG + ".csv"], "pipe", "--waypoints"),
    (["simulate", "--urdf", LONG + ".urdf"], "pipe", "--urdf"),
    (["plot", LONG + ".mcap"], "pipe", "does not exist"),
    # --- places that cannot be written (root included: kernel file systems refuse)
    (["simulate", *QUICK, "--out", "/sys/x.mcap"], "pipe", "cannot write log '/sys/x.mcap'"),
    (["simulate", *QUICK, "--out", "/proc/x.mcap"], "pipe", "cannot write log '/proc/x.mcap'"),
    (["simulate", *QUICK, "--figures", "/sys"], "pipe", "figure directory '/sys'"),
    (["compare", "--out", "/sys"], "pipe", "output directory '/sys' is not writable"),
    (["plot", "good.mcap", "--out", "/proc"], "pipe", "output directory '/proc'"),
    (["simulate", *QUICK, "--out", "a_file/x.mcap"], "pipe", "'a_file' is not a directory"),
    (["simulate", *QUICK, "--out", "nowhere/"], "pipe", "directory 'nowhere/' does not exist"),
    (["simulate", *QUICK, "--figures", "a_file"], "pipe", "Directory 'a_file' is a file"),
    # --- outputs that are not regular files, and symbolic links that cannot be written through
    (
        ["simulate", *QUICK, "--out", "dangling.mcap"],
        "pipe",
        "(the target of the symbolic link 'dangling.mcap'): directory",
    ),
    (["simulate", *QUICK, "--out", "loop.mcap"], "pipe", "loop.mcap"),
    (["simulate", *QUICK, "--out", "null.mcap"], "pipe", "not a regular file"),
    (["simulate", *QUICK, "--out", "/dev/null"], "pipe", "not a regular file"),
    (["simulate", *QUICK, "--out", "fifo.mcap"], "pipe", "not a regular file"),
    (["simulate", *QUICK, "--out", "figs"], "pipe", "it is a directory"),
    # --- standard output full or closed: nothing printed, so nothing written either
    (["simulate", *QUICK, "--json"], "full", "cannot write to standard output"),
    (["simulate", *QUICK], "full", "cannot write to standard output"),
    (["simulate", *QUICK, "--figures", "figs"], "full", "cannot write to standard output"),
    (["simulate", *QUICK, "--json"], "closed", "standard output is closed"),
    (["simulate", *QUICK, "--figures", "figs"], "closed", "standard output is closed"),
    (["info"], "full", "rrnn info: error: cannot write to standard output"),
    (["info"], "closed", "standard output is closed"),
    (["plot", "good.mcap", "--out", "figs"], "full", "cannot write to standard output"),
    (["plot", "good.mcap", "--out", "figs"], "closed", "standard output is closed"),
    (["--help"], "full", "cannot write to standard output"),
    (["simulate", "--help"], "closed", "standard output is closed"),
    (["--version"], "closed", "standard output is closed"),
    ([*FAST_COMPARE, "--out", "figs"], "full", "cannot write to standard output"),
    # --- a set of outputs where one part fails: none is written, the old files stay
    (["simulate", *QUICK, "--figures", "figs_blocked"], "pipe", "it is a directory"),
    ([*FAST_COMPARE, "--out", "out_blocked"], "pipe", "metrics.md"),
    # --- damaged and hand-edited logs (CRCs valid) in rrnn plot
    (["plot", "flipped.mcap", "--out", "figs"], "pipe", "fails its CRC"),
    (["plot", "truncated.mcap", "--out", "figs"], "pipe", "truncated"),
    (["plot", "urdf_edited.mcap", "--out", "figs"], "pipe", "SHA-256"),
    (["plot", "good.mcap", "flipped.mcap", "--out", "figs"], "pipe", "flipped.mcap"),
    *[(["plot", name, "--out", "figs"], "pipe", EDIT_SAYS.get(name, name)) for name in EDITS],
    # --- a finite-difference spacing the run is too short for (it would print as a measured 0)
    (["simulate", *QUICK, "--fd-spacing", "5"], "pipe", "--fd-spacing 5: the finite difference"),
    (
        ["simulate", "--path", "line", "--size", "0.02", "--duration", "0.04"],
        "pipe",
        "--duration 0.04: the finite difference of order N = 5",
    ),
    (["compare", "--duration", "0.02"], "pipe", "give --duration ≥ 0.05 s"),
    # --- no command, a warning from a dependency next to an error
    ([], "pipe", "rrnn: error: missing command"),
    (["simulate", "--size", "1e308"], "pipe", "beyond the arm's reach"),
    # --- starts and measurements no arm has
    (
        ["simulate", *QUICK, "--start-offset", "1=1e300"],
        "pipe",
        "the arm would start at 1e+300 rad, outside the model's joint limits",
    ),
    (
        ["simulate", *QUICK, "--start-offset", "4=-1"],
        "pipe",
        "start_offset of joint 4 (iiwa_joint_4): the arm would start at -2.2 rad",
    ),
    (["simulate", *QUICK, "--noise", "1e300"], "pipe", "is not a measurement"),
    # inside the model's limits (±2.0944 rad) but outside the ±2 rad bound strict mode holds
    (
        ["simulate", *QUICK, "--start-offset", "4=-0.85"],
        "pipe",
        "the start q0 + start_offset: viability: joint 4 order 0 (angle) value -2.05 rad is "
        "outside its bounds [-2, 2] rad",
    ),
    (["simulate", "--dt", "10"], "pipe", "strict mode at --dt 10: viability"),
    # --- a chain too short for the exact joint reference (its J J^T is singular everywhere)
    (
        [
            "simulate",
            "--urdf",
            str(FIXTURE_DIR / "planar2.urdf"),
            "--path",
            "line",
            "--size",
            "0.02",
        ],
        "pipe",
        "planar2 has 2 moving joint(s); the exact reference",
    ),
    # --- logging rates no whole number of samples gives (the QUICK run samples at 1 kHz)
    (
        ["simulate", *QUICK, "--log-rate", "1e-300", "--out", "x.mcap"],
        "pipe",
        "(--log-rate) 1e-300 Hz is below one logged interval",
    ),
    (
        ["simulate", *QUICK, "--log-rate", "1e300", "--out", "x.mcap"],
        "pipe",
        "(--log-rate) 1e+300 Hz is above the run's sample rate of 1000 Hz",
    ),
    (
        ["simulate", *QUICK, "--log-rate", "1001", "--out", "x.mcap"],
        "pipe",
        "(--log-rate) 1001 Hz is above the run's sample rate of 1000 Hz",
    ),
    (
        ["simulate", *QUICK, "--log-rate", "300", "--out", "x.mcap"],
        "pipe",
        "(--log-rate) 300 Hz is not 1000 Hz divided by a whole number k",
    ),
    # --- a single-valued option given twice (Click would keep the last, silently)
    (
        ["simulate", *QUICK, "--orders", "5", "--orders", "3"],
        "pipe",
        "--orders given more than once",
    ),
    (["simulate", *QUICK, "-N", "5", "--orders", "3"], "pipe", "--orders given more than once"),
    (["simulate", *QUICK, "--strict", "--no-strict"], "pipe", "--strict given more than once"),
    (["simulate", *QUICK, "--out", "a.mcap", "--out=b.mcap"], "pipe", "--out given more than once"),
    (["simulate", "--path", "line", *QUICK], "pipe", "--path given more than once"),
    (["simulate", *QUICK, "-q", "--quiet"], "pipe", "--quiet given more than once"),
    (["info", "--urdf", "a.urdf", "--urdf", "b.urdf"], "pipe", "--urdf given more than once"),
    (["plot", "good.mcap", "--out", "figs", "--out", "figs"], "pipe", "--out given more than once"),
    (["compare", "--dt", "0.01", "--dt", "0.02"], "pipe", "--dt given more than once"),
    (["certify", "--seed", "1", "--seed", "2"], "pipe", "--seed given more than once"),
    # --- a repeatable option: each joint at most once
    (
        ["simulate", *QUICK, "--start-offset", "1=0.01", "--start-offset", "1=0.02"],
        "pipe",
        "joint 1 is given twice (0.01 rad and 0.02 rad)",
    ),
    (
        [
            "simulate",
            *QUICK,
            "--start-offset",
            "2=0.01",
            "--start-offset",
            "3=0",
            "--start-offset",
            "02=0.01",
        ],
        "pipe",
        "joint 2 is given twice",
    ),
    # --- a reference step the run never reaches (recorded, never applied)
    (
        ["simulate", *QUICK, "--reference-step", "5,0,0,0.01"],
        "pipe",
        "the step time 5 s is outside the run, [0, 2) s",
    ),
    (["simulate", *QUICK, "--reference-step", "2,0,0,0.01"], "pipe", "outside the run"),
    (["simulate", *QUICK, "--reference-step", "-0.5,0,0,0.01"], "pipe", "outside the run"),
    (["simulate", *QUICK, "--reference-step", "1e308,0,0,0"], "pipe", "outside the run"),
    (["simulate", *QUICK, "--reference-step", "nan,0,0,0"], "pipe", "outside the run"),
    # --- numbers that would overflow later, and options out of their range
    (
        ["simulate", "--duration", "1e308"],
        "pipe",
        "'--duration': '1e308' is above the largest accepted value",
    ),
    (["simulate", "--duration", "1e10"], "pipe", "above the largest accepted value, 3.2e+07 s"),
    (["simulate", "--dt", "1e308"], "pipe", "'--dt': '1e308' is above the largest accepted"),
    (["simulate", "--dt", "4e7"], "pipe", "above the largest accepted value, 3.2e+07 s"),
    (["simulate", "--seed", "-1"], "pipe", "'--seed': -1 is not in the range"),
    (["simulate", "--seed", str(2**64)], "pipe", "'--seed'"),
    (["simulate", "--port", "70000"], "pipe", "'--port': 70000 is not in the range"),
    (["simulate", "--speed", "1e308"], "pipe", "'--speed': '1e308' is above the largest"),
    (
        ["simulate", *QUICK, "--noise", "inf"],
        "pipe",
        "--noise inf: noise (rad) must be a finite number >= 0",
    ),
    (["simulate", *QUICK, "--noise", "nan"], "pipe", "--noise nan"),
    (
        ["certify", "--workers", "100000000000000000000"],
        "pipe",
        "'--workers': 100000000000000000000 is not in the range 1<=x<=1024",
    ),
    (["certify", "--workers", "0"], "pipe", "'--workers': 0 is not in the range"),
    (["certify", "--seed", "-1"], "pipe", "'--seed': -1 is not in the range"),
    (["certify", "--cases", "1000000000000"], "pipe", "'--cases': 1000000000000 is not in"),
    (["certify", "--cases", "0"], "pipe", "'--cases': 0 is not in the range"),
    (["certify", "--pool", "0"], "pipe", "'--pool': 0 is not in the range"),
    (
        ["certify", "--scheduler", "not an address"],
        "pipe",
        "'not an address' is not a scheduler address [PROTOCOL://]HOST:PORT",
    ),
    (["certify", "--scheduler", "tcp://host:99999"], "pipe", "is not a scheduler address"),
    (["certify", "--scheduler", "tcp://:8786"], "pipe", "is not a scheduler address"),
    (["certify", "--scheduler", "http://host:8786"], "pipe", "is not a scheduler address"),
]


def _params():
    out = []
    for args, stdout, needle, *marks in CASES:
        name = " ".join(a if len(a) < 40 else f"<{len(a)} chars>" for a in args) or "(none)"
        out.append(pytest.param(args, stdout, needle, id=f"{name} [stdout {stdout}]", marks=marks))
    return out


def test_the_table_is_large():
    assert len(CASES) >= 90


@pytest.mark.parametrize("args, stdout, needle", _params())
def test_hostile_input_is_one_line_exit_2_and_leaves_everything_as_it_was(
    cwd, args, stdout, needle
):
    before = _snapshot(cwd)
    code, out, err = _run(args, stdout, cwd=cwd)
    assert "Traceback" not in out + err, err
    assert code == 2, (code, err)
    assert len(err.splitlines()) == 1 and err.endswith("\n"), err
    assert err.startswith("rrnn"), err
    assert needle in err, err
    assert _snapshot(cwd) == before  # nothing new, nothing changed, nothing left behind


# ------------------------------------------------------------------------ not failures


def test_no_command_prints_the_usage_on_stdout(tmp_path):
    code, out, err = _run([], cwd=tmp_path)
    assert code == 2 and out.startswith("Usage: rrnn")
    assert err == "rrnn: error: missing command (see 'rrnn --help')\n"


def test_a_symbolic_link_is_written_through(tmp_path):
    (tmp_path / "logs").mkdir()
    target = tmp_path / "logs" / "run.mcap"
    target.write_bytes(b"old")
    os.symlink("logs/run.mcap", tmp_path / "latest.mcap")
    code, out, err = _run(["simulate", *QUICK, "-q", "--out", "latest.mcap"], cwd=tmp_path)
    assert code == 0, err
    assert os.readlink(tmp_path / "latest.mcap") == "logs/run.mcap"  # still the link
    assert log.read(target).metrics["max_error_m"] >= 0  # the file it points to is the log
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest.mcap", "logs"]
    assert sorted(p.name for p in (tmp_path / "logs").iterdir()) == ["run.mcap"]


def test_out_directory_with_a_separator_writes_the_default_name_inside(tmp_path):
    (tmp_path / "runs").mkdir()
    code, _, err = _run(["simulate", *QUICK, "-q", "--out", "runs/"], cwd=tmp_path)
    assert code == 0, err
    assert [p.name for p in (tmp_path / "runs").iterdir()] == [DEFAULT_LOG]


def test_a_legal_name_of_the_longest_length_is_written(tmp_path):
    name = "x" * (os.pathconf(tmp_path, "PC_NAME_MAX") - len(".mcap")) + ".mcap"
    code, _, err = _run(["simulate", *QUICK, "-q", "--out", name], cwd=tmp_path)
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_a_warning_of_a_successful_run_is_one_line_without_a_source_path():
    import warnings

    from click.testing import CliRunner

    from rrnn.cli import main

    def warn_then_succeed(*args, **kwargs):
        warnings.warn("overflow encountered in dot", RuntimeWarning)
        warnings.warn("overflow encountered in dot", RuntimeWarning)
        return None

    import rrnn.cli.info as info

    original = info.need_stdout
    info.need_stdout = lambda what: warn_then_succeed()
    try:
        result = CliRunner().invoke(main, ["info"], prog_name="rrnn")
    finally:
        info.need_stdout = original
    assert result.exit_code == 0, result.output
    assert result.stderr == "rrnn info: warning: RuntimeWarning: overflow encountered in dot\n"


def test_a_killed_writers_temporary_is_removed_by_the_next_write(tmp_path):
    """SIGKILL while the log is written (after the run, whose length makes the write long)
    leaves the writer's temporary; the next write to that directory removes it."""
    proc = subprocess.Popen(
        [EXE, "simulate", "--path", "circle", "--duration", "60", "-q", "--out", "big.mcap"],
        cwd=tmp_path,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    temps = []
    while time.monotonic() < deadline and not temps:
        temps = [
            p
            for p in tmp_path.iterdir()
            if files.TEMP_NAME.fullmatch(p.name) and p.stat().st_size > 0
        ]
        time.sleep(0.02)
    proc.kill()
    proc.wait()
    assert temps, "the writer never started its temporary file"
    left = [p.name for p in tmp_path.iterdir()]
    assert left and all(files.TEMP_NAME.fullmatch(n) for n in left), left  # SIGKILL: left over
    time.sleep(files.STALE_TEMP_AGE_S + 0.1)  # untouched since the kill, and unlocked
    code, _, err = _run(["simulate", *QUICK, "-q", "--out", "next.mcap"], cwd=tmp_path)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["next.mcap"]


def test_a_live_writers_temporary_is_left_alone(tmp_path):
    """A temporary another writer still holds (locked) survives a write beside it, however
    old its modification time."""
    with files.atomic_output(tmp_path / "slow.bin") as stream:
        stream.write(b"partial")
        stream.flush()
        tmp = [p for p in tmp_path.iterdir() if files.TEMP_NAME.fullmatch(p.name)]
        old = time.time() - 100 * files.STALE_TEMP_AGE_S
        os.utime(tmp[0], (old, old))
        files.write_text(tmp_path / "other.txt", "x")
        assert tmp[0].exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.txt", "slow.bin"]


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_during_compares_writing_leaves_nothing_new(tmp_path, signum, code):
    """The figures of compare take seconds to draw; a signal then leaves the old metrics.md
    and the old figure exactly as they were and no new figure beside them."""
    (tmp_path / "metrics.md").write_text("old table")
    (tmp_path / "tracking-circle.png").write_bytes(b"old figure")
    before = _snapshot(tmp_path)
    proc = subprocess.Popen(
        [EXE, *FAST_COMPARE, "--out", str(tmp_path), "-q"], stderr=subprocess.PIPE, text=True
    )

    def staged(p) -> bool:
        # A temporary can be renamed into place between the listing and the stat.
        try:
            return bool(files.TEMP_NAME.fullmatch(p.name)) and p.stat().st_size > 0
        except FileNotFoundError:
            return False

    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if any(staged(p) for p in tmp_path.iterdir()):
                break  # at least one figure is staged
            time.sleep(0.01)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, err
    assert "Traceback" not in err
    assert _snapshot(tmp_path) == before


# ------------------------------------------------------------------------------ exit codes
@pytest.mark.parametrize(
    "args, code",
    [
        ([*QUICK], 0),
        ([*QUICK, "--json"], 0),
        ([*QUICK, "--method", "pinv", "--timing", "const"], 1),  # a velocity jump at the start
        ([*QUICK, "--method", "pinv", "--timing", "const", "--json"], 1),
        ([*QUICK, "--method", "pinv", "--timing", "const", "-q"], 1),
        ([*QUICK, "-N", "7"], 1),  # orders 6, 7 unbounded: no filter, order 4 overshoots
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else str(v),
)
def test_simulate_exits_1_when_a_bound_was_violated_and_0_when_every_bound_held(
    tmp_path, args, code
):
    got, out, err = _run(["simulate", *args, "--out", "run.mcap"], cwd=tmp_path)
    m = log.read(tmp_path / "run.mcap").metrics
    held = m["within_bounds_states"] and m["within_bounds_finite_differences"]
    assert got == code == (0 if held else 1), err
    if "-q" not in args and "--json" not in args:
        assert ("BOUNDS VIOLATED" in out) == (code == 1), out


def test_every_commands_help_states_its_exit_codes():
    for command in ("simulate", "compare", "info", "plot", "certify"):
        code, out, _ = _run([command, "--help"])
        text = " ".join(out.split())
        assert code == 0 and "Exit codes: 0 done" in text, (command, text)
        assert "2 refused" in text and "130 / 143 ended by SIGINT / SIGTERM" in text, command
    _, out, _ = _run(["simulate", "--help"])
    assert "1 the run finished and some bound was violated" in " ".join(out.split())


#: Start-up, from the first line of rrnn.cli on: its imports, the parsing, the scenario and
#: its strict tables, the run. The bare interpreter and `import rrnn` come before any code of
#: the command line can run.
STARTUP = (
    "import sys, rrnn; sys.stderr.write('ready\\n'); sys.stderr.flush(); "
    "from rrnn.cli import main; main(sys.argv[1:])"
)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("delay", [0.03, 0.06, 0.1, 0.2, 0.4, 0.8])
def test_a_signal_at_any_moment_of_start_up_ends_with_128_plus_signum(tmp_path, signum, delay):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            STARTUP,
            "simulate",
            "--path",
            "circle",
            "--duration",
            "2000",
            "-q",
            "--out",
            "run.mcap",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr.readline() == "ready\n"
        time.sleep(delay)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 128 + signum, err
    assert err == "rrnn: interrupted\n", err
    assert list(tmp_path.iterdir()) == []
