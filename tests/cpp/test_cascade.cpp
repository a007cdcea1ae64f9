// The cascade's building blocks and one control step: exact zero-order-hold integration of the
// chain (ZohChain<N>, N = 1..8), the θ increment and its compensated summation, make_rrnn's
// validation messages, the clamped targets under active bounds, the angle box Ω1, and step()'s
// refusal of bad input. References are computed independently here (long double where exactness
// is claimed), not taken from the library.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/robot_model.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;

using ::testing::HasSubstr;
using ::testing::Not;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kEps = std::numeric_limits<double>::epsilon();

rrnn::RrnnConfig tuned_config(int orders) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = orders;
  c.gains = rrnn::design_gains(orders, 1e-3, 2.0, lambda_max_at(theta0()));
  c.limits = box_limits(orders);
  c.dt = 1e-3;
  return c;
}

long double factorial(int m) {
  long double f = 1;
  for (int i = 2; i <= m; ++i) f *= i;
  return f;
}

long double ipow(long double x, int m) {
  long double r = 1;
  for (int i = 0; i < m; ++i) r *= x;
  return r;
}

// ---------------------------------------------------------------------------------------------
// ZohChain<N>, N = 1..8
// ---------------------------------------------------------------------------------------------

template <int N>
struct Order {
  static constexpr int value = N;
};

template <typename T>
class CascadeZohChain : public ::testing::Test {};

using AllOrders = ::testing::Types<Order<1>, Order<2>, Order<3>, Order<4>, Order<5>, Order<6>,
                                   Order<7>, Order<8>>;
TYPED_TEST_SUITE(CascadeZohChain, AllOrders);

// With u held for m steps the chain must sit exactly on the polynomial
// x_i(t) = Σ_{j≥i} x_j(0) t^(j−i)/(j−i)! + u t^(N−i)/(N−i)!.
TYPED_TEST(CascadeZohChain, ConstantInputFollowsThePolynomial) {
  constexpr int N = TypeParam::value;
  using Chain = rrnn::ZohChain<N>;
  std::mt19937_64 rng(100 + N);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (const auto& [h, steps] : std::vector<std::pair<double, int>>{{1e-3, 1000}, {0.05, 40}}) {
    const Chain chain(h);
    typename Chain::Vec x0;
    for (int i = 0; i < N; ++i) x0(i) = uni(rng);
    const double u = uni(rng);
    typename Chain::Vec x = x0;
    for (int m = 0; m < steps; ++m) x = chain.phi * x + chain.gamma * u;
    const long double t = static_cast<long double>(h) * steps;
    for (int i = 0; i < N; ++i) {
      long double exact = 0, scale = 0;
      for (int j = i; j < N; ++j) {
        const long double term = x0(j) * ipow(t, j - i) / factorial(j - i);
        exact += term;
        scale += std::fabs(term);
      }
      const long double top = u * ipow(t, N - i) / factorial(N - i);
      exact += top;
      scale += std::fabs(top);
      EXPECT_LE(std::fabs(x(i) - exact), 1e-12L * scale)
          << "N = " << N << ", h = " << h << ", state " << i << ": " << x(i) << " vs exact "
          << static_cast<double>(exact);
    }
  }
}

// With a fresh u every step the states stay consistent derivatives of one piecewise polynomial:
// x_i(t+h) − x_i(t) = ∫_t^{t+h} x_(i+1), the integral taken in closed form over the polynomial
// piece; and the end state equals the convolution formula over every piece.
TYPED_TEST(CascadeZohChain, PiecewiseConstantInputGivesConsistentDerivatives) {
  constexpr int N = TypeParam::value;
  using Chain = rrnn::ZohChain<N>;
  std::mt19937_64 rng(200 + N);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double h = 1e-2;
  const int steps = 200;
  const Chain chain(h);
  typename Chain::Vec x0;
  for (int i = 0; i < N; ++i) x0(i) = uni(rng);
  std::vector<double> us(steps);
  for (double& u : us) u = uni(rng);

  typename Chain::Vec x = x0;
  double worst = 0;  // worst error of a step, in units of its own rounding scale
  for (int m = 0; m < steps; ++m) {
    const double u = us[m];
    const typename Chain::Vec y = chain.phi * x + chain.gamma * u;
    for (int i = 0; i < N; ++i) {
      // ∫_0^h x_(i+1)(s) ds, x_(i+1)(s) = Σ_{j>i} x_j s^(j−i−1)/(j−i−1)! + u s^(N−i−1)/(N−i−1)!
      long double integral = 0, scale = std::fabs(static_cast<long double>(x(i)));
      for (int j = i + 1; j < N; ++j) {
        const long double term = x(j) * ipow(h, j - i) / factorial(j - i);
        integral += term;
        scale += std::fabs(term);
      }
      const long double top = u * ipow(h, N - i) / factorial(N - i);
      integral += top;
      scale += std::fabs(top);
      const long double diff = static_cast<long double>(y(i)) - x(i);
      worst = std::max(worst, static_cast<double>(std::fabs(diff - integral) / (kEps * scale)));
    }
    x = y;
  }
  EXPECT_LE(worst, 8.0) << "N = " << N << ": a step's Δx_i differs from ∫x_(i+1) by more than "
                        << "8 ulp of its scale";

  // End state by superposition: x_i(T) = Σ_j x_j(0) T^(j−i)/(j−i)! +
  //   Σ_m u_m [(T − t_m)^(N−i) − (T − t_(m+1))^(N−i)] / (N−i)!.
  const long double T = static_cast<long double>(h) * steps;
  for (int i = 0; i < N; ++i) {
    long double exact = 0, scale = 0;
    for (int j = i; j < N; ++j) {
      const long double term = x0(j) * ipow(T, j - i) / factorial(j - i);
      exact += term;
      scale += std::fabs(term);
    }
    for (int m = 0; m < steps; ++m) {
      const long double a = T - static_cast<long double>(h) * m;
      const long double b = T - static_cast<long double>(h) * (m + 1);
      const long double term = us[m] * (ipow(a, N - i) - ipow(b, N - i)) / factorial(N - i);
      exact += term;
      scale += std::fabs(term);
    }
    EXPECT_LE(std::fabs(x(i) - exact), 1e-12L * scale)
        << "N = " << N << ", state " << i << " after " << steps << " pieces";
  }
}

