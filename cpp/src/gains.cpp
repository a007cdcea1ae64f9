// GCC 12 reports a false -Wmaybe-uninitialized inside Eigen's blocked Householder code (only run
// for matrices of 48+ rows) when Eigen is included with -I rather than as a system header. The
// state of that diagnostic follows the header's source lines, so it must be set before the first
// Eigen include, which is the one in gains.hpp.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <vector>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/limits.hpp"

namespace rrnn {

namespace {

constexpr int kMaxOrders = 8;
// Routh entries within this fraction of the terms they were computed from are cancellation
// residue: the paper's circle gains give k4 (k5 - k3) = 0 exactly, which rounding must not hide.
constexpr double kRouthZero = 1e-10;
// Stand-in for a zero first-column entry; small against the O(1) entries of the rescaled
// array, large enough that the 1/epsilon terms that follow stay far from overflow.
constexpr double kRouthEpsilon = 1e-10;

using detail::fmt;

std::string fmt4(double v, bool sign = false) {
  if (std::isinf(v)) return v > 0 ? "+inf" : "-inf";
  char buf[32];
  std::snprintf(buf, sizeof buf, sign ? "%+.4g" : "%.4g", v);
  return buf;
}

void check_orders(int n, const std::string& who) {
  if (n < 1 || n > kMaxOrders)
    throw Error(who + ": orders " + std::to_string(n) + " is outside the supported range 1.." +
                    std::to_string(kMaxOrders),
                "orders");
}

void check_gain_vector(const Eigen::VectorXd& gains, const std::string& who) {
  const int n = static_cast<int>(gains.size());
  if (n < 1 || n > kMaxOrders)
    throw Error(who + ": " + std::to_string(n) + " gains given (orders " + std::to_string(n) +
                    "), the supported orders are 1.." + std::to_string(kMaxOrders),
                "gains");
  for (int i = 0; i < n; ++i)
    if (!(std::isfinite(gains(i)) && gains(i) > 0))
      throw Error(who + ": gain k" + std::to_string(i + 1) + " (index " + std::to_string(i) +
                      ") is " + fmt(gains(i)) + ", every gain must be finite and > 0",
                  "gains");
}

void check_positive(double v, const std::string& who, const std::string& what,
                    const std::string& unit, const std::string& field) {
  if (!(std::isfinite(v) && v > 0))
    throw Error(who + ": " + what + " " + fmt(v) + unit + " must be finite and > 0", field);
}

void check_lambda(double lambda, const std::string& who) {
  if (!(std::isfinite(lambda) && lambda >= 0))
    throw Error(
        who + ": lambda " + fmt(lambda) + " must be finite and >= 0 (an eigenvalue of J^T J)",
        "lambda");
}

double factorial(int n) {
  double f = 1;
  for (int i = 2; i <= n; ++i) f *= i;
  return f;
}

// u = L x for one mode, built from the cascade itself rather than from D_N, so that tests
// comparing the two check the derivation of the closed form.
Eigen::RowVectorXd feedback_row(const Eigen::VectorXd& gains, double lambda) {
  const int n = static_cast<int>(gains.size());
  Eigen::RowVectorXd w = Eigen::RowVectorXd::Zero(n);
  w(0) = -gains(0) * lambda;  // w1 = -k1 lambda x0
  for (int i = 1; i < n; ++i) {
    Eigen::RowVectorXd xi = Eigen::RowVectorXd::Zero(n);
    xi(i) = 1;
    w = -gains(i) * (xi - w);  // w(i+1) = -k(i+1) (x_i - w_i)
  }
  return w;
}

Eigen::MatrixXd continuous_matrix(const Eigen::VectorXd& gains, double lambda) {
  const int n = static_cast<int>(gains.size());
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i + 1 < n; ++i) m(i, i + 1) = 1;
  m.row(n - 1) += feedback_row(gains, lambda);
  return m;
}

Eigen::MatrixXd discrete_matrix(const Eigen::VectorXd& gains, double dt, double lambda) {
  const int n = static_cast<int>(gains.size());
  Eigen::MatrixXd phi = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd gamma(n);
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j) phi(i, j) = std::pow(dt, j - i) / factorial(j - i);
    gamma(i) = std::pow(dt, n - i) / factorial(n - i);
  }
  return phi + gamma * feedback_row(gains, lambda);
}

