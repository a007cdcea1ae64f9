"""The process shell every `rrnn` command shares: the one-line error funnel, the standard
descriptors, a closed or full stdout, signals and the worker thread, and warnings.

Errors in what the user gave end the command with ONE line on stderr,
``rrnn <command>: error: <option>: <library message>``, and exit code 2, before anything is
written. Exit codes: 0 done (and, for `simulate`, every bound held), 1 the run finished and a
bound was violated, 2 refused, 130 / 143 ended by SIGINT / SIGTERM.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import warnings

import click

import rrnn
from rrnn import files

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}
#: Exit codes a script can rely on.
EXIT_OK, EXIT_VIOLATION, EXIT_REFUSED = 0, 1, 2
EXIT_CODES_HELP = (
    "Exit codes: 0 done{ok}; 1 {violation}; 2 refused (one line on stderr, "
    "nothing written); 130 / 143 ended by SIGINT / SIGTERM."
)


def exit_codes(ok: str = "", violation: str = "never") -> str:
    """The --help paragraph on exit codes."""
    return "\n\n" + EXIT_CODES_HELP.format(ok=ok, violation=violation)


class CliError(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = EXIT_REFUSED


def one_line(text) -> str:
    return " ".join(str(text).split()).removeprefix("rrnn: ")


def fail(message: str):
    exc = CliError(one_line(message))
    exc.ctx = click.get_current_context(silent=True)
    raise exc


def refuse(option: str, exc: BaseException):
    """One error line: `option: message` (the message's own leading file name dropped when the
    option already shows it)."""
    detail = getattr(exc, "strerror", None) if isinstance(exc, OSError) else None
    text = str(detail or exc).removeprefix("rrnn: ")
    value = option.partition(" ")[2]
    if value and text.startswith(value + ": "):
        text = text[len(value) + 2 :]
    fail(f"{option}: {text}" if option else text)


def library(option: str, fn, *args, **kwargs):
    """fn(*args), with a library error shown after the option it concerns."""
    try:
        return fn(*args, **kwargs)
    except (rrnn.RrnnError, OSError) as exc:
        refuse(option, exc)


# ----------------------------------------------------------------------------- signals
def _leave_at_once(signum, frame):
    """A signal while nothing is written ends the process at once with 128 + signum."""
    os.write(2, b"rrnn: interrupted\n")
    os._exit(128 + signum)


def _unwind(signum, frame):
    """Inside a command: SIGINT and SIGTERM unwind through the writers' clean-up, so a killed
    run leaves no temporary or partial file behind (SystemExit, not KeyboardInterrupt, which
    Click would answer with a stray empty line on stderr)."""
    raise SystemExit(128 + signum)


def install_command_handlers() -> dict:
    """The handlers while a command runs; returns the previous ones."""
    return _on_signals(_unwind)


def _on_signals(handler) -> dict:
    if threading.current_thread() is not threading.main_thread():
        return {}
    return {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}


def in_worker(fn, on_cancel=None, name: str = "rrnn-worker"):
    """fn() in a worker thread while the main thread stays in Python, where signal handlers run:
    Ctrl-C and SIGTERM then end the command at once (128 + signum) after `on_cancel()` (e.g. a
    cancel flag the C++ loop polls). Nothing may be written yet: nothing is cleaned up."""
    outcome = {}

    def work():
        try:
            outcome["value"] = fn()
        except BaseException as exc:  # handed to the main thread
            outcome["error"] = exc

    def on_signal(signum, frame):
        if on_cancel is not None:
            on_cancel()
        _leave_at_once(signum, frame)

    worker = threading.Thread(target=work, name=name, daemon=True)
    previous = _on_signals(on_signal)
    try:
        worker.start()
        while worker.is_alive():
            worker.join(0.02)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


# ----------------------------------------------------------------------------- descriptors
def guard_standard_descriptors() -> None:
    """Open /dev/null on a closed fd 0, 1 or 2 (``>&-``): else the first file this process opens
    (a log's temporary) would get that number, and anything printed to it would land inside."""
    for fd in (0, 1, 2):
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_RDWR)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)


def need_stdout(what: str) -> None:
    """Fail before anything runs when the command has to print and stdout is closed."""
    if sys.stdout is None:
        fail(
            f"cannot {what}: standard output is closed; redirect it (e.g. > /dev/null)"
            + (" or pass --quiet" if "summary" in what else "")
        )