// increment() is (Φx + Γu)_0 − x_0 up to rounding, and does not read x_0 at all.
TYPED_TEST(CascadeZohChain, IncrementIsTheStepOfThetaWithoutTheta) {
  constexpr int N = TypeParam::value;
  using Chain = rrnn::ZohChain<N>;
  std::mt19937_64 rng(300 + N);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const Chain chain(1e-3);
  for (int trial = 0; trial < 100; ++trial) {
    typename Chain::Vec x;
    for (int i = 0; i < N; ++i) x(i) = uni(rng);
    const double u = uni(rng);
    x(0) = 0.0;
    const double inc = chain.increment(x, u);
    const double via_state = (chain.phi * x + chain.gamma * u)(0) - x(0);
    long double exact = 0, scale = 0;
    for (int j = 1; j < N; ++j) {
      exact += static_cast<long double>(chain.phi(0, j)) * x(j);
      scale += std::fabs(static_cast<long double>(chain.phi(0, j)) * x(j));
    }
    exact += static_cast<long double>(chain.gamma(0)) * u;
    scale += std::fabs(static_cast<long double>(chain.gamma(0)) * u);
    EXPECT_LE(std::fabs(inc - via_state), 4 * kEps * scale) << "trial " << trial;
    EXPECT_LE(std::fabs(inc - exact), 4 * kEps * scale) << "trial " << trial;

    // θ = 1e6: the increment must be bit-identical (it is formed without θ), while the
    // difference of two states near 1e6 only resolves multiples of ulp(1e6) ≈ 1.2e-10.
    for (double big : {1e6, -3.5e4, 1e12}) {
      typename Chain::Vec xb = x;
      xb(0) = big;
      EXPECT_EQ(chain.increment(xb, u), inc) << "θ = " << big << " changed the increment";
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Compensated summation of θ inside Cascade::step
// ---------------------------------------------------------------------------------------------

// θ = 1e6 rad on every joint and a velocity box of ±1e-7 rad/s at dt = 1 ms: each increment is
// ≈ 1e-10 rad, just below ulp(1e6) ≈ 1.16e-10, so plain θ += δ rounds every step. The
// controller's compensated θ must stay within one ulp of θ0 + Σδ (Σδ summed exactly in long
// double), where plain summation drifts by hundreds of ulp.
void check_compensated_theta(int orders) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = orders;
  c.gains = rrnn::design_gains(orders, 1e-3, 2.0, lambda_max_at(theta0()));
  std::vector<double> b(orders + 1, kInf);
  b[1] = 1e-7;
  c.limits = rrnn::Limits::symmetric(7, b);
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  const Eigen::VectorXd q0 = Eigen::VectorXd::Constant(7, 1e6);
  rrnn::JointState s = ctl->initial_state(q0);
  rrnn::StepOutput out = ctl->make_output();
  rrnn::TaskReference ref;
  ref.position = tip_at(q0) + Eigen::Vector3d(0.3, 0.3, 0.3);  // far: the velocity box saturates

  const int steps = 10000;
  std::vector<long double> sum(7, 0.0L);
  std::vector<double> plain(q0.data(), q0.data() + 7);
  for (int m = 0; m < steps; ++m) {
    ASSERT_EQ(ctl->step(ref, s, out), rrnn::Result::Working) << "step " << m;
    for (int j = 0; j < 7; ++j) {
      sum[j] += out.increment(j);
      plain[j] += out.increment(j);
    }
  }
  const double ulp = std::nextafter(1e6, kInf) - 1e6;
  double worst_plain = 0;
  int moved = 0;
  for (int j = 0; j < 7; ++j) {
    const long double exact = static_cast<long double>(q0(j)) + sum[j];
    const double err_kahan = static_cast<double>(std::fabs(s.derivatives(0, j) - exact));
    const double err_plain = static_cast<double>(std::fabs(plain[j] - exact));
    EXPECT_LE(err_kahan, ulp) << "N = " << orders << ", joint " << j + 1
                              << ": compensated θ is off the exact sum by " << err_kahan / ulp
                              << " ulp (plain summation: " << err_plain / ulp << " ulp)";
    // Compensated θ minus its residual is the exact sum to far below one ulp.
    const long double refined = static_cast<long double>(s.derivatives(0, j)) - s.compensation(j);
    EXPECT_LE(static_cast<double>(std::fabs(refined - exact)), 1e-3 * ulp) << "joint " << j + 1;
    worst_plain = std::max(worst_plain, err_plain);
    if (std::fabs(sum[j]) > 0.5e-6) ++moved;
  }
  EXPECT_GE(moved, 3) << "the scenario should move several joints at the velocity bound";
  EXPECT_GT(worst_plain, 100 * ulp) << "plain summation should have drifted; the test is moot";
}

TEST(CascadeCompensation, ThetaNearOneMillionN1) { check_compensated_theta(1); }
TEST(CascadeCompensation, ThetaNearOneMillionN5) { check_compensated_theta(5); }

// ---------------------------------------------------------------------------------------------
// make_rrnn validation
// ---------------------------------------------------------------------------------------------

TEST(CascadeValidation, RejectsOrdersOutsideOneToEight) {
  for (int orders : {0, 9, -1}) {
    rrnn::RrnnConfig c = tuned_config(5);
    c.orders = orders;
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("orders")) << msg;
    EXPECT_THAT(msg, HasSubstr("got " + std::to_string(orders))) << msg;
    EXPECT_THAT(msg, HasSubstr("1..8")) << msg;
  }
  for (int orders = 1; orders <= 8; ++orders) {
    EXPECT_NO_THROW(rrnn::make_rrnn(iiwa(), tuned_config(orders))) << "orders " << orders;
  }
}

TEST(CascadeValidation, RejectsWrongGainCount) {
  for (int count : {1, 4, 6}) {
    rrnn::RrnnConfig c = tuned_config(5);
    c.gains = Eigen::VectorXd::Constant(count, 10.0);
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("5 gains")) << msg;
    EXPECT_THAT(msg, HasSubstr("got " + std::to_string(count))) << msg;
  }
}

