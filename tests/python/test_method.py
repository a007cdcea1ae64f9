"""The method itself: the cascade step against an independent numpy oracle, the paper's gains,
the tuned presets, the baselines, what the bounds do and do not guarantee, and randomized
invariants. Numbers in comments are what these runs measured; the assertions are the claims
(or, where the paper's claim is false, the honest finding; see docs/method.md §6–9).

Two measures of "order k is within its bound" are used, as the simulator reports them:
- states: the cascade's own states, the exact derivatives of the commanded piecewise polynomial;
- finite differences (FD) of the interval-mean velocity at a declared spacing H, the same
  measure for every method. H = 10 ms throughout (FD_SPACING).
"""

from __future__ import annotations

import functools
import math
import re
from fractions import Fraction

import numpy as np
import oracle
import pytest

import rrnn
from rrnn import _core
from rrnn import scenarios as S

FD_SPACING = 0.01  # H (s) of every finite-difference metric in this file
PAPER_CIRCLE_BOUNDS = tuple(_core.paper.circle_bounds)
PAPER_SQUARE_BOUNDS = tuple(_core.paper.square_bounds)
PAPER_CIRCLE_GAINS = tuple(_core.paper.circle_gains)
PAPER_SQUARE_GAINS = tuple(_core.paper.square_gains)
LAMBDA_MARGIN = _core.Rrnn().lambda_margin  # the check covers λ ∈ [0, margin · λmax]
#: Scenario overrides that are fields of the controller config or of SimulationOptions.
#: This file tests the paper's cascade structure (the robust default is tested in test_robust.py).
PAPER = "paper"
CONTROLLER_FIELDS = ("structure", "feedforward", "kappa", "allow_unstable", "gain", "epsilon")
OPTION_FIELDS = ("record_every", "fd_spacing", "tolerance")
LOW_GAINS = (1.0, 2.0, 4.0, 8.0, 16.0)  # docs/method.md §9
TOL = 1e-9  # the simulator's relative violation tolerance


# --------------------------------------------------------------------------- helpers
@functools.cache
def _robot():
    return rrnn.Robot.iiwa14()


def run(preset, method="rrnn", orders=None, **overrides):
    """rrnn.simulate of a preset with H = FD_SPACING. Cached: several tests share runs.
    Overrides named in CONTROLLER_FIELDS / OPTION_FIELDS go to Scenario.controller / .options."""
    key = (preset, method, orders, tuple(sorted((k, _hashable(v)) for k, v in overrides.items())))
    return _run_cached(key)


def _hashable(v):
    if isinstance(v, np.ndarray):
        return ("array", tuple(v.ravel().tolist()), v.shape)
    if isinstance(v, (list, tuple)):
        return tuple(_hashable(x) for x in v)
    return v


def _unhash(v):
    if isinstance(v, tuple) and len(v) == 3 and v[0] == "array":
        return np.array(v[1]).reshape(v[2])
    if isinstance(v, tuple):
        return tuple(_unhash(x) for x in v)
    return v


@functools.cache
def _run_cached(key):
    preset, method, orders, items = key
    overrides = {k: _unhash(v) for k, v in items}
    controller = {k: overrides.pop(k) for k in CONTROLLER_FIELDS if k in overrides}
    if method == "rrnn":
        controller.setdefault("structure", PAPER)
    options = {k: overrides.pop(k) for k in OPTION_FIELDS if k in overrides}
    options.setdefault("fd_spacing", FD_SPACING)
    if orders is not None:
        overrides["orders"] = orders
    sc = S.Scenario.preset(
        preset, robot=_robot(), method=method, controller=controller, options=options, **overrides
    )
    return rrnn.simulate(sc)


def rrnn_controller(N, gains, lower, upper, dt, **fields):
    """The cascade for the iiwa from flat arrays (make_controller of an rrnn.Rrnn config)."""
    fields.setdefault("structure", PAPER)
    if fields["structure"] == PAPER:
        fields.setdefault("strict", False)  # the paper's structure has no viability filter
    config = rrnn.Rrnn(
        orders=N, gains=np.asarray(gains, float), limits=rrnn.Limits(lower, upper), dt=dt, **fields
    )
    return rrnn.make_controller(_robot(), config)


def reference(position, velocity):
    return rrnn.TaskReference(
        position=np.asarray(position, float), velocity=np.asarray(velocity, float)
    )


def order(tr, k):
    return tr.metrics["per_order"][k]


def state_ratio(tr, k):
    return order(tr, k)["states"]["max_ratio"]


def fd_ratio(tr, k):
    return order(tr, k)["finite_differences"]["max_ratio"]


def describe(tr):
    """One line per order, for assertion messages."""
    lines = [
        f"{tr.method} max error {tr.metrics['max_error_m'] * 1e3:.4g} mm, "
        f"H = {tr.metrics['fd_spacing_s']} s"
    ]
    for o in tr.metrics["per_order"]:
        s, f = o["states"], o["finite_differences"]
        st = f"{s['max_ratio']}/{s['violations_total']}" if s["available"] else "-"
        lines.append(
            f"  order {o['order']}: states {st}, FD {f['max_ratio']}/{f['violations_total']}"
        )
    return "\n".join(lines)


