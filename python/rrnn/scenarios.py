"""Scenarios: preset recipes that build the composable objects a run needs — robot, controller
config, path, start and simulation options — from a few plain, JSON-ready fields. The paper's
§5.1 tasks are presets. Every default of the controllers and the simulator is read from the C++
structs (``rrnn.Rrnn()``, ``rrnn.SimulationOptions()``), never restated here.

Units: m, s, rad and rad/s^k; gains in 1/s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from rrnn import _core
from rrnn.errors import RrnnError
from rrnn.robot import Robot

PATHS = ("circle", "square", "line", "waypoints")
TIMINGS = ("smooth", "sin2", "const")
MAX_ORDERS = 8
#: rad: measurement noise at or above this is refused (it is not a measurement of an angle).
MAX_NOISE_RAD = 1.0
# What a Scenario's `governor` dict may set (rrnn.Governor's keyword arguments).
GOVERNOR_SETTINGS = ("share", "min_box", "check_samples", "max_speed")
#: m: the corner tolerance of a waypoints path unless Scenario.blend says otherwise.
DEFAULT_BLEND_M = _core.Path.default_blend

#: Seconds of motion per metre of path for line and waypoints (the square's speed).
SECONDS_PER_METRE = _core.paper.square_duration_s / (4 * _core.paper.square_side_m)
#: The trace keeps at most this many samples per second of simulated time (a finer dt is stepped
#: at full rate but recorded at this rate; the metrics use every step).
TRACE_RATE_HZ = 1000.0
#: The most control steps a run may take (duration / dt): 1e9 steps are 11.6 days at 1 kHz; past
#: it the step counts, the profile and the trace no longer fit in memory or in an int.
MAX_STEPS = 1e9
#: Times (evenly spaced over the motion, both ends included) at which the path's distance from
#: the base is compared with the arm's reach.
REACH_CHECK_SAMPLES = 512
#: m: a start whose position Jacobian's smallest singular value is below this is refused; the
#: robust cascade's reference inverts J Jᵀ without damping.
SINGULAR_SIGMA_M = 1e-5

_RRNN = _core.Rrnn()
_OPTIONS = _core.SimulationOptions()


def methods() -> tuple:
    """The --method names of every registered controller ("rrnn", "pinv", "rnn", …)."""
    return tuple(_core.CONTROLLERS)


def controller_type(method: str):
    """The config class registered under `method` (rrnn.Rrnn, rrnn.Pseudoinverse, …)."""
    try:
        return _core.CONTROLLERS[method]
    except KeyError:
        raise RrnnError(
            f"unknown method {method!r}; choose one of {', '.join(methods())}"
        ) from None


class Setup(NamedTuple):
    """Everything `rrnn.simulate` takes, as built by `Scenario.build()`."""

    robot: Robot
    controller: Any  # a controller config: rrnn.Rrnn, rrnn.Pseudoinverse, rrnn.ProjectionRnn, …
    path: _core.Path
    q0: np.ndarray
    options: _core.SimulationOptions
    governor: Any | None = None  # an rrnn.Governor re-timing `path`, or None


@dataclass
class Scenario:
    """A run as a recipe.

    Attributes:
        path: "circle", "square", "line" or "waypoints".
        size: circle radius, square side or line length (m).
        waypoints: for "waypoints", points (m) as offsets from the start tool point, shape (m, 3).
        blend: for "waypoints", the corner tolerance (m): every waypoint whose corner turns by at
            most 45° is rounded within this distance of the polyline and passed without stopping
            (rrnn.Path.waypoints); sharper corners stay exact stops. None (default):
            DEFAULT_BLEND_M for "waypoints"; 0: stop exactly at every waypoint. Only waypoint
            paths take a blend > 0.
        timing: "smooth" (degree-11 smoothstep), "sin2" or "const".
        duration: s.
        bounds: per order k = 0..K, a scalar (symmetric ±b, every joint), shape (n,) or a (2, n)
            array (lower row, upper row); rad/s^k. Orders beyond K are unbounded.
        method: a registered controller ("rrnn", "pinv", "rnn").
        orders: N, the cascade's orders and the orders the metrics measure (0..N).
        gains: the cascade's gains: "tuned" (designed in C++), "paper" or k1..kN (1/s).
        dt: control step (s).
        q0: start configuration (rad), at rest; None: the robot model's home.
        urdf, tip: the robot (a URDF file and its tip link); None: the iiwa 14 shipped.
        controller: further fields of the method's config, by name (e.g. feedforward, kappa,
            allow_unstable for "rrnn"; gain for "pinv"; gain, epsilon for "rnn").
        options: further fields of rrnn.SimulationOptions (record_every, fd_spacing, tolerance).
        start_offset: {joint (1-based): rad}: the arm starts this far from q0 while the path stays
            where q0 puts it (a start off the path).
        noise: rad, white noise on the measured θ the controller feeds back (seeded by seed).
        reference_step: (t in s, (dx, dy, dz) in m): the desired position jumps by that much at t.
        seed: seeds the noise; recorded with the run.
        governor: re-time the path so the joint reference stays within a share of every bound
            (rrnn.Governor, docs/method.md §12): None (default) does so for the strict robust
            RRNN, True for any method, False never; a dict ({"share": 0.8, "min_box": 0.05,
            "check_samples": 400, "max_speed": 1.25}) turns it on with those settings
            (max_speed 1: never faster than the path's own timing, not even to make up the lag
            of the speed ramps).
    """

    name: str = "custom"
    path: str = "circle"
    size: float = _core.paper.circle_radius_m
    waypoints: np.ndarray | None = None
    blend: float | None = None
    timing: str = "smooth"
    duration: float = _core.paper.circle_duration_s
    bounds: tuple = tuple(_core.paper.circle_bounds)
    method: str = "rrnn"
    orders: int = _RRNN.orders
    gains: str | Sequence[float] = "tuned"
    dt: float = _RRNN.dt
    q0: np.ndarray | None = None
    urdf: str | None = None
    tip: str | None = None
    controller: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    start_offset: dict = field(default_factory=dict)
    noise: float = 0.0
    reference_step: tuple | None = None
    seed: int | None = None
    governor: None | bool | dict = None
    robot: Robot | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.tip is not None and not self.urdf:
            raise RrnnError(
                f"tip link {self.tip!r} needs a urdf (the shipped iiwa 14's tip is fixed)",
                field="tip",
            )
        if self.robot is None:
            self.robot = Robot.from_urdf(self.urdf, tip=self.tip) if self.urdf else Robot.iiwa14()

    @staticmethod
    def presets() -> tuple:
        return ("circle", "square", "line", "waypoints", "paper-circle", "paper-square")

    @classmethod
    def preset(cls, name: str, **overrides) -> Scenario:
        """A named scenario; keyword arguments override its fields.

        "paper-circle" / "paper-square": §5.1 exactly (radius 0.15 m / side 0.20 m, 30 s / 40 s,
        the paper's bounds and gains). "circle" / "square": the same tasks with tuned gains.
        "line": one 0.20 m side; "waypoints": the square's corners as a polyline.
        """
        p = _core.paper
        circle = dict(
            path="circle",
            size=p.circle_radius_m,
            duration=p.circle_duration_s,
            bounds=tuple(p.circle_bounds),
        )
        square = dict(
            path="square",
            size=p.square_side_m,
            duration=p.square_duration_s,
            bounds=tuple(p.square_bounds),
        )
        side = p.square_side_m
        recipes = {
            "circle": circle,
            "square": square,
            "paper-circle": dict(circle, gains="paper"),
            "paper-square": dict(square, gains="paper"),
            "line": dict(square, path="line", size=side, duration=side * SECONDS_PER_METRE),
            "waypoints": dict(
                square,
                path="waypoints",
                size=0.0,
                waypoints=np.array([[0, side, 0], [0, side, side], [0, 0, side], [0, 0, 0]]),
                duration=4 * side * SECONDS_PER_METRE,
            ),
        }
        if name not in recipes:
            raise RrnnError(
                f"unknown scenario preset {name!r}; choose one of " + ", ".join(cls.presets()),
                field="path",
            )
        _known_fields(overrides)
        return cls(name=name, **dict(recipes[name], **overrides))

    def replace(self, **changes) -> Scenario:
        _known_fields(changes)
        if ("urdf" in changes or "tip" in changes) and "robot" not in changes:
            changes["robot"] = None
        return dataclasses.replace(self, **changes)

    # ----------------------------------------------------------------- what it builds
    def start(self) -> np.ndarray:
        """q0 (rad): the given start, or the robot model's home."""
        n = self.robot.n_joints
        q0 = self.robot.home if self.q0 is None else _floats(self.q0, "q0 (rad)", "q0")
        if q0.shape != (n,):
            raise RrnnError(
                f"q0 must have {n} entries (one per joint, rad), got shape {q0.shape}", field="q0"
            )
        if not np.all(np.isfinite(q0)):
            raise RrnnError(f"q0 (rad) must be finite, got {q0.tolist()}", field="q0")
        return q0

    def start_position(self) -> np.ndarray:
        """Tool point at q0 (m)."""
        return self.robot.forward_kinematics(self.start())[:3, 3]

    def limits(self, orders: int | None = None) -> _core.Limits:
        """The bounds of orders 0..orders (default: self.orders), validated."""
        orders = self.orders if orders is None else orders
        n = self.robot.n_joints
        lower = np.full((orders + 1, n), -np.inf)
        upper = np.full((orders + 1, n), np.inf)
        for k, b in enumerate(self.bounds[: orders + 1]):
            try:
                arr = np.asarray(b, dtype=float)
            except (TypeError, ValueError):
                raise RrnnError(
                    f"bounds of order {k} must be numbers, got {b!r}", field="bounds"
                ) from None
            if arr.ndim == 0 or arr.shape == (n,):
                lower[k], upper[k] = -arr, arr
            elif arr.shape == (2, n):
                lower[k], upper[k] = arr[0], arr[1]
            else:
                raise RrnnError(
                    f"bounds of order {k} must be a scalar, shape ({n},) or (2, {n}); "
                    f"got shape {arr.shape}",
                    field="bounds",
                )
        limits = _core.Limits(lower, upper)
        limits.validate(n, orders, self.robot.joint_names)
        return limits

    def make_path(self) -> _core.Path:
        """The desired path, placed in the vertical plane x = x0 through the start point, with
        in-plane axes u = base y, v = base z (the robot faces +x)."""
        r0 = self.start_position()
        u = np.array([0.0, 1.0, 0.0])
        if self.timing not in TIMINGS:
            raise RrnnError(
                f"unknown timing {self.timing!r}; choose one of {', '.join(TIMINGS)}",
                field="timing",
            )
        if self.path != "waypoints" and self.blend_m() > 0:
            raise RrnnError(
                f"blend {self.blend!r} m: only a waypoints path has corners to round "
                f"(the {self.path} keeps its own geometry); use blend 0 or None",
                field="blend",
            )
        if self.path == "circle":
            return _core.Path.circle(r0, self.size, self.duration, self.timing)
        if self.path == "square":
            return _core.Path.square(r0, self.size, self.duration, self.timing)
        if self.path == "line":
            return _core.Path.line(r0, r0 + self.size * u, self.duration, self.timing)
        if self.path == "waypoints":
            if self.waypoints is None:
                raise RrnnError(
                    "path 'waypoints' needs waypoints (offsets from the start, m)",
                    field="waypoints",
                )
            pts = np.asarray(self.waypoints, dtype=float)
            if pts.ndim != 2 or pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
                raise RrnnError(
                    f"waypoints must be finite numbers of shape (m, 3), got {pts!r}",
                    field="waypoints",
                )
            if len(pts) == 0 or np.any(pts[0] != 0):
                pts = np.vstack([np.zeros(3), pts])
            return _core.Path.waypoints(r0 + pts, self.duration, self.timing, self.blend_m())
        raise RrnnError(
            f"unknown path {self.path!r}; choose one of {', '.join(PATHS)}", field="path"
        )

    def controller_config(self):
        """The method's config with this scenario's orders, dt, bounds and gains filled in."""
        cls = controller_type(self.method)
        values = dict(self.controller)
        if "orders" in cls.fields:
            values["orders"] = self.orders
        if "dt" in cls.fields:
            values["dt"] = self.dt
        if "limits" in cls.fields:
            values["limits"] = self.limits(self.orders if "orders" in cls.fields else 1)
        if "gains" in cls.fields:
            values["gains"] = self._gains()
            if self.gains == "paper":
                values.setdefault("structure", "paper")  # the paper's gains mean its structure
            if values.get("structure") == "paper":
                values.setdefault("strict", False)  # the paper's structure has no filter
            elif "strict" not in values and not self._bounded_to(self.orders):
                # The filter needs a finite bound on every order 1..N; a run that leaves one
                # unbounded runs without it unless strict=True is asked for (then it is an error).
                values["strict"] = False
        return cls(**values)

    def _bounded_to(self, orders: int) -> bool:
        """Whether every order 1..orders has a finite bound for every joint."""
        try:
            limits = self.limits(orders)
        except RrnnError:
            return True  # the bad bounds are reported where they are used
        return all(
            np.isfinite(limits.lower[k]).all() and np.isfinite(limits.upper[k]).all()
            for k in range(1, orders + 1)
        )

    def _gains(self) -> list:
        if isinstance(self.gains, str):
            if self.gains == "tuned":
                return []  # designed at construction, in C++
            if self.gains == "paper":
                p = _core.paper
                if self.orders != len(p.circle_gains):
                    raise RrnnError(
                        f"the paper gives gains for {len(p.circle_gains)} orders "
                        f"only, not N = {self.orders}; use tuned gains or give k1..kN",
                        field="gains",
                    )
                return list(p.square_gains if self.path == "square" else p.circle_gains)
            raise RrnnError(
                f"gains must be 'tuned', 'paper' or k1..kN (1/s), got {self.gains!r}", field="gains"
            )
        k = [float(x) for x in _floats(self.gains, "gains k1..kN (1/s)", "gains").ravel()]
        if len(k) != self.orders:
            raise RrnnError(
                f"{self.orders} orders need {self.orders} gains k1..k{self.orders}, got {len(k)}",
                field="gains",
            )
        return k

    def build(self, profile: bool = True) -> Setup:
        """The objects `rrnn.simulate` takes. `profile`: size the robust cascade's pole from the
        share of each bound the reference uses (a run of the joint reference along the whole
        path); False leaves the shares empty (a quick check of every other field)."""
        _positive(self.dt, "dt (s)", "dt")
        _positive(self.duration, "duration (s)", "duration")
        steps = self.duration / self.dt
        if not steps <= MAX_STEPS:
            raise RrnnError(
                f"duration {self.duration!r} s at dt = {self.dt!r} s is {steps:.3g} control steps, "
                f"more than {MAX_STEPS:.0e}: give a shorter duration or a larger dt",
                field="dt" if self.dt < 1e-6 else "duration",
            )
        q0 = self.start()
        options = _core.SimulationOptions(**self.options)
        if "record_every" not in self.options:
            options.record_every = max(1, round(1.0 / (TRACE_RATE_HZ * self.dt)))
        options.duration = self.duration
        options.q0 = q0
        options.limits = self.limits(self.orders)
        options.start_offset = self._start_offset()
        if not (
            isinstance(self.noise, (int, float))
            and not isinstance(self.noise, bool)
            and math.isfinite(self.noise)
            and self.noise >= 0
        ):
            raise RrnnError(
                f"noise (rad) must be a finite number >= 0, got {self.noise!r}", field="noise"
            )
        options.noise_sigma = float(self.noise)
        options.noise_seed = 0 if self.seed is None else int(self.seed) % 2**64
        if self.reference_step is not None:
            try:
                when, size = self.reference_step
                options.reference_step_time = float(when)
                options.reference_step = [float(x) for x in size]
            except (TypeError, ValueError):
                raise RrnnError(
                    "reference_step must be (t in s, (dx, dy, dz) in m), got "
                    f"{self.reference_step!r}",
                    field="reference_step",
                ) from None
        path = self.make_path()
        config = self.controller_config()
        self._check_plausible(q0, path, options.limits, options.start_offset, options.noise_sigma)
        self._check_rnn_gain(config, q0)
        # The governor profiles and plans the whole path: only for the run itself.
        governor = self.make_governor(config, path, q0, options.limits, plan=profile)
        if (
            profile
            and isinstance(config, _core.Rrnn)
            and config.structure == "robust"
            and 1 <= config.orders <= MAX_ORDERS
            and len(config.gains) == 0
            and config.pole == 0
            and len(config.reference_shares) == 0
        ):
            # The pole is sized from the share of each bound the reference itself uses: that of
            # the re-timed path where the governor re-times it.
            if governor is not None and not governor.identity:
                config.reference_shares = governor.planned_shares
            else:
                profile = _core.profile_reference(
                    self.robot._core,
                    path,
                    q0,
                    options.limits,
                    config.orders,
                    config.dt,
                    config.ik_gain,
                )
                config.reference_shares = profile["shares"]
        return Setup(self.robot, config, path, q0, options, governor)

    def make_governor(self, config, path, q0, limits, plan: bool = True):
        """The rrnn.Governor this scenario's `governor` field asks for (None: no re-timing).
        `plan` False only checks the field and returns None."""
        wanted = self.governor
        if isinstance(wanted, bool) or wanted is None:
            settings = {}
        elif isinstance(wanted, dict):
            settings = dict(wanted)
            unknown = set(settings) - set(GOVERNOR_SETTINGS)
            if unknown:
                raise RrnnError(
                    f"governor settings {sorted(unknown)} are unknown; the settings "
                    f"are {', '.join(GOVERNOR_SETTINGS)}",
                    field="governor",
                )
        else:
            raise RrnnError(
                f"governor must be None, True, False or a dict of settings, got {wanted!r}",
                field="governor",
            )
        strict_rrnn = (
            isinstance(config, _core.Rrnn) and config.structure == "robust" and config.strict
        )
        if wanted is False or (wanted is None and not strict_rrnn) or not plan:
            return None
        rrnn_config = isinstance(config, _core.Rrnn)
        orders = config.orders if rrnn_config else self.orders
        ik_gain = config.ik_gain if rrnn_config else _RRNN.ik_gain
        # The plan is made for the reference the controller runs, null-space centring included.
        if rrnn_config:
            settings.update(null_gain=config.null_gain, null_target=config.null_target)
        try:
            return _core.Governor(
                self.robot._core, path, q0, limits, orders, self.dt, ik_gain=ik_gain, **settings
            )
        except TypeError as exc:
            raise RrnnError(f"governor settings {settings!r}: {exc}", field="governor") from None

    def _check_plausible(
        self, q0: np.ndarray, path, limits, start_offset=(), noise_sigma: float = 0.0
    ) -> None:
        """What would make a run meaningless, refused before it starts: a start (q0, and q0
        plus its start offset) outside the model's joint limits, measurement noise of a radian or
        more, a singular start, a velocity bound of 0 (no motion possible) and a path beyond the
        arm's reach (the sum of its link lengths, measured at q0)."""
        robot = self.robot
        lo, hi = robot.position_limits
        # Joint by joint (for the message) only once a whole-array test has found a joint out.
        if not np.all((lo <= q0) & (q0 <= hi)):
            for j, (q, a, b) in enumerate(zip(q0, lo, hi)):
                if not a <= q <= b:
                    raise RrnnError(
                        f"q0 of joint {j + 1} ({robot.joint_names[j]}) is {q:.6g} "
                        f"rad, outside the model's joint limits [{a:.6g}, {b:.6g}] "
                        "rad",
                        field="q0",
                    )
        offset = np.asarray(start_offset, dtype=float)
        if offset.size and not np.all((lo <= q0 + offset) & (q0 + offset <= hi)):
            for j, (q, a, b) in enumerate(zip(q0 + offset, lo, hi)):
                if not a <= q <= b:
                    raise RrnnError(
                        f"start_offset of joint {j + 1} ({robot.joint_names[j]}): "
                        f"the arm would start at {q:.6g} rad, outside the model's "
                        f"joint limits [{a:.6g}, {b:.6g}] rad",
                        field="start_offset",
                    )
        if noise_sigma >= MAX_NOISE_RAD:
            raise RrnnError(
                f"noise (rad) is {noise_sigma:.6g}: a measurement noise of "
                f"{MAX_NOISE_RAD:g} rad or more is not a measurement",
                field="noise",
            )
        if limits.orders >= 1:
            zero = np.flatnonzero((limits.lower[1] == 0) & (limits.upper[1] == 0))
            if len(zero) == robot.n_joints:
                raise RrnnError(
                    "every joint's velocity bound is 0 rad/s: no motion is possible", field="bounds"
                )
        sigma = np.linalg.svd(robot.jacobian(q0)[:3], compute_uv=False)
        if sigma[-1] < SINGULAR_SIGMA_M:
            raise RrnnError(
                f"the start q0 is singular: the position Jacobian's smallest singular "
                f"value is {sigma[-1]:.3g} m (below {SINGULAR_SIGMA_M:g} m)",
                field="q0",
            )
        poses = np.array([p[:3, 3] for p in robot.link_poses(q0).values()])
        reach = float(np.sum(np.linalg.norm(np.diff(poses, axis=0), axis=1)))
        base = poses[0]
        far = float(
            np.max(
                np.linalg.norm(
                    path.positions(np.linspace(0.0, path.duration, REACH_CHECK_SAMPLES)) - base,
                    axis=1,
                )
            )
        )
        if far > reach:
            raise RrnnError(
                f"the path reaches {far:.4g} m from the base, beyond the arm's reach "
                f"of {reach:.4g} m (the sum of its link lengths)",
                field="size",
            )

    def _check_rnn_gain(self, config, q0) -> None:
        """The projection RNN's sampled task loop, e⁺ ≈ (I − dt·k·J Jᵀ) e, is stable only for
        k·λmax(J Jᵀ)·dt < 2 (the pseudoinverse's K·dt < 2 is checked in C++); beyond it the
        velocity clamp turns the loop into a relay."""
        if not isinstance(config, _core.ProjectionRnn):
            return
        lam = float(_core.task_lambda_max(self.robot._core, q0))
        product = config.gain * lam * config.dt
        if product >= 2.0:
            raise RrnnError(
                f"rnn: gain k = {config.gain:g} 1/s at dt = {config.dt:g} s with "
                f"λmax(J Jᵀ) = {lam:.4g} m² at q0 gives k·λmax·dt = {product:.4g}; "
                f"the sampled task loop is unstable unless it is < 2 (k < "
                f"{2.0 / (lam * config.dt):.4g} 1/s)",
                field="gain",
            )

    def _start_offset(self) -> list:
        n = self.robot.n_joints
        offset = [0.0] * n
        items = self.start_offset.items() if isinstance(self.start_offset, dict) else None
        if items is None:
            raise RrnnError(
                f"start_offset must be {{joint (1..{n}): rad}}, got {self.start_offset!r}",
                field="start_offset",
            )
        for joint, rad in items:
            j = int(joint) if str(joint).isdigit() else -1
            if not 1 <= j <= n:
                raise RrnnError(
                    f"start_offset: joint {joint!r} is not in 1..{n}", field="start_offset"
                )
            value = float(_floats(rad, f"start_offset of joint {j} (rad)", "start_offset"))
            if not math.isfinite(value):
                raise RrnnError(
                    f"start_offset of joint {j} (rad) must be finite, got {rad!r}",
                    field="start_offset",
                )
            offset[j - 1] = value
        return offset if any(offset) else []

    # ----------------------------------------------------------------- serialisation
    def blend_m(self) -> float:
        """The corner tolerance (m) the path is built with: `blend`, or its default."""
        if self.blend is None:
            return DEFAULT_BLEND_M if self.path == "waypoints" else 0.0
        if (
            isinstance(self.blend, bool)
            or not isinstance(self.blend, (int, float, np.floating, np.integer))
            or not (math.isfinite(self.blend) and self.blend >= 0)
        ):
            raise RrnnError(
                f"blend must be a finite number >= 0 (m), got {self.blend!r}", field="blend"
            )
        return float(self.blend)

    def to_dict(self) -> dict:
        """Every parameter, JSON-ready (for logs and reports); from_dict inverts it."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "robot"}
        d["q0"] = None if self.q0 is None else np.asarray(self.q0, dtype=float).tolist()
        d["waypoints"] = None if self.waypoints is None else np.asarray(self.waypoints).tolist()
        d["bounds"] = [np.asarray(b, dtype=float).tolist() for b in self.bounds]
        d["gains"] = self.gains if isinstance(self.gains, str) else [float(x) for x in self.gains]
        d["controller"] = {k: _plain(v) for k, v in self.controller.items()}
        d["options"] = {k: _plain(v) for k, v in self.options.items()}
        d["start_offset"] = {str(k): float(v) for k, v in self.start_offset.items()}
        d["reference_step"] = (
            None
            if self.reference_step is None
            else [float(self.reference_step[0]), [float(x) for x in self.reference_step[1]]]
        )
        return d

    @classmethod
    def from_dict(cls, d: dict, robot: Robot | None = None) -> Scenario:
        """Inverse of to_dict; `robot` (e.g. from a log's attached URDF) replaces urdf/tip."""
        names = {f.name for f in dataclasses.fields(cls)} - {"robot"}
        unknown = set(d) - names
        if unknown:
            raise RrnnError(f"scenario has unknown fields {sorted(unknown)}")
        values = dict(d)
        if "blend" not in values and values.get("path") == "waypoints":
            values["blend"] = 0.0  # written before blending existed: it stopped at every point
        values["bounds"] = tuple(values.get("bounds", cls.bounds))
        for key in ("q0", "waypoints"):
            if values.get(key) is not None:
                values[key] = _floats(values[key], key)
        step = values.get("reference_step")
        if (
            isinstance(step, (list, tuple))
            and len(step) == 2
            and isinstance(step[1], (list, tuple))
        ):
            values["reference_step"] = (step[0], tuple(step[1]))  # JSON has no tuples
        return cls(robot=robot, **values)


def _known_fields(values: dict) -> None:
    unknown = set(values) - {f.name for f in dataclasses.fields(Scenario)}
    if unknown:
        raise RrnnError(
            f"Scenario has no field(s) {sorted(unknown)}; its fields are "
            + ", ".join(f.name for f in dataclasses.fields(Scenario))
        )


def _floats(value, what: str, field: str | None = None) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise RrnnError(f"{what} must be numbers, got {value!r}", field=field) from None


def _positive(value, what: str, field: str | None = None) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.floating, np.integer))
        or not (math.isfinite(value) and value > 0)
    ):
        raise RrnnError(f"{what} must be a finite number > 0, got {value!r}", field=field)


def _plain(v):
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if hasattr(v, "tolist"):
        return v.tolist()
    return v