// No gains given: make_rrnn designs them (design_gains at the model's home λmax) and the
// controller runs exactly those.
TEST(CascadeValidation, EmptyGainsAreDesigned) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.gains.resize(0);
  c.lambda_max = 0.0;
  const rrnn::ResolvedGains r = rrnn::resolve_gains(iiwa(), c);
  EXPECT_TRUE(r.designed);
  EXPECT_DOUBLE_EQ(r.lambda_max, lambda_max_at(iiwa().home()));
  const Eigen::VectorXd expected = rrnn::design_gains(5, 1e-3, 2.0, r.lambda_max);
  EXPECT_EQ(r.gains, expected);
  EXPECT_TRUE(r.report.stable());
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  EXPECT_EQ(dynamic_cast<rrnn::Cascade<5>&>(*ctl).config().gains, expected);
}

// The stability gate lives in the cascade's construction: proven-unstable gains are refused with
// a message naming them, unless allow_unstable.
TEST(CascadeValidation, RefusesProvenUnstableGainsUnlessAllowed) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.gains = (Eigen::VectorXd(5) << 100, 1e4, 2e4, 2e4, 2e4).finished();  // the paper's circle
  const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  EXPECT_THAT(msg, HasSubstr("proven unstable")) << msg;
  EXPECT_THAT(msg, HasSubstr("[100, 10000, 20000, 20000, 20000]")) << msg;
  c.allow_unstable = true;
  EXPECT_NO_THROW(rrnn::make_rrnn(iiwa(), c));
}

TEST(CascadeValidation, RejectsNonPositiveGainNamingItsIndex) {
  const double bad[] = {0.0, -1.0, std::nan(""), kInf};
  for (int i = 0; i < 5; ++i) {
    for (double v : bad) {
      rrnn::RrnnConfig c = tuned_config(5);
      c.gains(i) = v;
      const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
      EXPECT_THAT(msg, HasSubstr("k" + std::to_string(i + 1))) << msg;
      for (int other = 1; other <= 5; ++other) {
        if (other != i + 1) {
          EXPECT_THAT(msg, Not(HasSubstr("k" + std::to_string(other) + " ")));
        }
      }
      EXPECT_THAT(msg, Not(HasSubstr("no exception")));
    }
  }
}

