// The simulator on the reference scenario of docs/method.md §5: iiwa 14 from
// θ0 = [0, 0.6, 0, −1.2, 0, 0.8, 0] rad, circle R = 0.15 m over 30 s through the start tool point
// in the base y–z plane, smooth timing, bounds ±(2, 0.2, 0.1, 0.1, 0.2, 0.2) for orders 0..5,
// tuned gains design_gains(N, 1 ms, ratio 2, λmax(J Jᵀ at θ0)). Checks the tracking and bound
// figures, the trace layout, the finite-difference metrics against independent recomputations
// (from the recorded q and from a motion known in closed form), every order 1..8, the option
// validation, and the paper's gains.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/path.hpp"
#include "rrnn/robot_model.hpp"
#include "rrnn/simulator.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;

using ::testing::HasSubstr;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kDt = 1e-3;
constexpr double kH = 0.01;  // the default fd_spacing

const rrnn::Path& circle() {
  static const rrnn::Path path =
      rrnn::Path::circle(tip_at(theta0()), 0.15, 30.0, rrnn::Timing::Smooth);
  return path;
}

rrnn::RrnnConfig tuned(int orders) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = orders;
  c.gains = rrnn::design_gains(orders, kDt, 2.0, lambda_max());
  c.limits = box_limits(orders);
  c.dt = kDt;
  c.lambda_max = lambda_max();
  return c;
}

rrnn::SimulationOptions options(const rrnn::Limits& limits, int record_every = 1) {
  rrnn::SimulationOptions o;
  o.q0 = theta0();
  o.limits = limits;
  o.record_every = record_every;
  o.fd_spacing = kH;
  return o;
}

bool all_finite(const rrnn::Trace& tr) {
  bool ok = tr.t.allFinite() && tr.q.allFinite() && tr.ee.allFinite() &&
            tr.ee_desired.allFinite() && tr.error.allFinite() &&
            std::isfinite(tr.metrics.max_error) && std::isfinite(tr.metrics.rms_error);
  for (const auto& d : tr.derivatives) ok = ok && d.allFinite();
  return ok;
}

// The tuned N = 5 run, shared by several tests (≈ 0.1 s each).
const rrnn::Trace& tuned_n5(int record_every) {
  static std::unique_ptr<rrnn::Trace> every1, every10;
  std::unique_ptr<rrnn::Trace>& slot = record_every == 1 ? every1 : every10;
  if (!slot) {
    auto ctl = rrnn::make_rrnn(iiwa(), tuned(5));
    slot = std::make_unique<rrnn::Trace>(
        rrnn::simulate(*ctl, circle(), options(box_limits(5), record_every)));
  }
  return *slot;
}

// ---------------------------------------------------------------------------------------------
// Tuned cascade, N = 5
// ---------------------------------------------------------------------------------------------

TEST(SimulatorTuned, SmoothCircleN5TracksWithinTenMillimetresAndEveryBound) {
  const rrnn::Trace& tr = tuned_n5(1);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  EXPECT_TRUE(tr.message.empty()) << tr.message;
  EXPECT_LT(tr.metrics.max_error, 10e-3);
  EXPECT_GT(tr.metrics.max_error, 0.0);
  EXPECT_LE(tr.metrics.rms_error, tr.metrics.max_error);
  EXPECT_DOUBLE_EQ(tr.metrics.fd_spacing, kH);
  ASSERT_EQ(tr.metrics.states.size(), 6u);
  ASSERT_EQ(tr.metrics.finite_differences.size(), 6u);
  for (int k = 0; k <= 5; ++k) {
    const rrnn::OrderStats& st = tr.metrics.states[k];
    const rrnn::OrderStats& fd = tr.metrics.finite_differences[k];
    ASSERT_TRUE(st.available) << "order " << k;
    ASSERT_TRUE(fd.available) << "order " << k;
    EXPECT_EQ(st.violations.sum(), 0) << "states, order " << k << ": ratio " << st.ratio.maxCoeff();
    EXPECT_EQ(fd.violations.sum(), 0)
        << "finite differences, order " << k << ": ratio " << fd.ratio.maxCoeff();
    EXPECT_LE(st.ratio.maxCoeff(), 1.0) << "order " << k;
    EXPECT_LE(fd.ratio.maxCoeff(), 1.0) << "order " << k;
    EXPECT_EQ(st.violation_time.sum(), 0.0);
    EXPECT_EQ(fd.violation_time.sum(), 0.0);
    // The round-off floor below which an excess is not counted must stay far below the bound,
    // or it would hide real violations (states are exact: no floor).
    if (st.resolution.size() > 0) {
      EXPECT_EQ(st.resolution.maxCoeff(), 0.0) << "order " << k;
    }
    ASSERT_EQ(fd.resolution.size(), 7) << "order " << k;
    if (k >= 1) {
      EXPECT_GT(fd.resolution.maxCoeff(), 0.0) << "order " << k;
    }
    EXPECT_LT(fd.resolution.maxCoeff(), 1e-6 * box_limits(5).upper[k](0)) << "order " << k;
    // The motion is real at every order (a silent all-zero metric would also "pass").
    EXPECT_GT(st.max_abs.maxCoeff(), 0.0) << "order " << k;
    EXPECT_GT(fd.max_abs.maxCoeff(), 0.0) << "order " << k;
  }
}