// Phi + Gamma L - I, formed without ever adding the identity: when every k dt is small the
// eigenvalues z sit within k dt of 1, and computing them from Phi + Gamma L would lose that
// distance to the rounding of 1 + (small) (a stable loop then read as |z| = 1.00009).
Eigen::MatrixXd discrete_matrix_minus_identity(const Eigen::VectorXd& gains, double dt,
                                               double lambda) {
  Eigen::MatrixXd m = discrete_matrix(gains, dt, lambda);
  const int n = static_cast<int>(gains.size());
  Eigen::VectorXd gamma(n);
  for (int i = 0; i < n; ++i) gamma(i) = std::pow(dt, n - i) / factorial(n - i);
  const Eigen::RowVectorXd L = feedback_row(gains, lambda);
  for (int i = 0; i < n; ++i) m(i, i) = gamma(i) * L(i);
  return m;
}

// Spectral radius from the eigenvalues mu of M - I: |z|^2 = 1 + (2 Re mu + |mu|^2), with the
// bracket evaluated on its own so a radius of 1 - 1e-9 stays distinguishable from 1.
// `scale` ~ the expected |mu|: M - I is companion-like (ones above the diagonal, the feedback in
// the last row), whose eigenvalues are perturbed by about eps^(1/N) unless the state is rescaled
// so every entry is O(scale); the similarity diag(scale^-i) does that and keeps the eigenvalues.
double spectral_radius_of(Eigen::MatrixXd m_minus_identity, double scale = 1.0) {
  if (m_minus_identity.size() == 0) return 0;
  if (scale > 0 && std::isfinite(scale) && scale < 1) {
    const int n = static_cast<int>(m_minus_identity.rows());
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) m_minus_identity(i, j) *= std::pow(scale, j - i);
    }
  }
  Eigen::EigenSolver<Eigen::MatrixXd> es(m_minus_identity, false);
  double q = -1.0;
  for (int i = 0; i < es.eigenvalues().size(); ++i) {
    const std::complex<double> mu = es.eigenvalues()(i);
    q = std::max(q, 2.0 * mu.real() + std::norm(mu));
  }
  return std::sqrt(std::max(0.0, 1.0 + q));
}

// Monic polynomial in sigma = s / rho with rho ~ the largest root modulus, so that Routh
// entries and companion eigenvalues are O(1) even when kN...k1 ~ 1e25 (paper's square gains).
// A positive rescaling of s keeps every root in its half-plane.
double rescale(const Eigen::VectorXd& poly, Eigen::VectorXd& out) {
  const int n = static_cast<int>(poly.size()) - 1;
  out = poly / poly(0);
  double rho = 0;
  for (int j = 1; j <= n; ++j)
    if (out(j) != 0) rho = std::max(rho, std::pow(std::abs(out(j)), 1.0 / j));
  if (!(rho > 0 && std::isfinite(rho))) rho = 1;
  for (int j = 1; j <= n; ++j)
    for (int q = 0; q < j; ++q) out(j) /= rho;
  return rho;
}

void check_poly(const Eigen::VectorXd& poly, const std::string& who) {
  if (poly.size() == 0)
    throw Error(who + ": empty polynomial (need the leading coefficient)", "poly");
  for (Eigen::Index j = 0; j < poly.size(); ++j)
    if (!std::isfinite(poly(j)))
      throw Error(who + ": coefficient " + std::to_string(j) + " (of s^" +
                      std::to_string(poly.size() - 1 - j) + ") is " + fmt(poly(j)) +
                      ", must be finite",
                  "poly");
  if (poly(0) == 0)
    throw Error(who + ": leading coefficient (of s^" + std::to_string(poly.size() - 1) +
                    ") is 0; drop leading zeros so the degree is defined",
                "poly");
}

