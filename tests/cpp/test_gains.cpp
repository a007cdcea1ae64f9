// See gains.cpp: silences a GCC 12 false positive inside Eigen when it is not a system header.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"

namespace {

using Eigen::VectorXd;

// Paper section 5.1 (k1 = 100, k_i = c_i k1), read as k1..k5.
VectorXd circle_gains() {
  VectorXd k(5);
  k << 100, 1e4, 2e4, 2e4, 2e4;
  return k;
}
VectorXd square_gains() {
  VectorXd k(5);
  k << 100, 1e5, 1.5e5, 2e5, 2.5e5;
  return k;
}
// sigma_max(J_pos)^2 at the start configuration of docs/method.md §5 (sigma = 0.85, 0.83, 0.27).
constexpr double kLambdaMax = 0.7225;

std::string thrown(const std::function<void()>& f) {
  try {
    f();
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "";
}

Eigen::VectorXcd eigenvalues(const Eigen::MatrixXd& m) {
  return Eigen::EigenSolver<Eigen::MatrixXd>(m, false).eigenvalues();
}

// Roots of a polynomial (highest power first) by the companion matrix, independent of gains.cpp.
Eigen::VectorXcd roots(const VectorXd& p) {
  const int n = static_cast<int>(p.size()) - 1;
  Eigen::MatrixXd c = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j) c(0, j) = -p(j + 1) / p(0);
  for (int i = 1; i < n; ++i) c(i, i - 1) = 1;
  return eigenvalues(c);
}

// Time unit in which D_N's coefficients are at most 1: roots scaled by it are O(1).
double time_unit(const VectorXd& p) {
  double rho = 0;
  for (int j = 1; j < p.size(); ++j) rho = std::max(rho, std::pow(std::abs(p(j) / p(0)), 1.0 / j));
  return rho > 0 ? 1 / rho : 1;
}

// The same loop with the state theta^(i) tau^i (a diagonal similarity) and time measured in
// units of tau: eigenvalues become mu * tau for the continuous matrix and stay the same for the
// discrete one (pass scale_time = false), while the entries shrink from ~1e-25..1e25 to O(1),
// which Eigen's unbalanced eigensolver needs for accurate eigenvalues.
Eigen::MatrixXd rescaled(const Eigen::MatrixXd& m, double tau, bool scale_time) {
  Eigen::MatrixXd r = m;
  for (int i = 0; i < m.rows(); ++i)
    for (int j = 0; j < m.cols(); ++j) r(i, j) *= std::pow(tau, i - j + (scale_time ? 1 : 0));
  return r;
}

VectorXd random_gains(std::mt19937& rng, int n) {
  // Log-uniform over two decades: ratios near and far from 1, stable and unstable sets.
  std::uniform_real_distribution<double> e(1.0, 3.0);
  VectorXd k(n);
  for (int i = 0; i < n; ++i) k(i) = std::pow(10.0, e(rng));
  return k;
}

// ---------------------------------------------------------------------------------- design_gains

TEST(DesignGains, GeometricSetEndingAtOneOverDt) {
  const VectorXd k = rrnn::design_gains(5, 1e-3, 2.0, kLambdaMax);
  ASSERT_EQ(k.size(), 5);
  EXPECT_DOUBLE_EQ(k(4), 1000);
  EXPECT_DOUBLE_EQ(k(3), 500);
  EXPECT_DOUBLE_EQ(k(2), 250);
  EXPECT_DOUBLE_EQ(k(1), 125);
  EXPECT_DOUBLE_EQ(k(0), 125 / (2 * kLambdaMax));  // 86.5: k1 lambda_max = k2 / ratio

  // The ratio-1.5 set of docs/method.md §6.3, k ~ (273, 296, 444, 667, 1000).
  const VectorXd k15 = rrnn::design_gains(5, 1e-3, 1.5, kLambdaMax);
  EXPECT_NEAR(k15(0), 273.4, 0.1);
  EXPECT_NEAR(k15(1), 296.3, 0.1);
  EXPECT_NEAR(k15(2), 444.4, 0.1);
  EXPECT_NEAR(k15(3), 666.7, 0.1);
  EXPECT_DOUBLE_EQ(k15(4), 1000);
}

TEST(DesignGains, SmallOrders) {
  const VectorXd k1 = rrnn::design_gains(1, 1e-3, 2.0, 0.5);
  ASSERT_EQ(k1.size(), 1);
  EXPECT_DOUBLE_EQ(k1(0), 1.0 / (1e-3 * 0.5) / 2.0);
  const VectorXd k2 = rrnn::design_gains(2, 1e-2, 4.0, 0.5);
  ASSERT_EQ(k2.size(), 2);
  EXPECT_DOUBLE_EQ(k2(1), 100);
  EXPECT_DOUBLE_EQ(k2(0), 100 / (4.0 * 0.5));
}

TEST(DesignGains, ValidatesArguments) {
  for (int n = 1; n <= 8; ++n) EXPECT_EQ(rrnn::design_gains(n, 1e-3).size(), n);
  const std::string m0 = thrown([] { rrnn::design_gains(0, 1e-3); });
  EXPECT_NE(m0.find("orders 0"), std::string::npos) << m0;
  EXPECT_NE(m0.find("1..8"), std::string::npos) << m0;
  const std::string m9 = thrown([] { rrnn::design_gains(9, 1e-3); });
  EXPECT_NE(m9.find("orders 9"), std::string::npos) << m9;
  EXPECT_NE(thrown([] { rrnn::design_gains(5, 0); }).find("dt_s 0 s"), std::string::npos);
  EXPECT_NE(thrown([] { rrnn::design_gains(5, -1e-3); }).find("dt_s -0.001 s"), std::string::npos);
  EXPECT_NE(thrown([] { rrnn::design_gains(5, 1e-3, 1.0); }).find("ratio 1 "), std::string::npos);
  EXPECT_NE(thrown([] { rrnn::design_gains(5, 1e-3, 2.0, 0); }).find("lambda_max 0"),
            std::string::npos);
  EXPECT_FALSE(thrown([] { rrnn::design_gains(5, std::nan(""), 2.0); }).empty());
  EXPECT_FALSE(
      thrown([] { rrnn::design_gains(5, 1e-3, std::numeric_limits<double>::infinity()); }).empty());
}

// ------------------------------------------------------------------ polynomial and loop matrices

TEST(CharacteristicPolynomial, FiveOrdersIsSTimesD4PlusTaskTerm) {
  const VectorXd k = circle_gains();
  const double k1 = k(0), k2 = k(1), k3 = k(2), k4 = k(3), k5 = k(4), lambda = 0.37;
  // D4 = s^4 + k5 s^3 + k5k4 s^2 + k5k4k3 s + k5k4k3k2; D5 = s D4 + k1 lambda k5k4k3k2.
  VectorXd expected(6);
  expected << 1, k5, k5 * k4, k5 * k4 * k3, k5 * k4 * k3 * k2, k1 * lambda * k5 * k4 * k3 * k2;
  const VectorXd p = rrnn::characteristic_polynomial(k, lambda);
  ASSERT_EQ(p.size(), 6);
  for (int j = 0; j < 6; ++j) EXPECT_DOUBLE_EQ(p(j), expected(j)) << "coefficient " << j;
}

TEST(CharacteristicPolynomial, MatchesClosedLoopEigenvaluesForRandomGains) {
  std::mt19937 rng(20220517);
  std::uniform_real_distribution<double> lam(0.0, 1.0);
  for (int n = 1; n <= 8; ++n)
    for (int trial = 0; trial < 20; ++trial) {
      const VectorXd k = random_gains(rng, n);
      const double lambda = lam(rng);
      const VectorXd p_raw = rrnn::characteristic_polynomial(k, lambda);
      const Eigen::MatrixXd a = rrnn::continuous_closed_loop(k, lambda);
      ASSERT_EQ(a.rows(), n);
      // Compared in the time unit tau: coefficients p_j tau^j, eigenvalues mu tau.
      const double tau = time_unit(p_raw);
      VectorXd p = p_raw;
      for (int j = 0; j <= n; ++j) p(j) *= std::pow(tau, j);
      const Eigen::VectorXcd mu = eigenvalues(rescaled(a, tau, true));
      // Every eigenvalue of A + B L is a root of D_N, up to a perturbation of the (O(1))
      // coefficients of the size of the eigensolver's rounding.
      for (int i = 0; i < n; ++i) {
        std::complex<double> value = 0;
        for (int j = 0; j <= n; ++j) value = value * mu(i) + p(j);
        EXPECT_LE(std::abs(value), 1e-12 * std::pow(1 + std::abs(mu(i)), n))
            << "N " << n << " trial " << trial;
      }
      // And the polynomial rebuilt from those eigenvalues has D_N's coefficients (all <= 1).
      Eigen::VectorXcd q = Eigen::VectorXcd::Zero(n + 1);
      q(0) = 1;
      for (int i = 0; i < n; ++i)
        for (int j = i + 1; j >= 1; --j) q(j) -= mu(i) * q(j - 1);
      for (int j = 0; j <= n; ++j)
        EXPECT_NEAR(q(j).real(), p(j), 1e-10) << "N " << n << " coefficient " << j;
    }
}

TEST(ClosedLoop, DiscreteIsExactZeroOrderHoldOfContinuous) {
  std::mt19937 rng(7);
  for (int n = 1; n <= 8; ++n) {
    const VectorXd k = random_gains(rng, n);
    const double dt = 2e-3, lambda = 0.6;
    const Eigen::MatrixXd acl = rrnn::continuous_closed_loop(k, lambda);
    Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
    for (int i = 0; i + 1 < n; ++i) a(i, i + 1) = 1;
    const Eigen::RowVectorXd l = acl.row(n - 1) - a.row(n - 1);
    // The chain is nilpotent, so exp(A dt) and its integral are finite sums.
    Eigen::MatrixXd phi = Eigen::MatrixXd::Zero(n, n), power = Eigen::MatrixXd::Identity(n, n);
    Eigen::VectorXd b = Eigen::VectorXd::Zero(n), gamma = Eigen::VectorXd::Zero(n);
    b(n - 1) = 1;
    double factorial = 1;
    for (int m = 0; m <= n; ++m) {
      if (m > 0) factorial *= m;
      phi += power * std::pow(dt, m) / factorial;
      gamma += power * b * std::pow(dt, m + 1) / (factorial * (m + 1));
      power = power * a;
    }
    const Eigen::MatrixXd expected = phi + gamma * l;
    const Eigen::MatrixXd got = rrnn::discrete_closed_loop(k, dt, lambda);
    ASSERT_EQ(got.rows(), n);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < n; ++j)
        EXPECT_NEAR(got(i, j), expected(i, j), 1e-12 * (1 + std::abs(expected(i, j))))
            << "N " << n << " (" << i << "," << j << ")";
  }
}