TEST(SimulatorTrace, SizesWithRecordEveryOneAndTen) {
  const int steps = 30000;
  for (int every : {1, 10}) {
    const rrnn::Trace& tr = tuned_n5(every);
    const long samples = (steps + every - 1) / every;
    ASSERT_EQ(tr.result, rrnn::Result::Finished);
    EXPECT_EQ(tr.steps, steps);
    EXPECT_DOUBLE_EQ(tr.dt, kDt);
    EXPECT_EQ(tr.t.size(), samples) << "record_every " << every;
    EXPECT_EQ(tr.q.rows(), samples);
    EXPECT_EQ(tr.q.cols(), 7);
    ASSERT_EQ(tr.derivatives.size(), 6u);
    for (const auto& d : tr.derivatives) {
      EXPECT_EQ(d.rows(), samples);
      EXPECT_EQ(d.cols(), 7);
    }
    EXPECT_EQ(tr.ee.rows(), samples);
    EXPECT_EQ(tr.ee.cols(), 3);
    EXPECT_EQ(tr.ee_desired.rows(), samples);
    EXPECT_EQ(tr.ee_desired.cols(), 3);
    EXPECT_EQ(tr.error.size(), samples);
    for (long i = 0; i < samples; i += 997) {
      EXPECT_NEAR(tr.t(i), i * every * kDt, 1e-9) << "sample " << i;
    }
    EXPECT_NEAR(tr.t(samples - 1), (samples - 1) * every * kDt, 1e-9);
    EXPECT_TRUE(all_finite(tr));
  }
  // The coarse trace is the fine one thinned, and the metrics (which use every step) agree.
  const rrnn::Trace& a = tuned_n5(1);
  const rrnn::Trace& b = tuned_n5(10);
  for (long i = 0; i < b.t.size(); ++i) {
    ASSERT_EQ(b.q.row(i), a.q.row(10 * i)) << "sample " << i;
    for (std::size_t k = 0; k < a.derivatives.size(); ++k) {
      ASSERT_EQ(b.derivatives[k].row(i), a.derivatives[k].row(10 * i));
    }
    ASSERT_EQ(b.error(i), a.error(10 * i));
  }
  EXPECT_EQ(a.metrics.max_error, b.metrics.max_error);
  EXPECT_EQ(a.metrics.rms_error, b.metrics.rms_error);
  for (int k = 0; k <= 5; ++k) {
    EXPECT_EQ(a.metrics.states[k].max_abs, b.metrics.states[k].max_abs);
    EXPECT_EQ(a.metrics.finite_differences[k].max_abs, b.metrics.finite_differences[k].max_abs);
  }
}

// Rows mean what simulator.hpp says: rows 0..N−1 the state at t, row N the top derivative held
// over [t, t + dt) (so the next row is the exact ZOH step of this one), ee = FK(q), ee_desired =
// the path at t, error = |ee − ee_desired|.
TEST(SimulatorTrace, RowsAreTheStateAtTAndTheCommandOverTheStep) {
  const rrnn::Trace& tr = tuned_n5(1);
  const rrnn::ZohChain<5> chain(kDt);
  rrnn::Kinematics kin(iiwa());
  Eigen::Vector3d r, rd, rd_dot;
  double worst_zoh = 0;
  for (long i = 0; i + 1 < tr.t.size(); i += 37) {
    for (int j = 0; j < 7; ++j) {
      Eigen::Matrix<double, 5, 1> x;
      for (int k = 0; k < 5; ++k) x(k) = tr.derivatives[k](i, j);
      const Eigen::Matrix<double, 5, 1> y = chain.phi * x + chain.gamma * tr.derivatives[5](i, j);
      for (int k = 1; k < 5; ++k) {
        worst_zoh = std::max(
            worst_zoh, std::abs(tr.derivatives[k](i + 1, j) - y(k)) / (1e-15 + std::abs(y(k))));
      }
      ASSERT_EQ(tr.q(i, j), tr.derivatives[0](i, j));
    }
    kin.tip_position(tr.q.row(i).transpose(), r);
    circle().sample(tr.t(i), rd, rd_dot);
    ASSERT_LT((tr.ee.row(i).transpose() - r).norm(), 1e-13) << "sample " << i;
    ASSERT_LT((tr.ee_desired.row(i).transpose() - rd).norm(), 1e-13) << "sample " << i;
    ASSERT_NEAR(tr.error(i), (r - rd).norm(), 1e-13) << "sample " << i;
  }
  EXPECT_LT(worst_zoh, 1e-12);
  EXPECT_EQ(tr.q.row(0).transpose(), theta0());
  for (int k = 1; k < 5; ++k) EXPECT_TRUE(tr.derivatives[k].row(0).isZero(0)) << "rest at t = 0";
}