TEST(CascadeValidation, RejectsLimitsOfTheWrongOrderCount) {
  for (int given : {3, 6}) {  // orders 0..3 and 0..6 for N = 5
    rrnn::RrnnConfig c = tuned_config(5);
    c.limits = box_limits(given);
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("orders 0..5")) << msg;
    EXPECT_THAT(msg, HasSubstr("got " + std::to_string(given + 1))) << msg;
  }
}

TEST(CascadeValidation, RejectsLimitsOfTheWrongJointCountNamingTheOrder) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.limits.upper[3] = Eigen::VectorXd::Constant(6, 0.1);
  const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  EXPECT_THAT(msg, HasSubstr("order 3 (jerk)")) << msg;
  EXPECT_THAT(msg, HasSubstr("got 6")) << msg;
}

TEST(CascadeValidation, RejectsBadBoundNamingOrderAndJoint) {
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.limits.lower[4](2) = 0.5;  // above its upper bound 0.2 and above 0
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("order 4 (snap)")) << msg;
    EXPECT_THAT(msg, HasSubstr("joint 3")) << msg;
    EXPECT_THAT(msg, HasSubstr(iiwa().joint_names()[2])) << msg;
  }
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.limits.upper[2](6) = std::nan("");
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("order 2 (acceleration)")) << msg;
    EXPECT_THAT(msg, HasSubstr("joint 7")) << msg;
    EXPECT_THAT(msg, HasSubstr("NaN")) << msg;
  }
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.limits.upper[1](0) = -0.1;  // a velocity box without 0
    const std::string msg = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
    EXPECT_THAT(msg, HasSubstr("order 1 (velocity)")) << msg;
    EXPECT_THAT(msg, HasSubstr("joint 1")) << msg;
  }
}

// error.hpp: "Messages start with "rrnn: "" — once. make_rrnn's own messages already begin with
// "rrnn: " and rrnn::Error prepends it again.
TEST(CascadeValidation, MessagesCarryThePrefixOnce) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.orders = 9;
  const std::string orders = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  c = tuned_config(5);
  c.gains(1) = -1;
  const std::string gain = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  c = tuned_config(5);
  c.gains.resize(3);
  const std::string count = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  for (const std::string& msg : {orders, gain, count}) {
    EXPECT_THAT(msg, ::testing::StartsWith("rrnn: ")) << msg;
    EXPECT_THAT(msg, Not(HasSubstr("rrnn: rrnn:"))) << msg;
  }
}

TEST(CascadeValidation, RejectsBadStepKappaAndDamping) {
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.dt = 0;
    EXPECT_THAT(error_of([&] { rrnn::make_rrnn(iiwa(), c); }), HasSubstr("dt"));
  }
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.kappa = -1;
    EXPECT_THAT(error_of([&] { rrnn::make_rrnn(iiwa(), c); }), HasSubstr("kappa"));
  }
  {
    rrnn::RrnnConfig c = tuned_config(5);
    c.feedforward = true;
    c.damping = 0;
    EXPECT_THAT(error_of([&] { rrnn::make_rrnn(iiwa(), c); }), HasSubstr("damping"));
  }
}

// ---------------------------------------------------------------------------------------------
// One step with active bounds
// ---------------------------------------------------------------------------------------------

// The paper's eq. 5–8 written out independently: w1 = P_Ω1(−k1 Jᵀ(r − r_d)),
// w(i+1) = P_Ω(i+1)(−k(i+1)(x_i − w_i)), u = w_N. Returns u per joint and records every target.
struct ReferenceCascade {
  rrnn::RrnnConfig c;
  rrnn::Kinematics kin{iiwa()};
  rrnn::Matrix6Xd J6{6, 7};

  // targets(i − 1, j) = w_i of joint j, i = 1..N.
  Eigen::VectorXd top(const rrnn::JointState& s, const rrnn::TaskReference& ref,
                      Eigen::MatrixXd& targets, Eigen::MatrixXi& saturated) {
    const int N = c.orders;
    const Eigen::VectorXd q = s.derivatives.row(0).transpose();
    kin.jacobian(q, J6);
    Eigen::Vector3d r;
    kin.tip_position(q, r);
    const Eigen::Matrix<double, 3, Eigen::Dynamic> J = J6.topRows<3>();
    const Eigen::VectorXd drive = -c.gains(0) * (J.transpose() * (r - ref.position)).eval();
    targets.resize(N, 7);
    saturated.setZero(N, 7);
    Eigen::VectorXd u(7);
    for (int j = 0; j < 7; ++j) {
      const double a = c.limits.lower[1](j), b = c.limits.upper[1](j);
      const double x0 = s.derivatives(0, j);
      const double lo = std::clamp(c.kappa * (c.limits.lower[0](j) - x0), a, b);
      const double hi = std::clamp(c.kappa * (c.limits.upper[0](j) - x0), a, b);
      double w = std::clamp(drive(j), lo, hi);
      saturated(0, j) = w != drive(j);
      targets(0, j) = w;
      for (int i = 1; i < N; ++i) {
        const double raw = -c.gains(i) * (s.derivatives(i, j) - w);
        w = std::clamp(raw, c.limits.lower[i + 1](j), c.limits.upper[i + 1](j));
        saturated(i, j) = w != raw;
        targets(i, j) = w;
      }
      u(j) = w;
    }
    return u;
  }
};