def assert_all_within(tr, kinds=("states", "finite_differences"), orders=None):
    """No violation and max ratio <= 1 + TOL for every available order (both measures)."""
    ks = range(tr.orders + 1) if orders is None else orders
    for kind in kinds:
        for k in ks:
            s = order(tr, k)[kind]
            if not s["available"]:
                continue
            assert s["violations_total"] == 0, f"{kind} order {k}\n{describe(tr)}"
            if all(b is None for b in order(tr, k)["lower"] + order(tr, k)["upper"]):
                assert s["max_ratio"] is None  # no bound at this order: nothing to compare
                continue
            assert s["max_ratio"] is not None and s["max_ratio"] <= 1 + TOL, (
                f"{kind} order {k}\n{describe(tr)}"
            )


def fd_from_states(tr, H):
    """Independent FD metric from the recorded trace (every step recorded): the step increments
    δ = Σ_{j≥1} h^j/j! x_j + h^N/N! u rebuilt from the states, summed per window of length H,
    and the backward differences taken in exact rational arithmetic (zero motion before t = 0).
    Returns the max ratio |FD_k| / bound_k for k = 1..N (symmetric bounds)."""
    N, h = tr.orders, tr.dt
    every = round(H / h)
    assert abs(every * h - H) < 1e-12 * H
    D = tr.derivatives  # (N + 1, T, n)
    assert np.allclose(np.diff(tr.t), h), "needs every step recorded"
    coef = [h**j / math.factorial(j) for j in range(N + 1)]
    inc = sum(coef[j] * D[j] for j in range(1, N + 1))
    T, n = inc.shape
    W = T // every
    sums = [
        [Fraction(math.fsum(inc[m * every : (m + 1) * every, j])) for j in range(n)]
        for m in range(W)
    ]
    sums = [[Fraction(0)] * n] * N + sums  # at rest before t = 0
    ratios = []
    for k in range(1, N + 1):
        worst = 0.0
        for i in range(N, len(sums)):
            for j in range(n):
                d = sum((-1) ** m * math.comb(k - 1, m) * sums[i - m][j] for m in range(k))
                val = float(d) / H**k
                worst = max(worst, abs(val) / tr.upper[k][j])
        ratios.append(worst)
    return ratios


# --------------------------------------------------------------------------- 1. oracle
def _kappa_of(ctrl):
    return float(re.search(r"kappa=([0-9.eE+-]+)", repr(ctrl)).group(1))


def _random_case(rng, N, mode, feedforward):
    """A random state (clamps active, θ possibly outside the angle box), bounds, gains, target."""
    n = 7
    h = float(10 ** rng.uniform(-4, -2))
    b = np.concatenate([[2.0], 10 ** rng.uniform(-2, 0.5, N)])
    lower = -np.tile(b[:, None], (1, n))
    upper = np.tile(b[:, None], (1, n))
    if mode == "unbounded-high":  # no clamp above order 1: the raw arithmetic of the chain
        lower[2:], upper[2:] = -np.inf, np.inf
    if mode == "asymmetric":
        lower *= rng.uniform(0.2, 1.0, size=lower.shape)
        upper *= rng.uniform(0.2, 1.0, size=upper.shape)
        lower[0], upper[0] = -1.0, 0.5
    if mode == "designed":
        gains = np.asarray(_core.design_gains(N, h, 2.0, 0.9))
    else:
        gains = 10 ** rng.uniform(0, 3, N)
    x = np.zeros((N + 1, n))
    x[0] = rrnn.IIWA14_HOME + rng.uniform(-1.5, 1.5, n)  # some joints outside ±2 rad
    for k in range(1, N + 1):
        x[k] = b[k] * rng.uniform(-2, 2, n)  # states may sit beyond their bounds
    kappa = float(rng.uniform(0.5, 5.0))
    return x, lower, upper, gains, h, kappa


def _close(actual, expected, rtol=1e-12):
    """Element-wise |a − e| <= rtol |e| + rtol·1e-2·(largest |e| of that row): relative per
    entry, with a floor of 1e-14 of the row's magnitude for entries that cancel to ~0."""
    actual, expected = np.asarray(actual), np.asarray(expected)
    floor = 1e-2 * rtol * np.max(np.abs(expected), axis=-1, keepdims=True)
    return np.abs(actual - expected) <= rtol * np.abs(expected) + floor


MODES = ("random", "unbounded-high", "designed", "asymmetric")


