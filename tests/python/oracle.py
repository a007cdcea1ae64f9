"""Plain-numpy reference for ONE step of the cascaded recursive RNN (paper eq. 5-8, 10).

Written from the formulation, not from the C++ code, so the tests can compare the two:

    Ω1      = velocity box ∩ [κ(θ⁻ − θ), κ(θ⁺ − θ)]          (per joint; see `omega1`)
    w1      = P_Ω1(−k1 Jᵀ(r − r_d) [+ J⁺ ṙ_d])
    w(i+1)  = P_Ω(i+1)(−k(i+1) (x_i − w_i)),   i = 1..N−1
    u       = w_N  (the top derivative, held constant over the step)
    x⁺      = Φ x + Γ u   with Φ_ij = h^(j−i)/(j−i)!, Γ_i = h^(N−i)/(N−i)!  (exact zero-order hold)

State layout (as the library's JointState.derivatives): x has shape (N + 1, n), row k = θ^(k);
rows 0..N−1 are the state, row N is the top derivative commanded over the previous step (it is
not used by the step, only overwritten with the new u).
"""

from __future__ import annotations

from math import factorial

import numpy as np


def omega1(theta, vel_lower, vel_upper, ang_lower, ang_upper, kappa):
    """Per-joint interval (lo, hi) of the first target.

    The angle box is turned into a velocity interval [κ(θ⁻ − θ), κ(θ⁺ − θ)] and intersected
    with the velocity box. Outside the angle box the two can be disjoint; then the physical
    velocity bound wins: the joint heads back into the angle box at full speed, i.e. Ω1 is the
    single point of the velocity box nearest to the converted angle interval.
    """
    a_lo = kappa * (np.asarray(ang_lower, float) - theta)
    a_hi = kappa * (np.asarray(ang_upper, float) - theta)
    lo = np.maximum(vel_lower, a_lo)
    hi = np.minimum(vel_upper, a_hi)
    below = a_lo > vel_upper  # θ far below θ⁻: must move up, faster than allowed
    above = a_hi < vel_lower  # θ far above θ⁺: must move down
    lo = np.where(below, vel_upper, np.where(above, vel_lower, lo))
    hi = np.where(below, vel_upper, np.where(above, vel_lower, hi))
    return lo, hi


def damped_pinv(J, sigma0=1e-3, max_damping=1e-3):
    """J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹, μ² = μ_max² (1 − (σ_min/σ0)²) below σ0, else 0 (controller.hpp).

    Away from singular configurations (σ_min ≥ σ0) this is the Moore-Penrose pseudoinverse.
    """
    J = np.asarray(J, float)
    s = np.linalg.svd(J, compute_uv=False)
    smin = s.min()
    if smin >= sigma0:
        return np.linalg.pinv(J)
    mu2 = max_damping**2 * (1.0 - (smin / sigma0) ** 2)
    return J.T @ np.linalg.inv(J @ J.T + mu2 * np.eye(J.shape[0]))


def zoh_matrices(N, h):
    """Φ (N×N) and Γ (N,) of the chain x0' = x1, …, x(N−1)' = u under a zero-order hold of u."""
    phi = np.zeros((N, N))
    gamma = np.zeros(N)
    for i in range(N):
        for j in range(i, N):
            phi[i, j] = h ** (j - i) / factorial(j - i)
        gamma[i] = h ** (N - i) / factorial(N - i)
    return phi, gamma


def cascade_targets(
    x, r, J, r_d, rdot_d, gains, lower, upper, kappa=1.0, feedforward=False, damping=1e-3
):
    """The targets w1..wN of one step, shape (N, n): row i−1 = w_i (wN = u)."""
    x = np.asarray(x, float)
    gains = np.asarray(gains, float)
    lower = np.asarray(lower, float)
    upper = np.asarray(upper, float)
    N = gains.size
    n = x.shape[1]
    assert x.shape == (N + 1, n), x.shape
    assert lower.shape == upper.shape == (N + 1, n)
    J = np.asarray(J, float)
    assert J.shape == (3, n)
    e = np.asarray(r, float) - np.asarray(r_d, float)
    drive = -gains[0] * (J.T @ e)
    if feedforward:
        drive = drive + damped_pinv(J, damping, damping) @ np.asarray(rdot_d, float)
    lo, hi = omega1(x[0], lower[1], upper[1], lower[0], upper[0], kappa)
    w = np.empty((N, n))
    w[0] = np.minimum(np.maximum(drive, lo), hi)
    for i in range(1, N):
        w[i] = np.clip(-gains[i] * (x[i] - w[i - 1]), lower[i + 1], upper[i + 1])
    return w


def cascade_step(
    x, r, J, r_d, rdot_d, gains, lower, upper, dt, kappa=1.0, feedforward=False, damping=1e-3
):
    """One control period of the N-order cascade for n joints.

    Args:
        x: (N + 1, n) state, row k = θ^(k) (rad/s^k); row N (last u) is ignored.
        r: (3,) tool point at θ = x[0] (m). J: (3, n) position Jacobian at θ.
        r_d, rdot_d: (3,) desired position (m) and velocity (m/s).
        gains: k1..kN (1/s). lower, upper: (N + 1, n) bounds of orders 0..N.
        dt: step h (s). kappa: κ (1/s). feedforward: add J⁺ ṙ_d to the first target.

    Returns:
        (x_next, increment): x_next (N + 1, n), rows 0..N−1 the state after the step, row N the
        commanded u; increment (n,) = θ(t + h) − θ(t) = Σ_{j≥1} h^j/j! x_j + h^N/N! u.
    """
    x = np.asarray(x, float)
    N = np.asarray(gains).size
    w = cascade_targets(x, r, J, r_d, rdot_d, gains, lower, upper, kappa, feedforward, damping)
    u = w[-1]
    phi, gamma = zoh_matrices(N, dt)
    chain = x[:N]
    y = phi @ chain + np.outer(gamma, u)
    increment = phi[0, 1:] @ chain[1:] + gamma[0] * u
    x_next = np.empty_like(x)
    x_next[0] = chain[0] + increment
    x_next[1:N] = y[1:]
    x_next[N] = u
    return x_next, increment