Eigen::VectorXcd roots_of(const Eigen::VectorXd& poly) {
  const int n = static_cast<int>(poly.size()) - 1;
  if (n <= 0) return Eigen::VectorXcd(0);
  Eigen::VectorXd c;
  const double rho = rescale(poly, c);
  Eigen::MatrixXd companion = Eigen::MatrixXd::Zero(n, n);
  companion.row(0) = -c.tail(n).transpose();
  for (int i = 1; i < n; ++i) companion(i, i - 1) = 1;
  Eigen::EigenSolver<Eigen::MatrixXd> es(companion, false);
  return es.eigenvalues() * rho;
}

double max_real(const Eigen::VectorXcd& roots) {
  return roots.size() ? roots.real().maxCoeff() : -std::numeric_limits<double>::infinity();
}

struct Routh {
  int rhp_roots;  // sign changes in the first column
  bool strict;    // no special case met and every first-column entry > 0: Hurwitz
};

Routh routh(const Eigen::VectorXd& poly, const std::string& who) {
  check_poly(poly, who);
  const int n = static_cast<int>(poly.size()) - 1;
  if (n == 0) return {0, true};
  Eigen::VectorXd c;
  rescale(poly, c);

  // Rows hold the coefficients of s^p, s^(p-2), ...; one spare zero so "j + 1" never overruns.
  const int width = n / 2 + 2;
  Eigen::VectorXd prev = Eigen::VectorXd::Zero(width), cur = Eigen::VectorXd::Zero(width);
  for (int j = 0; 2 * j <= n; ++j) prev(j) = c(2 * j);
  for (int j = 0; 2 * j + 1 <= n; ++j) cur(j) = c(2 * j + 1);

  std::vector<double> first{prev(0)};
  bool strict = true;
  for (int i = 1; i <= n; ++i) {
    const int p = n - i;  // cur holds the row of s^p
    const int len = p / 2 + 1;
    if (cur.head(len).cwiseAbs().maxCoeff() == 0) {
      // Roots symmetric about the origin: the row above, as a polynomial in s, divides D;
      // its derivative continues the array.
      strict = false;
      for (int j = 0; j < len; ++j) cur(j) = prev(j) * (p + 1 - 2 * j);
    }
    if (cur(0) == 0) {
      strict = false;
      cur(0) = kRouthEpsilon * cur.head(len).cwiseAbs().maxCoeff();
    }
    first.push_back(cur(0));
    if (i == n) break;

    Eigen::VectorXd next = Eigen::VectorXd::Zero(width);
    for (int j = 0; j < (p - 1) / 2 + 1; ++j) {
      const double a = cur(0) * prev(j + 1), b = prev(0) * cur(j + 1);
      const double e = (a - b) / cur(0);
      const double scale = (std::abs(a) + std::abs(b)) / std::abs(cur(0));
      next(j) = std::abs(e) <= kRouthZero * scale ? 0.0 : e;
    }
    prev = cur;
    cur = next;
  }

  int changes = 0;
  for (std::size_t i = 1; i < first.size(); ++i)
    if ((first[i] > 0) != (first[i - 1] > 0)) ++changes;
  // Leading entry is +1 after normalisation, so no sign change means every entry is positive.
  return {changes, strict && changes == 0};
}

Eigen::VectorXd char_poly(const Eigen::VectorXd& gains, double lambda, const std::string& who) {
  const int n = static_cast<int>(gains.size());
  Eigen::VectorXd c(n + 1);
  c(0) = 1;
  double product = 1;
  for (int j = 1; j <= n; ++j) {
    product *= gains(n - j);  // kN, kN k(N-1), ..., kN...k1
    c(j) = product;
  }
  c(n) *= lambda;
  if (!c.allFinite())
    throw Error(who + ": the gain product kN...k1 lambda overflows a double (" + fmt(c(n)) + ")",
                "gains");
  return c;
}

}  // namespace