@pytest.mark.parametrize("feedforward", [False, True])
@pytest.mark.parametrize("N", range(1, 9))
def test_step_matches_numpy_oracle(N, feedforward):
    """C++ Cascade<N>::step == oracle.cascade_step on seeded random states: every entry of the
    new state, the top derivative u and the increment agree to 1e-12 relative (see _close)."""
    robot = _robot()
    rng = np.random.default_rng(1000 * N + feedforward)
    coverage = dict(outside_box=0, disjoint=0, clamped=0, free=0)
    for trial in range(24):
        mode = MODES[trial % len(MODES)]
        x, lower, upper, gains, h, kappa = _random_case(rng, N, mode, feedforward)
        # Random gains may be proven unstable: this compares one step, not a run.
        ctrl = rrnn_controller(
            N, gains, lower, upper, h, kappa=kappa, feedforward=feedforward, allow_unstable=True
        )
        assert _kappa_of(ctrl) == pytest.approx(kappa, rel=1e-15)
        state = ctrl.initial_state(x[0])
        state.derivatives = x.copy()
        r = robot.forward_kinematics(x[0])[:3, 3]
        J = robot.jacobian(x[0])[:3]
        r_d = r + rng.normal(0, 0.05, 3)
        rdot_d = rng.normal(0, 0.05, 3)
        out = ctrl.step(reference(r_d, rdot_d), state)  # raises RrnnError on an error result
        assert isinstance(out, rrnn.StepOutput)

        x_next, inc = oracle.cascade_step(
            x, r, J, r_d, rdot_d, gains, lower, upper, h, kappa, feedforward
        )
        ok = _close(state.derivatives, x_next)
        assert ok.all(), (trial, mode, np.argwhere(~ok), state.derivatives - x_next)
        assert _close(out.increment, inc).all(), (trial, mode)
        np.testing.assert_allclose(out.tip_position, r, rtol=0, atol=1e-15)
        np.testing.assert_allclose(out.task_error, r - r_d, rtol=0, atol=1e-15)
        # Compensated summation: θ⁺ − c equals θ + δ exactly (Fast2Sum, |θ| >= |δ| here).
        for j in range(7):
            if abs(x[0, j]) >= abs(out.increment[j]):
                assert Fraction(state.derivatives[0, j]) - Fraction(
                    state.compensation[j]
                ) == Fraction(x[0, j]) + Fraction(out.increment[j])

        # What the trial exercised.
        lo_a, hi_a = kappa * (lower[0] - x[0]), kappa * (upper[0] - x[0])
        coverage["outside_box"] += int(np.sum((x[0] < lower[0]) | (x[0] > upper[0])))
        coverage["disjoint"] += int(np.sum((lo_a > upper[1]) | (hi_a < lower[1])))
        w = oracle.cascade_targets(x, r, J, r_d, rdot_d, gains, lower, upper, kappa, feedforward)
        at_bound = (w == lower[1:]) | (w == upper[1:])
        # "Some clamp acted": w1 at an end of Ω1 (velocity box ∩ κ-converted angle box) or a
        # higher target at its order's bound.
        lo1, hi1 = oracle.omega1(x[0], lower[1], upper[1], lower[0], upper[0], kappa)
        active = ((w[0] == lo1) | (w[0] == hi1)).any() or at_bound[1:].any()
        assert out.bound_active == bool(active), (trial, mode)
        coverage["clamped"] += int(at_bound.sum())
        coverage["free"] += int((~at_bound).sum())
    assert all(v > 0 for v in coverage.values()), coverage


@pytest.mark.parametrize("kappa", [1.0, 3.0])
def test_omega1_outside_the_angle_box(kappa):
    """N = 1, so u = w1 is visible: far outside the angle box the velocity bound wins (the joint
    returns at full speed, whatever the task asks); near the box edge the κ-converted angle box
    limits the speed towards it."""
    robot = _robot()
    n, vb = 7, 0.3
    lower = np.array([[-2.0] * n, [-vb] * n])
    upper = -lower
    ctrl = rrnn_controller(1, [50.0], lower, upper, 1e-3, kappa=kappa)
    q = rrnn.IIWA14_HOME.copy()
    q[1] = -2.0 - 1.0  # 1 rad below θ⁻: κ(θ⁻ − θ) = κ > vb, disjoint from the velocity box
    q[3] = 2.0 + 1.0  # 1 rad above θ⁺
    q[5] = 2.0 - 0.01  # inside, 0.01 rad from θ⁺: at most κ·0.01 upwards
    r = robot.forward_kinematics(q)[:3, 3]
    J = robot.jacobian(q)[:3]
    for direction in (+1.0, -1.0):
        e_d = direction * 1.0 * J[:, 5] / np.linalg.norm(J[:, 5])  # drive joint 6 either way
        s = ctrl.initial_state(q)
        ctrl.step(reference(r + e_d, np.zeros(3)), s)
        u = s.derivatives[1]
        assert u[1] == vb and u[3] == -vb  # full speed back into the box, either task direction
        drive6 = 50.0 * (J.T @ e_d)[5]
        assert u[5] == pytest.approx(min(max(drive6, -vb), kappa * 0.01), rel=1e-12)


def test_bound_active_only_when_a_clamp_acts():
    """StepOutput.bound_active: False at rest at home on the target with nothing near a bound
    (and nothing moves), True once a target is clamped."""
    robot = _robot()
    n, vb = 7, 0.3
    lower = np.array([[-2.9] * n, [-vb] * n])
    ctrl = rrnn_controller(1, [50.0], lower, -lower, 1e-3)
    q = rrnn.IIWA14_HOME.copy()
    r = robot.forward_kinematics(q)[:3, 3]
    s = ctrl.initial_state(q)
    out = ctrl.step(reference(r, np.zeros(3)), s)
    assert not out.bound_active
    np.testing.assert_array_equal(out.increment, 0.0)
    out = ctrl.step(reference(r + [0.0, 0.5, 0.0], np.zeros(3)), s)  # 50·Jᵀe ≫ 0.3 rad/s
    assert out.bound_active
    assert np.abs(s.derivatives[1]).max() == vb


