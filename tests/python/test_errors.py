"""One error base (issue 7): every bad input the package is given ends in an rrnn.RrnnError (a
ValueError) whose message names the quantity at fault, and through the command line in exactly
one line on stderr, "rrnn <command>: error: …", exit code 2, no traceback and no file written.

Cases the library does not meet yet are kept, marked xfail(strict=True) with what happens: they
are bugs for the library's owner, not relaxed expectations.
"""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import rrnn
from rrnn import _core, files, limits_file, log
from rrnn.cli import main

# ------------------------------------------------------------------------------- the base


def test_every_error_class_derives_from_the_one_base():
    assert issubclass(rrnn.RrnnError, ValueError)
    assert rrnn.RrnnError is _core.RrnnError
    assert issubclass(rrnn.InputFileError, rrnn.RrnnError)
    assert issubclass(limits_file.InputFileError, rrnn.RrnnError)
    assert issubclass(log.LogError, rrnn.RrnnError)


# ------------------------------------------------------------------------ the Python API


class Env:
    """What the Python cases need: a robot, a controller and its state, damaged input files."""


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    e = Env()
    d = tmp_path_factory.mktemp("inputs")
    e.dir = d
    e.robot = rrnn.Robot.iiwa14()
    setup = rrnn.Scenario.preset("circle").build()
    e.limits = setup.controller.limits  # the §5.1 bounds of orders 0..5
    e.ctrl = rrnn.make_controller(e.robot, setup.controller)
    e.state = e.ctrl.initial_state(e.robot.home)
    e.ref = rrnn.TaskReference(position=np.zeros(3), velocity=np.zeros(3))
    n2 = rrnn.Scenario.preset("circle", orders=2).build().controller
    other = rrnn.make_controller(e.robot, n2)
    e.state_n2 = other.initial_state(e.robot.home)  # a state of a 2-order cascade
    start = e.robot.forward_kinematics(e.robot.home)[:3, 3]
    e.path = rrnn.Path.circle(start, 0.01, 0.1)
    e.trace = rrnn.simulate(rrnn.Scenario.preset("line", size=0.02, duration=0.2, method="pinv"))
    (d / "bad.urdf").write_text("<robot")
    (d / "bad_value.yaml").write_text("orders: {0: 2, 1: abc}\n")
    (d / "lohi.yaml").write_text("orders: {0: 2, 1: {lower: 0.5, upper: 0.1}}\n")
    (d / "text.mcap").write_text("hello, this is not an MCAP file\n")
    (d / "empty.mcap").write_bytes(b"")
    log.write(e.trace, d / "good.mcap")
    data = (d / "good.mcap").read_bytes()
    (d / "truncated.mcap").write_bytes(data[: len(data) // 2])
    (d / "a_dir").mkdir()
    return e


def _sim(**fields):
    """rrnn.simulate of a short circle scenario with `fields` changed."""
    return rrnn.simulate(rrnn.Scenario.preset("circle", duration=0.1, **fields))


def _make(e, config):
    return rrnn.make_controller(e.robot, config)


def xfail(reason, raises=None):
    return pytest.mark.xfail(strict=True, reason=reason, raises=raises)


STR_Q0 = ["a"] * 7

#: (id, call of env, substring the message must contain naming the quantity at fault, marks)
CASES = [
    # ---- Scenario fields, found by build() or simulate()
    (
        "Scenario path spiral",
        lambda e: rrnn.Scenario(path="spiral").build(),
        "unknown path 'spiral'",
    ),
    (
        "Scenario timing fast",
        lambda e: rrnn.Scenario(timing="fast").build(),
        "unknown timing 'fast'",
    ),
    ("Scenario method lqr", lambda e: rrnn.Scenario(method="lqr").build(), "unknown method 'lqr'"),
    ("Scenario q0 of 3", lambda e: rrnn.Scenario(q0=[0.0] * 3).build(), "q0 must have 7 entries"),
    (
        "Scenario q0 NaN",
        lambda e: rrnn.Scenario(q0=[np.nan] * 7).build(),
        "q0 (rad) must be finite",
    ),
    ("Scenario q0 strings", lambda e: rrnn.Scenario(q0=STR_Q0).build(), "q0"),
    ("Scenario gains abc", lambda e: rrnn.Scenario(gains="abc").build(), "gains must be 'tuned'"),
    (
        "Scenario 3 gains for N=5",
        lambda e: rrnn.Scenario(gains=[1, 2, 3]).build(),
        "5 orders need 5 gains",
    ),
    (
        "Scenario gains with a string",
        lambda e: rrnn.Scenario(gains=[1, 2, "x", 4, 5]).build(),
        "gains",
    ),
    ("Scenario gains NaN", lambda e: _sim(gains=[np.nan] * 5), "gain k1 (1/s) must be finite"),
    (
        "Scenario gains negative",
        lambda e: _sim(gains=[-1.0] * 5),
        "gain k1 (1/s) must be finite and > 0",
    ),
    (
        "Scenario rnn gain beyond its stability limit",
        lambda e: rrnn.Scenario.preset("line", method="rnn", controller={"gain": 1e5}).build(),
        "k·λmax·dt = 72",
    ),
    (
        "Scenario paper gains N=3",
        lambda e: rrnn.Scenario(gains="paper", orders=3).build(),
        "gains for 5 orders only",
    ),
    (
        "Scenario bounds not numbers",
        lambda e: rrnn.Scenario(bounds=(2.0, "x")).build(),
        "bounds of order 1 must be numbers",
    ),
    (
        "Scenario bounds shape (3,)",
        lambda e: rrnn.Scenario(bounds=(2.0, [1, 2, 3])).build(),
        "bounds of order 1 must be a scalar, shape (7,) or (2, 7)",
    ),
    (
        "Scenario bounds lower > upper",
        lambda e: rrnn.Scenario(bounds=(2.0, [[0.1] * 7, [-0.1] * 7])).build(),
        "order 1 (velocity), joint 1 (iiwa_joint_1): lower bound 0.1 rad/s is above the upper",
    ),
    (
        "Scenario bounds NaN",
        lambda e: rrnn.Scenario(bounds=(2.0, np.nan)).build(),
        "order 1 (velocity), joint 1 (iiwa_joint_1): lower bound is NaN",
    ),
    ("Scenario size -1", lambda e: rrnn.Scenario(size=-1).build(), "radius must be > 0 m"),
    (
        "Scenario duration -1",
        lambda e: rrnn.Scenario(duration=-1).build(),
        "duration (s) must be a finite number > 0",
    ),
    ("Scenario dt 0", lambda e: rrnn.Scenario(dt=0).build(), "dt"),
    ("Scenario dt NaN", lambda e: rrnn.Scenario(dt=float("nan")).build(), "dt"),
    ("Scenario dt -1 ms", lambda e: _sim(dt=-1e-3), "dt (s) must be a finite number > 0"),
    ("Scenario orders 9 at simulate", lambda e: _sim(orders=9), "orders N must be 1..8, got 9"),
    ("Scenario orders 0 at simulate", lambda e: _sim(orders=0), "orders N must be 1..8, got 0"),
    (
        "Scenario waypoints missing",
        lambda e: rrnn.Scenario(path="waypoints").build(),
        "needs waypoints",
    ),
    (
        "Scenario waypoints NaN",
        lambda e: rrnn.Scenario(path="waypoints", waypoints=[[0, np.nan, 0]]).build(),
        "waypoints must be finite numbers of shape (m, 3)",
    ),
    (
        "Scenario waypoints shape (1, 2)",
        lambda e: rrnn.Scenario(path="waypoints", waypoints=[[0, 0.1]]).build(),
        "waypoints must be finite numbers of shape (m, 3)",
    ),
    (
        "Scenario controller unknown field",
        lambda e: rrnn.Scenario(controller={"bogus": 1}).build(),
        "Rrnn has no field 'bogus'",
    ),
    (
        "Scenario controller feedforward 'yes'",
        lambda e: rrnn.Scenario(controller={"feedforward": "yes"}).build(),
        "Rrnn.feedforward must be True or False",
    ),
    (
        "Scenario controller kappa 'x'",
        lambda e: rrnn.Scenario(controller={"kappa": "x"}).build(),
        "Rrnn.kappa must be a number",
    ),
    (
        "Scenario pinv gain -1",
        lambda e: _sim(method="pinv", controller={"gain": -1.0}),
        "pinv: gain K (1/s) must be finite and > 0",
    ),
    (
        "Scenario rnn epsilon 0",
        lambda e: _sim(method="rnn", controller={"epsilon": 0.0}),
        "rnn: epsilon (s) must be finite and > 0",
    ),
    (
        "Scenario options unknown field",
        lambda e: rrnn.Scenario(options={"bogus": 1}).build(),
        "SimulationOptions has no field 'bogus'",
    ),
    (
        "Scenario options record_every 'a'",
        lambda e: rrnn.Scenario(options={"record_every": "a"}).build(),
        "SimulationOptions.record_every must be an integer",
    ),
    (
        "Scenario options record_every 0",
        lambda e: _sim(options={"record_every": 0}),
        "record_every (samples kept per control step) must be >= 1, got 0",
    ),
    (
        "Scenario options fd_spacing 1.5 ms",
        lambda e: _sim(options={"fd_spacing": 0.0015}),
        "finite-difference spacing H = 0.0015 s must be a positive multiple of dt = 0.001 s",
    ),
    (
        "Scenario options fd_spacing negative",
        lambda e: _sim(options={"fd_spacing": -0.01}),
        "finite-difference spacing H = -0.01 s",
    ),
    (
        "Scenario options tolerance -1",
        lambda e: _sim(options={"tolerance": -1.0}),
        "tolerance must be finite and >= 0",
    ),
    (
        "Scenario urdf missing",
        lambda e: rrnn.Scenario(urdf=str(e.dir / "none.urdf")),
        "cannot open URDF file",
    ),
    (
        "Scenario urdf damaged",
        lambda e: rrnn.Scenario(urdf=str(e.dir / "bad.urdf")),
        "not a valid URDF",
    ),
    ("Scenario tip without urdf", lambda e: rrnn.Scenario(tip="nolink"), "tip"),
    ("Scenario.limits(-1)", lambda e: rrnn.Scenario().limits(-1), "orders -1 must be >= 0"),
    # ---- Scenario.preset / from_dict
    (
        "Scenario.preset unknown name",
        lambda e: rrnn.Scenario.preset("nope"),
        "unknown scenario preset 'nope'",
    ),
    (
        "Scenario.preset unknown override",
        lambda e: rrnn.Scenario.preset("circle", bogus=1),
        "bogus",
    ),
    (
        "Scenario.preset urdf missing",
        lambda e: rrnn.Scenario.preset("circle", urdf=str(e.dir / "none.urdf")),
        "cannot open URDF file",
    ),
    (
        "Scenario.from_dict unknown field",
        lambda e: rrnn.Scenario.from_dict({"bogus": 1}),
        "scenario has unknown fields ['bogus']",
    ),
    ("Scenario.from_dict q0 strings", lambda e: rrnn.Scenario.from_dict({"q0": STR_Q0}), "q0"),
    # ---- rrnn.simulate
    (
        "simulate paper-circle (gate)",
        lambda e: rrnn.simulate(rrnn.Scenario.preset("paper-circle")),
        "proven unstable",
    ),
    ("simulate robot only", lambda e: rrnn.simulate(e.robot), "needs a robot, a controller config"),
    (
        "simulate controller 'rrnn'",
        lambda e: rrnn.simulate(e.robot, "rrnn", e.path),
        "controller must be a controller config",
    ),
    (
        "simulate q0 of 2",
        lambda e: rrnn.simulate(e.robot, rrnn.Pseudoinverse(), e.path, [0, 0]),
        "q0 has 2 entries, the model has 7 joints",
    ),
    (
        "simulate q0 NaN",
        lambda e: rrnn.simulate(e.robot, rrnn.Pseudoinverse(), e.path, [np.nan] * 7),
        "q0 of joint 1 (iiwa_joint_1) is not finite",
    ),
    (
        "simulate q0 strings",
        lambda e: rrnn.simulate(e.robot, rrnn.Pseudoinverse(), e.path, STR_Q0),
        "q0",
    ),
    (
        "simulate duration -1",
        lambda e: rrnn.simulate(e.robot, rrnn.Pseudoinverse(), e.path, duration=-1.0),
        "duration must be > 0 s",
    ),
    (
        "simulate options limits of 3 joints",
        lambda e: rrnn.simulate(
            e.robot,
            rrnn.Pseudoinverse(),
            e.path,
            options=rrnn.SimulationOptions(limits=rrnn.Limits.symmetric(3, [1.0, 1.0])),
        ),
        "expected 7 lower bounds (one per joint), got 3",
    ),
    (
        "simulate SimulationOptions(record_every=0)",
        lambda e: rrnn.simulate(
            e.robot,
            rrnn.Pseudoinverse(),
            e.path,
            options=rrnn.SimulationOptions(
                record_every=0,
                limits=rrnn.Limits(np.full((2, 7), -np.inf), np.full((2, 7), np.inf)),
            ),
        ),
        "record_every (samples kept per control step) must be >= 1, got 0",
    ),
    (
        "simulate path 'circle'",
        lambda e: rrnn.simulate(e.robot, rrnn.Pseudoinverse(), "circle"),
        "path",
    ),
    (
        "simulate robot 'iiwa'",
        lambda e: rrnn.simulate("iiwa", rrnn.Pseudoinverse(), e.path),
        "robot",
    ),
    # ---- controller configs and make_controller
    ("Rrnn(orders=True)", lambda e: rrnn.Rrnn(orders=True), "Rrnn.orders must be an integer"),
    ("Rrnn(orders=2.5)", lambda e: rrnn.Rrnn(orders=2.5), "Rrnn.orders must be an integer"),
    ("Rrnn(unknown=1)", lambda e: rrnn.Rrnn(unknown=1), "Rrnn has no field 'unknown'"),
    ("Rrnn(gains='abc')", lambda e: rrnn.Rrnn(gains="abc"), "Rrnn.gains must be"),
    ("Rrnn(limits='x')", lambda e: rrnn.Rrnn(limits="x"), "Rrnn.limits must be"),
    (
        "Rrnn().orders = 'x'",
        lambda e: setattr(rrnn.Rrnn(), "orders", "x"),
        "Rrnn.orders must be an integer",
    ),
    (
        "Pseudoinverse(gain='x')",
        lambda e: rrnn.Pseudoinverse(gain="x"),
        "Pseudoinverse.gain must be a number",
    ),
    (
        "make Rrnn(orders=9)",
        lambda e: _make(e, rrnn.Rrnn(orders=9, limits=e.limits)),
        "orders N must be 1..8, got 9",
    ),
    (
        "make Rrnn without limits",
        lambda e: _make(e, rrnn.Rrnn()),
        "limits: expected 6 lower-bound vectors (orders 0..5), got 0",
    ),
    (
        "make Rrnn 2 gains for N=5",
        lambda e: _make(e, rrnn.Rrnn(limits=e.limits, gains=[1.0, 2.0])),
        "5 orders need 5 gains k1..k5, got 2",
    ),
    (
        "make Rrnn gains NaN",
        lambda e: _make(e, rrnn.Rrnn(limits=e.limits, gains=[np.nan] * 5)),
        "gain k1 (1/s) must be finite",
    ),
    (
        "make Rrnn paper gains (gate)",
        lambda e: _make(e, rrnn.Rrnn(limits=e.limits, gains=list(_core.paper.circle_gains))),
        "proven unstable",
    ),
    (
        "make Rrnn dt 0",
        lambda e: _make(e, rrnn.Rrnn(limits=e.limits, dt=0.0)),
        "dt (s) must be finite and > 0, got 0",
    ),
    (
        "make Rrnn kappa -1",
        lambda e: _make(e, rrnn.Rrnn(limits=e.limits, kappa=-1.0)),
        "kappa (1/s) must be finite and > 0",
    ),
    (
        "make Rrnn limits of 3 joints",
        lambda e: _make(
            e, rrnn.Rrnn(limits=rrnn.Limits.symmetric(3, [2.0, 0.2, 0.1, 0.1, 0.2, 0.2]))
        ),
        "order 0 (angle): expected 7 lower bounds (one per joint), got 3",
    ),
    (
        "make Rrnn limits of orders 0..2 for N=5",
        lambda e: _make(e, rrnn.Rrnn(limits=rrnn.Limits.symmetric(7, [2.0, 0.2, 0.1]))),
        "expected 6 lower-bound vectors (orders 0..5), got 3",
    ),
    (
        "make Rrnn limits from 1-d arrays",
        lambda e: _make(e, rrnn.Rrnn(limits=rrnn.Limits(np.zeros(7), np.zeros(7)))),
        "limits: expected 6 lower-bound vectors",
    ),
    (
        "make Rrnn limits lower > upper",
        lambda e: _make(
            e, rrnn.Rrnn(orders=1, limits=rrnn.Limits(np.ones((2, 7)), -np.ones((2, 7))))
        ),
        "order 0 (angle), joint 1 (iiwa_joint_1): lower bound 1 rad is above the upper bound -1 "
        "rad",
    ),
    (
        "make Rrnn velocity box without 0",
        lambda e: _make(
            e,
            rrnn.Rrnn(
                orders=1,
                limits=rrnn.Limits(
                    np.array([[-2.0] * 7, [0.05] * 7]), np.array([[2.0] * 7, [0.1] * 7])
                ),
            ),
        ),
        "order 1 (velocity), joint 1 (iiwa_joint_1): lower bound 0.05 rad/s is above 0",
    ),
    (
        "make Pseudoinverse gain -1",
        lambda e: _make(e, rrnn.Pseudoinverse(gain=-1.0)),
        "gain K (1/s) must be finite and > 0",
    ),
    (
        "make Pseudoinverse dt 0",
        lambda e: _make(e, rrnn.Pseudoinverse(dt=0.0)),
        "dt (s) must be finite and > 0",
    ),
    (
        "make ProjectionRnn without limits",
        lambda e: _make(e, rrnn.ProjectionRnn()),
        "limits must give orders 0 and 1",
    ),
    (
        "make ProjectionRnn epsilon 0",
        lambda e: _make(e, rrnn.ProjectionRnn(epsilon=0.0)),
        "epsilon (s) must be finite and > 0",
    ),
    ("make_controller config 'rrnn'", lambda e: _make(e, "rrnn"), "controller"),
    # ---- the stepping API
    (
        "initial_state q0 of 3",
        lambda e: e.ctrl.initial_state(np.zeros(3)),
        "q0 has 3 entries, the model has 7 joints",
    ),
    (
        "initial_state q0 NaN",
        lambda e: e.ctrl.initial_state(np.full(7, np.nan)),
        "q0 of joint 1 (iiwa_joint_1) is not finite",
    ),
    ("initial_state q0 of shape (2, 7)", lambda e: e.ctrl.initial_state(np.zeros((2, 7))), "q0"),
    (
        "TaskReference position of 2",
        lambda e: rrnn.TaskReference(position=np.zeros(2), velocity=np.zeros(3)),
        "TaskReference.position must be",
    ),
    (
        "TaskReference velocity of 4",
        lambda e: rrnn.TaskReference(position=np.zeros(3), velocity=np.zeros(4)),
        "TaskReference.velocity must be",
    ),
    (
        "TaskReference position 'abc'",
        lambda e: rrnn.TaskReference(position="abc"),
        "TaskReference.position must be",
    ),
    (
        "TaskReference unknown field",
        lambda e: rrnn.TaskReference(bogus=1),
        "TaskReference has no field 'bogus'",
    ),
    (
        "reference.position = 5 entries",
        lambda e: setattr(e.ref, "position", np.zeros(5)),
        "TaskReference.position must be",
    ),
    (
        "step reference position NaN",
        lambda e: e.ctrl.step(
            rrnn.TaskReference(position=np.full(3, np.nan), velocity=np.zeros(3)),
            e.ctrl.initial_state(e.robot.home),
        ),
        "position",
    ),
    (
        "step reference velocity NaN",
        lambda e: e.ctrl.step(
            rrnn.TaskReference(position=np.zeros(3), velocity=np.full(3, np.nan)),
            e.ctrl.initial_state(e.robot.home),
        ),
        "velocity",
    ),
    ("step state of a 2-order cascade", lambda e: e.ctrl.step(e.ref, e.state_n2), "state"),
    ("step state None", lambda e: e.ctrl.step(e.ref, None), "state"),
    # ---- Limits
    (
        "Limits shapes (2, 7) and (3, 7)",
        lambda e: rrnn.Limits(np.zeros((2, 7)), np.zeros((3, 7))),
        "lower has shape (2, 7), upper (3, 7)",
    ),
    (
        "Limits lower > upper",
        lambda e: rrnn.Limits(np.ones((2, 7)), -np.ones((2, 7))).validate(
            7, 1, e.robot.joint_names
        ),
        "order 0 (angle), joint 1 (iiwa_joint_1): lower bound 1 rad is above the upper bound -1 "
        "rad",
    ),
    (
        "Limits.validate 3 joints",
        lambda e: e.limits.validate(3, 5, ["a", "b", "c"]),
        "expected 3 lower bounds (one per joint), got 7",
    ),
    (
        "Limits.validate 1 joint name",
        lambda e: e.limits.validate(7, 5, ["a"]),
        "expected 7 joint names, got 1",
    ),
    (
        "Limits.symmetric negative",
        lambda e: rrnn.Limits.symmetric(7, [-1.0, 0.2]),
        "order 0 (angle): symmetric bound -1 rad must be >= 0",
    ),
    (
        "Limits.symmetric NaN",
        lambda e: rrnn.Limits.symmetric(7, [np.nan]),
        "order 0 (angle): symmetric bound nan rad must be >= 0",
    ),
    ("Limits of strings", lambda e: rrnn.Limits("a", "b"), "lower"),
    # ---- Robot
    (
        "Robot.from_urdf missing",
        lambda e: rrnn.Robot.from_urdf(e.dir / "none.urdf"),
        "none.urdf: cannot open URDF file",
    ),
    (
        "Robot.from_urdf damaged",
        lambda e: rrnn.Robot.from_urdf(e.dir / "bad.urdf"),
        "bad.urdf: not a valid URDF",
    ),
    (
        "Robot.from_urdf a directory",
        lambda e: rrnn.Robot.from_urdf(e.dir / "a_dir"),
        "a_dir: URDF file is a directory",
    ),
    (
        "Robot.from_urdf unknown tip",
        lambda e: rrnn.Robot.from_urdf(rrnn.robot.urdf_path(), tip="nolink"),
        "unknown tip link 'nolink'",
    ),
    (
        "Robot.from_urdf unknown base",
        lambda e: rrnn.Robot.from_urdf(rrnn.robot.urdf_path(), base="nolink"),
        "unknown base link 'nolink'",
    ),
    ("Robot.from_urdf_string empty", lambda e: rrnn.Robot.from_urdf_string(""), "not a valid URDF"),
    (
        "Robot.from_urdf_string no links",
        lambda e: rrnn.Robot.from_urdf_string("<robot name='x'></robot>"),
        "No link elements",
    ),
    (
        "forward_kinematics q of 3",
        lambda e: e.robot.forward_kinematics([0] * 3),
        "q must have shape (7,) or (m, 7), got (3,)",
    ),
    (
        "forward_kinematics q of (2, 2, 7)",
        lambda e: e.robot.forward_kinematics(np.zeros((2, 2, 7))),
        "q must have shape (7,) or (m, 7), got (2, 2, 7)",
    ),
    (
        "forward_kinematics q None",
        lambda e: e.robot.forward_kinematics(None),
        "q must have shape (7,) or (m, 7), got ()",
    ),
    (
        "forward_kinematics q strings",
        lambda e: e.robot.forward_kinematics(STR_Q0),
        "q must be an array of numbers",
    ),
    (
        "forward_kinematics q NaN",
        lambda e: e.robot.forward_kinematics([np.nan] * 7),
        "q must be finite: entry 0 is nan",
    ),
    (
        "jacobian q of 8",
        lambda e: e.robot.jacobian([0] * 8),
        "q must have shape (7,) or (m, 7), got (8,)",
    ),
    (
        "link_poses q of 2",
        lambda e: e.robot.link_poses([0] * 2),
        "q must have shape (7,) or (m, 7)",
    ),
    (
        "task_lambda_max q of 3",
        lambda e: _core.task_lambda_max(e.robot._core, np.zeros(3)),
        "joint vector q has 3 entries",
    ),
    (
        "task_lambda_max q NaN",
        lambda e: _core.task_lambda_max(e.robot._core, np.full(7, np.nan)),
        "the configuration q is not finite",
    ),
    # ---- Path
    (
        "Path.circle start of 2",
        lambda e: rrnn.Path.circle(np.zeros(2), 0.1, 1.0),
        "start must have 3 entries (x, y, z in m), got 2",
    ),
    (
        "Path.circle radius -0.1",
        lambda e: rrnn.Path.circle(np.zeros(3), -0.1, 1.0),
        "radius must be > 0 m, got -0.1",
    ),
    (
        "Path.circle radius NaN",
        lambda e: rrnn.Path.circle(np.zeros(3), np.nan, 1.0),
        "radius must be finite",
    ),
    ("Path.circle radius 'x'", lambda e: rrnn.Path.circle(np.zeros(3), "x", 1.0), "radius"),
    (
        "Path.circle duration 0",
        lambda e: rrnn.Path.circle(np.zeros(3), 0.1, 0.0),
        "duration must be > 0 s, got 0",
    ),
    (
        "Path.circle timing fast",
        lambda e: rrnn.Path.circle(np.zeros(3), 0.1, 1.0, "fast"),
        "timing: unknown name 'fast'",
    ),
    (
        "Path.circle u = v",
        lambda e: rrnn.Path.circle(
            np.zeros(3), 0.1, 1.0, "smooth", np.array([0, 1.0, 0]), np.array([0, 1.0, 0])
        ),
        "u and v must be orthogonal",
    ),
    (
        "Path.circle u = 0",
        lambda e: rrnn.Path.circle(
            np.zeros(3), 0.1, 1.0, "smooth", np.zeros(3), np.array([0, 0, 1.0])
        ),
        "u must be a unit vector",
    ),
    (
        "Path.square side -0.1",
        lambda e: rrnn.Path.square(np.zeros(3), -0.1, 1.0),
        "side must be > 0 m",
    ),
    (
        "Path.line end NaN",
        lambda e: rrnn.Path.line(np.zeros(3), np.full(3, np.nan), 1.0),
        "end must be finite",
    ),
    (
        "Path.line start = end",
        lambda e: rrnn.Path.line(np.zeros(3), np.zeros(3), 1.0),
        "start and end must differ",
    ),
    (
        "Path.waypoints shape (3, 2)",
        lambda e: rrnn.Path.waypoints(np.zeros((3, 2)), 1.0),
        "waypoints must have shape (m, 3)",
    ),
    (
        "Path.waypoints one point",
        lambda e: rrnn.Path.waypoints(np.zeros((1, 3)), 1.0),
        "need at least 2 points, got 1",
    ),
    (
        "Path.waypoints repeated point",
        lambda e: rrnn.Path.waypoints(np.zeros((3, 3)), 1.0),
        "segment 0 (point 0 -> point 1) has zero length",
    ),
    # ---- options, gains
    (
        "SimulationOptions unknown field",
        lambda e: rrnn.SimulationOptions(bogus=1),
        "SimulationOptions has no field 'bogus'",
    ),
    ("design_gains orders 0", lambda e: rrnn.design_gains(0, 1e-3), "orders 0 is outside"),
    ("design_gains orders 9", lambda e: rrnn.design_gains(9, 1e-3), "orders 9 is outside"),
    ("design_gains dt 0", lambda e: rrnn.design_gains(5, 0.0), "dt_s 0 s must be finite and > 0"),
    ("design_gains ratio 0", lambda e: rrnn.design_gains(5, 1e-3, 0.0), "ratio 0 must be"),
    ("check_gains no gains", lambda e: rrnn.check_gains([], 1e-3, 1.0), "0 gains given"),
    (
        "check_gains NaN",
        lambda e: rrnn.check_gains([np.nan] * 5, 1e-3, 1.0),
        "gain k1 (index 0) is nan",
    ),
    ("check_gains dt -1", lambda e: rrnn.check_gains([1.0] * 5, -1.0, 1.0), "dt_s -1 s"),
    (
        "check_gains lambda_max -1",
        lambda e: rrnn.check_gains([1.0] * 5, 1e-3, -1.0),
        "lambda_max -1 must be",
    ),
    # ---- input files and logs
    (
        "load_limits bad value",
        lambda e: limits_file.load_limits(e.dir / "bad_value.yaml", 7, e.robot.joint_names),
        "order 1: 'abc' is not a number",
    ),
    (
        "load_limits lower > upper",
        lambda e: limits_file.load_limits(e.dir / "lohi.yaml", 7, e.robot.joint_names),
        "order 1 (velocity), joint 1 (iiwa_joint_1): lower bound 0.5 rad/s is above",
    ),
    (
        "load_limits missing",
        lambda e: limits_file.load_limits(e.dir / "none.yaml", 7),
        "limits file not found",
    ),
    (
        "parse_limits order 9",
        lambda e: limits_file.parse_limits({"orders": {9: 1.0}}, 7),
        "order 9 is outside 0..8",
    ),
    (
        "load_waypoints missing",
        lambda e: limits_file.load_waypoints(e.dir / "none.csv"),
        "waypoints file not found",
    ),
    (
        "parse_waypoints one point",
        lambda e: limits_file.parse_waypoints("0,0,0\n"),
        "1 point(s); a waypoints path needs at least 2",
    ),
    ("log.read a text file", lambda e: log.read(e.dir / "text.mcap"), "it is not an MCAP file"),
    ("log.read an empty file", lambda e: log.read(e.dir / "empty.mcap"), "is empty (0 bytes)"),
    ("log.read a truncated log", lambda e: log.read(e.dir / "truncated.mcap"), "truncated"),
    ("log.read missing", lambda e: log.read(e.dir / "none.mcap"), "No such file or directory"),
    ("log.read a directory", lambda e: log.read(e.dir / "a_dir"), "Is a directory"),
    (
        "log.write into a missing directory",
        lambda e: log.write(e.trace, e.dir / "nowhere" / "x.mcap"),
        "nowhere' does not exist",
    ),
    (
        "log.write onto a directory",
        lambda e: log.write(e.trace, e.dir / "a_dir"),
        "it is a directory",
    ),
    (
        "log.write compression gzip",
        lambda e: log.write(e.trace, e.dir / "c.mcap", compression="gzip"),
        "compression must be 'zstd', 'lz4' or None",
    ),
    (
        "log.write rate_hz 0",
        lambda e: log.write(e.trace, e.dir / "r.mcap", rate_hz=0),
        "rate_hz (Hz) must be a finite number > 0",
    ),
    (
        "files.write_text onto a directory",
        lambda e: files.write_text(e.dir / "a_dir", "x", "table"),
        "it is a directory",
    ),
]


def _params(cases):
    out = []
    for case in cases:
        name, fn, needle, *marks = case
        out.append(pytest.param(fn, needle, id=name, marks=marks))
    return out


@pytest.mark.parametrize("call, needle", _params(CASES))
def test_python_api_raises_the_one_base_naming_the_quantity(env, call, needle):
    before = sorted(p.name for p in env.dir.iterdir())
    try:
        call(env)
    except rrnn.RrnnError as exc:
        error = exc
    else:
        pytest.fail("no error raised")
    assert isinstance(error, ValueError)
    message = str(error)
    assert "\n" not in message.strip(), message
    assert needle in message, message
    assert sorted(p.name for p in env.dir.iterdir()) == before  # nothing left behind


def test_the_table_is_large_and_mostly_met():
    assert len(CASES) >= 30
    failing = [c for c in CASES if len(c) > 3]
    assert len(failing) < len(CASES) // 4


# ------------------------------------------------------------------------ the command line


def _snapshot(root: Path) -> dict:
    """Every file and directory below root with its size, mtime and content hash."""
    snap = {}
    for p in sorted(root.rglob("*")):
        st = p.stat()
        digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        snap[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns, digest)
    return snap


@pytest.fixture(scope="module")
def good_log(env):
    return (env.dir / "good.mcap").read_bytes()


@pytest.fixture
def cwd(tmp_path, good_log, monkeypatch):
    """A fresh working directory holding the damaged inputs the CLI cases name."""
    (tmp_path / "bad.urdf").write_text("<robot")
    (tmp_path / "bad_value.yaml").write_text("orders: {0: 2, 1: abc}\n")
    (tmp_path / "lohi.yaml").write_text("orders: {0: 2, 1: {lower: 0.5, upper: 0.1}}\n")
    (tmp_path / "nan.csv").write_text("0,0,0\n0,nan,0\n")
    (tmp_path / "text.mcap").write_text("hello, this is not an MCAP file\n")
    (tmp_path / "empty.mcap").write_bytes(b"")
    (tmp_path / "truncated.mcap").write_bytes(good_log[: len(good_log) // 2])
    monkeypatch.chdir(tmp_path)
    return tmp_path


IIWA = str(rrnn.robot.urdf_path())
QUICK = ["--path", "line", "--size", "0.02", "--duration", "2"]

#: (args, substring naming the quantity at fault, marks); file names are relative to the cwd.
CLI_CASES = [
    (["simulate", "--urdf", "missing.urdf"], "missing.urdf: cannot open URDF file"),
    (["simulate", "--urdf", "bad.urdf"], "bad.urdf: not a valid URDF"),
    (["simulate", "--urdf", IIWA, "--tip", "nolink"], "unknown tip link 'nolink'"),
    (["simulate", "--tip", "nolink"], "--tip needs --urdf"),
    (["simulate", "--q0", "0,0,0"], "q0 must have 7 entries"),
    (["simulate", "--q0", "nan,0,0,0,0,0,0"], "must be finite"),
    (["simulate", "--q0", "a,b"], "--q0 'a,b': expected comma-separated joint angles"),
    (["simulate", "--limits", "bad_value.yaml"], "order 1: 'abc' is not a number"),
    (["simulate", "--limits", "lohi.yaml"], "lower bound 0.5 rad/s is above the upper bound"),
    (["simulate", "--limits", "missing.yaml"], "limits file not found"),
    (["simulate", "--waypoints", "nan.csv"], "line 2: 'nan' is not a finite number"),
    (["simulate", "--gains", "abc"], "--gains 'abc'"),
    (["simulate", "--gains", "nan,1,1,1,1"], "gain k1 (1/s) must be finite"),
    (["simulate", "--gains", "-1,1,1,1,1"], "gain k1 (1/s) must be finite and > 0"),
    (["simulate", "--gains", "1,2,3"], "5 orders need 5 gains"),
    (["simulate", "--gains", "paper"], "proven unstable"),
    (["simulate", "--gains", "paper", "--orders", "3"], "gains for 5 orders only"),
    (["simulate", "--orders", "9"], "'--orders' / '-N': 9 is not in the range 1<=x<=8"),
    (["simulate", "--orders", "true"], "'--orders' / '-N'"),
    (["simulate", "--method", "lqr"], "'--method'"),
    (["simulate", "--path", "spiral"], "'--path'"),
    (["simulate", "--timing", "fast"], "'--timing'"),
    (
        ["simulate", "--fd-spacing", "0.0015"],
        "--fd-spacing 0.0015: simulate: finite-difference spacing H = 0.0015 s must be a positive "
        "multiple of dt",
    ),
    (["simulate", "--dt", "0"], "'--dt': '0' is not a finite number > 0"),
    (["simulate", "--dt", "inf"], "'--dt': 'inf' is not a finite number > 0"),
    (["simulate", "--dt", "nan"], "dt"),
    (["simulate", "--duration", "nan"], "'--duration': 'nan' is not a finite number > 0"),
    (["simulate", "--size", "nan"], "'--size': 'nan' is not a finite number > 0"),
    (["simulate", "--size", "-1"], "'--size': '-1' is not a finite number > 0"),
    (["simulate", "--out", "."], "it is a directory"),
    (["simulate", *QUICK, "--log-rate", "nan"], "'--log-rate': 'nan' is not a finite number > 0"),
    (["plot", "text.mcap"], "it is not an MCAP file"),
    (["plot", "empty.mcap"], "is empty (0 bytes)"),
    (["plot", "truncated.mcap"], "truncated"),
    (["plot", "missing.mcap"], "'missing.mcap' does not exist"),
    (["info", "--urdf", "bad.urdf"], "bad.urdf: not a valid URDF"),
    (["info", "--urdf", "missing.urdf"], "missing.urdf: cannot open URDF file"),
    (["info", "--urdf", IIWA, "--tip", "nolink"], "unknown tip link 'nolink'"),
    (["info", "--tip", "nolink"], "--tip"),
    (["compare", "--out", "lohi.yaml"], "'lohi.yaml' is a file"),
    (["compare", "--orders", "9"], "9 is not in the range 1<=x<=8"),
    (["compare", "--dt", "nan"], "dt"),
]


def _cli_params(cases):
    out = []
    for case in cases:
        args, needle, *marks = case
        out.append(
            pytest.param(
                args, needle, id=" ".join(a if a != IIWA else "IIWA" for a in args), marks=marks
            )
        )
    return out


def _invoke_in_process(args):
    result = CliRunner().invoke(main, args, prog_name="rrnn")
    crashed = result.exception is not None and not isinstance(result.exception, SystemExit)
    return result.exit_code, result.stdout, result.stderr, crashed


def _invoke_subprocess(args):
    exe = Path(sys.executable).with_name("rrnn")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "rrnn.cli"]
    proc = subprocess.run(
        cmd + args, capture_output=True, text=True, timeout=300, env=dict(os.environ, COLUMNS="80")
    )
    return proc.returncode, proc.stdout, proc.stderr, "Traceback" in proc.stderr


def _check_cli(cwd, args, needle, invoke):
    before = _snapshot(cwd)
    code, stdout, stderr, crashed = invoke(args)
    assert not crashed, stderr
    assert "Traceback" not in stdout + stderr
    assert code == 2, (code, stdout, stderr)
    lines = stderr.splitlines()
    assert len(lines) == 1 and stderr.endswith("\n"), stderr
    assert lines[0].startswith(f"rrnn {args[0]}: error: "), lines[0]
    assert needle in lines[0], lines[0]
    assert stdout == ""
    assert _snapshot(cwd) == before  # nothing written, nothing changed


@pytest.mark.parametrize("args, needle", _cli_params(CLI_CASES))
def test_cli_bad_input_is_one_line_exit_2(cwd, args, needle):
    _check_cli(cwd, args, needle, _invoke_in_process)


@pytest.mark.parametrize("args, needle", _cli_params(CLI_CASES))
def test_cli_bad_input_through_the_installed_entry_point(cwd, args, needle):
    _check_cli(cwd, args, needle, _invoke_subprocess)


#: The option a library error is shown after ("rrnn simulate: error: <option> <value>: <message>")
#: is the option whose value is at fault, found from the error's field (RrnnError.field).
OPTION_CASES = [
    (["simulate", "--urdf", "bad.urdf"], "--urdf bad.urdf"),
    (["simulate", "--urdf", "missing.urdf"], "--urdf missing.urdf"),
    (["simulate", "--urdf", IIWA, "--tip", "nolink"], "--tip nolink"),
    (["simulate", "--limits", "bad_value.yaml"], "--limits bad_value.yaml"),
    (["simulate", "--waypoints", "nan.csv"], "--waypoints nan.csv"),
    (["simulate", "--gains", "nan,1,1,1,1"], "--gains nan,1,1,1,1"),
    (["simulate", "--gains", "paper"], "--gains paper"),
    (["simulate", "--q0", "a,b"], "--q0 'a,b'"),
    (["simulate", "--q0", "0,0,0"], "--q0 0,0,0"),
    (["simulate", "--q0", "nan,0,0,0,0,0,0"], "--q0 nan,0,0,0,0,0,0"),
    (["simulate", "--q0", "0,0,0,0,0,0,9"], "--q0 0,0,0,0,0,0,9"),  # outside the joint limits
    (["simulate", "--limits", "lohi.yaml"], "--limits lohi.yaml"),
    (["simulate", "--gains", "1,2,3"], "--gains 1,2,3"),
    (["simulate", "--gains", "paper", "--orders", "3"], "--gains paper"),
    (["simulate", *QUICK, "--start-offset", "9=0.1"], "--start-offset"),
    (["simulate", *QUICK, "--noise", "2"], "--noise 2.0"),
    (["simulate", "--dt", "0.003", "--fd-spacing", "0.01"], "--fd-spacing 0.01"),
    (["simulate", "--dt", "inf"], "--dt"),
    (["simulate", "--duration", "nan"], "--duration"),
    (["simulate", "--size", "nan"], "--size"),
    (["simulate", "--fd-spacing", "0.0015"], "--fd-spacing 0.0015"),
    (["simulate", *QUICK, "--log-rate", "nan"], "--log-rate"),
]


@pytest.mark.parametrize("args, option", _cli_params(OPTION_CASES))
def test_cli_error_is_shown_after_the_option_at_fault(cwd, args, option):
    code, stdout, stderr, crashed = _invoke_in_process(args)
    assert code == 2 and not crashed, stderr
    # Library errors follow the option; values Click itself refuses say "Invalid value for".
    assert stderr.startswith(
        (
            f"rrnn {args[0]}: error: {option}: ",
            f"rrnn {args[0]}: error: Invalid value for '{option}'",
        )
    ), stderr


# ------------------------------------------------------------------ errors carry their field
FIELD_CASES = [
    (
        "C++ Limits.validate",
        lambda e: rrnn.Limits([[-1.0] * 7], [[-2.0] * 7]).validate(7, 0),
        "limits",
    ),
    ("C++ simulator fd_steps", lambda e: _core.fd_steps(0.0015, 0.001), "fd_spacing"),
    ("C++ URDF missing", lambda e: rrnn.Robot.from_urdf(e.dir / "none.urdf"), "urdf"),
    ("C++ URDF tip", lambda e: rrnn.Robot.from_urdf(IIWA, tip="nolink"), "tip"),
    ("C++ cascade dt", lambda e: _make(e, rrnn.Rrnn(dt=-1.0, limits=e.limits)), "dt"),
    ("C++ cascade orders", lambda e: _make(e, rrnn.Rrnn(orders=9, limits=e.limits)), "orders"),
    (
        "C++ cascade gains",
        lambda e: _make(e, rrnn.Rrnn(gains=[1.0, 2.0], limits=e.limits)),
        "gains",
    ),
    ("C++ design_gains dt", lambda e: rrnn.design_gains(3, -1.0), "dt"),
    ("C++ kinematics q", lambda e: e.robot.forward_kinematics(np.zeros(3)), "q"),
    ("Python scenario q0", lambda e: _sim(q0=[0.0] * 3), "q0"),
    ("Python scenario gains", lambda e: _sim(gains=[1.0, 2.0]), "gains"),
    ("Python scenario timing", lambda e: _sim(timing="fast"), "timing"),
    ("Python scenario start_offset", lambda e: _sim(start_offset={9: 0.1}), "start_offset"),
    ("Python scenario noise", lambda e: _sim(noise=-1.0), "noise"),
    ("Python scenario dt", lambda e: _sim(dt=0.0), "dt"),
]


@pytest.mark.parametrize("call, field", [pytest.param(c, f, id=i) for i, c, f in FIELD_CASES])
def test_an_error_names_its_field(env, call, field):
    with pytest.raises(rrnn.RrnnError) as err:
        call(env)
    assert err.value.field == field, (err.value, err.value.field)


def test_an_error_without_a_field_has_none_and_the_field_survives_pickling():
    import pickle

    assert rrnn.RrnnError("no field").field is None
    err = rrnn.RrnnError("dt must be > 0", field="dt")
    back = pickle.loads(pickle.dumps(err))
    assert type(back) is rrnn.RrnnError and back.field == "dt" and str(back) == str(err)
    sub = pickle.loads(pickle.dumps(rrnn.InputFileError("x.yaml: bad", field="limits")))
    assert type(sub) is rrnn.InputFileError and sub.field == "limits"


def test_every_field_the_cli_maps_names_an_option_of_simulate():
    import dataclasses

    from rrnn.cli.build import FIELD_OPTIONS
    from rrnn.cli.simulate import SimulateOptions

    names = {f.name for f in dataclasses.fields(SimulateOptions)}
    for field, options in FIELD_OPTIONS.items():
        assert options and set(options) <= names, (field, options)
