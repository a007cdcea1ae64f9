"""Scenarios: the task (path, timing, duration), the bounds of every order and the controller
settings, in one plain, inspectable object. The paper's §5.1 tasks are presets.

Units: m, s, rad and rad/s^k; gains in 1/s.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np

from rrnn import _core
from rrnn.robot import IIWA14_HOME, Robot

PATHS = ("circle", "square", "line", "waypoints")
TIMINGS = ("smooth", "sin2", "const")
METHODS = ("rrnn", "pinv", "rnn")
MAX_ORDERS = 8

#: §5.1 of the paper: bounds of orders 0..5 (rad, rad/s, …, rad/s^5), symmetric, every joint.
PAPER_CIRCLE_BOUNDS = (2.0, 0.2, 0.1, 0.1, 0.2, 0.2)
PAPER_SQUARE_BOUNDS = (2.0, 0.1, 0.15, 0.2, 0.4, 0.5)
#: §5.1 gains, as written. The square lists k1..k6 for five orders; we read k1..k5 and drop k6
#: (reading k3..k6 as k2..k5 instead is also unstable, more so: see docs/method.md).
PAPER_CIRCLE_GAINS = (100.0, 100 * 100.0, 200 * 100.0, 200 * 100.0, 200 * 100.0)
PAPER_SQUARE_GAINS = (100.0, 1000 * 100.0, 1500 * 100.0, 2000 * 100.0, 2500 * 100.0)
#: Ratio of consecutive tuned gains. For N = 5 the linear loop needs a ratio above ≈ 1.466;
#: 2 leaves margin for λ(J Jᵀ) drifting along the path and for saturation.
TUNED_RATIO = 2.0
#: Tuned gains are designed for a step of at least this (s); smaller steps reuse them.
TUNED_MIN_DT = 1e-3
#: The gain check covers λ ∈ [0, LAMBDA_MARGIN · λmax(J Jᵀ at θ0)] because λ changes along a path.
LAMBDA_MARGIN = 1.25
#: Seconds of motion per metre of path for line and waypoints (the square's speed).
SECONDS_PER_METRE = 50.0

Bound = Union[float, Sequence[float]]


@dataclass
class Scenario:
    """Everything a simulation needs.

    Attributes:
        path: "circle", "square", "line" or "waypoints".
        size: circle radius, square side or line length (m).
        waypoints: for "waypoints", points (m) as offsets from the start tool point, shape (m, 3);
            the path starts at the start point and runs through them.
        timing: "smooth" (degree-11 smoothstep), "sin2" or "const".
        duration: s.
        bounds: per order k = 0..K, a scalar (symmetric ±b, every joint) or a (2, n) array
            (lower row, upper row); rad/s^k. Orders beyond K are unbounded.
        gains: "tuned", "paper" or an explicit k1..kN (1/s).
        dt: control step (s). fd_spacing: H (s) for the finite-difference metrics.
        theta0: start configuration (rad), at rest.
        feedforward: add J⁺ ṙ_d inside the first target (RRNN and RNN).
        kappa: angle-box-to-velocity gain κ (1/s).
        pinv_gain: K (1/s) of the pseudoinverse baseline.
        rnn_gain, rnn_epsilon: k (1/s) and ε (s) of the projection RNN baseline.
        orders: default number of orders N of the cascade.
        allow_unstable: run gains that check_gains proves unstable.
        record_every: keep every k-th step in the trace; None = every step up to 1 kHz.
        seed: recorded with the run for reproducibility; nothing in a simulation is random.
    """

    name: str = "custom"
    robot: Robot = field(default_factory=Robot.iiwa14, repr=False)
    path: str = "circle"
    size: float = 0.15
    waypoints: Optional[np.ndarray] = None
    timing: str = "smooth"
    duration: float = 30.0
    bounds: tuple = PAPER_CIRCLE_BOUNDS
    gains: Union[str, Sequence[float]] = "tuned"
    dt: float = 1e-3
    fd_spacing: float = 0.01
    theta0: np.ndarray = field(default_factory=lambda: IIWA14_HOME.copy())
    feedforward: bool = False
    kappa: float = 1.0
    pinv_gain: float = 100.0
    rnn_gain: float = 100.0
    rnn_epsilon: float = 1e-4
    orders: int = 5
    allow_unstable: bool = False
    record_every: Optional[int] = None
    seed: Optional[int] = None

    @staticmethod
    def presets() -> tuple:
        return ("circle", "square", "line", "waypoints", "paper-circle", "paper-square")

    @classmethod
    def preset(cls, name: str, **overrides) -> "Scenario":
        """A named scenario; keyword arguments override its fields.

        "paper-circle" / "paper-square": §5.1 exactly (radius 0.15 m / side 0.20 m, 30 s / 40 s,
        the paper's bounds and gains). "circle" / "square": the same tasks with tuned gains.
        "line": one 0.20 m side; "waypoints": the square's corners as a polyline.
        """
        if name == "circle":
            base = dict(path="circle", size=0.15, duration=30.0, bounds=PAPER_CIRCLE_BOUNDS)
        elif name == "square":
            base = dict(path="square", size=0.20, duration=40.0, bounds=PAPER_SQUARE_BOUNDS)
        elif name == "paper-circle":
            base = dict(path="circle", size=0.15, duration=30.0, bounds=PAPER_CIRCLE_BOUNDS,
                        gains="paper")
        elif name == "paper-square":
            base = dict(path="square", size=0.20, duration=40.0, bounds=PAPER_SQUARE_BOUNDS,
                        gains="paper")
        elif name == "line":
            base = dict(path="line", size=0.20, duration=0.20 * SECONDS_PER_METRE,
                        bounds=PAPER_SQUARE_BOUNDS)
        elif name == "waypoints":
            pts = np.array([[0, 0.2, 0], [0, 0.2, 0.2], [0, 0, 0.2], [0, 0, 0]])
            base = dict(path="waypoints", waypoints=pts, size=0.0,
                        duration=0.8 * SECONDS_PER_METRE, bounds=PAPER_SQUARE_BOUNDS)
        else:
            raise ValueError(f"unknown scenario preset {name!r}; choose one of "
                             + ", ".join(cls.presets()))
        base.update(overrides)
        return cls(name=name, **base)

    def replace(self, **changes) -> "Scenario":
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------- derived quantities
    def start_position(self) -> np.ndarray:
        """Tool point at θ0 (m)."""
        return self.robot.forward_kinematics(self.theta0)[:3, 3]

    def lambda_max(self) -> float:
        """Largest eigenvalue of J Jᵀ (position rows) at θ0, m²/rad²."""
        J = self.robot.jacobian(self.theta0)[:3]
        return float(np.linalg.eigvalsh(J @ J.T).max())

    def limits(self, orders: int) -> tuple:
        """(lower, upper), each of shape (orders + 1, n): the bounds of orders 0..orders."""
        n = self.robot.n_joints
        lower = np.full((orders + 1, n), -np.inf)
        upper = np.full((orders + 1, n), np.inf)
        for k, b in enumerate(self.bounds[: orders + 1]):
            arr = np.asarray(b, dtype=float)
            if arr.ndim == 0:
                lower[k], upper[k] = -arr, arr
            elif arr.shape == (2, n):
                lower[k], upper[k] = arr[0], arr[1]
            elif arr.shape == (n,):
                lower[k], upper[k] = -arr, arr
            else:
                raise ValueError(f"bounds of order {k} must be a scalar, shape ({n},) or (2, {n}); "
                                 f"got shape {arr.shape}")
        _core.validate_limits(lower, upper, n, self.robot.joint_names)
        return lower, upper

    def resolved_gains(self, orders: int) -> np.ndarray:
        """k1..kN (1/s) for an N-order cascade."""
        if isinstance(self.gains, str):
            if self.gains == "tuned":
                # Designed for max(dt, TUNED_MIN_DT), not for dt itself: the static gain from the
                # task error to the top order is Π k_i ∝ dt^−N, so below ~0.5 ms (N = 5) the
                # float64 round-off of r alone (~1e-16 m) times Π k saturates the top bound and
                # the cascade falls into its limit cycle (docs/method.md §9).
                return np.asarray(_core.design_gains(orders, max(self.dt, TUNED_MIN_DT),
                                                     TUNED_RATIO, self.lambda_max()))
            if self.gains == "paper":
                if orders != 5:
                    raise ValueError(f"the paper gives gains for 5 orders only, not {orders}; "
                                     "use gains='tuned' or give k1..kN")
                return np.array(PAPER_SQUARE_GAINS if self.path == "square"
                                else PAPER_CIRCLE_GAINS)
            raise ValueError(f"gains must be 'tuned', 'paper' or a list of numbers, "
                             f"got {self.gains!r}")
        k = np.asarray(self.gains, dtype=float).ravel()
        if k.size != orders:
            raise ValueError(f"{orders} orders need {orders} gains k1..k{orders}, got {k.size}")
        return k

    def gain_report(self, orders: int) -> dict:
        """check_gains over λ ∈ [0, LAMBDA_MARGIN · λmax(θ0)] at this dt."""
        return dict(_core.check_gains(self.resolved_gains(orders), self.dt,
                                      LAMBDA_MARGIN * self.lambda_max()))

    def make_path(self) -> _core.Path:
        """The desired path, placed in the vertical plane x = x0 through the start point, with
        in-plane axes u = base y, v = base z (the robot faces +x)."""
        r0 = self.start_position()
        u, v = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
        _require_positive(self.duration, "duration (s)")
        if self.timing not in TIMINGS:
            raise ValueError(f"unknown timing {self.timing!r}; choose one of {', '.join(TIMINGS)}")
        if self.path == "circle":
            return _core.Path.circle(r0, self.size, self.duration, self.timing, u, v)
        if self.path == "square":
            return _core.Path.square(r0, self.size, self.duration, self.timing, u, v)
        if self.path == "line":
            _require_positive(self.size, "line length (m)")
            return _core.Path.line(r0, r0 + self.size * u, self.duration, self.timing)
        if self.path == "waypoints":
            if self.waypoints is None:
                raise ValueError("path 'waypoints' needs waypoints (offsets from the start, m)")
            pts = np.asarray(self.waypoints, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise ValueError(f"waypoints must have shape (m, 3), got {pts.shape}")
            if not np.all(np.isfinite(pts)):
                raise ValueError("waypoints must be finite numbers")
            if len(pts) == 0 or np.any(pts[0] != 0):
                pts = np.vstack([np.zeros(3), pts])
            return _core.Path.waypoints(r0 + pts, self.duration, self.timing)
        raise ValueError(f"unknown path {self.path!r}; choose one of {', '.join(PATHS)}")

    def to_dict(self) -> dict:
        """Every parameter, JSON-ready (for logs and reports)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "robot"}
        d["theta0"] = np.asarray(self.theta0, dtype=float).tolist()
        d["waypoints"] = None if self.waypoints is None else np.asarray(self.waypoints).tolist()
        d["bounds"] = [np.asarray(b, dtype=float).tolist() for b in self.bounds]
        d["gains"] = self.gains if isinstance(self.gains, str) else [float(x) for x in self.gains]
        d["robot"] = {"name": self.robot.name, "base": self.robot.base_link,
                      "tip": self.robot.tip_link}
        return d


def _require_positive(value, what: str) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{what} must be a finite number > 0, got {value!r}")