// ---------------------------------------------------------------------------------------------
// Finite-difference metrics
// ---------------------------------------------------------------------------------------------

// Pseudoinverse: its order-1 state is the commanded velocity, piecewise constant over dt. The
// order-1 finite difference is the mean of that velocity over H-windows, so its peak can only be
// lower than the state's peak, and by no more than H · (peak acceleration) — the slope over one
// window — which the order-2 finite difference estimates (factor 2 for the estimate).
TEST(SimulatorFiniteDifferences, PseudoinverseVelocityAgreesWithItsState) {
  auto ctl = rrnn::make_pseudoinverse(iiwa(), rrnn::PseudoinverseConfig{});
  const rrnn::Trace tr = rrnn::simulate(*ctl, circle(), options(box_limits(5)));
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  ASSERT_TRUE(tr.metrics.states[1].available);
  for (int k = 2; k <= 5; ++k) EXPECT_FALSE(tr.metrics.states[k].available) << "order " << k;
  const Eigen::VectorXd& st = tr.metrics.states[1].max_abs;
  const Eigen::VectorXd& fd = tr.metrics.finite_differences[1].max_abs;
  const Eigen::VectorXd& acc = tr.metrics.finite_differences[2].max_abs;
  for (int j = 0; j < 7; ++j) {
    EXPECT_LE(fd(j), st(j) * (1 + 1e-12) + 1e-15) << "joint " << j + 1;
    EXPECT_GE(fd(j), st(j) - 2 * kH * acc(j)) << "joint " << j + 1;
  }
  EXPECT_GT(st.maxCoeff(), 0.05);
  // docs/method.md §8: a smooth start keeps the pseudoinverse within every bound of the circle.
  for (int k = 0; k <= 5; ++k) {
    EXPECT_EQ(tr.metrics.finite_differences[k].violations.sum(), 0) << "order " << k;
  }
  EXPECT_LT(tr.metrics.max_error, 1e-5);
}

// My own finite differences from the trace's q (recorded every step): v_m = (q(mH) − q((m−1)H))/H,
// zero before t = 0, and order k = (k−1)-th backward difference of v over H^(k−1).
struct FdRecomputation {
  std::vector<Eigen::VectorXd> max_abs, ratio;
  std::vector<Eigen::VectorXi> violations, near_bound;
  std::vector<double> tol;  // absolute, per order
  long samples = 0;
};