// A far step target makes every level saturate at some point. At every step: u (row N) lies in
// the order-N box; u equals the independent cascade's u; and walking back from u through the
// unsaturated levels (w_(i−1) = x_(i−1) + w_i / k_i) every recovered target lies in its box.
void check_active_bounds(int orders) {
  rrnn::RrnnConfig c = tuned_config(orders);
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  ReferenceCascade refc{c};
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::TaskReference ref;
  ref.position = tip_at(theta0()) + Eigen::Vector3d(0.0, 0.08, -0.05);
  const int N = orders;
  const int steps = 6000;
  Eigen::MatrixXd targets;
  Eigen::MatrixXi saturated;
  Eigen::VectorXi saturated_steps = Eigen::VectorXi::Zero(N);
  double worst_u_diff = 0, worst_box = 0;
  for (int m = 0; m < steps; ++m) {
    const rrnn::JointState before = s;
    const Eigen::VectorXd u_ref = refc.top(before, ref, targets, saturated);
    ASSERT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::Working) << "step " << m;
    for (int i = 0; i < N; ++i) saturated_steps(i) += saturated.row(i).any() ? 1 : 0;
    for (int j = 0; j < 7; ++j) {
      const double u = s.derivatives(N, j);
      ASSERT_GE(u, c.limits.lower[N](j)) << "step " << m << ", joint " << j + 1;
      ASSERT_LE(u, c.limits.upper[N](j)) << "step " << m << ", joint " << j + 1;
      worst_u_diff = std::max(worst_u_diff, std::abs(u - u_ref(j)));
      // Walk back while the level above is strictly inside its box (so it was not clamped).
      double w = u;
      for (int i = N; i >= 2; --i) {
        if (!(w > c.limits.lower[i](j) && w < c.limits.upper[i](j))) break;
        const double below = before.derivatives(i - 1, j) + w / c.gains(i - 1);
        const double lo = c.limits.lower[i - 1](j), hi = c.limits.upper[i - 1](j);
        // Rounding of x + w/k: a few ulp of |x| + |w/k|.
        const double slack = 1e-12 * (std::abs(before.derivatives(i - 1, j)) + std::abs(w));
        worst_box = std::max(worst_box, std::max(lo - below, below - hi) - slack);
        w = below;
      }
    }
    for (int i = 0; i < N; ++i) {
      for (int j = 0; j < 7; ++j) {
        const double lo = i == 0 ? -kInf : c.limits.lower[i + 1](j);
        const double hi = i == 0 ? kInf : c.limits.upper[i + 1](j);
        ASSERT_TRUE(targets(i, j) >= lo && targets(i, j) <= hi);
      }
    }
  }
  // The library and the independent cascade share every clamp; unsaturated levels amplify a
  // rounding difference of the drive by at most k2·…·kN ≈ 1.5e10 × 1e-17.
  EXPECT_LE(worst_u_diff, 1e-6 * c.limits.upper[N](0)) << "N = " << N;
  EXPECT_LE(worst_box, 0.0) << "N = " << N << ": a recovered target left its box by " << worst_box;
  for (int i = 0; i < N; ++i) {
    EXPECT_GT(saturated_steps(i), 0)
        << "N = " << N << ": level " << i + 1 << " never saturated; the bounds were not active";
  }
}

TEST(CascadeStep, TopOrderAndTargetsStayInTheirBoxesN5) { check_active_bounds(5); }
TEST(CascadeStep, TopOrderAndTargetsStayInTheirBoxesN3) { check_active_bounds(3); }
TEST(CascadeStep, TopOrderAndTargetsStayInTheirBoxesN1) { check_active_bounds(1); }

