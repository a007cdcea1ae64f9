"""What an rrnn MCAP log holds besides its channels: the metadata and attachment names, the
format version, and the error a log that cannot be written or read raises."""

from __future__ import annotations

from rrnn.errors import InputFileError

SCENARIO_METADATA = "rrnn.scenario"
RUN_METADATA = "rrnn.run"
URDF_ATTACHMENT = "robot.urdf"
#: Version of the channel layout; read refuses other versions with a clear message.
LOG_FORMAT = 2


class LogError(InputFileError):
    """A log cannot be written or read: the message names the file and what is wrong where."""
