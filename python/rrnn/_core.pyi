"""Type stubs of the compiled core, rrnn._core (cpp/bindings).

Units: m, s, rad; rad/s^k for the k-th joint derivative θ^(k); gains in 1/s. n = the robot's
number of joints, N = a controller's (or a Limits') top derivative order.

Struct classes (Rrnn, Pseudoinverse, ProjectionRnn, SimulationOptions, TaskReference, JointState,
StepOutput) are the C++ structs themselves: their class attribute `fields` names every field in
order, the keyword constructor takes any subset of them (every default is the C++ one), setters
check the type and raise RrnnError naming the field, `replace(**changes)` copies, `==` compares
every field and `repr` pastes back as Python. tests/python/test_stubs.py checks this file
against the module.
"""

from collections.abc import Callable, Sequence
from typing import Any, ClassVar, overload

import numpy as np
from numpy.typing import ArrayLike

__version__: str  # rrnn's version, from CMakeLists.txt

class RrnnError(ValueError):
    """The one exception type of the core (a ValueError); messages start with "rrnn: " when they
    come from the C++ library. `field` names the config field or argument at fault ("dt",
    "limits", "gains", "q0", …), None when no single one is."""

    field: str | None
    def __init__(self, *args: object, field: str | None = None) -> None: ...

# ---------------------------------------------------------------------------- results, limits