// The exact zero-order hold is what the step integrates: rows 1..N−1 of the new state are
// Φx + Γu of the old one with the u the step reports, and row 0 moves by `increment`.
TEST(CascadeStep, StateAdvancesByTheZeroOrderHold) {
  rrnn::RrnnConfig c = tuned_config(5);
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  const rrnn::ZohChain<5> chain(c.dt);
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::StepOutput out = ctl->make_output();
  rrnn::TaskReference ref;
  ref.position = tip_at(theta0()) + Eigen::Vector3d(0.0, 0.02, 0.01);
  for (int m = 0; m < 500; ++m) {
    const rrnn::JointState before = s;
    ASSERT_EQ(ctl->step(ref, s, out), rrnn::Result::Working);
    for (int j = 0; j < 7; ++j) {
      const Eigen::Matrix<double, 5, 1> x = before.derivatives.col(j).head<5>();
      const double u = s.derivatives(5, j);
      const Eigen::Matrix<double, 5, 1> y = chain.phi * x + chain.gamma * u;
      for (int i = 1; i < 5; ++i) {
        ASSERT_NEAR(s.derivatives(i, j), y(i), 1e-15 + 1e-13 * std::abs(y(i)))
            << "step " << m << ", joint " << j + 1 << ", order " << i;
      }
      ASSERT_EQ(out.increment(j), chain.increment(x, u));
      ASSERT_NEAR(s.derivatives(0, j), x(0) + out.increment(j), 1e-15);  // θ = O(1) rad
    }
    // The task quantities are those at the start of the step.
    const Eigen::Vector3d r = tip_at(before.derivatives.row(0).transpose());
    ASSERT_LT((out.tip_position - r).norm(), 1e-14);
    ASSERT_LT((out.task_error - (r - ref.position)).norm(), 1e-14);
  }
}

// ---------------------------------------------------------------------------------------------
// Ω1: the angle box converted to velocities by κ
// ---------------------------------------------------------------------------------------------

// N = 1, the command is w1 itself. Joint 2 sits at 0.6 rad; with an angle box ending at 0.3 rad
// and κ = 1 the converted bound κ(0.3 − 0.6) = −0.3 lies below the velocity bound −0.2, so the
// two are disjoint and the joint must return at exactly the velocity bound, whatever the task
// asks. Just outside (box end 0.5 rad) it returns at κ·(excess) = 0.1 rad/s.
TEST(CascadeOmega1, OutsideTheAngleBoxTheJointReturnsAtTheVelocityBound) {
  for (double k1 : {1e-300, 1.0, 1e3}) {  // k1 must be > 0; 1e-300 makes the drive vanish
    for (double upper : {0.3, 0.0, 0.5}) {
      rrnn::RrnnConfig c = tuned_config(1);
      c.allow_unstable = true;  // k1 = 1e-300 leaves the θ mode marginal (radius 1)
      c.gains(0) = k1;
      c.limits.upper[0](1) = upper;
      auto ctl = rrnn::make_rrnn(iiwa(), c);
      const rrnn::JointState s = ctl->initial_state(theta0());
      // The tip itself (zero drive) and targets that pull joint 2 either way.
      const Eigen::Vector3d offsets[] = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.3, 0, -0.3),
                                         Eigen::Vector3d(-0.3, 0, 0.3)};
      for (const Eigen::Vector3d& offset : offsets) {
        rrnn::JointState st = s;
        rrnn::TaskReference ref;
        ref.position = tip_at(theta0()) + offset;
        rrnn::StepOutput out = ctl->make_output();
        ASSERT_EQ(ctl->step(ref, st, out), rrnn::Result::Working);
        const double v = st.derivatives(1, 1);
        const std::string where = "k1 = " + std::to_string(k1) + ", box end " +
                                  std::to_string(upper) + " rad, offset " +
                                  std::to_string(offset.x());
        if (upper < 0.6 - 0.2) {
          // κ(upper − θ) < −b1: Ω1 would be empty, the velocity bound wins.
          EXPECT_EQ(v, -0.2) << where;
        } else {
          // −b1 ≤ κ(upper − θ) = −0.1 < 0: back at least at κ·excess, at most at b1.
          EXPECT_GE(v, -0.2) << where;
          EXPECT_LE(v, 0.5 - 0.6 + 1e-15) << where;
          if (offset.isZero()) {
            EXPECT_NEAR(v, -0.1, 1e-15) << where;
          }
        }
        EXPECT_LT(st.derivatives(0, 1), 0.6) << "joint 2 must move back into its box; " << where;
      }
    }
  }
}

