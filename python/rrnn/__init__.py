"""rrnn: kinematic control of redundant robot arms under joint limits of every derivative order.

The compiled core (``rrnn._core``) holds the kinematics, the controllers and the simulation loop;
the parameter objects below are its C++ structs, so every default is stated once, in C++.
"""

from rrnn import log  # noqa: E402  (after simulate: log builds on Trace)
from rrnn._core import (
    Cancel,
    Governor,
    JointState,
    Limits,
    Path,
    Progress,
    ProjectionRnn,
    Pseudoinverse,
    Rrnn,
    SimulationOptions,
    StepOutput,
    TaskReference,
    __version__,
    check_gains,
    design_gains,
    paper,
)
from rrnn.errors import InputFileError, RrnnError
from rrnn.robot import Robot
from rrnn.scenarios import Scenario, Setup, methods
from rrnn.simulate import Trace, make_controller, simulate

#: The iiwa 14's home configuration (rad), read from its URDF.
IIWA14_HOME = Robot.iiwa14().home

__all__ = [
    "Cancel",
    "Governor",
    "IIWA14_HOME",
    "InputFileError",
    "JointState",
    "Limits",
    "Path",
    "Progress",
    "ProjectionRnn",
    "Pseudoinverse",
    "Robot",
    "Rrnn",
    "RrnnError",
    "Scenario",
    "Setup",
    "SimulationOptions",
    "StepOutput",
    "TaskReference",
    "Trace",
    "__version__",
    "check_gains",
    "design_gains",
    "log",
    "make_controller",
    "methods",
    "paper",
    "simulate",
]