TEST(ClosedLoop, OneOrderIsScalar) {
  VectorXd k(1);
  k << 40;
  EXPECT_DOUBLE_EQ(rrnn::continuous_closed_loop(k, 0.5)(0, 0), -20);
  EXPECT_DOUBLE_EQ(rrnn::discrete_closed_loop(k, 0.01, 0.5)(0, 0), 1 - 0.2);
}

TEST(ClosedLoop, ValidatesArguments) {
  const VectorXd k = circle_gains();
  EXPECT_NE(thrown([&] { rrnn::continuous_closed_loop(k, -1); }).find("lambda -1"),
            std::string::npos);
  EXPECT_NE(thrown([&] { rrnn::discrete_closed_loop(k, 0, 1); }).find("dt_s 0 s"),
            std::string::npos);
  EXPECT_NO_THROW(rrnn::characteristic_polynomial(k, 0));
  EXPECT_FALSE(thrown([&] { rrnn::characteristic_polynomial(VectorXd(0), 1); }).empty());
}

// ---------------------------------------------------------------------------------------- Routh

int rhp_by_eigenvalues(const VectorXd& p, bool* ambiguous) {
  const Eigen::VectorXcd r = roots(p);
  int count = 0;
  *ambiguous = false;
  for (int i = 0; i < r.size(); ++i) {
    if (std::abs(r(i).real()) < 1e-6 * std::abs(r(i))) *ambiguous = true;
    if (r(i).real() > 0) ++count;
  }
  return count;
}