// N = 5 with the tuned gains, θ2 = 0.6 rad and its box ending at 0 rad: while θ2 is more than
// b1/κ outside, the first target is pinned at −b1 (checked against the independent cascade) and
// the joint moves back monotonically until it is inside.
TEST(CascadeOmega1, FifthOrderPinsTheFirstTargetAndMovesBack) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.limits.upper[0](1) = 0.0;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  ReferenceCascade refc{c};
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::TaskReference ref;
  ref.position = tip_at(theta0());
  Eigen::MatrixXd targets;
  Eigen::MatrixXi saturated;
  double prev = s.derivatives(0, 1), first_inside = -1, worst_u = 0;
  int pinned_steps = 0;
  for (int m = 0; m < 10000 && first_inside < 0; ++m) {
    const Eigen::VectorXd u_ref = refc.top(s, ref, targets, saturated);
    const bool far_outside = s.derivatives(0, 1) - 0.0 > 0.2 / c.kappa;
    ASSERT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::Working) << "step " << m;
    worst_u = std::max(worst_u, std::abs(s.derivatives(5, 1) - u_ref(1)));
    if (far_outside) {
      ASSERT_EQ(targets(0, 1), -0.2) << "step " << m << ": w1 of joint 2 is not the bound";
      ++pinned_steps;
    }
    const double th = s.derivatives(0, 1);
    ASSERT_LE(th, prev) << "step " << m << ": θ2 moved outward while outside";
    prev = th;
    if (th <= 0.0) first_inside = (m + 1) * c.dt;
  }
  EXPECT_LE(worst_u, 1e-6 * 0.2);
  EXPECT_GT(pinned_steps, 1000);
  EXPECT_LT(prev, 0.6 - 0.5) << "θ2 barely moved";
  // 0.6 rad at ≤ 0.2 rad/s after a ramp of ≥ 2 s (0.1 rad/s²) cannot take less than 3 s.
  EXPECT_GT(first_inside, 3.0) << "θ2 came back faster than the velocity bound allows";
  EXPECT_LT(first_inside, 10.0) << "θ2 did not come back into its box within 10 s";
}

// The honest finding (docs/method.md §9): the cascade clamps targets, not states. Pinned at −b1,
// w1 makes every inner level saturate; the integrated velocity overshoots the bound about 6×,
// and θ2 sails through its whole box and out of the other side (below −2 rad) in a relay cycle.
// This pins today's behaviour of the paper's structure; a viability filter on u would (and
// should) make this test fail.
TEST(CascadeOmega1, FifthOrderVelocityStateOvershootsItsBoundFinding) {
  rrnn::RrnnConfig c = tuned_config(5);
  c.limits.upper[0](1) = 0.0;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::TaskReference ref;
  ref.position = tip_at(theta0());
  double min_velocity = 0, min_theta = s.derivatives(0, 1);
  for (int m = 0; m < 12000; ++m) {
    ASSERT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::Working) << "step " << m;
    ASSERT_GE(s.derivatives(5, 1), -0.2);  // the top order is the one order held
    ASSERT_LE(s.derivatives(5, 1), 0.2);
    min_velocity = std::min(min_velocity, s.derivatives(1, 1));
    min_theta = std::min(min_theta, s.derivatives(0, 1));
  }
  EXPECT_LT(min_velocity, -5 * 0.2) << "the velocity state no longer overshoots: update §4";
  EXPECT_LT(min_theta, -2.0) << "θ2 no longer leaves the angle box: update docs/method.md §9";
}

// ---------------------------------------------------------------------------------------------
// step(): invalid input leaves the state untouched
// ---------------------------------------------------------------------------------------------

bool same_state(const rrnn::JointState& a, const rrnn::JointState& b) {
  auto same = [](const auto& x, const auto& y) {
    if (x.rows() != y.rows() || x.cols() != y.cols()) return false;
    for (Eigen::Index i = 0; i < x.size(); ++i) {
      const double p = x.data()[i], q = y.data()[i];
      if (!(p == q || (std::isnan(p) && std::isnan(q)))) return false;
    }
    return true;
  };
  return same(a.derivatives, b.derivatives) && same(a.compensation, b.compensation);
}

std::vector<std::unique_ptr<rrnn::Controller>> controllers_under_test() {
  std::vector<std::unique_ptr<rrnn::Controller>> v;
  for (int n : {1, 5, 8}) {
    rrnn::RrnnConfig c = tuned_config(n);
    v.push_back(rrnn::make_rrnn(iiwa(), c));
    c.feedforward = true;
    v.push_back(rrnn::make_rrnn(iiwa(), c));
  }
  v.push_back(rrnn::make_pseudoinverse(iiwa(), rrnn::PseudoinverseConfig{}));
  rrnn::ProjectionRnnConfig p;
  p.limits = box_limits(1);
  v.push_back(rrnn::make_projection_rnn(iiwa(), p));
  return v;
}

