"""The robot model: a kinematic chain loaded from a URDF (wraps ``rrnn._core.Robot``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np

from rrnn import _core
from rrnn.errors import RrnnError


def urdf_path(name: str = "iiwa14.urdf") -> Path:
    """Path of a robot model shipped inside the package."""
    return Path(str(resources.files("rrnn") / "urdf" / name))


class Robot:
    """A serial chain from a base link to a tip link, read from a URDF through KDL.

    Joint quantities are in rad (revolute) or m (prismatic); poses are 4x4 homogeneous
    transforms of the base frame, positions in m.
    """

    def __init__(self, core: _core.Robot):
        self._core = core

    @classmethod
    def from_urdf(cls, path, base: str | None = None, tip: str | None = None) -> Robot:
        """Load a URDF file. ``base`` defaults to the root link, ``tip`` to the single leaf."""
        return cls(_core.Robot.from_urdf(str(path), base or "", tip or ""))

    @classmethod
    def from_urdf_string(cls, xml: str, base: str | None = None, tip: str | None = None) -> Robot:
        """Load a URDF from its XML text."""
        return cls(_core.Robot.from_urdf_string(xml, base or "", tip or ""))

    @classmethod
    def iiwa14(cls) -> Robot:
        """The KUKA LBR iiwa 14 R820 shipped with rrnn (base ``iiwa_link_0``, tip
        ``iiwa_link_ee``)."""
        return cls.from_urdf(urdf_path("iiwa14.urdf"))

    @property
    def name(self) -> str:
        return self._core.name

    @property
    def home(self) -> np.ndarray:
        """(n,) the model's home configuration (rad): from the URDF's `<!-- rrnn:home … -->`
        comment, else the middle of each joint's limits."""
        return np.asarray(self._core.home)

    @property
    def reference_configurations(self) -> dict:
        """Named configurations shipped with the model (rad)."""
        return {k: np.asarray(v) for k, v in self._core.reference_configurations.items()}

    @property
    def source(self) -> str:
        """Where the model was read from (file path or a description)."""
        return self._core.source

    @property
    def n_joints(self) -> int:
        return self._core.n_joints

    @property
    def joint_names(self) -> list:
        return list(self._core.joint_names)

    @property
    def joint_types(self) -> list:
        """Type of every moving joint, base to tip: "revolute", "continuous" or "prismatic"."""
        return list(self._core.joint_types)

    def joint_unit(self, joint: int, order: int = 0) -> str:
        """Unit of order `order` (0: position, 1: velocity, ...) of joint `joint` (0-based):
        rad, rad/s, rad/s^2, ... for a revolute or continuous joint, m, m/s, ... for a prismatic
        one."""
        if (
            isinstance(joint, bool)
            or not isinstance(joint, (int, np.integer))
            or not 0 <= joint < self.n_joints
        ):
            raise RrnnError(f"joint index {joint!r} is not an integer 0..{self.n_joints - 1}")
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 0:
            raise RrnnError(f"order {order!r} is not an integer >= 0")
        base = "m" if self.joint_types[joint] == "prismatic" else "rad"
        return base if order == 0 else f"{base}/s" if order == 1 else f"{base}/s^{order}"

    @property
    def link_names(self) -> list:
        return list(self._core.link_names)

    @property
    def base_link(self) -> str:
        return self._core.base_link

    @property
    def tip_link(self) -> str:
        return self._core.tip_link

    @property
    def urdf(self) -> str:
        """The URDF text the model was built from."""
        return self._core.urdf

    @property
    def position_limits(self) -> np.ndarray:
        """Shape (2, n): lower row, upper row, in rad (or m); +-inf for continuous joints."""
        return np.asarray(self._core.position_limits)

    @property
    def velocity_limits(self) -> np.ndarray:
        """Shape (2, n): lower row, upper row, in rad/s (or m/s); inf where the URDF gives none."""
        return np.asarray(self._core.velocity_limits)

    def forward_kinematics(self, q) -> np.ndarray:
        """Tip pose. ``q`` of shape (n,) gives (4, 4); a batch (m, n) gives (m, 4, 4)."""
        return self._core.forward_kinematics(_as_float_array(q, "q"))

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of the tip in the base frame, linear rows first.

        ``q`` of shape (n,) gives (6, n); a batch (m, n) gives (m, 6, n).
        """
        return self._core.jacobian(_as_float_array(q, "q"))

    def link_poses(self, q) -> dict:
        """Pose (4, 4) of every link from the base to the tip, keyed by link name, in chain
        order."""
        poses = self._core.link_poses(_as_float_array(q, "q"))
        return dict(zip(self.link_names, poses))

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, joints={self.n_joints}, base={self.base_link!r}, "
            f"tip={self.tip_link!r})"
        )


def _as_float_array(value, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise RrnnError(f"{name} must be an array of numbers: {exc}") from None