# --------------------------------------------------------------------------- 2. gain check
def _numpy_max_real(gains, lambdas):
    """max Re of the roots of D_N(s) = s^N + kN s^(N−1) + … + kN…k2 s + kN…k1 λ over λ."""
    k = np.asarray(gains, float)[::-1]  # kN, …, k1
    prods = np.cumprod(k)
    worst = -np.inf
    for lam in lambdas:
        c = np.concatenate([[1.0], prods])
        c[-1] *= lam
        rho = max(abs(c[j]) ** (1 / j) for j in range(1, c.size))  # rescale s = ρσ
        roots = np.roots(c / rho ** np.arange(c.size)) * rho
        worst = max(worst, roots.real.max())
    return worst


def _numpy_inner_max_real(gains):
    k = np.asarray(gains, float)[::-1][:-1]  # kN..k2: D_N(s)/s at λ = 0
    c = np.concatenate([[1.0], np.cumprod(k)])
    rho = max(abs(c[j]) ** (1 / j) for j in range(1, c.size))
    return (np.roots(c / rho ** np.arange(c.size)) * rho).real.max()


def _numpy_spectral_radius(gains, dt, lambdas):
    """Exact-ZOH closed loop Φ + Γ L(λ), L built from the cascade formulas, in the state θ^(i) dt^i
    (similar matrix, well conditioned): max |eig| over λ."""
    g = np.asarray(gains, float) * dt
    N = g.size
    phi, gamma = oracle.zoh_matrices(N, 1.0)
    worst = 0.0
    for lam in lambdas:
        w = np.zeros(N)
        w[0] = -g[0] * lam
        for i in range(1, N):
            xi = np.zeros(N)
            xi[i] = 1
            w = -g[i] * (xi - w)
        worst = max(worst, np.abs(np.linalg.eigvals(phi + np.outer(gamma, w))).max())
    return worst


@pytest.mark.parametrize("preset,expected", [("paper-circle", 3.4e3), ("paper-square", 9.2e3)])
def test_paper_gains_are_unstable(preset, expected):
    sc = S.Scenario.preset(
        preset, robot=_robot(), controller={"allow_unstable": True, "structure": PAPER}
    )
    lam_max = _lambda_max_at_start(sc)
    lam = LAMBDA_MARGIN * lam_max
    gains = PAPER_CIRCLE_GAINS if preset == "paper-circle" else PAPER_SQUARE_GAINS
    info = rrnn.make_controller(sc.robot, sc.controller_config()).info
    np.testing.assert_array_equal(info["gains"], gains)
    assert info["lambda_max"] == lam_max
    rep = _core.check_gains(gains, sc.dt, lam)
    assert rep == info["gain_check"]
    assert not rep["stable"] and not rep["continuous_stable"] and not rep["discrete_stable"]
    # measured: +3379 (circle), +9218 (square) 1/s
    assert rep["max_real_part"] == pytest.approx(expected, rel=0.02)
    lambdas = [lam * j / 64 for j in range(1, 65)]
    assert rep["max_real_part"] == pytest.approx(_numpy_max_real(gains, lambdas), rel=1e-6)
    # The inner loop alone is already unstable: it is the gain ratios, not the task loop.
    assert rep["inner_max_real_part"] == pytest.approx(_numpy_inner_max_real(gains), rel=1e-6)
    assert rep["inner_max_real_part"] > 0.9 * expected
    assert rep["spectral_radius"] > 1
    assert rep["routh_sign_changes"] == 2
    # The instability does not depend on dt (it is the continuous loop): also at 10 µs.
    assert not _core.check_gains(gains, 1e-5, lam)["continuous_stable"]


def _lambda_max_at_start(sc):
    """λmax(J Jᵀ) of the position Jacobian at the scenario's start (the robot's home here, where
    the cascade designs and checks its gains), checked against numpy."""
    q = sc.start()
    np.testing.assert_array_equal(q, sc.robot.home)
    lam = _core.task_lambda_max(sc.robot._core, q)
    J = sc.robot.jacobian(q)[:3]
    assert lam == pytest.approx(np.linalg.eigvalsh(J @ J.T).max(), rel=1e-12)
    return lam


def test_paper_gains_refused_without_allow_unstable():
    sc = S.Scenario.preset("paper-circle", robot=_robot())
    with pytest.raises(rrnn.RrnnError, match="proven unstable.*unstable gains are allowed"):
        rrnn.simulate(sc)
    with pytest.raises(rrnn.RrnnError, match="proven unstable.*unstable gains are allowed"):
        rrnn.make_controller(sc.robot, sc.controller_config())