// Tolerance. The simulator forms each window's displacement by summing that window's step
// increments (never differencing θ), so its numbers carry essentially no cancellation error. Mine
// differences the recorded θ, which is the controller's compensated sum rounded to double:
// within one ulp of the exact θ0 + Σδ. So each v_m is off by ≤ 2 ulp(|θ|)/H, and the order-k
// difference, with Σ|binomial(k−1, i)| = 2^(k−1), by ≤ 2^k ulp(|θ|)/H^k. For |θ| ≤ 2 rad and
// H = 10 ms that is 4.4e-14 (k = 1) … 1.4e-4 rad/s^5 (k = 5), well under the bounds (≥ 0.1).
// Doubled for safety, plus 1e-12 relative for the simulator's own rounding.
FdRecomputation recompute_fd(const rrnn::Trace& tr, const rrnn::Limits& limits, double tolerance) {
  const int N = limits.orders();
  const long every = std::lround(kH / tr.dt);
  const long M = (tr.q.rows() - 1) / every;  // samples m = 1..M have row m·every in the trace
  const double qmax = std::max(1.0, tr.q.cwiseAbs().maxCoeff());
  const double ulp = qmax * std::numeric_limits<double>::epsilon();
  FdRecomputation out;
  out.samples = M;
  for (int k = 0; k <= N; ++k) {
    out.max_abs.push_back(Eigen::VectorXd::Zero(7));
    out.ratio.push_back(Eigen::VectorXd::Zero(7));
    out.violations.push_back(Eigen::VectorXi::Zero(7));
    out.near_bound.push_back(Eigen::VectorXi::Zero(7));
    out.tol.push_back(k == 0 ? 2 * ulp : 2 * std::pow(2.0, k) * ulp / std::pow(kH, k));
  }
  for (int j = 0; j < 7; ++j) {
    std::vector<double> v(M + 1, 0.0);  // v[0] = rest before t = 0
    for (long m = 1; m <= M; ++m) {
      v[m] = (tr.q(m * every, j) - tr.q((m - 1) * every, j)) / kH;
      for (int k = 0; k <= N; ++k) {
        double x;
        if (k == 0) {
          x = tr.q(m * every, j);
        } else {
          x = 0;
          double binom = 1;  // C(k−1, i)
          for (int i = 0; i < k; ++i) {
            if (m - i >= 0) x += ((i % 2) ? -binom : binom) * v[m - i];
            binom = binom * (k - 1 - i) / (i + 1);
          }
          x /= std::pow(kH, k - 1);
        }
        const double lo = limits.lower[k](j), hi = limits.upper[k](j);
        out.max_abs[k](j) = std::max(out.max_abs[k](j), std::abs(x));
        if (x > 0 && std::isfinite(hi)) out.ratio[k](j) = std::max(out.ratio[k](j), x / hi);
        if (x < 0 && std::isfinite(lo)) out.ratio[k](j) = std::max(out.ratio[k](j), x / lo);
        if (x > hi + tolerance * std::abs(hi) || x < lo - tolerance * std::abs(lo)) {
          ++out.violations[k](j);
        }
        const double t = out.tol[k] + 1e-12 * std::abs(x);
        if (std::abs(x - hi) <= t || std::abs(x - lo) <= t) ++out.near_bound[k](j);
      }
    }
  }
  return out;
}

void expect_fd_matches_recomputation(rrnn::Controller& ctl, const rrnn::Limits& limits) {
  rrnn::SimulationOptions o = options(limits);
  // One H and one dt past the path, so the last finite-difference sample (t = 30.01 s) is the
  // state recorded in row 30010: the simulator and the recomputation see the same samples.
  o.duration = circle().duration() + kH + kDt;
  const rrnn::Trace tr = rrnn::simulate(ctl, circle(), o);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  ASSERT_EQ(tr.q.rows(), 30011);
  const FdRecomputation mine = recompute_fd(tr, limits, o.tolerance);
  ASSERT_EQ(mine.samples, 3001);
  long total_violations = 0;
  for (int k = 0; k <= limits.orders(); ++k) {
    const rrnn::OrderStats& fd = tr.metrics.finite_differences[k];
    ASSERT_TRUE(fd.available);
    for (int j = 0; j < 7; ++j) {
      const double tol = mine.tol[k] + 1e-12 * mine.max_abs[k](j);
      EXPECT_NEAR(fd.max_abs(j), mine.max_abs[k](j), tol)
          << ctl.name() << ", order " << k << ", joint " << j + 1;
      const double bound = std::min(std::abs(limits.lower[k](j)), limits.upper[k](j));
      EXPECT_NEAR(fd.ratio(j), mine.ratio[k](j), tol / bound)
          << ctl.name() << ", order " << k << ", joint " << j + 1;
      // Counts may differ only by samples that lie within the tolerance of a bound.
      EXPECT_LE(std::abs(fd.violations(j) - mine.violations[k](j)), mine.near_bound[k](j))
          << ctl.name() << ", order " << k << ", joint " << j + 1;
      EXPECT_NEAR(fd.violation_time(j), fd.violations(j) * kH, 1e-9 * (1 + fd.violations(j) * kH));
      total_violations += fd.violations(j);
    }
  }
  EXPECT_GT(total_violations, 0) << "the limits were meant to be crossed, so counts are compared";
}

// Tight limits (which a pseudoinverse ignores and a cascade's metric only measures) so that the
// violation counts are non-trivial.
rrnn::Limits tight_limits() {
  return rrnn::Limits::symmetric(7, {1.0, 0.05, 0.03, 0.02, 0.015, 0.015});
}

TEST(SimulatorFiniteDifferences, PseudoinverseMatchesRecomputationFromTraceQ) {
  auto ctl = rrnn::make_pseudoinverse(iiwa(), rrnn::PseudoinverseConfig{});
  expect_fd_matches_recomputation(*ctl, tight_limits());
}

TEST(SimulatorFiniteDifferences, CascadeMatchesRecomputationFromTraceQ) {
  auto ctl = rrnn::make_rrnn(iiwa(), tuned(5));
  expect_fd_matches_recomputation(*ctl, tight_limits());
}