Eigen::VectorXd design_gains(int orders, double dt_s, double ratio, double lambda_max) {
  const std::string who = "design_gains";
  check_orders(orders, who);
  check_positive(dt_s, who, "dt_s", " s", "dt");
  if (!(std::isfinite(ratio) && ratio > 1))
    throw Error(who + ": ratio " + fmt(ratio) +
                    " must be finite and > 1 (each level slower than the one above)",
                "ratio");
  check_positive(lambda_max, who, "lambda_max", "", "lambda_max");

  Eigen::VectorXd k(orders);
  // k_N dt = 1: the top level settles within about one step under zero-order hold.
  k(orders - 1) = 1.0 / dt_s;
  for (int i = orders - 2; i >= 1; --i) k(i) = k(i + 1) / ratio;
  // The task loop's rate is k1 lambda, so lambda_max sets its fastest mode.
  k(0) = orders > 1 ? k(1) / (ratio * lambda_max) : 1.0 / (dt_s * lambda_max) / ratio;
  return k;
}

Eigen::MatrixXd continuous_closed_loop(const Eigen::VectorXd& gains, double lambda) {
  const std::string who = "continuous_closed_loop";
  check_gain_vector(gains, who);
  check_lambda(lambda, who);
  return continuous_matrix(gains, lambda);
}

Eigen::MatrixXd discrete_closed_loop(const Eigen::VectorXd& gains, double dt_s, double lambda) {
  const std::string who = "discrete_closed_loop";
  check_gain_vector(gains, who);
  check_positive(dt_s, who, "dt_s", " s", "dt");
  check_lambda(lambda, who);
  return discrete_matrix(gains, dt_s, lambda);
}

Eigen::VectorXd characteristic_polynomial(const Eigen::VectorXd& gains, double lambda) {
  const std::string who = "characteristic_polynomial";
  check_gain_vector(gains, who);
  check_lambda(lambda, who);
  return char_poly(gains, lambda, who);
}

int routh_hurwitz_rhp_roots(const Eigen::VectorXd& poly) {
  return routh(poly, "routh_hurwitz_rhp_roots").rhp_roots;
}

GainReport check_gains(const Eigen::VectorXd& gains, double dt_s, double lambda_max, int grid) {
  const std::string who = "check_gains";
  check_gain_vector(gains, who);
  check_positive(dt_s, who, "dt_s", " s", "dt");
  check_positive(lambda_max, who, "lambda_max", "", "lambda_max");
  if (grid < 1) throw Error(who + ": grid " + std::to_string(grid) + " must be >= 1", "grid");

  const int n = static_cast<int>(gains.size());
  GainReport r;
  r.orders = n;
  r.dt_s = dt_s;
  r.lambda_max = lambda_max;
  r.grid = grid;

  // The discrete loop depends on dt only through k_i dt; with those gains and a unit step the
  // matrix is the one of the state theta^(i) dt^i, whose entries are O(k dt) instead of spanning
  // dt^N .. kN...k1 (eigenvalues unchanged, far better conditioned).
  const Eigen::VectorXd gains_dt = gains * dt_s;

  // Inner loop (lambda = 0): D_N(s) = s * D_inner(s) and the discrete matrix is block upper
  // triangular with the theta mode's z = 1 in the corner, so both drop exactly.
  const Eigen::VectorXd inner_poly = char_poly(gains, 0.0, who).head(n);
  r.inner_max_real_part = max_real(roots_of(inner_poly));
  const bool inner_hurwitz = routh(inner_poly, who).strict;
  const Eigen::VectorXcd inner_roots = roots_of(inner_poly);
  r.inner_spectral_radius = spectral_radius_of(
      discrete_matrix_minus_identity(gains_dt, 1.0, 0.0).bottomRightCorner(n - 1, n - 1),
      inner_roots.size() ? inner_roots.cwiseAbs().maxCoeff() * dt_s : 1.0);

  r.continuous_stable = inner_hurwitz;
  r.max_real_part = -std::numeric_limits<double>::infinity();
  r.spectral_radius = 0;
  for (int j = 1; j <= grid; ++j) {
    const double lambda = j == grid ? lambda_max : lambda_max * j / grid;
    const Eigen::VectorXd poly = char_poly(gains, lambda, who);
    const Eigen::VectorXcd roots = roots_of(poly);
    const double re = max_real(roots);
    if (re > r.max_real_part) {
      r.max_real_part = re;
      r.worst_lambda = lambda;
    }
    const Routh rh = routh(poly, who);
    r.continuous_stable = r.continuous_stable && rh.strict;
    r.routh_sign_changes = std::max(r.routh_sign_changes, rh.rhp_roots);
    r.spectral_radius = std::max(
        r.spectral_radius, spectral_radius_of(discrete_matrix_minus_identity(gains_dt, 1.0, lambda),
                                              roots.cwiseAbs().maxCoeff() * dt_s));
  }
  r.discrete_stable = r.spectral_radius < 1 && r.inner_spectral_radius < 1;
  return r;
}

