"""Type stubs of the compiled core (cpp/bindings). Units: m, s, rad, rad/s^k."""

from typing import Any, Dict, List, Optional, Tuple

import numpy as np

__version__: str

class RrnnError(ValueError): ...

class Result:
    Working: "Result"
    Finished: "Result"
    ErrorInvalidInput: "Result"
    ErrorNonFinite: "Result"

class Robot:
    @staticmethod
    def from_urdf(path: str, base: str = "", tip: str = "") -> "Robot": ...
    @staticmethod
    def from_urdf_string(xml: str, base: str = "", tip: str = "") -> "Robot": ...
    name: str
    n_joints: int
    joint_names: List[str]
    link_names: List[str]
    base_link: str
    tip_link: str
    source: str
    urdf: str
    position_limits: np.ndarray  # (2, n)
    velocity_limits: np.ndarray  # (2, n)
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray: ...  # (4,4) or (m,4,4)
    def jacobian(self, q: np.ndarray) -> np.ndarray: ...  # (6,n) or (m,6,n)
    def link_poses(self, q: np.ndarray) -> np.ndarray: ...  # (links,4,4)

class Path:
    @staticmethod
    def circle(start: np.ndarray, radius: float, duration: float, timing: str,
               u: np.ndarray, v: np.ndarray) -> "Path": ...
    @staticmethod
    def square(start: np.ndarray, side: float, duration: float, timing: str,
               u: np.ndarray, v: np.ndarray) -> "Path": ...
    @staticmethod
    def line(start: np.ndarray, end: np.ndarray, duration: float, timing: str) -> "Path": ...
    @staticmethod
    def waypoints(points: np.ndarray, duration: float, timing: str) -> "Path": ...
    def sample(self, t: float) -> Tuple[np.ndarray, np.ndarray]: ...
    duration: float
    kind: str
    timing: str
    vertices: np.ndarray  # (m, 3)

class JointState:
    derivatives: np.ndarray  # (orders+1, n)
    increment: np.ndarray  # (n,)
    compensation: np.ndarray  # (n,)
    tip_position: np.ndarray  # (3,)
    task_error: np.ndarray  # (3,)
    time: float

class Controller:
    @staticmethod
    def rrnn(robot: Robot, orders: int, gains: np.ndarray, lower: np.ndarray, upper: np.ndarray,
             dt: float, kappa: float = 1.0, feedforward: bool = False) -> "Controller": ...
    @staticmethod
    def pinv(robot: Robot, gain: float, dt: float) -> "Controller": ...
    @staticmethod
    def rnn(robot: Robot, gain: float, epsilon: float, lower: np.ndarray, upper: np.ndarray,
            dt: float, kappa: float = 1.0, feedforward: bool = False) -> "Controller": ...
    orders: int
    name: str
    dt: float
    def initial_state(self, q0: np.ndarray) -> JointState: ...
    def step(self, state: JointState, position: np.ndarray, velocity: np.ndarray) -> Result: ...

def validate_limits(lower: np.ndarray, upper: np.ndarray, n_joints: int,
                    joint_names: List[str]) -> None: ...
def order_name(k: int) -> str: ...
def order_unit(k: int) -> str: ...
def design_gains(orders: int, dt: float, ratio: float = 2.0,
                 lambda_max: float = 1.0) -> np.ndarray: ...
def check_gains(gains: np.ndarray, dt: float, lambda_max: float,
                grid: int = 64) -> Dict[str, Any]: ...
def characteristic_polynomial(gains: np.ndarray, lambda_: float) -> np.ndarray: ...
def timing_derivative(timing: str, tau: float, k: int) -> float: ...
def simulate(controller: Controller, path: Path, q0: np.ndarray, lower: np.ndarray,
             upper: np.ndarray, duration: float = 0.0, record_every: int = 1,
             fd_spacing: float = 0.01, tolerance: float = 1e-9, allow_unstable: bool = False,
             lambda_margin: float = 1.25,
             progress: Optional["Progress"] = None) -> Dict[str, Any]: ...

class Progress:
    def __init__(self) -> None: ...
    steps: int