TEST(Routh, CountsRightHalfPlaneRootsOfRandomPolynomials) {
  std::mt19937 rng(12345);
  std::normal_distribution<double> coef(0.0, 1.0);
  std::uniform_real_distribution<double> magnitude(-3.0, 3.0);
  int checked = 0;
  for (int n = 1; n <= 8; ++n)
    for (int trial = 0; trial < 200; ++trial) {
      VectorXd p(n + 1);
      for (int j = 0; j <= n; ++j) p(j) = coef(rng) * std::pow(10.0, magnitude(rng));
      bool ambiguous = false;
      const int expected = rhp_by_eigenvalues(p, &ambiguous);
      if (ambiguous) continue;
      ++checked;
      EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(p), expected) << "N " << n << " trial " << trial;
    }
  EXPECT_GT(checked, 1500);
  // Polynomials with all-positive coefficients are the interesting (stable or not) case.
  for (int n = 1; n <= 8; ++n)
    for (int trial = 0; trial < 200; ++trial) {
      VectorXd p(n + 1);
      for (int j = 0; j <= n; ++j) p(j) = std::pow(10.0, magnitude(rng));
      bool ambiguous = false;
      const int expected = rhp_by_eigenvalues(p, &ambiguous);
      if (!ambiguous) {
        EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(p), expected) << "N " << n << " trial " << trial;
      }
    }
}

TEST(Routh, SpecialCases) {
  auto poly = [](std::initializer_list<double> c) {
    VectorXd p(static_cast<Eigen::Index>(c.size()));
    Eigen::Index i = 0;
    for (double v : c) p(i++) = v;
    return p;
  };
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({3})), 0);
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 2})), 0);
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, -2})), 1);
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({-1, 2})), 1);  // sign of the leading term
  // Zero first-column entry, epsilon method: textbook case with 2 RHP roots.
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 2, 2, 4, 11, 10})), 2);
  // Zero rows (roots symmetric about the origin); imaginary-axis roots are not counted.
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 0, 1})), 0);             // +-j
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 1, 1, 1})), 0);          // -1, +-j
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 0, 0, 0, -1})), 1);      // +-1, +-j
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 7, 6, 42, 8, 56})), 0);  // -7, +-j2, +-j sqrt2
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 0, -1, 0})), 1);         // 0, +-1
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 1, 0})), 0);             // 0, -1
  // Huge coefficients (the paper's square gains reach 1e23) are rescaled, not overflowed.
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(poly({1, 3e60, 3e120, 1e180})), 0);  // (s + 1e60)^3

  EXPECT_FALSE(thrown([&] { rrnn::routh_hurwitz_rhp_roots(VectorXd(0)); }).empty());
  const std::string lead = thrown([&] { rrnn::routh_hurwitz_rhp_roots(poly({0, 1, 2})); });
  EXPECT_NE(lead.find("leading coefficient"), std::string::npos) << lead;
  const std::string nan = thrown([&] { rrnn::routh_hurwitz_rhp_roots(poly({1, std::nan("")})); });
  EXPECT_NE(nan.find("coefficient 1"), std::string::npos) << nan;
}

// ------------------------------------------------------------------------------ the paper's gains

TEST(PaperGains, CircleInnerLoopFailsRouthConditionAWithEquality) {
  const VectorXd k = circle_gains();
  // D4 Hurwitz needs (a) k5 > k3 and (b) k4 (k5 - k3) > k5 k2: here k5 - k3 is exactly 0, the
  // s^2 row of the Routh array starts with 0 and the epsilon method finds the unstable pair.
  EXPECT_EQ(k(4) - k(2), 0.0);
  const VectorXd d4 = rrnn::characteristic_polynomial(k, 0).head(5);
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(d4), 2);
  EXPECT_EQ(rrnn::routh_hurwitz_rhp_roots(rrnn::characteristic_polynomial(k, 0.72)), 2);
}

TEST(PaperGains, CircleIsUnstable) {
  const rrnn::GainReport r = rrnn::check_gains(circle_gains(), 1e-3, 0.72);
  EXPECT_FALSE(r.continuous_stable);
  EXPECT_FALSE(r.discrete_stable);
  EXPECT_FALSE(r.stable());
  EXPECT_EQ(r.orders, 5);
  EXPECT_NEAR(r.max_real_part, 3376, 0.02 * 3376);   // measured +3378.2 1/s at lambda 0.72
  EXPECT_NEAR(r.inner_max_real_part, 3376.19, 0.5);  // +3376: the inner loop (method.md §6.2)
  EXPECT_DOUBLE_EQ(r.worst_lambda, 0.72);
  EXPECT_EQ(r.routh_sign_changes, 2);
  EXPECT_GT(r.spectral_radius, 1);
  EXPECT_NE(r.to_string().find("UNSTABLE"), std::string::npos) << r.to_string();
}