// A fake controller whose motion is known in closed form: θ_j(t) = θ0_j + c_j t³/6 (constant
// jerk c_j from rest at t = 0), increments formed exactly from the polynomial. Its velocity state
// is the mean velocity of the step.
class CubicMotion final : public rrnn::Controller {
 public:
  CubicMotion(const Eigen::VectorXd& jerk, double dt, long fail_at = -1)
      : c_(jerk), dt_(dt), fail_at_(fail_at) {}
  int orders() const override { return 1; }
  const char* name() const override { return "cubic"; }
  double dt() const override { return dt_; }
  const rrnn::RobotModel& model() const override { return iiwa(); }
  rrnn::Result step(const rrnn::TaskReference& ref, rrnn::JointState& s,
                    rrnn::StepOutput& out) noexcept override {
    if (step_ == fail_at_) return rrnn::Result::ErrorNonFinite;
    const long double t0 = static_cast<long double>(dt_) * step_, t1 = t0 + dt_;
    for (int j = 0; j < 7; ++j) {
      // t1³ − t0³ = (t1 − t0)(t1² + t1 t0 + t0²), no cancellation.
      const long double dp = c_(j) * (t1 - t0) * (t1 * t1 + t1 * t0 + t0 * t0) / 6;
      const double delta = static_cast<double>(dp);
      const double y = delta - s.compensation(j);
      const double t = s.derivatives(0, j) + y;
      s.compensation(j) = (t - s.derivatives(0, j)) - y;
      s.derivatives(0, j) = t;
      s.derivatives(1, j) = delta / dt_;
      out.increment(j) = delta;
    }
    out.tip_position = ref.position;
    out.task_error.setZero();
    ++step_;
    return rrnn::Result::Working;
  }
  std::string to_string() const override { return "CubicMotion"; }

 private:
  Eigen::VectorXd c_;
  double dt_;
  long fail_at_;
  long step_ = 0;
};

// With v_m the mean velocity over [(m−1)H, mH] and rest before 0, for P(t) = c t³/6 over
// T = M·H (M ≥ 5), the backward differences work out by hand to:
//   order 1: peak at the last window, c (T² − TH + H²/3)/2
//   order 2: c (T − H)                     (second difference of t³/6, last window)
//   order 3: c, from m = 3 on; c/6 and 5c/6 at m = 1, 2
//   order 4: 0 from m = 4 on; c/(6H), 2c/(3H), c/(6H) at m = 1..3 → peak 2c/(3H)
//   order 5: c/(6H²), c/(2H²), −c/(2H²), −c/(6H²), 0, … → peak c/(2H²)
// and with a jerk bound b: |c| > b violates at m ≥ 3, and also at m = 2 when 5|c|/6 > b.
TEST(SimulatorFiniteDifferences, KnownCubicMotion) {
  Eigen::VectorXd c(7);
  c << 0.0, 0.5, -0.5, 1.1, -1.5, 0.95, 2.0;
  CubicMotion fake(c, kDt);
  const double T = 1.0;
  const long M = std::lround(T / kH);
  // The fake ignores its reference; any path of duration T will do.
  const rrnn::Path path = rrnn::Path::line(
      tip_at(theta0()), tip_at(theta0()) + Eigen::Vector3d(0, 0, 1e-3), T, rrnn::Timing::Smooth);
  rrnn::SimulationOptions o =
      options(rrnn::Limits::symmetric(7, {kInf, kInf, kInf, 1.0, kInf, kInf}));
  o.duration = T;
  const rrnn::Trace tr = rrnn::simulate(fake, path, o);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  const auto& fd = tr.metrics.finite_differences;
  ASSERT_EQ(fd.size(), 6u);
  for (int j = 0; j < 7; ++j) {
    const double a = std::abs(c(j));
    // Order 0 is θ itself, monotone in t: its peak |θ| is at the first or the last sample.
    const double expected[6] = {std::max(std::abs(theta0()(j) + c(j) * kH * kH * kH / 6),
                                         std::abs(theta0()(j) + c(j) * T * T * T / 6)),
                                a * (T * T - T * kH + kH * kH / 3) / 2,
                                a * (T - kH),
                                a,
                                2 * a / (3 * kH),
                                a / (2 * kH * kH)};
    for (int k = 0; k <= 5; ++k) {
      // Round-off: increments exact to 1 ulp, windows summed with compensation; the order-5
      // difference divides by H⁴ = 1e-8, so allow 1e-9 relative plus an absolute floor.
      EXPECT_NEAR(fd[k].max_abs(j), expected[k], 1e-9 * expected[k] + 1e-9)
          << "joint " << j + 1 << " (c = " << c(j) << "), order " << k;
    }
    const long expected_violations = a > 1.0 ? (5 * a / 6 > 1.0 ? M - 1 : M - 2) : 0;
    EXPECT_EQ(fd[3].violations(j), expected_violations) << "joint " << j + 1;
    EXPECT_NEAR(fd[3].violation_time(j), expected_violations * kH, 1e-12);
    EXPECT_NEAR(fd[3].ratio(j), a, 1e-9) << "joint " << j + 1;
    for (int k : {0, 1, 2, 4, 5}) EXPECT_EQ(fd[k].violations(j), 0);
  }
  // The fake commands velocity only: states beyond order 1 are not available.
  EXPECT_TRUE(tr.metrics.states[0].available);
  EXPECT_TRUE(tr.metrics.states[1].available);
  for (int k = 2; k <= 5; ++k) EXPECT_FALSE(tr.metrics.states[k].available) << "order " << k;
  // Its velocity state is the mean over each step; the last step's is the largest.
  for (int j = 0; j < 7; ++j) {
    const double a = std::abs(c(j));
    EXPECT_NEAR(tr.metrics.states[1].max_abs(j), a * (T * T - T * kDt + kDt * kDt / 3) / 2, 1e-12);
  }
}

