"""MCAP logs of a simulation that Foxglove opens directly, and that `read` turns back into a Trace.

The channels, schemas and message layout are described in `rrnn.foxglove` (protobuf messages,
simulated time). The file is written by the foxglove-sdk's compiled MCAP writer (zstd chunks,
chunk / data-section / summary / attachment CRCs) and read back by a verifying reader.

Metadata records: "rrnn.scenario" (every Scenario parameter, each value JSON text) and "rrnn.run"
(rrnn version, method, orders, dt, the message layout, the logging rates and the SHA-256 of the
URDF, each value JSON text). Attachment "robot.urdf" (application/xml): the URDF the run used.

Modules: `writer` (write), `reader` (read), `checks` (the metadata against itself and the data),
`mcap_reader` (the verifying MCAP parser), `format` (record names, LOG_FORMAT, LogError).
"""

from rrnn.log.format import LOG_FORMAT, RUN_METADATA, SCENARIO_METADATA, URDF_ATTACHMENT, LogError  # noqa: F401
from rrnn.log.reader import read  # noqa: F401
from rrnn.log.writer import CHUNK_SIZE, publish, write  # noqa: F401
