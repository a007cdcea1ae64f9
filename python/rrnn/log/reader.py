"""Reading an MCAP log back into a Trace: every byte verified (`rrnn.log.mcap_reader`), then
the metadata checked against itself and the data (`rrnn.log.checks`)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pathlib

import numpy as np

from rrnn import files
from rrnn import foxglove as fg
from rrnn.log import checks
from rrnn.log.format import LOG_FORMAT, RUN_METADATA, SCENARIO_METADATA, URDF_ATTACHMENT, LogError
from rrnn.log.mcap_reader import McapFile
from rrnn.robot import Robot
from rrnn.scenarios import Scenario
from rrnn.simulate import Trace


def read(path) -> Trace:
    """Read a log written by `write` back into a Trace.

    The arrays are those of the logged samples (all of them at the default rate), bit for bit;
    metrics and gains as written; the scenario rebuilt from the "rrnn.scenario" metadata with the
    robot loaded from the attached URDF.

    Every byte is verified before anything is decoded: the MCAP structure, every chunk's CRC, the
    data-section and summary CRCs, the attachment CRC, and the URDF against the SHA-256 recorded
    at write time. Then the metadata, which a rewrite with valid CRCs could still have edited,
    is checked against itself and the data: every "rrnn.run" field's type and range (method
    among rrnn.methods(), dt > 0 and finite, whole orders, ...), the joint count and names
    against the URDF and /bounds, dt and the sample period against the logged timestamps,
    method / orders / dt against /metrics, and the scenario's method, orders, dt, bounds,
    duration and path against the run (the path through the logged desired tool points: at
    their times, or, where a governor re-timed the path, geometrically). Raises LogError (an
    rrnn.RrnnError) naming the file and, for a damaged or truncated log, what is damaged at
    which byte, for edited metadata the record, field, value and what was expected; a valid
    MCAP file that rrnn did not write is called "not an rrnn log".
    """
    path = pathlib.Path(path)
    where = repr(str(path))
    try:
        files.check_input(path, "log", files.MAX_LOG_BYTES, LogError, where=where)
        data = path.read_bytes()
    except OSError as exc:
        raise LogError(f"cannot read log {where}: {exc.strerror or exc}") from None
    mcap = McapFile(data, where)

    run_raw = mcap.metadata.get(RUN_METADATA)
    if run_raw is None:
        raise LogError(
            f"{where} is an intact MCAP file but not an rrnn log: no {RUN_METADATA!r} metadata"
        )
    try:
        run = {k: json.loads(v) for k, v in run_raw.items()}
        params = {k: json.loads(v) for k, v in mcap.metadata.get(SCENARIO_METADATA, {}).items()}
    except ValueError as exc:
        raise LogError(f"{where}: metadata is not JSON text: {exc}") from None
    if run.get("log_format") != LOG_FORMAT:
        raise LogError(
            f"{where} was written by rrnn {run.get('rrnn_version', '?')} in log format "
            f"{run.get('log_format', 1)}; this rrnn reads format {LOG_FORMAT}: "
            "re-run the simulation to write a new log"
        )
    urdf = mcap.attachments.get(URDF_ATTACHMENT)
    if urdf is None:
        raise LogError(f"{where}: attachment {URDF_ATTACHMENT!r} is missing")
    digest = hashlib.sha256(urdf).hexdigest()
    if digest != run.get("urdf_sha256"):
        raise LogError(
            f"{where}: attachment {URDF_ATTACHMENT!r} does not match the SHA-256 "
            f"recorded when the log was written ({run.get('urdf_sha256')}; the "
            f"attachment's is {digest}): the robot model was altered"
        )

    checks.check_run_record(run, where)
    top, bound_order, n = run["top_derivative_order"], run["bound_order"], run["n_joints"]
    precision = run["precision"]
    # The messages' size follows from these fields: an edited one shows as a layout mismatch.
    joint = _decode(
        mcap,
        where,
        "/joint_state",
        fg.joint_state_layout(top, n, precision),
        f" (the layout metadata {RUN_METADATA!r} gives: top_derivative_order {top}, "
        f"n_joints {n}, precision {precision!r})",
    )
    tool = _decode(
        mcap,
        where,
        "/tool",
        fg.tool_layout(precision),
        f" (the layout metadata {RUN_METADATA!r} gives: precision {precision!r})",
    )
    try:
        bound_names, lower, upper = fg.decode_bounds(_first(mcap, where, "/bounds"), bound_order, n)
        metrics, gains = fg.decode_metrics(_first(mcap, where, "/metrics", last=True))
    except ValueError as exc:
        raise LogError(f"{where}: {exc}") from None
    if len(joint) != len(tool):
        raise LogError(f"{where}: {len(joint)} /joint_state messages but {len(tool)} /tool")
    if list(bound_names) != run["joint_names"]:
        raise checks.bad_field(
            where,
            RUN_METADATA,
            "joint_names",
            run["joint_names"],
            f"the joint names of the /bounds messages, {list(bound_names)}",
        )
    checks.check_times(joint["t"], run, where)
    checks.check_metrics(metrics, run, where)

    if run["has_scenario"] and not params:
        raise LogError(f"{where}: metadata {SCENARIO_METADATA!r} is missing")
    if not run["has_scenario"] and params:
        raise checks.bad_field(
            where,
            RUN_METADATA,
            "has_scenario",
            False,
            f"true: the log holds {SCENARIO_METADATA!r} metadata",
        )
    try:
        robot = Robot.from_urdf_string(urdf.decode(), run["base_link"], run["tip_link"])
    except (TypeError, ValueError) as exc:
        raise LogError(
            f"{where}: cannot rebuild the robot from attachment {URDF_ATTACHMENT!r} "
            f"between links {run['base_link']!r} and {run['tip_link']!r}: "
            f"{exc}"
        ) from None
    for key, value in (
        ("n_joints", robot.n_joints),
        ("joint_names", list(robot.joint_names)),
        ("link_names", list(robot.link_names)),
    ):
        if run[key] != value:
            raise checks.bad_field(
                where, RUN_METADATA, key, run[key], f"{value!r}, those of the attached URDF"
            )
    try:
        scenario = _scenario(params, robot) if run["has_scenario"] else None
    except (KeyError, TypeError, ValueError) as exc:
        raise LogError(
            f"{where}: cannot rebuild the scenario from its metadata: {type(exc).__name__}: {exc}"
        ) from None
    ee_desired = _vectors(tool, "desired")
    if scenario is not None:
        checks.check_scenario(scenario, run, lower, upper, joint["t"], ee_desired, metrics, where)
    derivatives = np.empty((top + 1, len(joint), n))
    for k in range(top + 1):  # one converting copy per order (stack then astype made two)
        derivatives[k] = joint[fg.ORDER_FIELDS[k]]
    fields = dict(
        scenario=scenario,
        method=run["method"],
        orders=run["orders"],
        dt=run["dt"],
        t=joint["t"].copy(),
        q=derivatives[0].copy(),
        derivatives=derivatives,
        ee=_vectors(tool, "actual"),
        ee_desired=ee_desired,
        error=tool["error_norm"].astype(float),
        lower=lower,
        upper=upper,
        gains=None if gains is None or gains.size == 0 else gains,
        metrics=metrics,
    )
    if "robot" in {f.name for f in dataclasses.fields(Trace)}:
        fields["robot"] = robot
    return Trace(**fields)


def _scenario(params: dict, robot: Robot) -> Scenario:
    """Invert Scenario.to_dict, with the robot of the attached URDF."""
    from_dict = getattr(Scenario, "from_dict", None)
    if from_dict is not None:
        return from_dict(params, robot=robot)
    return Scenario(robot=robot, **params)


def _decode(
    mcap: McapFile, where: str, topic: str, layout: fg.Layout, described_by: str = ""
) -> np.ndarray:
    sizes = mcap.sizes_of(topic)
    if not sizes.size:
        raise LogError(f"{where}: no {topic} messages")
    try:
        layout.check_sizes(sizes)
        return layout.decode_rows(mcap.rows_of(topic, layout.size))
    except ValueError as exc:
        raise LogError(f"{where}: {topic}: {exc}{described_by}") from None


def _first(mcap: McapFile, where: str, topic: str, last: bool = False) -> bytes:
    payloads = mcap.messages_of(topic)
    if not payloads:
        raise LogError(f"{where}: no {topic} message")
    return payloads[-1 if last else 0]


def _vectors(table: np.ndarray, name: str) -> np.ndarray:
    out = np.empty((len(table), 3))
    for i, a in enumerate("xyz"):
        out[:, i] = table[f"{name}.{a}"]
    return out