TEST(PaperGains, CircleIsUnstableAtEveryStepSize) {
  // Gains fixed, so the continuous pair at +3376 1/s shows up as |z| ~ exp(3376 dt) > 1 at
  // small steps and as a far larger radius once kN dt > 1.
  for (double dt : {1e-3, 1e-4, 1e-5, 1e-6}) {
    const rrnn::GainReport r = rrnn::check_gains(circle_gains(), dt, 0.72, 16);
    EXPECT_FALSE(r.discrete_stable) << "dt " << dt;
    EXPECT_GT(r.spectral_radius, 1.0) << "dt " << dt;
  }
}

TEST(PaperGains, SquareIsUnstable) {
  const rrnn::GainReport r = rrnn::check_gains(square_gains(), 1e-3, 0.72);
  EXPECT_FALSE(r.continuous_stable);
  EXPECT_FALSE(r.discrete_stable);
  EXPECT_NEAR(r.max_real_part, 9218, 0.02 * 9218);  // measured +9218.3 1/s
  EXPECT_EQ(r.routh_sign_changes, 2);

  // Reading the paper's k3..k6 as k2..k5 (docs/method.md §6.2: inner loop +28 005 1/s).
  VectorXd shifted(5);
  shifted << 100, 1.5e5, 2e5, 2.5e5, 3e5;
  EXPECT_NEAR(rrnn::check_gains(shifted, 1e-3, 0.72).max_real_part, 28005, 0.02 * 28005);
}

// ------------------------------------------------------------------------ time-scale separation

TEST(DesignedGains, RatioTwoAndOneAndAHalfAreStable) {
  for (double ratio : {2.0, 1.5}) {
    const VectorXd k = rrnn::design_gains(5, 1e-3, ratio, kLambdaMax);
    const rrnn::GainReport r = rrnn::check_gains(k, 1e-3, kLambdaMax);
    EXPECT_TRUE(r.continuous_stable) << r.to_string();
    EXPECT_TRUE(r.discrete_stable) << r.to_string();
    EXPECT_TRUE(r.stable());
    EXPECT_LT(r.max_real_part, 0);
    EXPECT_LT(r.inner_max_real_part, 0);
    EXPECT_LT(r.spectral_radius, 1);
    EXPECT_LT(r.inner_spectral_radius, 1);
    EXPECT_EQ(r.routh_sign_changes, 0);
    EXPECT_NE(r.to_string().find("stable."), std::string::npos) << r.to_string();
  }
  // The slowest mode is the task loop at the smallest grid lambda (lambda_max / 64), which the
  // fast levels follow almost statically: z ~ 1 - k1 lambda dt, to a few per cent.
  for (double ratio : {2.0, 1.5}) {
    const Eigen::VectorXd k = rrnn::design_gains(5, 1e-3, ratio, kLambdaMax);
    const rrnn::GainReport r = rrnn::check_gains(k, 1e-3, kLambdaMax);
    const double slow = k(0) * (kLambdaMax / 64) * 1e-3;
    EXPECT_NEAR(1.0 - r.spectral_radius, slow, 0.05 * slow) << "ratio " << ratio;
  }
}

TEST(DesignedGains, RatioOnePointTwoIsUnstable) {
  const rrnn::GainReport r =
      rrnn::check_gains(rrnn::design_gains(5, 1e-3, 1.2, kLambdaMax), 1e-3, kLambdaMax);
  EXPECT_FALSE(r.continuous_stable);
  EXPECT_FALSE(r.discrete_stable);
  EXPECT_GT(r.max_real_part, 0.0);
  EXPECT_GT(r.spectral_radius, 1.0);
  EXPECT_EQ(r.routh_sign_changes, 2);
  // The reported real part is that of the roots of D_5 at the worst lambda, built here from the
  // gains directly and solved as a companion matrix in s / k5, where its entries are O(1) (the
  // unscaled closed-loop matrix spans 1..1e14 and Eigen's solver, which does not balance, is off
  // by 50 % on it).
  const Eigen::VectorXd k = rrnn::design_gains(5, 1e-3, 1.2, kLambdaMax);
  const double c[6] = {1,
                       k(4),
                       k(4) * k(3),
                       k(4) * k(3) * k(2),
                       k(4) * k(3) * k(2) * k(1),
                       k(4) * k(3) * k(2) * k(1) * k(0) * r.worst_lambda};
  const double rho = k(4);
  Eigen::Matrix<double, 5, 5> companion = Eigen::Matrix<double, 5, 5>::Zero();
  for (int i = 0; i < 5; ++i) companion(0, i) = -c[i + 1] / std::pow(rho, i + 1);
  for (int i = 1; i < 5; ++i) companion(i, i - 1) = 1.0;
  const double re = rho * companion.eigenvalues().real().maxCoeff();
  EXPECT_NEAR(r.max_real_part, re, 1e-6 * r.max_real_part);
}