std::string GainReport::to_string() const {
  std::string s = std::to_string(orders) + " orders, dt = " + fmt4(dt_s) + " s, lambda on " +
                  std::to_string(grid) + " points in (0, " + fmt4(lambda_max) + "]: ";
  s += stable() ? "stable."
                : std::string("UNSTABLE (") +
                      (continuous_stable ? "discrete loop"
                       : discrete_stable ? "continuous loop"
                                         : "both loops") +
                      ").";
  s += " Continuous loop: largest real part " + fmt4(max_real_part, true) +
       " 1/s at lambda = " + fmt4(worst_lambda) + ", Routh counts " +
       (routh_sign_changes ? std::to_string(routh_sign_changes) : std::string("no")) +
       " right-half-plane root" + (routh_sign_changes == 1 ? "" : "s") + ";";
  s += orders > 1 ? " inner loop (orders 1.." + std::to_string(orders - 1) + ", lambda = 0) " +
                        fmt4(inner_max_real_part, true) + " 1/s."
                  : " no inner loop (1 order).";
  s += " Discrete loop (zero-order hold): spectral radius " + fmt4(spectral_radius) +
       (orders > 1 ? ", inner loop " + fmt4(inner_spectral_radius) : std::string()) +
       " (stable below 1).";
  return s;
}

Eigen::VectorXd pole_placement_gains(int orders, double p) {
  const std::string who = "pole_placement_gains";
  check_orders(orders, who);
  check_positive(p, who, "pole p", " 1/s", "pole");
  Eigen::VectorXd k(orders);
  for (int j = 1; j <= orders; ++j) k(j - 1) = static_cast<double>(j) / (orders - j + 1) * p;
  return k;
}

Eigen::VectorXd joint_characteristic_polynomial(const Eigen::VectorXd& gains) {
  const std::string who = "joint_characteristic_polynomial";
  check_gain_vector(gains, who);
  const int n = static_cast<int>(gains.size());
  Eigen::VectorXd poly(n + 1);
  poly(0) = 1;
  // Coefficient of s^(N-m) is the product of the m outermost gains kN...k(N-m+1).
  for (int m = 1; m <= n; ++m) poly(m) = poly(m - 1) * gains(n - m);
  return poly;
}

namespace {

// |e^(k)(t)| / (p^k e0) at x = p t for the all-poles-at--p response from rest. With
// g(x) = exp(-x) sum_{m<N} x^m / m! one has g'(x) = -x^(N-1) exp(-x) / (N-1)!, so
// g^(k) = -exp(-x) P_k(x) / (N-1)! with P_k = exp(x) d^(k-1)/dx^(k-1) [x^(N-1) exp(-x)]
//       = sum_i C(k-1, i) (-1)^(k-1-i) (N-1)! / (N-1-i)! x^(N-1-i)   (Leibniz rule).
class ResponseDerivative {
 public:
  ResponseDerivative(int orders, int k) : coefficients_(orders, 0.0) {
    const int n = orders - 1, j = k - 1;
    double binom = 1;  // C(j, i)
    for (int i = 0; i <= std::min(j, n); ++i) {
      if (i > 0) binom = binom * (j - i + 1) / i;
      const double sign = ((j - i) % 2) ? -1.0 : 1.0;
      coefficients_[n - i] = sign * binom / factorial(n - i);  // the (N-1)! cancels
    }
  }
  double operator()(double x) const {
    double sum = 0;
    for (std::size_t i = coefficients_.size(); i-- > 0;) sum = sum * x + coefficients_[i];
    return std::abs(std::exp(-x) * sum);
  }