class Result:
    """What a control step or a simulation reported (C++ rrnn::Result)."""

    Working: ClassVar[Result]
    Finished: ClassVar[Result]
    Cancelled: ClassVar[Result]
    ErrorInvalidInput: ClassVar[Result]
    ErrorNonFinite: ClassVar[Result]
    def __init__(self, value: int) -> None: ...
    def __int__(self) -> int: ...
    def __index__(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def value(self) -> int: ...

class Limits:
    """Bounds of orders k = 0..N: lower[k], upper[k] per joint (rad/s^k); ±inf = none."""

    @overload
    def __init__(self, lower: ArrayLike, upper: ArrayLike) -> None: ...  # each (N + 1, n)
    @overload
    def __init__(self) -> None: ...  # empty: no orders (orders == -1)
    @staticmethod
    def symmetric(n_joints: int, bounds: Sequence[float]) -> Limits: ...  # ±bounds[k] (rad/s^k)
    @property
    def lower(self) -> np.ndarray: ...  # (N + 1, n) lower bounds, rad/s^k
    @property
    def upper(self) -> np.ndarray: ...  # (N + 1, n) upper bounds, rad/s^k
    @property
    def orders(self) -> int: ...  # N (rows − 1; −1 when empty)
    @property
    def n_joints(self) -> int: ...
    def validate(self, n_joints: int, orders: int, joint_names: Sequence[str] = ...) -> None: ...
    # raises RrnnError naming order, joint, value and bound

# ------------------------------------------------------------------- real-time structs

class TaskReference:
    """Tool-point reference: position (m) and velocity (m/s)."""

    fields: ClassVar[tuple[str, ...]]
    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s
    now: np.ndarray  # (3, 10): r_d^(k) at t, column k (m/s^k)
    next: np.ndarray  # (3, 10): r_d^(k) at t + dt (the robust cascade runs one step ahead)
    order: int  # highest filled column of now and next
    def __init__(
        self,
        *,
        position: ArrayLike = ...,
        velocity: ArrayLike = ...,
        now: ArrayLike = ...,
        next: ArrayLike = ...,
        order: int = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> TaskReference: ...

class JointState:
    """What a controller integrates: row k of derivatives = θ^(k). Advanced in place by
    Controller.step."""

    fields: ClassVar[tuple[str, ...]]
    derivatives: np.ndarray  # (N + 1, n) rad/s^k; row 0 = θ (rad)
    compensation: np.ndarray  # (n,) rad, Kahan residual of θ
    measured: np.ndarray  # (n,) measured θ (rad) fed back instead of row 0; empty: row 0
    def __init__(
        self,
        *,
        derivatives: ArrayLike = ...,
        compensation: ArrayLike = ...,
        measured: ArrayLike = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> JointState: ...

class StepOutput:
    """What one step reported."""

    fields: ClassVar[tuple[str, ...]]
    increment: np.ndarray  # (n,) θ(t + dt) − θ(t), rad
    tip_position: np.ndarray  # (3,) m, at the step's start
    task_error: np.ndarray  # (3,) r − r_d, m
    bound_active: bool  # some clamp acted
    filter_active: bool  # the strict viability filter changed some joint's top derivative
    filter_infeasible: bool  # some joint had no admissible u (outside every viable set)
    def __init__(
        self,
        *,
        increment: ArrayLike = ...,
        tip_position: ArrayLike = ...,
        task_error: ArrayLike = ...,
        bound_active: bool = ...,
        filter_active: bool = ...,
        filter_infeasible: bool = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> StepOutput: ...

# ---------------------------------------------------------------------------- controllers

class Controller:
    """A controller built by <Config>.make(robot) (or rrnn.make_controller): the stepping API."""

    @property
    def orders(self) -> int: ...  # its own top order: N for the cascade, 1 for the baselines
    @property
    def name(self) -> str: ...
    @property
    def dt(self) -> float: ...  # control step, s
    @property
    def info(self) -> dict[str, Any]: ...
    # cascade: "gains" (k1..kN, 1/s), "gains_designed" (bool), "lambda_max" (λmax(J Jᵀ) used for
    # the design, m²), "gain_check" (check_gains' dict); baselines: {}
    def initial_state(self, q0: ArrayLike) -> JointState: ...  # at rest at q0 (n,), rad
    def step(self, reference: TaskReference, state: JointState) -> StepOutput: ...
    # one control period: advances `state` in place; RrnnError for a wrong shape, a non-finite
    # reference or a non-finite result

class Rrnn:
    """The recursive RNN cascade (paper eq. 5-8): N orders, every default from C++."""

    fields: ClassVar[tuple[str, ...]]
    method: ClassVar[str]  # "rrnn", its key in CONTROLLERS
    orders: int  # N, the number of orders (1..8)
    structure: str  # "robust" (default) or "paper"
    gains: np.ndarray  # k1..kN (1/s); empty: designed at make()
    limits: Limits  # bounds of orders 0..N (rad/s^k)
    dt: float  # control step (s)
    kappa: float  # angle box to velocity box gain (1/s)
    feedforward: bool  # add J⁺ ṙ_d inside the first target
    damping: float  # singular-value threshold of the damped J⁺ (m)
    design_ratio: float  # ratio of consecutive designed gains
    design_min_dt: float  # designed gains use max(dt, this) (s)
    lambda_max: float  # λmax(J Jᵀ) for design and check (m²); 0: at the model's home
    lambda_margin: float  # the check covers this much more λ (factor)
    allow_unstable: bool  # build even if check_gains proves the gains unstable
    pole: float  # robust: pole p (1/s) of the designed gains; 0: chosen from the bounds
    pole_max: float  # robust: cap of the chosen pole (1/s)
    start_error: float  # robust: joint start error (rad) the linear zone absorbs
    reference_shares: np.ndarray  # robust: s_k = max|θ_d^(k)|/b_k, k = 1..N; empty: 0
    ik_gain: float  # robust: K_r (1/s) of the joint reference's IK
    null_gain: float  # robust: joint centring gain (1/s); 0: off
    null_target: np.ndarray  # robust: centring target (rad); empty: middle of the limits
    strict: bool  # robust: viability filter on u (every order held at every sample)
    def __init__(
        self,
        *,
        orders: int = ...,
        structure: str = ...,
        gains: ArrayLike = ...,
        limits: Limits = ...,
        dt: float = ...,
        kappa: float = ...,
        feedforward: bool = ...,
        damping: float = ...,
        design_ratio: float = ...,
        design_min_dt: float = ...,
        lambda_max: float = ...,
        lambda_margin: float = ...,
        allow_unstable: bool = ...,
        pole: float = ...,
        pole_max: float = ...,
        start_error: float = ...,
        reference_shares: ArrayLike = ...,
        ik_gain: float = ...,
        null_gain: float = ...,
        null_target: ArrayLike = ...,
        strict: bool = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> Rrnn: ...
    def make(self, robot: Robot) -> Controller: ...
    # RrnnError for bad input and for gains check_gains proves unstable (unless allow_unstable)

class Pseudoinverse:
    """Baseline: damped Jacobian pseudoinverse, no joint limits."""

    fields: ClassVar[tuple[str, ...]]
    method: ClassVar[str]  # "pinv"
    gain: float  # K (1/s)
    dt: float  # control step (s)
    sigma0: float  # singular value where damping starts (m)
    max_damping: float  # largest damping (m)
    def __init__(
        self, *, gain: float = ..., dt: float = ..., sigma0: float = ..., max_damping: float = ...
    ) -> None: ...
    def replace(self, **changes: Any) -> Pseudoinverse: ...
    def make(self, robot: Robot) -> Controller: ...

class ProjectionRnn:
    """Baseline: the conventional projection RNN (paper eq. 2-3), angle and velocity bounds."""

    fields: ClassVar[tuple[str, ...]]
    method: ClassVar[str]  # "rnn"
    gain: float  # k (1/s)
    epsilon: float  # time constant ε (s)
    kappa: float  # angle box to velocity box gain (1/s)
    dt: float  # control step (s)
    limits: Limits  # bounds; orders 0 (rad) and 1 (rad/s) are used
    feedforward: bool  # add J⁺ ṙ_d in the projection
    feedforward_damping: float  # singular-value threshold of that J⁺ (m)
    def __init__(
        self,
        *,
        gain: float = ...,
        epsilon: float = ...,
        kappa: float = ...,
        dt: float = ...,
        limits: Limits = ...,
        feedforward: bool = ...,
        feedforward_damping: float = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> ProjectionRnn: ...
    def make(self, robot: Robot) -> Controller: ...

#: method name ("rrnn", "pinv", "rnn") -> its config class
CONTROLLERS: dict[str, type[Rrnn | Pseudoinverse | ProjectionRnn]]

# ------------------------------------------------------------------------------- robot

class Robot:
    """Kinematic chain loaded from a URDF (base → tip), with its own workspace."""

    @staticmethod
    def from_urdf(path: str, base: str = "", tip: str = "") -> Robot: ...  # "": root / leaf
    @staticmethod
    def from_urdf_string(xml: str, base: str = "", tip: str = "") -> Robot: ...
    @property
    def name(self) -> str: ...
    @property
    def n_joints(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def joint_types(self) -> list[str]: ...  # "revolute", "continuous", "prismatic"
    @property
    def link_names(self) -> list[str]: ...
    @property
    def base_link(self) -> str: ...
    @property
    def tip_link(self) -> str: ...
    @property
    def source(self) -> str: ...  # the URDF's file path ("<urdf string>" from a string)
    @property
    def urdf(self) -> str: ...  # the URDF text
    @property
    def home(self) -> np.ndarray: ...  # (n,) the model's home configuration, rad
    @property
    def reference_configurations(self) -> dict[str, np.ndarray]: ...  # name -> (n,) rad
    @property
    def position_limits(self) -> np.ndarray: ...  # (2, n) lower row, upper row; rad
    @property
    def velocity_limits(self) -> np.ndarray: ...  # (2, n) −v_max, +v_max; rad/s
    def forward_kinematics(self, q: ArrayLike) -> np.ndarray: ...
    # q (n,) rad -> (4, 4) tip pose (m); q (m, n) -> (m, 4, 4)
    def jacobian(self, q: ArrayLike) -> np.ndarray: ...
    # q (n,) -> (6, n), linear rows (m/rad) first, then angular (rad/rad); q (m, n) -> (m, 6, n)
    def link_poses(self, q: ArrayLike) -> np.ndarray: ...  # q (n,) -> (links, 4, 4), m

# -------------------------------------------------------------------------------- paths

class Path:
    """Desired tool-point path with analytic position (m) and velocity (m/s). timing: "smooth"
    (degree-11 smoothstep), "sin2" or "const". u, v: the plane's in-plane unit axes."""

    @staticmethod
    def circle(
        start: ArrayLike,
        radius: float,
        duration: float,
        timing: str = "smooth",
        u: ArrayLike = ...,
        v: ArrayLike = ...,
    ) -> Path: ...
    # start (3,) m on the circle, radius m, duration s; u, v default base y, base z
    @staticmethod
    def square(
        start: ArrayLike,
        side: float,
        duration: float,
        timing: str = "smooth",
        u: ArrayLike = ...,
        v: ArrayLike = ...,
    ) -> Path: ...  # side m
    @staticmethod
    def line(
        start: ArrayLike, end: ArrayLike, duration: float, timing: str = "smooth"
    ) -> Path: ...  # start, end (3,) m
    default_blend: float  # m: the corner tolerance of a waypoints path where none is chosen
    @staticmethod
    def waypoints(
        points: ArrayLike, duration: float, timing: str = "smooth", blend: float = 0.0
    ) -> Path: ...
    # points (m, 3) m, visited in order over `duration` s; blend m: the corner tolerance (0: stop
    # exactly at every point; > 0: corners rounded within it, passed without stopping)
    def sample(
        self, t: float
    ) -> tuple[np.ndarray, np.ndarray]: ...  # t s -> r_d (3,) m, ṙ_d (3,) m/s
    def positions(self, times: ArrayLike) -> np.ndarray: ...
    # times (n,) s -> r_d (n, 3) m, row i bit for bit sample(times[i])[0]
    def reference(self, t: float, dt: float = ..., order: int = ...) -> TaskReference: ...
    # r_d^(0..order) at t and at t + dt (s)
    @property
    def duration(self) -> float: ...  # s
    @property
    def blend(self) -> float: ...  # m: the corner tolerance, 0 for exact stops
    @property
    def blended_corners(self) -> int: ...  # waypoints rounded instead of stopped at
    @property
    def blend_deviation(self) -> float: ...  # m: largest distance from the polyline (<= blend)
    @property
    def kind(self) -> str: ...  # "circle", "square", "line", "waypoints"
    @property
    def timing(self) -> str: ...  # "smooth", "sin2", "const"
    @property
    def vertices(self) -> np.ndarray: ...  # (m, 3) m: corners / waypoints
    @property
    def rest_times(self) -> list[float]: ...  # s: 0, each corner or waypoint, the end
    def distance_to(self, point: ArrayLike) -> float: ...  # (3,) m -> m to the geometric path

class Governor:
    """A path re-timed so that its joint reference needs at most `share` of every bound,
    stopping exactly at each rest point (docs/method.md §12)."""

    def __init__(
        self,
        robot: Any,
        path: Path,
        q0: ArrayLike,
        limits: Limits,
        orders: int,
        dt: float,
        share: float = ...,
        min_box: float = ...,
        check_samples: int = ...,
        ik_gain: float = ...,
        viable: bool = ...,
        max_speed: float = ...,
        min_singular_value: float = ...,
        max_ik_error: float = ...,
        max_plan_ratio: float = ...,
        max_plan_extra: float = ...,
        null_gain: float = ...,
        null_target: ArrayLike = ...,
    ) -> None: ...
    # robot: rrnn.Robot; q0 (n,) rad; limits of orders 0..orders; dt s; min_box s; ik_gain 1/s;
    # viable: keep the reference inside the strict filter's viable sets; max_speed: ṡ at most
    # (≥ 1), a cruise faster than the path's own timing only to make up the ramps' lag;
    # refuses a path it cannot follow: σ_min(J) < min_singular_value (m/rad), IK error >
    # max_ik_error (m), a joint past its angle bound, a plan > max_plan_ratio × the duration
    # and > max_plan_extra (s) beyond it
    @property
    def identity(self) -> bool: ...  # True: the path's own timing is kept, bit for bit
    @property
    def end_time(self) -> float: ...  # s: when the re-timed reference reaches the path's end
    @property
    def end_lag(self) -> float: ...  # s: end_time − the path's duration
    @property
    def path(self) -> Path: ...
    @property
    def planned_shares(self) -> np.ndarray: ...  # (N,) max |θ_d^(k)| / b_k planned, k = 1..N
    @property
    def pieces(self) -> list[dict[str, Any]]: ...
    # per rest-to-rest piece: s_begin, s_end (s of path time), t_begin, t_end (s), speed (ṡ),
    # up, down (box widths of the ramps, s)
    def progress(self, t: float, order: int = 1) -> np.ndarray: ...  # s(t), s^(k)(t), k ≤ order
    def reference(self, t: float, dt: float = ..., order: int = ...) -> TaskReference: ...
    # r_d^(0..order) of the re-timed path at t and t + dt (s)

# --------------------------------------------------------------------------- simulation

class SimulationOptions:
    """How simulate() runs and measures."""

    fields: ClassVar[tuple[str, ...]]
    duration: float  # s; 0: the path's duration
    record_every: int  # keep every k-th control step in the trace
    fd_spacing: float  # H (s) of the finite-difference metrics, a multiple of dt
    tolerance: float  # relative: |x| > bound (1 + tol) counts as a violation
    limits: Limits  # bounds the metrics compare against (rad/s^k)
    q0: np.ndarray  # (n,) start at rest (rad)
    start_offset: np.ndarray  # (n,) rad: the arm starts at q0 + this, the reference at q0
    noise_sigma: float  # rad: white noise on the measured θ the controller feeds back
    noise_seed: int  # seed of that noise
    reference_step_time: float  # s: from then on r_d moves by reference_step; < 0: never
    reference_step: np.ndarray  # (3,) m
    settle_error: float  # m: error below which the run counts as settled
    def __init__(
        self,
        *,
        duration: float = ...,
        record_every: int = ...,
        fd_spacing: float = ...,
        tolerance: float = ...,
        limits: Limits = ...,
        q0: ArrayLike = ...,
        start_offset: ArrayLike = ...,
        noise_sigma: float = ...,
        noise_seed: int = ...,
        reference_step_time: float = ...,
        reference_step: ArrayLike = ...,
        settle_error: float = ...,
    ) -> None: ...
    def replace(self, **changes: Any) -> SimulationOptions: ...

class Progress:
    """Control steps done by a running simulate() (readable from another thread)."""

    def __init__(self) -> None: ...
    @property
    def steps(self) -> int: ...

class Cancel:
    """Set to stop a running simulate() (within 256 steps), e.g. from a signal handler."""

    def __init__(self) -> None: ...
    def set(self) -> None: ...
    @property
    def is_set(self) -> bool: ...

class RawTrace:
    """What rrnn::simulate returned, as arrays; T recorded samples (every record_every steps)."""

    @property
    def result(self) -> Result: ...  # Finished, Cancelled or an error
    @property
    def message(self) -> str: ...  # why it stopped, when not Finished
    @property
    def dt(self) -> float: ...  # control step, s
    @property
    def steps(self) -> int: ...  # control steps run
    @property
    def t(self) -> np.ndarray: ...  # (T,) s
    @property
    def q(self) -> np.ndarray: ...  # (T, n) rad
    @property
    def derivatives(self) -> list[np.ndarray]: ...  # K + 1 arrays (T, n): θ^(k), rad/s^k
    @property
    def ee(self) -> np.ndarray: ...  # (T, 3) tool point, m
    @property
    def ee_desired(self) -> np.ndarray: ...  # (T, 3) desired tool point, m
    @property
    def error(self) -> np.ndarray: ...  # (T,) |ee − ee_desired|, m
    @property
    def bound_active_steps(self) -> int: ...  # steps in which some clamp acted
    @property
    def filter_active_steps(self) -> int: ...  # steps in which the strict filter acted
    @property
    def filter_infeasible_steps(self) -> int: ...  # steps without an admissible u (expected 0)
    @property
    def metrics(self) -> dict[str, Any]: ...
    # "max_error", "rms_error", "contour_error" (m), "fd_spacing", "end_lag" (s); "states",
    # "finite_differences": per order k a dict with "available" and, if so, per joint
    # "max_abs" (rad/s^k), "ratio", "violations" (samples), "violation_time" (s),
    # "resolution" (rad/s^k)

def simulate(
    controller: Controller,
    path: Path,
    options: SimulationOptions,
    progress: Progress | None = None,
    cancel: Cancel | None = None,
    governor: Governor | None = None,
) -> RawTrace: ...

# the fixed-step loop in C++, GIL released

# -------------------------------------------------------------------------------- gains

def order_name(k: int) -> str: ...  # "angle", "velocity", "acceleration", "jerk", …
def order_unit(k: int) -> str: ...  # "rad", "rad/s", "rad/s^2", …
def design_gains(
    orders: int, dt: float, ratio: float = 2.0, lambda_max: float = 1.0
) -> np.ndarray: ...

# k1..kN (1/s), time-scale separated: kN = 1/dt, k_i = k_(i+1)/ratio for i = 2..N−1,
# k1 = k2/(ratio·lambda_max) (lambda_max: λmax(J Jᵀ), m²); RrnnError unless N in 1..8
def check_gains(
    gains: ArrayLike, dt: float, lambda_max: float, grid: int = 64
) -> dict[str, Any]: ...

# gains (1/s), dt (s), λ ∈ (0, lambda_max] (m²) on `grid` points. Keys: orders, stable,
# continuous_stable, discrete_stable, max_real_part (1/s), inner_max_real_part (1/s),
# spectral_radius, inner_spectral_radius, worst_lambda, routh_sign_changes, dt (s),
# lambda_max, summary (text)
def characteristic_polynomial(gains: ArrayLike, lambda_: float) -> np.ndarray: ...

# D_N(s) of the loop linearised at λ = lambda_ (m²): N + 1 coefficients, highest power first
def fd_steps(fd_spacing: float, dt: float) -> int: ...
def profile_reference(
    robot: Robot, path: Path, q0: ArrayLike, limits: Limits, orders: int, dt: float, ik_gain: float
) -> dict[str, Any]: ...

# peaks of θ_d^(k) along path from q0 ("peak", (N+1, n)), "shares" s_k of limits, "steps",
# "max_task_error_m"
# H / dt for a finite-difference spacing H (s) that is a whole multiple of dt (s); RrnnError else
def task_lambda_max(robot: Robot, q: ArrayLike) -> float: ...

# λmax(J Jᵀ) of the position Jacobian at q (n,) rad; m²
def timing_derivative(timing: str, tau: float, k: int) -> float: ...

# d^k s / dτ^k of the timing law s(τ), τ ∈ [0, 1]
def prepare_viability_tables(
    limits: Limits, orders: int, dt: float, progress: Callable[[float], Any] | None = None
) -> dict[str, Any]: ...

# the strict filter's table per distinct joint bound set (orders 1..orders, step dt s), from the
# process, the disk cache or built; progress(fraction) while building. Keys: tables, joint_table,
# keys, seconds, build_seconds, bytes, rows, hits {memory, disk, built}, cache_dir (None: off)

class paper:
    """The submodule rrnn._core.paper: the numbers of the paper's section 5.1. (Declared as a
    class so that its attributes type-check.)"""

    circle_bounds: ClassVar[list[float]]  # orders 0..5, rad/s^k
    square_bounds: ClassVar[list[float]]  # orders 0..5, rad/s^k
    circle_gains: ClassVar[list[float]]  # k1..k5, 1/s
    square_gains: ClassVar[list[float]]  # k1..k5, 1/s
    circle_radius_m: ClassVar[float]  # m
    circle_duration_s: ClassVar[float]  # s
    square_side_m: ClassVar[float]  # m
    square_duration_s: ClassVar[float]  # s