// ---------------------------------------------------------------------------------------------
// A controller error ends the run early
// ---------------------------------------------------------------------------------------------

// simulator.hpp: "a controller error ends the run early with `result` set and the trace cut at
// the last finite sample". The fake fails on its 8th step (index 7).
TEST(SimulatorErrors, ControllerErrorCutsTheTraceAtTheLastGoodSample) {
  CubicMotion fake(Eigen::VectorXd::Constant(7, 0.3), kDt, 7);
  const rrnn::Trace tr = rrnn::simulate(fake, circle(), options(box_limits(5)));
  EXPECT_EQ(tr.result, rrnn::Result::ErrorNonFinite);
  EXPECT_EQ(tr.steps, 7);
  EXPECT_THAT(tr.message, HasSubstr("cubic"));
  EXPECT_THAT(tr.message, HasSubstr("t = 0.007"));
  EXPECT_EQ(tr.t.size(), 7);
  EXPECT_EQ(tr.q.rows(), 7);
  for (const auto& d : tr.derivatives) EXPECT_EQ(d.rows(), 7);
  EXPECT_EQ(tr.ee.rows(), 7);
  EXPECT_EQ(tr.ee_desired.rows(), 7);
  EXPECT_EQ(tr.error.size(), 7);
  EXPECT_TRUE(all_finite(tr));
  EXPECT_NEAR(tr.t(6), 0.006, 1e-15);
}

// The paper's gains with no bounds at all are linearly unstable (a pair at Re ≈ +3376 1/s,
// docs/method.md §6.2): the state overflows within a fraction of a second and the run stops with
// ErrorNonFinite and a finite trace, instead of writing infinities.
TEST(SimulatorErrors, UnboundedPaperGainsStopWithNonFinite) {
  rrnn::RrnnConfig c = tuned(5);
  c.gains = (Eigen::VectorXd(5) << 100, 1e4, 2e4, 2e4, 2e4).finished();
  c.limits = rrnn::Limits(7, 5);
  c.allow_unstable = true;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  rrnn::SimulationOptions o = options(box_limits(5));
  const rrnn::Trace tr = rrnn::simulate(*ctl, circle(), o);
  EXPECT_EQ(tr.result, rrnn::Result::ErrorNonFinite) << tr.message;
  EXPECT_THAT(tr.message, HasSubstr("unstable gains"));
  EXPECT_GT(tr.steps, 0);
  EXPECT_LT(tr.steps, 5000) << "expected a blow-up within 5 s";
  EXPECT_EQ(tr.t.size(), tr.steps);
  EXPECT_TRUE(all_finite(tr));
}

// ---------------------------------------------------------------------------------------------
// Every order 1..8
// ---------------------------------------------------------------------------------------------

class SimulatorAllOrders : public ::testing::TestWithParam<int> {};

