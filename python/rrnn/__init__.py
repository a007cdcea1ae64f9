"""rrnn: kinematic control of redundant robot arms under joint limits of every derivative order.

The compiled core (``rrnn._core``) holds the kinematics, the controllers and the simulation loop;
this package re-exports it with NumPy-friendly wrappers.
"""

from rrnn._core import RrnnError, __version__
from rrnn.robot import Robot

__all__ = ["Robot", "RrnnError", "__version__"]