 private:
  std::vector<double> coefficients_;  // of x^0 .. x^(N-1)
};

}  // namespace

Eigen::VectorXd pole_response_peaks(int orders) {
  check_orders(orders, "pole_response_peaks");
  Eigen::VectorXd c(orders);
  // Beyond x = 8 N + 60, exp(-x) x^(N-1) is below 1e-20 of its peak. Every local maximum on the
  // grid is refined by golden section inside its two cells, so a peak narrower than a cell
  // (there are none: the polynomial has degree < 8) is the only way to miss the largest.
  const double x_end = 8.0 * orders + 60.0;
  constexpr double kCell = 1e-2;
  const int cells = static_cast<int>(x_end / kCell);
  const double golden = 0.5 * (std::sqrt(5.0) - 1.0);
  std::vector<double> v(static_cast<std::size_t>(cells) + 2);
  for (int k = 1; k <= orders; ++k) {
    const ResponseDerivative f(orders, k);
    for (int i = 0; i <= cells + 1; ++i) v[static_cast<std::size_t>(i)] = f(i * kCell);
    double best = v[0];
    for (int i = 1; i <= cells; ++i) {
      const std::size_t u = static_cast<std::size_t>(i);
      if (!(v[u] >= v[u - 1] && v[u] >= v[u + 1])) continue;
      double lo = (i - 1) * kCell, hi = (i + 1) * kCell;
      for (int it = 0; it < 60; ++it) {
        const double a = hi - golden * (hi - lo), b = lo + golden * (hi - lo);
        if (f(a) < f(b))
          lo = a;
        else
          hi = b;
      }
      best = std::max({best, v[u], f(0.5 * (lo + hi))});
    }
    c(k - 1) = best;
  }
  return c;
}

PoleChoice choose_pole(const Eigen::VectorXd& bounds, const Eigen::VectorXd& shares, double dt_s,
                       double e0_rad, double p_max) {
  const std::string who = "choose_pole";
  const int n = static_cast<int>(bounds.size());
  check_orders(n, who + " (bounds b_1..b_N)");
  if (shares.size() != bounds.size())
    throw Error(who + ": " + std::to_string(shares.size()) + " shares s_k given for " +
                    std::to_string(n) + " bounds b_k; need one share per order 1.." +
                    std::to_string(n),
                "reference_shares");
  for (int k = 1; k <= n; ++k) {
    const double b = bounds(k - 1), s = shares(k - 1);
    const std::string order = "order " + std::to_string(k) + " (" + order_name(k) + ")";
    if (!(b > 0))
      throw Error(who + ": bound b_" + std::to_string(k) + " of " + order + " is " + fmt(b) + " " +
                      order_unit(k) + ", must be > 0 (+inf for no bound)",
                  "limits");
    if (!(s >= 0))
      throw Error(who + ": share s_" + std::to_string(k) + " of " + order + " is " + fmt(s) +
                      ", must be >= 0 (max|theta_d^(k)| / b_k; +inf for a zero bound)",
                  "reference_shares");
  }
  check_positive(dt_s, who, "dt", " s", "dt");
  check_positive(e0_rad, who, "start error e0", " rad", "e0");
  check_positive(p_max, who, "p_max", " 1/s", "p_max");

  PoleChoice c;
  c.orders = n;
  c.e0 = e0_rad;
  c.dt_s = dt_s;
  c.p_max = p_max;
  c.p_dt = 0.1 / dt_s;
  c.bounds = bounds;
  c.shares = shares;
  c.peaks = pole_response_peaks(n);
  c.order_limit = Eigen::VectorXd::Constant(n, std::numeric_limits<double>::quiet_NaN());
  c.p_lin = std::numeric_limits<double>::infinity();
  for (int k = 1; k <= n; ++k) {
    const double s = shares(k - 1);
    if (s >= 1) {
      c.exceeded_orders.push_back(k);
      continue;
    }
    const double limit = std::pow((1 - s) * bounds(k - 1) / (c.peaks(k - 1) * e0_rad), 1.0 / k);
    c.order_limit(k - 1) = limit;
    if (limit < c.p_lin) {
      c.p_lin = limit;
      c.lin_order = k;
    }
  }
  c.p = p_max;
  c.binding = "p_max";
  if (c.p_dt < c.p) {
    c.p = c.p_dt;
    c.binding = "dt";
  }
  if (c.p_lin < c.p) {
    c.p = c.p_lin;
    c.binding = "order " + std::to_string(c.lin_order);
    c.binding_order = c.lin_order;
  }
  return c;
}