@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_ratio_two_design_is_stable(dt):
    sc = S.Scenario.preset("circle", robot=_robot(), dt=dt, controller={"structure": PAPER})
    lam_max = _lambda_max_at_start(sc)
    lam = LAMBDA_MARGIN * lam_max
    gains = np.asarray(_core.design_gains(5, dt, 2.0, lam_max))
    info = rrnn.make_controller(sc.robot, sc.controller_config()).info
    np.testing.assert_allclose(info["gains"], gains, rtol=0, atol=0)
    assert gains[-1] * dt == pytest.approx(1.0, rel=1e-15)
    np.testing.assert_allclose(gains[2:] / gains[1:-1], 2.0, rtol=1e-15)
    rep = _core.check_gains(gains, dt, lam)
    assert rep == info["gain_check"]
    assert rep["stable"], rep["summary"]
    lambdas = [lam * j / 64 for j in range(1, 65)]
    assert rep["max_real_part"] < 0
    assert rep["max_real_part"] == pytest.approx(_numpy_max_real(gains, lambdas), rel=1e-6)
    rho = _numpy_spectral_radius(gains, dt, lambdas)
    assert rho < 1
    assert rep["spectral_radius"] == pytest.approx(rho, rel=1e-9)


@pytest.mark.parametrize("ratio", [1.3, 1.44, 1.49, 1.6, 3.0])
def test_check_gains_agrees_with_numpy_roots(ratio):
    """N = 5 needs a ratio above ≈ 1.4656 (gains.hpp); the verdict must match the roots."""
    gains = np.asarray(_core.design_gains(5, 1e-3, ratio, 1.0))
    rep = _core.check_gains(gains, 1e-3, 1.0)
    lambdas = [j / 64 for j in range(1, 65)]
    truth = _numpy_max_real(gains, lambdas)
    inner = _numpy_inner_max_real(gains)
    assert rep["continuous_stable"] == (truth < 0 and inner < 0), (truth, inner, rep["summary"])
    assert rep["continuous_stable"] == (ratio > 1.4656)


# --------------------------------------------------------------------------- 3. paper presets
@pytest.mark.parametrize("preset", ["paper-circle", "paper-square"])
def test_paper_presets_show_the_instability(preset):
    tr = run(preset, allow_unstable=True)
    m = tr.metrics
    assert np.isfinite(tr.derivatives).all()
    # measured: 1531 mm (circle), 1454 mm (square)
    assert m["max_error_m"] > 0.1, describe(tr)
    # Velocity state above its bound (measured 6.4× circle, 32× square), and the angle too.
    for k in (0, 1):
        assert state_ratio(tr, k) > 1 and order(tr, k)["states"]["violations_total"] > 0
        assert fd_ratio(tr, k) > 1 and order(tr, k)["finite_differences"]["violations_total"] > 0
    assert not m["within_bounds_states"] and not m["within_bounds_finite_differences"]
    # Only the clamped top order stays in its bound, and order N−1 within b_(N−1) + b_N·h.
    assert order(tr, 5)["states"]["violations_total"] == 0
    assert state_ratio(tr, 5) <= 1 + TOL
    b4, b5 = tr.upper[4][0], tr.upper[5][0]
    assert max(order(tr, 4)["states"]["max_abs"]) <= (b4 + b5 * tr.dt) * (1 + TOL)
    assert state_ratio(tr, 4) > 1  # and it does use that slack (limit cycle at the bounds)


# --------------------------------------------------------------------------- 4. tuned presets
@pytest.mark.parametrize("preset,limit_mm", [("circle", 10.0), ("square", 8.0)])
def test_tuned_presets_track_within_every_bound(preset, limit_mm):
    tr = run(preset)
    assert tr.dt == 1e-3 and tr.orders == 5 and tr.scenario.timing == "smooth"
    assert not tr.scenario.controller_config().feedforward
    assert tr.metrics["gain_check"]["stable"]
    assert tr.metrics["fd_spacing_s"] == FD_SPACING
    # measured: 3.32 mm (circle), 2.29 mm (square)
    assert tr.metrics["max_error_m"] * 1e3 < limit_mm, describe(tr)
    assert_all_within(tr)
    assert tr.metrics["within_bounds_states"] and tr.metrics["within_bounds_finite_differences"]
    # The path really is traversed: the tool point leaves the start by about the path size.
    assert np.ptp(tr.ee[:, 1]) > 0.9 * (
        2 * tr.scenario.size if preset == "circle" else tr.scenario.size
    )


@pytest.mark.parametrize("preset", ["circle", "square"])
def test_tuned_presets_with_feedforward(preset):
    tr = run(preset, feedforward=True)
    # measured: 0.0177 mm (circle), 0.0097 mm (square)
    assert tr.metrics["max_error_m"] * 1e3 < 0.05, describe(tr)
    assert_all_within(tr)