TEST(DesignedGains, SqrtTwoIsTheThresholdForFourOrdersOnly) {
  // N = 4, constant ratio rho: condition (b) becomes rho^2 - 1 > 1, i.e. rho > sqrt(2).
  EXPECT_FALSE(rrnn::check_gains(rrnn::design_gains(4, 1e-3, 1.41, kLambdaMax), 1e-3, kLambdaMax)
                   .continuous_stable);
  EXPECT_TRUE(rrnn::check_gains(rrnn::design_gains(4, 1e-3, 1.42, kLambdaMax), 1e-3, kLambdaMax)
                  .continuous_stable);
  // N = 5 needs rho > ~1.4656: sqrt(2) < 1.45 is still unstable in continuous time, while the
  // zero-order-hold loop at kN dt = 1 is stable there; both agree again from 1.47.
  const rrnn::GainReport r145 =
      rrnn::check_gains(rrnn::design_gains(5, 1e-3, 1.45, kLambdaMax), 1e-3, kLambdaMax);
  EXPECT_FALSE(r145.continuous_stable);
  EXPECT_NEAR(r145.max_real_part, 11.15, 0.05);
  EXPECT_TRUE(r145.discrete_stable);
  EXPECT_FALSE(r145.stable());
  EXPECT_FALSE(rrnn::check_gains(rrnn::design_gains(5, 1e-3, 1.46, kLambdaMax), 1e-3, kLambdaMax)
                   .continuous_stable);
  EXPECT_TRUE(
      rrnn::check_gains(rrnn::design_gains(5, 1e-3, 1.47, kLambdaMax), 1e-3, kLambdaMax).stable());
}

TEST(DesignedGains, RatioTwoIsStableForEveryOrder) {
  for (int n = 1; n <= 8; ++n)
    for (double dt : {1e-3, 1e-2}) {
      const rrnn::GainReport r =
          rrnn::check_gains(rrnn::design_gains(n, dt, 2.0, kLambdaMax), dt, kLambdaMax);
      EXPECT_TRUE(r.stable()) << "N " << n << ": " << r.to_string();
    }
}

TEST(DesignedGains, OnlyKDtMattersForTheDiscreteLoop) {
  const rrnn::GainReport a =
      rrnn::check_gains(rrnn::design_gains(5, 1e-3, 1.5, kLambdaMax), 1e-3, kLambdaMax);
  const rrnn::GainReport b =
      rrnn::check_gains(rrnn::design_gains(5, 1e-5, 1.5, kLambdaMax), 1e-5, kLambdaMax);
  EXPECT_NEAR(a.spectral_radius, b.spectral_radius, 1e-12);
  EXPECT_NEAR(b.max_real_part, 100 * a.max_real_part, 1e-6 * std::abs(b.max_real_part));
}

// ----------------------------------------------------------------------------------- check_gains

TEST(CheckGains, AgreesWithTheExposedMatrices) {
  std::mt19937 rng(99);
  int stable = 0, unstable = 0;
  for (int n = 1; n <= 8; ++n)
    for (int trial = 0; trial < 10; ++trial) {
      const VectorXd k = random_gains(rng, n);
      const double dt = 0.5 / k(n - 1);                             // kN dt = 0.5
      const rrnn::GainReport r = rrnn::check_gains(k, dt, 0.8, 1);  // one point: lambda = 0.8
      const double tau = time_unit(rrnn::characteristic_polynomial(k, 0.8));
      const Eigen::VectorXcd mu =
          eigenvalues(rescaled(rrnn::continuous_closed_loop(k, 0.8), tau, true)) / tau;
      const double re = mu.real().maxCoeff(), size = mu.cwiseAbs().maxCoeff();
      EXPECT_NEAR(r.max_real_part, re, 1e-9 * size) << "N " << n;
      const Eigen::VectorXcd z =
          eigenvalues(rescaled(rrnn::discrete_closed_loop(k, dt, 0.8), dt, false));
      EXPECT_NEAR(r.spectral_radius, z.cwiseAbs().maxCoeff(), 1e-9) << "N " << n;
      // Routh and the roots tell the same story.
      EXPECT_EQ(r.continuous_stable, r.max_real_part < 0 && r.inner_max_real_part < 0)
          << r.to_string();
      EXPECT_EQ(r.routh_sign_changes > 0, r.max_real_part > 0) << r.to_string();
      ++(r.continuous_stable ? stable : unstable);
    }
  EXPECT_GT(stable, 10);  // the random sets cover both outcomes
  EXPECT_GT(unstable, 10);
}

TEST(CheckGains, SlowLoopsAtSmallStepsStayDistinguishableFromOne) {
  // k·dt ~ 1e-5: every z lies within ~1e-7 of 1. Computed from Φ + ΓL directly, rounding of
  // 1 + (small) and the companion-like conditioning (eps^(1/N)) read this stable set as 1.00005.
  Eigen::VectorXd k(5);
  k << 1, 2, 4, 8, 16;
  const double dt = 1e-5;
  const rrnn::GainReport r = rrnn::check_gains(k, dt, 0.905);
  EXPECT_TRUE(r.continuous_stable);
  EXPECT_TRUE(r.discrete_stable) << r.to_string();
  ASSERT_LT(r.max_real_part, 0.0);
  // For s·dt ≪ 1 the slowest discrete mode is z ≈ exp(s dt).
  EXPECT_NEAR(r.spectral_radius, std::exp(r.max_real_part * dt), 1e-9) << r.to_string();
}

TEST(CheckGains, OneOrderHasNoInnerLoop) {
  VectorXd k(1);
  k << 500;
  const rrnn::GainReport r = rrnn::check_gains(k, 1e-3, 2.0, 8);
  EXPECT_TRUE(r.stable());
  EXPECT_EQ(r.inner_max_real_part, -std::numeric_limits<double>::infinity());
  EXPECT_EQ(r.inner_spectral_radius, 0);
  EXPECT_DOUBLE_EQ(r.max_real_part, -500 * 2.0 / 8);  // slowest at the first grid point
  EXPECT_DOUBLE_EQ(r.spectral_radius, 1 - 500 * 0.25 * 1e-3);
  // k1 lambda dt = 2.5 > 2: the Euler-like scalar step overshoots.
  EXPECT_FALSE(rrnn::check_gains(k, 1e-3 * 10, 0.5, 8).discrete_stable);
}