PoleChoice choose_pole(const Limits& limits, const Eigen::VectorXd& shares, double dt_s,
                       double e0_rad, double p_max) {
  const int n = static_cast<int>(shares.size());
  check_orders(n, "choose_pole (shares s_1..s_N)");
  if (limits.orders() < n)
    throw Error("choose_pole: limits have orders 0.." + std::to_string(limits.orders()) +
                    ", the shares need bounds of orders 1.." + std::to_string(n),
                "limits");
  Eigen::VectorXd bounds(n);
  for (int k = 1; k <= n; ++k) {
    const std::size_t u = static_cast<std::size_t>(k);
    if (limits.lower[u].size() == 0 || limits.lower[u].size() != limits.upper[u].size())
      throw Error("choose_pole: limits of order " + std::to_string(k) + " have " +
                      std::to_string(limits.lower[u].size()) + " lower and " +
                      std::to_string(limits.upper[u].size()) + " upper entries",
                  "limits");
    bounds(k - 1) = (-limits.lower[u]).cwiseMin(limits.upper[u]).minCoeff();
  }
  return choose_pole(bounds, shares, dt_s, e0_rad, p_max);
}

std::string PoleChoice::to_string() const {
  std::string s = "p = " + fmt4(p) + " 1/s, bound by ";
  if (binding_order > 0) {
    const int k = binding_order;
    s += "order " + std::to_string(k) + " (" + order_name(k) + "): c_" + std::to_string(k) + " p^" +
         std::to_string(k) + " e0 <= (1 - s_" + std::to_string(k) + ") b_" + std::to_string(k) +
         " with c = " + fmt4(peaks(k - 1)) + ", e0 = " + fmt4(e0) +
         " rad, s = " + fmt4(shares(k - 1)) + ", b = " + fmt4(bounds(k - 1)) + " " + order_unit(k) +
         ".";
  } else if (binding == "dt") {
    s += "the step: 0.1/dt = " + fmt4(p_dt) + " 1/s at dt = " + fmt4(dt_s) + " s.";
  } else {
    s += "the cap p_max = " + fmt4(p_max) + " 1/s.";
  }
  s += " Candidates: p_max = " + fmt4(p_max) + ", 0.1/dt = " + fmt4(p_dt) +
       ", p_lin(e0 = " + fmt4(e0) + " rad) = " + fmt4(p_lin) + " 1/s" +
       (lin_order > 0 ? " (from order " + std::to_string(lin_order) + ")" : std::string()) +
       ". Per order k, ((1 - s_k) b_k / (c_k e0))^(1/k) in 1/s:";
  for (int k = 1; k <= orders; ++k) {
    s += " " + std::to_string(k) + ": ";
    s += std::isnan(order_limit(k - 1)) ? std::string("none (s >= 1)") : fmt4(order_limit(k - 1));
    s +=
        " (c " + fmt4(peaks(k - 1)) + ", s " + fmt4(shares(k - 1)) + ")" + (k < orders ? ";" : ".");
  }
  if (!exceeded_orders.empty()) {
    s += " WARNING: the reference alone reaches or exceeds the bound of order";
    s += exceeded_orders.size() > 1 ? "s" : "";
    for (std::size_t i = 0; i < exceeded_orders.size(); ++i) {
      const int k = exceeded_orders[i];
      s += (i ? ", " : " ") + std::to_string(k) + " (" + order_name(k) + ", s_" +
           std::to_string(k) + " = " + fmt4(shares(k - 1)) + ")";
    }
    s += "; no pole keeps the feedback within it, and p_lin is taken over the other orders.";
  }
  return s;
}

}  // namespace rrnn