# --------------------------------------------------------------------------- 5. baselines
@pytest.mark.parametrize("method", ["pinv", "rnn"])
@pytest.mark.parametrize("preset", ["circle", "square"])
def test_baselines_with_sin2_break_the_high_orders(preset, method):
    """At H = 10 ms. measured (ratio of FD to bound, orders 3/4/5): pinv circle 2.8/145/16726,
    rnn circle 2.0/78/10673, pinv square 4.2/213/19671, rnn square 2.0/77/9149."""
    tr = run(preset, method, 5, timing="sin2")
    assert tr.metrics["fd_spacing_s"] == FD_SPACING
    assert tr.metrics["max_error_m"] < 5e-3  # they do track
    for k in (3, 4, 5):
        assert fd_ratio(tr, k) > 1, describe(tr)
        assert order(tr, k)["finite_differences"]["violations_total"] > 0
    assert fd_ratio(tr, 4) > 10 and fd_ratio(tr, 5) > 100
    # Orders 0..2 are within (the sin² start is an acceleration jump, small at this size).
    assert_all_within(tr, orders=(0, 1, 2))
    assert not order(tr, 3)["states"]["available"]  # a baseline has no state above order 1
    assert tr.metrics["controller_orders"] == 1 and tr.metrics["orders"] == 5


@pytest.mark.parametrize("method", ["pinv", "rnn"])
@pytest.mark.parametrize("preset", ["circle", "square"])
def test_baselines_with_smooth_timing_stay_within_every_bound(preset, method):
    tr = run(preset, method, 5, timing="smooth")
    assert tr.metrics["fd_spacing_s"] == FD_SPACING
    assert_all_within(tr)


@pytest.mark.parametrize("preset", ["circle", "square"])
def test_low_gain_cascade_with_sin2_holds_every_bound(preset):
    """k = (1, 2, 4, 8, 16) plus feed-forward, sin² timing, H = 10 ms. measured: 9.67 mm
    (circle), 6.58 mm (square); the top order saturates (ratio exactly 1)."""
    tr = run(preset, timing="sin2", gains=LOW_GAINS, feedforward=True)
    assert tr.metrics["max_error_m"] < 10e-3, describe(tr)
    assert_all_within(tr, kinds=("states",))
    assert state_ratio(tr, 5) == pytest.approx(1.0, abs=TOL)  # the top bound is active
    assert_all_within(tr, kinds=("finite_differences",), orders=range(5))
    # Order 5 by FD: within up to round-off. A conservative budget: were each interval mean to
    # carry ≈ ulp(|θ − θ0|)/H, the (k−1)-th difference would multiply it by ≤ 2^(k−1)/H^(k−1).
    P = np.abs(tr.q - tr.scenario.start()).max()
    budget = 2**4 * 4 * np.spacing(P) / FD_SPACING**5 / tr.upper[5].min()
    assert fd_ratio(tr, 5) <= 1 + budget, (budget, describe(tr))
    # Recomputed independently (window sums of the increments, exact differences): within
    # the bound to the states' own round-off.
    ratios = fd_from_states(tr, FD_SPACING)
    for k in range(1, 5):
        assert ratios[k - 1] == pytest.approx(fd_ratio(tr, k), rel=1e-6)
    assert ratios[4] <= 1 + 1e-7, ratios


def test_fd_metric_counts_no_violation_when_the_states_hold():
    """The FD metric sums each window's increments on its own and does not count excess below
    its stated round-off floor (`resolution`), so a top order held exactly at its bound is not a
    violation; the floor stays far below any real excess (baselines: ratios of 2 and more)."""
    tr = run("square", timing="sin2", gains=LOW_GAINS, feedforward=True)
    fd5 = order(tr, 5)["finite_differences"]
    assert max(fd5["resolution"]) < 1e-6 * tr.upper[5].min()
    assert tr.metrics["within_bounds_states"]
    assert order(tr, 5)["finite_differences"]["violations_total"] == 0, describe(tr)


# --------------------------------------------------------------------------- 6. bounds' effect
def _with_bound(bounds, k, value):
    b = list(bounds)
    b[k] = value
    return tuple(b)


@pytest.mark.parametrize("k", [4, 5])
def test_a_tight_bound_on_the_top_two_orders_is_held(k):
    """Orders N and N−1 (k_N·h = 1): with a bound at half the free peak the state never exceeds
    it; without the bound the same run exceeds that value. (Tracking is lost once such a bound
    is active: the loop falls into the limit cycle, velocity several times its bound.)"""
    free = run("circle", bounds=_with_bound(PAPER_CIRCLE_BOUNDS, k, np.inf))
    peak = max(order(free, k)["states"]["max_abs"])
    assert free.metrics["within_bounds_states"]
    b = 0.5 * peak
    tight = run("circle", bounds=_with_bound(PAPER_CIRCLE_BOUNDS, k, b))
    assert order(tight, k)["states"]["violations_total"] == 0
    assert max(order(tight, k)["states"]["max_abs"]) <= b * (1 + TOL)
    assert peak > 1.9 * b
    # measured: 1379 mm (k = 4); velocity 10× its bound
    assert tight.metrics["max_error_m"] > 0.1 and state_ratio(tight, 1) > 1, describe(tight)