// Each N runs the circle to the end with every trace value finite, tracks it (the slow task
// loop of the ratio-2 design costs accuracy as N grows: ≈ 0.4 mm at N = 1 to ≈ 22 mm at N = 8),
// and holds every bounded order up to N in its states and its finite differences.
TEST_P(SimulatorAllOrders, CircleFinishesFiniteAndWithinBounds) {
  const int N = GetParam();
  const rrnn::RrnnConfig c = tuned(N);
  ASSERT_TRUE(rrnn::check_gains(c.gains, kDt, lambda_max()).stable()) << "N = " << N;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  ASSERT_EQ(ctl->orders(), N);
  const rrnn::Trace tr = rrnn::simulate(*ctl, circle(), options(c.limits, 5));
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << "N = " << N << ": " << tr.message;
  EXPECT_EQ(tr.steps, 30000);
  ASSERT_EQ(tr.derivatives.size(), static_cast<std::size_t>(N + 1));
  EXPECT_EQ(tr.t.size(), 6000);
  EXPECT_TRUE(all_finite(tr)) << "N = " << N;
  EXPECT_LT(tr.metrics.max_error, 50e-3) << "N = " << N;
  for (int k = 0; k <= N; ++k) {
    EXPECT_TRUE(tr.metrics.states[k].max_abs.allFinite());
    EXPECT_TRUE(tr.metrics.finite_differences[k].max_abs.allFinite());
    EXPECT_EQ(tr.metrics.states[k].violations.sum(), 0) << "N = " << N << ", order " << k;
    EXPECT_EQ(tr.metrics.finite_differences[k].violations.sum(), 0)
        << "N = " << N << ", order " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(SimulatorOrders, SimulatorAllOrders, ::testing::Range(1, 9));

// ---------------------------------------------------------------------------------------------
// Bad options
// ---------------------------------------------------------------------------------------------

std::string simulate_error(const rrnn::SimulationOptions& o) {
  auto ctl = rrnn::make_rrnn(iiwa(), tuned(5));
  return error_of([&] { rrnn::simulate(*ctl, circle(), o); });
}

TEST(SimulatorOptions, FiniteDifferenceSpacingMustBeAMultipleOfDt) {
  for (double H : {0.0105, 0.0, -0.01, 4e-4, std::nan("")}) {
    rrnn::SimulationOptions o = options(box_limits(5));
    o.fd_spacing = H;
    const std::string msg = simulate_error(o);
    EXPECT_THAT(msg, HasSubstr("finite-difference spacing H")) << "H = " << H << ": " << msg;
    EXPECT_THAT(msg, HasSubstr("dt")) << msg;
  }
  rrnn::SimulationOptions o = options(box_limits(5));
  o.fd_spacing = 0.005;
  o.duration = 0.05;
  auto ctl = rrnn::make_rrnn(iiwa(), tuned(5));
  EXPECT_NO_THROW(rrnn::simulate(*ctl, circle(), o));
}

// duration: 0 means "the path's duration" (documented). A negative or NaN duration is not a
// duration at all and must be rejected, not silently replaced by the path's 30 s.
TEST(SimulatorOptions, DurationMustBePositive) {
  for (double d : {-1.0, -1e-3, std::nan(""), kInf}) {
    rrnn::SimulationOptions o = options(box_limits(5));
    o.duration = d;
    const std::string msg = simulate_error(o);
    EXPECT_THAT(msg, HasSubstr("duration")) << "duration = " << d << ": " << msg;
  }
  rrnn::SimulationOptions o = options(box_limits(5));
  o.duration = 0.0;
  auto ctl = rrnn::make_pseudoinverse(iiwa(), rrnn::PseudoinverseConfig{});
  const rrnn::Trace tr = rrnn::simulate(*ctl, circle(), o);
  EXPECT_EQ(tr.steps, 30000) << "duration 0 runs the whole path";
}

TEST(SimulatorOptions, DurationShorterThanOneStepIsRefused) {
  rrnn::SimulationOptions o = options(box_limits(5));
  o.duration = 0.4e-3;  // rounds to 0 steps at dt = 1 ms
  const std::string msg = simulate_error(o);
  EXPECT_THAT(msg, HasSubstr("shorter than one step")) << msg;
}

TEST(SimulatorOptions, RunsTooLongToStepOrHoldAreRefused) {
  rrnn::SimulationOptions o = options(box_limits(5));
  o.duration = 1e300;  // would overflow the step count
  EXPECT_THAT(simulate_error(o), HasSubstr("steps; at most"));
  o.duration = 1e6;  // 1e9 steps: steppable, but the trace would not fit
  const std::string msg = simulate_error(o);
  EXPECT_THAT(msg, HasSubstr("GB")) << msg;
  EXPECT_THAT(msg, HasSubstr("record_every")) << msg;
}

TEST(SimulatorOptions, RecordEveryMustBeAtLeastOne) {
  for (int every : {0, -3}) {
    rrnn::SimulationOptions o = options(box_limits(5));
    o.record_every = every;
    const std::string msg = simulate_error(o);
    EXPECT_THAT(msg, HasSubstr("record_every")) << msg;
    EXPECT_THAT(msg, HasSubstr(std::to_string(every))) << msg;
  }
}

TEST(SimulatorOptions, StartMustMatchTheJoints) {
  for (int size : {0, 6, 8}) {
    rrnn::SimulationOptions o = options(box_limits(5));
    o.q0 = Eigen::VectorXd::Zero(size);
    const std::string msg = simulate_error(o);
    EXPECT_THAT(msg, HasSubstr("q0")) << msg;
    EXPECT_THAT(msg, HasSubstr(std::to_string(size))) << msg;
  }
  rrnn::SimulationOptions o = options(box_limits(5));
  o.q0(3) = std::nan("");
  EXPECT_THAT(simulate_error(o), HasSubstr("q0"));
}

TEST(SimulatorOptions, EmptyLimitsAreRejected) {
  rrnn::SimulationOptions o = options(box_limits(5));
  o.limits = rrnn::Limits();
  EXPECT_THAT(simulate_error(o), HasSubstr("limits"));
}

// The simulator's own message says "give at least orders 0 and 1" — an angle-only Limits
// (orders 0..0) must then be refused too.
TEST(SimulatorOptions, AngleOnlyLimitsAreRejected) {
  rrnn::SimulationOptions o = options(rrnn::Limits::symmetric(7, {2.0}));
  const std::string msg = simulate_error(o);
  EXPECT_THAT(msg, HasSubstr("limits")) << msg;
  EXPECT_THAT(msg, HasSubstr("order")) << msg;
}

// Fewer orders than the controller commands leaves its top orders unmeasured (states of orders
// 3..5 of an N = 5 cascade silently missing from the metrics), so "no violation" would be
// vacuous: refuse it, naming the orders.
TEST(SimulatorOptions, LimitsWithFewerOrdersThanTheControllerAreRejected) {
  rrnn::SimulationOptions o = options(box_limits(2));
  const std::string msg = simulate_error(o);
  EXPECT_THAT(msg, HasSubstr("limits")) << msg;
  EXPECT_THAT(msg, HasSubstr("5")) << msg;
}

TEST(SimulatorOptions, LimitsOfTheWrongJointCountNameTheOrder) {
  rrnn::SimulationOptions o = options(box_limits(5));
  o.limits.lower[2] = Eigen::VectorXd::Constant(3, -0.1);
  const std::string msg = simulate_error(o);
  EXPECT_THAT(msg, HasSubstr("order 2")) << msg;
}

// ---------------------------------------------------------------------------------------------
// The paper's gains
// ---------------------------------------------------------------------------------------------

// k = (100, 1e4, 2e4, 2e4, 2e4): Routh–Hurwitz fails (docs/method.md §6.2) and with saturation the
// loop becomes a bounded nested relay cycle. The run finishes with finite values, but the error
// is far beyond 100 mm and the velocity state breaks its bound; only the clamped top order holds,
// and order 4 overshoots by at most one step of it (b5·dt).
TEST(SimulatorPaperGains, CircleFinishesButFailsHonestly) {
  rrnn::RrnnConfig c = tuned(5);
  c.gains = (Eigen::VectorXd(5) << 100, 1e4, 2e4, 2e4, 2e4).finished();
  EXPECT_FALSE(rrnn::check_gains(c.gains, kDt, lambda_max()).stable());
  // Refused unless asked for: check_gains proves these gains unstable.
  const std::string refused = error_of([&] { rrnn::make_rrnn(iiwa(), c); });
  EXPECT_THAT(refused, HasSubstr("proven unstable"));
  EXPECT_THAT(refused, HasSubstr("unstable gains are allowed"));
  c.allow_unstable = true;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  rrnn::SimulationOptions o = options(c.limits, 10);
  const rrnn::Trace tr = rrnn::simulate(*ctl, circle(), o);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  EXPECT_EQ(tr.steps, 30000);
  EXPECT_TRUE(all_finite(tr));
  EXPECT_GT(tr.metrics.max_error, 0.1);
  const rrnn::OrderStats& vel = tr.metrics.states[1];
  EXPECT_GT(vel.violations.sum(), 0);
  EXPECT_GT(vel.ratio.maxCoeff(), 2.0);
  EXPECT_GT(vel.violation_time.sum(), 1.0);
  EXPECT_EQ(tr.metrics.states[5].violations.sum(), 0) << "the clamped top order must hold";
  EXPECT_LE(tr.metrics.states[4].max_abs.maxCoeff(), 0.2 + 0.2 * kDt * (1 + 1e-9));
  // Bounded: a relay cycle, not a divergence.
  EXPECT_LT(tr.q.cwiseAbs().maxCoeff(), 50.0);
  EXPECT_LT(vel.max_abs.maxCoeff(), 20 * 0.2);
}

}  // namespace
