"""A progress bar (or spinner) on stderr while a long call runs; nothing for short ones."""

from __future__ import annotations

import sys
import threading
import time

#: Runs shorter than this show no progress indicator (s).
PROGRESS_DELAY_S = 1.0
PROGRESS_BAR_WIDTH = 30
SPINNER = "|/-\\"


def enabled(quiet: bool) -> bool:
    """Only for a person watching: not quiet, stdout and stderr both terminals."""
    # A closed stream (``>&-``) is None in sys.
    return (
        not quiet
        and sys.stdout is not None
        and sys.stderr is not None
        and sys.stdout.isatty()
        and sys.stderr.isatty()
    )


def run_with_progress(
    fn,
    label: str,
    enabled: bool,
    stream=None,
    delay: float = PROGRESS_DELAY_S,
    interval: float = 0.1,
    fraction=None,
):
    """Return `fn()`; if it takes longer than `delay` seconds and `enabled`, a spinner with the
    elapsed time runs on `stream` (default stderr) meanwhile and is erased at the end.

    `fn` runs in the calling thread (so Ctrl-C and the atomic writers' clean-up behave as
    usual); the spinner runs in a daemon thread, which keeps turning while the C++ loop runs
    because the loop releases the GIL. With `fraction` (a callable giving 0..1, e.g. from the
    simulator's step counter or a writer's callback) it is a progress bar with a percentage."""
    if not enabled:
        return fn()
    stream = stream if stream is not None else sys.stderr
    stop = threading.Event()

    def spin():
        start = time.monotonic()
        if stop.wait(delay):
            return
        tick, width = 0, 0
        while True:
            elapsed = time.monotonic() - start
            if fraction is not None:
                done = min(max(float(fraction()), 0.0), 1.0)
                filled = int(round(done * PROGRESS_BAR_WIDTH))
                bar = "#" * filled + "." * (PROGRESS_BAR_WIDTH - filled)
                text = f"\r{label} [{bar}] {done * 100:3.0f} %  {elapsed:.1f} s"
            else:
                text = f"\r{SPINNER[tick % len(SPINNER)]} {label}: {elapsed:.1f} s elapsed"
            width = max(width, len(text))
            stream.write(text)
            stream.flush()
            tick += 1
            if stop.wait(interval):
                break
        stream.write("\r" + " " * width + "\r")
        stream.flush()

    spinner = threading.Thread(target=spin, name="rrnn-progress", daemon=True)
    spinner.start()
    try:
        return fn()
    finally:
        stop.set()
        spinner.join()