def silence_stdout() -> None:
    """After a failed write to stdout, point fd 1 at /dev/null: what is still buffered then
    goes nowhere at exit instead of failing a second time with a traceback."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, fd)
    os.close(null)


def fail_stdout_if_broken() -> None:
    """Flush stdout now, so a full device or a closed pipe is reported as one error line."""
    if sys.stdout is None:
        return
    try:
        sys.stdout.flush()
    except OSError as exc:
        silence_stdout()
        fail(f"cannot write to standard output: {exc.strerror or exc}")


def emit(text: str) -> None:
    """Print `text` and flush: inside files.all_or_none() a failure to print (full device,
    closed pipe) keeps every file of the command from being written."""
    try:
        click.echo(text)
    except OSError as exc:
        silence_stdout()
        fail(f"cannot write to standard output: {exc.strerror or exc}")
    fail_stdout_if_broken()


def status(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


# ----------------------------------------------------------------------------- warnings
def report_warnings(caught, where: str) -> None:
    """Warnings of a command that succeeded, one line each (repeats dropped), without the file
    and source line of the dependency that raised them."""
    seen = set()
    for w in caught:
        line = f"{where}: warning: {w.category.__name__}: {one_line(w.message)}"
        if line not in seen:
            seen.add(line)
            click.echo(line, err=True)


@contextlib.contextmanager
def harmless_warnings_silenced():
    """Drawing figures of a diverged run (inf and NaN samples) makes numpy and matplotlib warn
    about values they then leave out of the plot, which is what a figure of such a run should
    show; nothing for the user to act on."""
    import numpy as np

    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", UserWarning)
        yield


# ----------------------------------------------------------------------------- the group
class Group(click.Group):
    """Runs in non-standalone mode and reports every Click error as one line on stderr."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        previous = install_command_handlers()
        guard_standard_descriptors()
        given = sys.argv[1:] if args is None else list(args)
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                code = self._run(given, prog_name, complete_var, **extra)
        finally:
            for s, h in previous.items():
                signal.signal(s, h)
        if code == EXIT_OK:
            report_warnings(caught, self._where(given))
        if standalone_mode:
            sys.exit(code)
        return code

    def _where(self, given) -> str:
        command = next((a for a in given if a in self.commands), None)
        return f"rrnn {command}" if command else "rrnn"

    def _run(self, given, prog_name, complete_var, **extra) -> int:
        try:
            if "--version" in given:
                need_stdout("print the version")
            elif not given or any(a in ("-h", "--help") for a in given):
                need_stdout("print the usage")
            if not given:
                # No command: the usage where a person reads it, one line of error, exit 2.
                with click.Context(self, info_name=prog_name or "rrnn") as ctx:
                    click.echo(ctx.get_help())
                fail_stdout_if_broken()
                click.echo("rrnn: error: missing command (see 'rrnn --help')", err=True)
                return EXIT_REFUSED
            rv = super().main(
                args=given,
                prog_name=prog_name,
                complete_var=complete_var,
                standalone_mode=False,
                **extra,
            )
            fail_stdout_if_broken()
            return rv if isinstance(rv, int) else EXIT_OK
        except click.ClickException as exc:
            ctx = getattr(exc, "ctx", None)
            where = ctx.command_path if ctx is not None else "rrnn"
            hint = (
                f" (see '{ctx.command_path} --help')"
                if isinstance(exc, click.UsageError) and ctx is not None
                else ""
            )
            click.echo(f"{where}: error: {one_line(exc.format_message())}{hint}", err=True)
            return exc.exit_code
        except (click.Abort, KeyboardInterrupt):
            click.echo("rrnn: interrupted", err=True)
            return 130
        except SystemExit as exc:
            if exc.code not in (128 + signal.SIGINT, 128 + signal.SIGTERM):
                raise
            click.echo("rrnn: interrupted", err=True)  # after the writers' clean-up
            return exc.code
        except OSError as exc:
            # An OS error no check foresaw (stdout on a full device or a closed pipe while
            # Click prints help, a file vanishing under us): one line, not a traceback.
            silence_stdout()
            if getattr(exc, "filename", None) is None:
                what = "cannot write to standard output"
            else:
                what = f"{files.shown(exc.filename)}"
            click.echo(f"{self._where(given)}: error: {what}: {exc.strerror or exc}", err=True)
            return EXIT_REFUSED
