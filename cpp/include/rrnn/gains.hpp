#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

#include "rrnn/limits.hpp"

namespace rrnn {

// Gain vectors hold k1..kN at indices 0..N-1 (gains(i) is k_(i+1)), N = number of orders, 1..8.
// The cascade (paper eq. 5-8): w1 = P(-k1 J^T (r - r_d)), w(i+1) = P(-k(i+1) (x_i - w_i)),
// u = theta^(N) = w_N held over each step. k2..kN are in 1/s; k1 multiplies J^T J, so k1*lambda is
// in 1/s. Without saturation, along an eigen-direction of J^T J with eigenvalue lambda,
// w1 = -k1 lambda x0 and every mode is the linear loop u = L(lambda) x with
//   D_N(s) = s^N + kN s^(N-1) + kN k(N-1) s^(N-2) + ... + kN...k2 s + kN...k2 k1 lambda.
// Only ratios k(i+1)/k(i), k2/(k1 lambda) and kN dt decide stability, not the gains' size.

/// Time-scale-separated gains: k_N = 1/dt (so k_N dt = 1), k_i = k_(i+1)/ratio for i = 2..N-1, and
/// k1 = k2 / (ratio * lambda_max) so the task loop k1*lambda_max is slower than level 2 by the same
/// ratio. N = 1: k1 = 1/(dt*lambda_max)/ratio. Throws rrnn::Error unless N is in 1..8, dt_s > 0,
/// ratio > 1 and lambda_max > 0 (all finite). For N = 5 a ratio must exceed about 1.4656 for the
/// continuous loop to be stable (sqrt(2) suffices only for N = 4); use check_gains().
Eigen::VectorXd design_gains(int orders, double dt_s, double ratio = 2.0, double lambda_max = 1.0);

struct GainReport {
  int orders = 0;
  /// Routh-Hurwitz holds strictly (every first-column entry > 0) at every lambda on the grid and
  /// for the inner loop at lambda = 0.
  bool continuous_stable = false;
  /// Discrete closed-loop spectral radius < 1 at every lambda on the grid and for the inner loop
  /// at lambda = 0.
  bool discrete_stable = false;
  bool stable() const { return continuous_stable && discrete_stable; }
  double max_real_part = 0;  // 1/s: largest real part of the continuous roots over the grid
  /// 1/s: of the inner loop alone (orders 1..N-1, theta not fed back, lambda = 0, s = 0 root
  /// excluded); -inf for N = 1, which has no inner loop.
  double inner_max_real_part = 0;
  double spectral_radius = 0;  // max over the grid (lambda > 0) of the discrete spectral radius
  double worst_lambda = 0;     // where max_real_part occurs (units of J^T J)
  int routh_sign_changes = 0;  // max over the grid: right-half-plane roots by Routh
  // Context, so that to_string() can say what was checked.
  double inner_spectral_radius = 0;  // discrete inner loop at lambda = 0 (0 for N = 1)
  double dt_s = 0;                   // s
  double lambda_max = 0;
  int grid = 0;
  std::string to_string() const;  // one paragraph a person can read
};

/// Checks the linearised loop at lambda_j = lambda_max * j / grid, j = 1..grid (so lambda_max is
/// included), plus the inner loop at lambda = 0, where the theta mode is a pure integrator
/// (s = 0, z = 1) and is excluded. A grid check: a dip into instability narrower than
/// lambda_max / grid can be missed. Throws rrnn::Error unless gains has 1..8 entries, all finite
/// and > 0, dt_s > 0, lambda_max > 0 (finite) and grid >= 1.
GainReport check_gains(const Eigen::VectorXd& gains, double dt_s, double lambda_max, int grid = 64);

/// A + B L(lambda) for the state x = (theta, theta', ..., theta^(N-1)) of one mode (N x N).
/// lambda must be finite and >= 0 (an eigenvalue of J^T J).
Eigen::MatrixXd continuous_closed_loop(const Eigen::VectorXd& gains, double lambda);
/// Phi + Gamma L(lambda): exact zero-order-hold step of length dt_s, Phi_ij = dt^(j-i)/(j-i)!,
/// Gamma_i = dt^(N-i)/(N-i)!, in the same unscaled state (entries span many decades; check_gains
/// uses the similar matrix with state theta^(i) dt^i for its eigenvalues).
Eigen::MatrixXd discrete_closed_loop(const Eigen::VectorXd& gains, double dt_s, double lambda);
/// Coefficients of D_N(s), highest power first (N + 1 entries, leading 1).
Eigen::VectorXd characteristic_polynomial(const Eigen::VectorXd& gains, double lambda);
/// Number of roots with positive real part, by the Routh array; coefficients highest power first,
/// leading coefficient non-zero, all finite (else rrnn::Error). The polynomial is first rescaled
/// in s (which keeps the count) so its coefficients are O(1). An entry that vanishes up to
/// rounding (|entry| <= 1e-10 of the terms it was computed from) is treated as 0. Special cases:
/// - a 0 first-column entry in an otherwise non-zero row: epsilon method, replaced by a small
///   positive epsilon (1e-10 of the row's largest entry) and the array continued, i.e. the limit
///   epsilon -> 0+; the count is right whenever no root lies on the imaginary axis.
/// - an all-zero row (roots symmetric about the origin): replaced by the derivative of the
///   auxiliary polynomial of the row above. Roots on the imaginary axis are then not counted.
int routh_hurwitz_rhp_roots(const Eigen::VectorXd& poly);

// ---------------------------------------------------------------------------------------------
// Pole placement for the joint-space cascade (docs/method.md §11, item 3).
//
// With a joint-space first stage w1 = theta_d' - k1 (theta - theta_d), the linear zone of one
// joint's error e = theta - theta_d obeys
//   e^(N) = -kN e^(N-1) - kN k(N-1) e^(N-2) - ... - kN...k1 e,
// whose characteristic polynomial has no lambda (unlike D_N above, where k1 multiplies J^T J).

/// Gains k1..kN (1/s, indices 0..N-1) with k_j = j / (N - j + 1) * p, which put every pole of the
/// joint-space cascade at s = -p: kN...k(N-m+1) = C(N, m) p^m, so the polynomial is (s + p)^N.
/// N = 5: p/5, p/2, p, 2p, 5p. Throws rrnn::Error unless N is in 1..8 and p (1/s) is finite > 0.
Eigen::VectorXd pole_placement_gains(int orders, double p);

/// Coefficients, highest power first (N + 1 entries, leading 1), of the joint-space polynomial
///   s^N + kN s^(N-1) + kN k(N-1) s^(N-2) + ... + kN...k2 s + kN...k1.
/// Throws rrnn::Error unless gains has 1..8 entries, all finite and > 0.
Eigen::VectorXd joint_characteristic_polynomial(const Eigen::VectorXd& gains);

/// c_k = max over t >= 0 of |e^(k)(t)| / (p^k e0), k = 1..N (index k - 1), for the linear response
/// from rest (e(0) = e0, e'(0) = ... = e^(N-1)(0) = 0) of the loop with all N poles at -p:
///   e(t) = e0 exp(-pt) sum_{m<N} (pt)^m / m!.
/// Independent of p and e0 (time scales with 1/p). c_N = 1 (the peak is at t = 0). N = 5:
/// about 0.195, 0.090, 0.077, 0.132, 1. Throws rrnn::Error unless N is in 1..8.
Eigen::VectorXd pole_response_peaks(int orders);

/// The pole p (1/s) for pole_placement_gains and why it has that value.
struct PoleChoice {
  int orders = 0;
  double p = 0;      ///< 1/s: min(p_max, p_lin, p_dt)
  double p_lin = 0;  ///< 1/s: largest p whose linear response from e0 uses only the bound
                     ///< left over by the reference at every order (+inf if no order limits it)
  double p_max = 0;  ///< 1/s: the cap asked for
  double p_dt = 0;   ///< 1/s: 0.1 / dt, so p dt <= 0.1 and the zero-order hold (kN dt = N p dt)
                     ///< stays a small perturbation of the continuous design
  double e0 = 0;     ///< rad: start error the linear response is sized for
  double dt_s = 0;   ///< s
  /// "p_max", "dt" or "order k" (k = 1..N, the order whose bound gives p_lin), whichever is
  /// smallest; ties go to the first in that list.
  std::string binding;
  int binding_order = 0;        ///< 1..N when an order binds, else 0
  int lin_order = 0;            ///< 1..N: the order giving p_lin (0 if none limits p)
  Eigen::VectorXd peaks;        ///< c_k, k = 1..N (index k - 1), from pole_response_peaks
  Eigen::VectorXd bounds;       ///< b_k (rad/s^k), k = 1..N, as given
  Eigen::VectorXd shares;       ///< s_k = max|theta_d^(k)| / b_k, as given
  Eigen::VectorXd order_limit;  ///< 1/s: ((1 - s_k) b_k / (c_k e0))^(1/k); NaN where s_k >= 1
  /// Orders k with s_k >= 1: the reference alone reaches or exceeds b_k, so no p keeps the
  /// response within that bound. p_lin and p then come from the other orders only.
  std::vector<int> exceeded_orders;
  bool reference_within_bounds() const { return exceeded_orders.empty(); }
  std::string to_string() const;  ///< which constraint bound p, with the numbers
};

/// p = min(p_max, p_lin(e0), 0.1 / dt) (docs/method.md §11, item 3), where p_lin is the largest p
/// with c_k p^k e0 <= (1 - s_k) b_k for every order k = 1..N (c_k from pole_response_peaks).
/// bounds: b_1..b_N (rad/s^k), for each order the smallest over the joints; +inf means no bound.
/// shares: s_1..s_N, the fraction of each bound the reference itself uses. e0 (rad): start error;
/// p_max (1/s): cap. Orders with s_k >= 1 are listed in exceeded_orders and left out of p_lin
/// rather than giving p <= 0. Throws rrnn::Error unless bounds and shares have the same size
/// 1..8, every b_k > 0 (not NaN), every s_k >= 0 (not NaN; +inf counts as exceeded), and dt_s,
/// e0_rad, p_max finite > 0.
PoleChoice choose_pole(const Eigen::VectorXd& bounds, const Eigen::VectorXd& shares, double dt_s,
                       double e0_rad = 0.1, double p_max = 1.0);
/// The same with b_k, k = 1..N (N = shares.size()), read from `limits`: the smallest over the
/// joints of min(-lower[k], upper[k]). Throws rrnn::Error if limits has fewer than N orders, or
/// as above.
PoleChoice choose_pole(const Limits& limits, const Eigen::VectorXd& shares, double dt_s,
                       double e0_rad = 0.1, double p_max = 1.0);

}  // namespace rrnn