def test_a_tight_order3_bound_is_not_held_honest_finding():
    """Paper's claim: every order stays within its bound. Finding (docs/method.md §9): the cascade
    clamps only the targets; an active bound on an intermediate order is exceeded by the state.
    Tuned gains, bound at half the free peak: order-3 state ≈ 8× its bound, error ≈ 0.9 m."""
    base = PAPER_CIRCLE_BOUNDS
    free = run("circle", bounds=_with_bound(base, 3, np.inf))
    peak = max(order(free, 3)["states"]["max_abs"])
    b = 0.5 * peak
    tight = run("circle", bounds=_with_bound(base, 3, b))
    assert peak > b  # without the bound the state exceeds that value
    assert state_ratio(tight, 3) > 1 and order(tight, 3)["states"]["violations_total"] > 0
    assert tight.metrics["max_error_m"] > 0.1 and state_ratio(tight, 1) > 1, describe(tight)


def test_order3_bound_has_an_effect_but_is_overshot_at_low_gain():
    """Low gains + feed-forward, sin² timing: tracking survives (≈ 9.7 mm) and the bound does cut
    the order-3 peak (0.0114 → ≈ 0.0061 rad/s³ with b = 0.0057), yet the state overshoots it by
    a few percent: the bound is not a guarantee for an intermediate order."""
    kw = dict(timing="sin2", gains=LOW_GAINS, feedforward=True)
    free = run("circle", bounds=_with_bound(PAPER_CIRCLE_BOUNDS, 3, np.inf), **kw)
    peak = max(order(free, 3)["states"]["max_abs"])
    b = 0.5 * peak
    tight = run("circle", bounds=_with_bound(PAPER_CIRCLE_BOUNDS, 3, b), **kw)
    tight_peak = max(order(tight, 3)["states"]["max_abs"])
    assert tight_peak < 0.75 * peak  # the bound acts
    assert tight_peak > b * (1 + 1e-3)  # but is overshot (measured 1.068 b)
    assert tight.metrics["max_error_m"] < 12e-3
    assert_all_within(tight, kinds=("states",), orders=(0, 1, 2, 4, 5))


# --------------------------------------------------------------------------- 7. orders 1..8
@pytest.mark.parametrize("N", range(1, 9))
def test_every_supported_order_runs(N):
    tr = run("circle", "rrnn", N)
    assert tr.orders == N and tr.derivatives.shape[0] == N + 1
    assert tr.metrics["controller_orders"] == N
    assert tr.metrics["gain_check"]["stable"]
    assert np.isfinite(tr.derivatives).all() and np.isfinite(tr.q).all()
    assert np.isfinite(tr.metrics["max_error_m"]) and np.isfinite(tr.metrics["rms_error_m"])
    for o in tr.metrics["per_order"]:
        for kind in ("states", "finite_differences"):
            assert o[kind]["available"]
            assert np.isfinite(o[kind]["max_abs"]).all()
    # measured 0.42 (N = 1) .. 22 mm (N = 8): the tuned k1 halves with every added order
    assert tr.metrics["max_error_m"] < 0.05
    assert_all_within(tr, kinds=("states",))


@pytest.mark.parametrize("N", [0, 9])
def test_unsupported_orders_are_refused(N):
    sc = S.Scenario.preset("circle", robot=_robot(), controller={"structure": PAPER})
    with pytest.raises(rrnn.RrnnError, match=rf"\b1\.\.8\b.*\b{N}\b"):
        rrnn.simulate(sc.replace(method="rrnn", orders=N))
    lim = np.ones((N + 1, 7))
    with pytest.raises(rrnn.RrnnError, match=rf"\b{N}\b"):
        rrnn_controller(N, np.ones(max(N, 1)), -lim, lim, 1e-3)
    with pytest.raises(rrnn.RrnnError, match=rf"orders {N}\b"):
        _core.design_gains(N, 1e-3)


# --------------------------------------------------------------------------- 8. random scenarios
def _random_scenario(seed):
    rng = np.random.default_rng(seed)
    kind = ("circle", "square", "line")[seed % 3]
    q0 = rrnn.IIWA14_HOME + rng.uniform(-0.25, 0.25, 7)
    if kind == "circle":
        size, dur, bounds = rng.uniform(0.05, 0.15), rng.uniform(30, 40), PAPER_CIRCLE_BOUNDS
    elif kind == "square":
        size, dur, bounds = rng.uniform(0.05, 0.2), rng.uniform(40, 50), PAPER_SQUARE_BOUNDS
    else:
        size, dur, bounds = rng.uniform(0.05, 0.2), rng.uniform(10, 15), PAPER_SQUARE_BOUNDS
    return S.Scenario(
        name=f"random-{seed}",
        robot=_robot(),
        path=kind,
        size=float(size),
        duration=float(dur),
        bounds=bounds,
        q0=q0,
        timing="smooth",
        controller={"feedforward": bool(rng.integers(2))},
        options={"fd_spacing": FD_SPACING},
        orders=int(rng.integers(4, 7)),
    )


@pytest.mark.parametrize("seed", range(8))
def test_random_scenarios_hold_every_bound(seed):
    sc = _random_scenario(seed)
    # the start is feasible and the arm at rest there
    assert np.all(np.abs(sc.q0) < 2.0)
    np.testing.assert_array_equal(sc.start(), sc.q0)
    tr = rrnn.simulate(sc)
    assert np.isfinite(tr.derivatives).all() and np.isfinite(tr.metrics["max_error_m"])
    assert tr.metrics["gain_check"]["stable"]
    assert_all_within(tr, kinds=("states",))
    assert tr.metrics["within_bounds_states"]


