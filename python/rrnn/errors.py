"""The package's one error base: everything rrnn raises for bad input derives from RrnnError
(a ValueError), whether it comes from C++ (rrnn::Error) or from Python."""

from rrnn._core import RrnnError

__all__ = ["RrnnError", "InputFileError"]


class InputFileError(RrnnError):
    """A file the user gave (limits, waypoints, log) cannot be read or is malformed."""