TEST(CheckGains, ValidatesArguments) {
  const VectorXd k = circle_gains();
  VectorXd bad = k;
  bad(2) = -5;
  const std::string m = thrown([&] { rrnn::check_gains(bad, 1e-3, 1); });
  EXPECT_NE(m.find("k3 (index 2) is -5"), std::string::npos) << m;
  bad(2) = 0;
  EXPECT_NE(thrown([&] { rrnn::check_gains(bad, 1e-3, 1); }).find("k3 (index 2) is 0"),
            std::string::npos);
  bad(2) = std::nan("");
  EXPECT_NE(thrown([&] { rrnn::check_gains(bad, 1e-3, 1); }).find("k3 (index 2) is nan"),
            std::string::npos);
  const std::string m9 = thrown([] { rrnn::check_gains(VectorXd::Ones(9), 1e-3, 1); });
  EXPECT_NE(m9.find("orders 9"), std::string::npos) << m9;
  const std::string m0 = thrown([] { rrnn::check_gains(VectorXd(0), 1e-3, 1); });
  EXPECT_NE(m0.find("orders 0"), std::string::npos) << m0;
  EXPECT_NE(thrown([&] { rrnn::check_gains(k, 0, 1); }).find("dt_s 0 s"), std::string::npos);
  EXPECT_NE(thrown([&] { rrnn::check_gains(k, 1e-3, -1); }).find("lambda_max -1"),
            std::string::npos);
  EXPECT_NE(thrown([&] { rrnn::check_gains(k, 1e-3, 1, 0); }).find("grid 0"), std::string::npos);
  for (int n = 1; n <= 8; ++n) EXPECT_NO_THROW(rrnn::check_gains(VectorXd::Ones(n), 1e-3, 1, 4));
}

// ------------------------------------------------------------------------------- pole placement

double binomial(int n, int m) {
  double c = 1;
  for (int i = 1; i <= m; ++i) c = c * (n - m + i) / i;
  return c;
}

TEST(PolePlacement, FiveOrdersArePOverFiveToFiveP) {
  const double p = 1.7;
  const VectorXd k = rrnn::pole_placement_gains(5, p);
  ASSERT_EQ(k.size(), 5);
  EXPECT_DOUBLE_EQ(k(0), p / 5);
  EXPECT_DOUBLE_EQ(k(1), p / 2);
  EXPECT_DOUBLE_EQ(k(2), p);
  EXPECT_DOUBLE_EQ(k(3), 2 * p);
  EXPECT_DOUBLE_EQ(k(4), 5 * p);
  for (int n = 1; n <= 8; ++n) {
    const VectorXd kn = rrnn::pole_placement_gains(n, p);
    EXPECT_NEAR(kn.prod(), std::pow(p, n), 1e-13 * std::pow(p, n)) << "N = " << n;
  }
}

TEST(PolePlacement, JointPolynomialIsBinomialOfSPlusP) {
  for (double p : {0.3, 1.0, 4.5}) {
    for (int n = 1; n <= 8; ++n) {
      const VectorXd poly = rrnn::joint_characteristic_polynomial(rrnn::pole_placement_gains(n, p));
      ASSERT_EQ(poly.size(), n + 1);
      for (int m = 0; m <= n; ++m) {
        const double expected = binomial(n, m) * std::pow(p, m);  // coefficient of s^(N-m)
        EXPECT_LE(std::abs(poly(m) - expected), 1e-12 * expected)
            << "N = " << n << ", p = " << p << ", s^" << n - m;
      }
    }
  }
}

TEST(PolePlacement, JointPolynomialIsTheCascadeWithUnitTaskGain) {
  // The joint-space first stage is the task-space one with k1 lambda replaced by k1, so the two
  // polynomials agree at lambda = 1 for any gains, and both match the cascade's own matrix.
  std::mt19937 rng(11);
  for (int n = 1; n <= 8; ++n) {
    const VectorXd k = random_gains(rng, n);
    const VectorXd joint = rrnn::joint_characteristic_polynomial(k);
    const VectorXd task = rrnn::characteristic_polynomial(k, 1.0);
    ASSERT_EQ(joint.size(), task.size());
    for (int m = 0; m <= n; ++m) EXPECT_LE(std::abs(joint(m) - task(m)), 1e-14 * task(m));
  }
}

TEST(PolePlacement, ValidatesArguments) {
  EXPECT_NE(thrown([] { rrnn::pole_placement_gains(0, 1.0); }).find("orders 0"), std::string::npos);
  EXPECT_NE(thrown([] { rrnn::pole_placement_gains(9, 1.0); }).find("orders 9"), std::string::npos);
  EXPECT_NE(thrown([] { rrnn::pole_placement_gains(5, -1.0); }).find("pole p -1 1/s"),
            std::string::npos);
  EXPECT_NE(thrown([] { rrnn::pole_placement_gains(5, std::nan("")); }).find("pole p nan"),
            std::string::npos);
  VectorXd bad = VectorXd::Ones(3);
  bad(1) = 0;
  EXPECT_NE(thrown([&] { rrnn::joint_characteristic_polynomial(bad); }).find("k2 (index 1) is 0"),
            std::string::npos);
}

TEST(PoleResponsePeaks, FiveOrdersMatchTheDesignNote) {
  // docs/method.md §11 (item 3) quotes c = (0.195, 0.090, 0.077, 0.132, 1) to 3 decimals.
  const VectorXd c = rrnn::pole_response_peaks(5);
  ASSERT_EQ(c.size(), 5);
  const double quoted[5] = {0.195, 0.090, 0.077, 0.132, 1.000};
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(c(k), quoted[k], 5e-4) << "order " << k + 1;
}