# --------------------------------------------------------------------------- 9. ZOH exactness
@pytest.mark.parametrize("N", range(1, 9))
def test_zoh_states_are_exact_polynomial_derivatives(N):
    """Hold u = ±c by the top-order clamp (the task target is decimetres away, so every target
    is far beyond c) with every lower order unbounded: after K steps the states must be the exact
    derivatives of θ0 ± c t^N/N! at t = K h, the increments must sum to the displacement."""
    robot = _robot()
    rng = np.random.default_rng(77 + N)
    n, h, K = 7, float(rng.uniform(5e-4, 2e-3)), 200
    while True:  # a start and a target with a clear drive direction on joints 1..6
        q0 = rrnn.IIWA14_HOME + rng.uniform(-0.3, 0.3, n)
        r0 = robot.forward_kinematics(q0)[:3, 3]
        r_d = r0 + rng.uniform(-0.4, 0.4, 3)
        drive = robot.jacobian(q0)[:3].T @ (r_d - r0)  # −Jᵀ(r − r_d)
        if np.all(np.abs(drive[:6]) > 0.02):
            break
    # The flange lies on the axis of joint 7: its position column is exactly 0, so that joint
    # gets no drive at all and must stay exactly at rest.
    assert drive[6] == 0
    sign = np.sign(drive)
    c = rng.uniform(0.05, 0.2, n)
    lower = np.full((N + 1, n), -np.inf)
    upper = np.full((N + 1, n), np.inf)
    lower[N] = np.where(sign > 0, 0.0, -c)
    upper[N] = np.where(sign < 0, 0.0, c)
    gains = np.asarray(_core.design_gains(N, h, 2.0, 1.0))
    # Designed and checked for λmax = 1 (the design's own), not the home pose's.
    ctrl = rrnn_controller(N, gains, lower, upper, h, lambda_max=1.0)
    s = ctrl.initial_state(q0)
    incs = []
    for _ in range(K):
        out = ctrl.step(reference(r_d, np.zeros(3)), s)
        np.testing.assert_array_equal(s.derivatives[N], sign * c)  # u saturated all along
        assert out.bound_active  # the top-order clamp acts at every step
        incs.append(out.increment.copy())
    t = Fraction(h) * K
    for i in range(1, N):
        exact = np.array(
            [
                float(Fraction(sign[j] * c[j]) * t ** (N - i) / math.factorial(N - i))
                for j in range(n)
            ]
        )
        np.testing.assert_allclose(s.derivatives[i], exact, rtol=1e-12, atol=0)
    disp = np.array([float(Fraction(sign[j] * c[j]) * t**N / math.factorial(N)) for j in range(n)])
    summed = np.array([math.fsum(col) for col in np.array(incs).T])
    np.testing.assert_allclose(summed, disp, rtol=1e-12, atol=0)
    # θ itself, with its compensation, is the start plus the displacement to a few ulps of θ.
    theta = s.derivatives[0] - s.compensation
    np.testing.assert_allclose(theta - q0, disp, rtol=0, atol=4 * np.spacing(np.abs(q0).max()))


def test_the_cpp_construction_itself_refuses_proven_unstable_gains():
    """C++ users get the same refusal as simulate(): the check is in the cascade's construction
    (make_rrnn, reached here through the config's own `make`), not in Python; allow_unstable
    builds it, and the C++ loop then runs it."""
    sc = rrnn.Scenario.preset("paper-circle")
    config = sc.controller_config()
    np.testing.assert_array_equal(config.gains, PAPER_CIRCLE_GAINS)
    assert not config.allow_unstable
    with pytest.raises(rrnn.RrnnError, match="rrnn: .*proven unstable.*unstable gains are allowed"):
        config.make(sc.robot._core)
    ctl = config.replace(allow_unstable=True).make(sc.robot._core)
    options = rrnn.SimulationOptions(duration=1.0, q0=sc.start(), limits=sc.limits(5))
    raw = _core.simulate(ctl, sc.make_path(), options)
    assert raw.result == _core.Result.Finished


@pytest.mark.parametrize("dt", [2e-4, 1e-4])
def test_tuned_gains_do_not_depend_on_a_smaller_step(dt):
    """Gains designed with k_N·dt = 1 at dt = 0.1 ms amplify the round-off of r by Π k ≈ 1e17 and
    saturate the top order at t = 0; the tuned preset designs for max(dt, 1 ms) instead, so a
    finer step tracks as well as 1 ms does and holds every bound."""
    coarse = run("circle")
    fine = run("circle", dt=dt)
    np.testing.assert_allclose(fine.metrics["gains"], coarse.metrics["gains"], rtol=1e-15)
    assert fine.metrics["max_error_m"] < 10e-3
    assert abs(fine.metrics["max_error_m"] - coarse.metrics["max_error_m"]) < 0.1e-3
    assert fine.metrics["within_bounds_states"]
    assert fine.metrics["within_bounds_finite_differences"]
