"""The ``rrnn`` command line (Click). Wiring only: scenarios, the simulator, logs, figures,
reports and progress live in their own modules; the process shell every command shares in
`rrnn.cli.shell`, each command in its own module taking one options object.
"""

import os as _os
import signal as _signal
import threading as _threading


def _leave_at_once(signum, frame):
    """Before a command has opened anything, a signal ends the process with 128 + signum."""
    _os.write(2, b"rrnn: interrupted\n")
    _os._exit(128 + signum)


# First, before the imports below (click, the commands: a tenth of a second): a signal during
# start-up ends with 130 / 143, not a traceback or a bare signal status. Only `import rrnn`
# itself, which Python runs before this package, comes earlier.
if _threading.current_thread() is _threading.main_thread():
    for _s in (_signal.SIGINT, _signal.SIGTERM):
        _signal.signal(_s, _leave_at_once)

import click  # noqa: E402

import rrnn  # noqa: E402

# The modules, not their commands, are the package's attributes (rrnn.cli.simulate is the module).
from rrnn.cli import certify, compare, info, plot, simulate  # noqa: E402
from rrnn.cli.shell import CONTEXT, Group  # noqa: E402

__all__ = ["main", "run"]


@click.group(cls=Group, context_settings=CONTEXT)
@click.version_option(rrnn.__version__, prog_name="rrnn")
def main() -> None:
    """Kinematic control of redundant arms under joint limits of every derivative order.

    Simulates the recursive recurrent neural network (RRNN) of Li & Li 2022 and two baselines on
    a KUKA LBR iiwa 14 (or any serial URDF chain), measures every order against its bounds, and
    draws the paper's figures. Units: m, s, rad, rad/s^k; errors are reported in mm; gains in 1/s.

    Exit codes: 0 done; 1 `simulate` ran and a bound was violated, or `certify` found a
    violation; 2 refused (one line on stderr, nothing written); 130 / 143 SIGINT / SIGTERM.
    """


for _module in (info, simulate, compare, plot, certify):
    main.add_command(getattr(_module, _module.__name__.rpartition(".")[2]))


def run(argv: list | None = None) -> int:
    """main() without sys.exit, for tests."""
    return main.main(args=argv, standalone_mode=False)