TEST(PoleResponsePeaks, FirstAndTopOrderInClosedForm) {
  // e'(t) = -e0 p (pt)^(N-1) exp(-pt) / (N-1)!, largest at pt = N - 1; e^(N)(0) = -p^N e0.
  for (int n = 1; n <= 8; ++n) {
    const VectorXd c = rrnn::pole_response_peaks(n);
    const int m = n - 1;
    double fact = 1;
    for (int i = 2; i <= m; ++i) fact *= i;
    const double c1 = (m == 0 ? 1.0 : std::pow(m, m)) * std::exp(-m) / fact;
    EXPECT_NEAR(c(0), c1, 1e-13) << "N = " << n;
    EXPECT_NEAR(c(n - 1), 1.0, 1e-13) << "N = " << n;
  }
}

TEST(PoleResponsePeaks, MatchASimulatedCascade) {
  // The response of the pole-placed cascade's own matrix (A x with x = (e, e', ..., e^(N-1)),
  // e^(N) = A.row(N-1) x), integrated by RK4 at p h = 2e-4 from rest at e0. The sampled maximum
  // of a smooth peak differs from the true one by ~ (p h)^2 relative at most, RK4 by (p h)^4.
  const double p = 2.0, e0 = 0.1;
  for (int n : {2, 3, 5, 8}) {
    const VectorXd c = rrnn::pole_response_peaks(n);
    const Eigen::MatrixXd a = rrnn::continuous_closed_loop(rrnn::pole_placement_gains(n, p), 1.0);
    VectorXd x = VectorXd::Zero(n);
    x(0) = e0;
    VectorXd peak = VectorXd::Zero(n);
    const double h = 2e-4 / p;
    for (int step = 0; step * h * p < 8.0 * n + 30; ++step) {
      for (int k = 1; k < n; ++k) peak(k - 1) = std::max(peak(k - 1), std::abs(x(k)));
      peak(n - 1) = std::max(peak(n - 1), std::abs(a.row(n - 1).dot(x)));
      const VectorXd k1 = a * x, k2 = a * (x + 0.5 * h * k1), k3 = a * (x + 0.5 * h * k2),
                     k4 = a * (x + h * k3);
      x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
    }
    for (int k = 1; k <= n; ++k) {
      const double predicted = c(k - 1) * std::pow(p, k) * e0;
      EXPECT_NEAR(peak(k - 1), predicted, 1e-7 * predicted) << "N = " << n << ", order " << k;
    }
  }
}

// The paper's bounds and the reference's shares of them, to 2 decimals (orders 1..5; docs/method.md
// §11, item 3, has 3).
VectorXd vec5(double a, double b, double c, double d, double e) {
  VectorXd v(5);
  v << a, b, c, d, e;
  return v;
}

TEST(ChoosePole, DesignNotePLinForCircleAndSquare) {
  const VectorXd circle_b = vec5(0.2, 0.1, 0.1, 0.2, 0.2);
  const VectorXd circle_s = vec5(0.42, 0.46, 0.27, 0.11, 0.11);
  const VectorXd square_b = vec5(0.1, 0.15, 0.2, 0.4, 0.5);
  const VectorXd square_s = vec5(0.63, 0.20, 0.15, 0.08, 0.08);
  const rrnn::PoleChoice circle = rrnn::choose_pole(circle_b, circle_s, 1e-3);
  const rrnn::PoleChoice square = rrnn::choose_pole(square_b, square_s, 1e-3);
  // The note quotes 1.12 and 1.36 with order 5 binding; shares are given to 2 decimals.
  EXPECT_NEAR(circle.p_lin, 1.12, 5e-3) << circle.to_string();
  EXPECT_NEAR(square.p_lin, 1.36, 5e-3) << square.to_string();
  for (const rrnn::PoleChoice* c : {&circle, &square}) {
    EXPECT_EQ(c->p, 1.0);  // p_max = 1 is below p_lin and 0.1/dt = 100
    EXPECT_EQ(c->binding, "p_max");
    EXPECT_EQ(c->binding_order, 0);
    EXPECT_EQ(c->lin_order, 5);
    EXPECT_DOUBLE_EQ(c->p_dt, 100.0);
    EXPECT_TRUE(c->reference_within_bounds());
    EXPECT_NE(c->to_string().find("cap p_max = 1"), std::string::npos) << c->to_string();
  }
  // Without the cap, order 5 binds and p = p_lin.
  const rrnn::PoleChoice free = rrnn::choose_pole(circle_b, circle_s, 1e-3, 0.1, 10.0);
  EXPECT_EQ(free.p, free.p_lin);
  EXPECT_EQ(free.binding, "order 5");
  EXPECT_EQ(free.binding_order, 5);
  EXPECT_NE(free.to_string().find("order 5 (crackle)"), std::string::npos) << free.to_string();
}

TEST(ChoosePole, LinearResponseAtPLinUsesExactlyTheLeftOverBound) {
  // At p_lin the binding order's peak equals the bound left by the reference; no other order
  // exceeds its own. A larger e0 scales p_lin down.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> share(0.0, 0.9), bound(-2.0, 1.0);
  for (int trial = 0; trial < 50; ++trial) {
    const int n = 1 + trial % 8;
    VectorXd b(n), s(n);
    for (int k = 0; k < n; ++k) {
      b(k) = std::pow(10.0, bound(rng));
      s(k) = share(rng);
    }
    const double e0 = 0.05;
    const rrnn::PoleChoice c = rrnn::choose_pole(b, s, 1e-6, e0, 1e6);
    ASSERT_GE(c.binding_order, 1) << c.to_string();
    const VectorXd peaks = rrnn::pole_response_peaks(n);
    for (int k = 1; k <= n; ++k) {
      const double used = peaks(k - 1) * std::pow(c.p, k) * e0, left = (1 - s(k - 1)) * b(k - 1);
      if (k == c.binding_order)
        EXPECT_NEAR(used, left, 1e-12 * left) << c.to_string();
      else
        EXPECT_LE(used, left * (1 + 1e-12)) << c.to_string();
    }
    const rrnn::PoleChoice larger = rrnn::choose_pole(b, s, 1e-6, 2 * e0, 1e6);
    EXPECT_LT(larger.p, c.p);
  }
}

