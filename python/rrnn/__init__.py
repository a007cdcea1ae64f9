"""rrnn: kinematic control of redundant robot arms under joint limits of every derivative order.

The compiled core (``rrnn._core``) holds the kinematics, the controllers and the simulation loop;
this package re-exports it with NumPy-friendly wrappers.
"""

from rrnn._core import Path, RrnnError, __version__, check_gains, design_gains
from rrnn.robot import IIWA14_HOME, Robot
from rrnn.scenarios import Scenario
from rrnn.simulate import Trace, simulate
from rrnn import log  # noqa: E402  (after simulate: log builds on Trace)

__all__ = ["IIWA14_HOME", "Path", "log", "Robot", "RrnnError", "Scenario", "Trace", "__version__",
           "check_gains", "design_gains", "simulate"]
