"""The package's one error base: everything rrnn raises for bad input derives from RrnnError
(a ValueError), whether it comes from C++ (rrnn::Error) or from Python.

``RrnnError.field`` names the config field or argument at fault ("dt", "limits", "gains", "q0",
…; None when no single one is): ``raise RrnnError(message, field="dt")``. The CLI maps it to its
option, so a message never has to be parsed to know what it is about.
"""

from rrnn._core import RrnnError

__all__ = ["RrnnError", "InputFileError"]


class InputFileError(RrnnError):
    """A file the user gave (limits, waypoints, log) cannot be read or is malformed."""