TEST(ChoosePole, StepBindsAtCoarseSteps) {
  const rrnn::PoleChoice c =
      rrnn::choose_pole(vec5(1, 1, 1, 1, 1), vec5(0, 0, 0, 0, 0), 0.5, 0.1, 10.0);
  EXPECT_DOUBLE_EQ(c.p, 0.2);
  EXPECT_EQ(c.binding, "dt");
  EXPECT_NE(c.to_string().find("0.1/dt = 0.2 1/s at dt = 0.5 s"), std::string::npos)
      << c.to_string();
}

TEST(ChoosePole, UnboundedOrdersDoNotLimit) {
  const double inf = std::numeric_limits<double>::infinity();
  const rrnn::PoleChoice c = rrnn::choose_pole(vec5(inf, inf, inf, inf, inf),
                                               vec5(0.5, 0.5, 0.5, 0.5, 0.5), 1e-3, 0.1, 3.0);
  EXPECT_TRUE(std::isinf(c.p_lin));
  EXPECT_EQ(c.p, 3.0);
}

TEST(ChoosePole, ReferenceBeyondABoundIsReportedNotTurnedIntoANegativePole) {
  const rrnn::PoleChoice c = rrnn::choose_pole(vec5(0.2, 0.1, 0.1, 0.2, 0.2),
                                               vec5(0.4, 1.3, 0.2, 1.0, 0.1), 1e-3, 0.1, 10.0);
  ASSERT_EQ(c.exceeded_orders, (std::vector<int>{2, 4}));
  EXPECT_FALSE(c.reference_within_bounds());
  EXPECT_TRUE(std::isnan(c.order_limit(1)));
  EXPECT_TRUE(std::isnan(c.order_limit(3)));
  EXPECT_GT(c.p, 0);
  EXPECT_EQ(c.p_lin, std::min({c.order_limit(0), c.order_limit(2), c.order_limit(4)}));
  const std::string text = c.to_string();
  EXPECT_NE(text.find("reference alone reaches or exceeds"), std::string::npos) << text;
  EXPECT_NE(text.find("2 (acceleration, s_2 = 1.3)"), std::string::npos) << text;
  EXPECT_NE(text.find("4 (snap, s_4 = 1)"), std::string::npos) << text;
}

TEST(ChoosePole, ValidatesArguments) {
  const VectorXd b = vec5(0.2, 0.1, 0.1, 0.2, 0.2), s = vec5(0.4, 0.4, 0.2, 0.1, 0.1);
  VectorXd bad = b;
  bad(2) = -0.1;
  std::string m = thrown([&] { rrnn::choose_pole(bad, s, 1e-3); });
  EXPECT_NE(m.find("bound b_3 of order 3 (jerk) is -0.1 rad/s^3"), std::string::npos) << m;
  bad = s;
  bad(0) = -0.5;
  m = thrown([&] { rrnn::choose_pole(b, bad, 1e-3); });
  EXPECT_NE(m.find("share s_1 of order 1 (velocity) is -0.5"), std::string::npos) << m;
  m = thrown([&] { rrnn::choose_pole(b, s.head(4), 1e-3); });
  EXPECT_NE(m.find("4 shares s_k given for 5 bounds"), std::string::npos) << m;
  m = thrown([&] { rrnn::choose_pole(VectorXd::Ones(9), VectorXd::Zero(9), 1e-3); });
  EXPECT_NE(m.find("orders 9"), std::string::npos) << m;
  EXPECT_NE(thrown([&] { rrnn::choose_pole(b, s, 0); }).find("dt 0 s"), std::string::npos);
  EXPECT_NE(thrown([&] { rrnn::choose_pole(b, s, 1e-3, -1); }).find("start error e0 -1 rad"),
            std::string::npos);
  EXPECT_NE(thrown([&] { rrnn::choose_pole(b, s, 1e-3, 0.1, 0); }).find("p_max 0 1/s"),
            std::string::npos);
}

TEST(ChoosePole, FromLimitsTakesTheSmallestBoundOverJoints) {
  rrnn::Limits limits = rrnn::Limits::symmetric(3, {2, 0.2, 0.1, 0.1});
  limits.upper[2](1) = 0.05;   // joint 2, order 2: the smallest, on the upper side
  limits.lower[3](0) = -0.04;  // joint 1, order 3: the smallest, on the lower side
  VectorXd s(3);
  s << 0.1, 0.2, 0.3;
  VectorXd b(3);
  b << 0.2, 0.05, 0.04;
  const rrnn::PoleChoice from_limits = rrnn::choose_pole(limits, s, 1e-3, 0.1, 10.0);
  const rrnn::PoleChoice from_vector = rrnn::choose_pole(b, s, 1e-3, 0.1, 10.0);
  EXPECT_EQ(from_limits.bounds, b);
  EXPECT_EQ(from_limits.p, from_vector.p);
  EXPECT_EQ(from_limits.to_string(), from_vector.to_string());
  const std::string m = thrown([&] { rrnn::choose_pole(limits, VectorXd::Zero(4), 1e-3); });
  EXPECT_NE(m.find("limits have orders 0..3, the shares need bounds of orders 1..4"),
            std::string::npos)
      << m;
  // An infinite share (zero bound, moving reference) counts as exceeded.
  s(1) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(rrnn::choose_pole(b, s, 1e-3).exceeded_orders, std::vector<int>{2});
}

}  // namespace