TEST(CascadeStep, WrongShapeIsInvalidInputAndLeavesTheStateAlone) {
  for (auto& ctl : controllers_under_test()) {
    const int N = ctl->orders();
    rrnn::TaskReference ref;
    ref.position = tip_at(theta0()) + Eigen::Vector3d(0, 0.01, 0);
    rrnn::JointState good = ctl->initial_state(theta0());
    for (int m = 0; m < 3; ++m)
      ASSERT_EQ(ctl->step(ref, good, scratch_output(*ctl)), rrnn::Result::Working);

    std::vector<std::pair<std::string, rrnn::JointState>> bad;
    auto with = [&](const std::string& what, const std::function<void(rrnn::JointState&)>& f) {
      rrnn::JointState s = good;
      f(s);
      bad.emplace_back(what, s);
    };
    with("N rows",
         [&](rrnn::JointState& s) { s.derivatives.conservativeResize(N, Eigen::NoChange); });
    with("N+2 rows", [&](rrnn::JointState& s) {
      s.derivatives.conservativeResize(N + 2, Eigen::NoChange);
      s.derivatives.row(N + 1).setZero();
    });
    with("6 columns",
         [&](rrnn::JointState& s) { s.derivatives.conservativeResize(Eigen::NoChange, 6); });
    with("compensation of 8", [&](rrnn::JointState& s) {
      s.compensation.conservativeResize(8);
      s.compensation(7) = 0;
    });
    with("empty", [&](rrnn::JointState& s) { s = rrnn::JointState(); });
    for (auto& [what, s] : bad) {
      const rrnn::JointState copy = s;
      EXPECT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::ErrorInvalidInput)
          << ctl->to_string() << ": " << what;
      EXPECT_TRUE(same_state(s, copy)) << ctl->to_string() << ": " << what;
    }
  }
}

TEST(CascadeStep, NonFiniteReferenceIsInvalidInputAndLeavesTheStateAlone) {
  const double nan = std::nan("");
  for (auto& ctl : controllers_under_test()) {
    rrnn::JointState s = ctl->initial_state(theta0());
    rrnn::TaskReference ok;
    ok.position = tip_at(theta0()) + Eigen::Vector3d(0, 0.01, 0);
    for (int m = 0; m < 3; ++m)
      ASSERT_EQ(ctl->step(ok, s, scratch_output(*ctl)), rrnn::Result::Working);
    for (int axis = 0; axis < 3; ++axis) {
      for (double v : {nan, kInf, -kInf}) {
        for (bool in_velocity : {false, true}) {
          rrnn::TaskReference ref = ok;
          (in_velocity ? ref.velocity : ref.position)(axis) = v;
          const rrnn::JointState copy = s;
          EXPECT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::ErrorInvalidInput)
              << ctl->to_string() << ": " << (in_velocity ? "velocity" : "position") << "(" << axis
              << ") = " << v;
          EXPECT_TRUE(same_state(s, copy)) << ctl->to_string();
        }
      }
    }
    // Still usable afterwards.
    EXPECT_EQ(ctl->step(ok, s, scratch_output(*ctl)), rrnn::Result::Working) << ctl->to_string();
  }
}

// A finite but absurd reference with no bounds at all overflows the drive: the step must report
// ErrorNonFinite and leave the state as it was.
TEST(CascadeStep, OverflowIsNonFiniteAndLeavesTheStateAlone) {
  for (int n : {1, 5}) {
    rrnn::RrnnConfig c = tuned_config(n);
    c.limits = rrnn::Limits(7, n);  // every bound infinite
    c.gains(0) = 1e10;
    c.allow_unstable = true;  // proven unstable: this test wants the overflow
    auto ctl = rrnn::make_rrnn(iiwa(), c);
    rrnn::JointState s = ctl->initial_state(theta0());
    rrnn::TaskReference ref;
    ref.position = Eigen::Vector3d(1e300, -1e300, 1e300);
    const rrnn::JointState copy = s;
    EXPECT_EQ(ctl->step(ref, s, scratch_output(*ctl)), rrnn::Result::ErrorNonFinite) << "N = " << n;
    EXPECT_TRUE(same_state(s, copy)) << "N = " << n;
  }
}

}  // namespace

namespace {

using namespace rrnn_test;

// The baselines are public classes too (for embedding without the factory), and their
// constructors validate like the factories.
TEST(Baselines, ConstructDirectlyAndValidate) {
  rrnn::PseudoinverseConfig pc;
  rrnn::Pseudoinverse pinv(iiwa(), pc);
  rrnn::JointState s = pinv.initial_state(theta0());
  rrnn::StepOutput out = pinv.make_output();
  rrnn::TaskReference ref;
  ref.position = tip_at(theta0()) + Eigen::Vector3d(0, 1e-3, 0);
  ASSERT_EQ(pinv.step(ref, s, out), rrnn::Result::Working);
  EXPECT_GT(s.derivatives.row(1).norm(), 0.0);
  pc.gain = -1;
  EXPECT_THROW(rrnn::Pseudoinverse(iiwa(), pc), rrnn::Error);

  rrnn::ProjectionRnnConfig rc;
  rc.limits = box_limits(1);
  rrnn::ProjectionRnn rnn(iiwa(), rc);
  EXPECT_EQ(rnn.orders(), 1);
  rc.epsilon = 0;
  EXPECT_THROW(rrnn::ProjectionRnn(iiwa(), rc), rrnn::Error);
}

}  // namespace
