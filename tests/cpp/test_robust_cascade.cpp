// The robust cascade from C++: the default structure of make_rrnn, its designed gains, and the
// start it survives (the numbers of every perturbation are in tests/python/test_robust.py).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "rrnn/cascade.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/path.hpp"
#include "rrnn/robust_cascade.hpp"
#include "rrnn/simulator.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;

rrnn::RrnnConfig robust(int orders) {
  rrnn::RrnnConfig c;
  c.orders = orders;
  c.limits = box_limits(orders, 1.0);
  return c;
}

rrnn::Trace run_circle(rrnn::Controller& ctl, const Eigen::VectorXd& offset, int orders) {
  rrnn::SimulationOptions o;
  o.q0 = theta0();
  o.start_offset = offset;
  o.limits = box_limits(orders, 1.0);
  o.record_every = 10;
  o.duration = 30.0;
  const rrnn::Path path = rrnn::Path::circle(tip_at(theta0()), 0.15, 30.0, rrnn::Timing::Smooth);
  return rrnn::simulate(ctl, path, o);
}

TEST(RobustCascade, IsTheDefaultStructure) {
  auto ctl = rrnn::make_rrnn(iiwa(), robust(5));
  EXPECT_NE(dynamic_cast<rrnn::RobustCascade<5>*>(ctl.get()), nullptr) << ctl->to_string();
  EXPECT_EQ(ctl->reference_order(), 6);
}

TEST(RobustCascade, DesignedGainsPutEveryPoleAtMinusP) {
  for (int N = 1; N <= 8; ++N) {
    rrnn::RrnnConfig c = robust(N);
    c.pole = 0.7;
    const rrnn::ResolvedGains r = rrnn::resolve_gains(iiwa(), c);
    ASSERT_TRUE(r.designed);
    const Eigen::VectorXd poly = rrnn::joint_characteristic_polynomial(r.gains);
    for (int m = 0; m <= N; ++m) {
      double binomial = 1;
      for (int i = 1; i <= m; ++i) binomial = binomial * (N - m + i) / i;
      EXPECT_NEAR(poly(m), binomial * std::pow(0.7, m), 1e-12 * binomial * std::pow(0.7, m))
          << "N = " << N << ", s^" << N - m;
    }
    EXPECT_TRUE(r.report.stable()) << "N = " << N;
  }
}

TEST(RobustCascade, TracksTheCircleToMicrometresAndAbsorbsATenthOfARadian) {
  auto ctl = rrnn::make_rrnn(iiwa(), robust(5));
  const rrnn::Trace exact = run_circle(*ctl, Eigen::VectorXd(), 5);
  ASSERT_EQ(exact.result, rrnn::Result::Finished) << exact.message;
  EXPECT_LT(exact.metrics.max_error, 2e-6);
  Eigen::VectorXd offset = Eigen::VectorXd::Zero(7);
  offset(0) = 0.1;  // rad on joint 1: ~7 cm at the tool
  const rrnn::Trace off = run_circle(*ctl, offset, 5);
  ASSERT_EQ(off.result, rrnn::Result::Finished) << off.message;
  EXPECT_GT(off.metrics.max_error, 0.04);
  EXPECT_LT(off.metrics.settle_time, 16.0);
  EXPECT_LT(off.metrics.final_error, 1e-9);
  EXPECT_LT(off.metrics.relay_fraction, 0.05);
  for (int k = 0; k <= 5; ++k) {
    EXPECT_EQ(off.metrics.states[k].violations.sum(), 0) << "order " << k;
  }
}

// Strict mode: the circle at twice the speed needs more than the bounds; the viability filter
// keeps every order of every joint inside its bound at every sample anyway.
TEST(RobustCascade, StrictModeHoldsEveryOrderOfAnInfeasibleReference) {
  rrnn::RrnnConfig c = robust(5);
  c.strict = true;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  rrnn::SimulationOptions o;
  o.q0 = theta0();
  o.limits = box_limits(5, 1.0);
  o.record_every = 10;
  const rrnn::Path fast = rrnn::Path::circle(tip_at(theta0()), 0.15, 15.0, rrnn::Timing::Smooth);
  const rrnn::Trace tr = rrnn::simulate(*ctl, fast, o);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  EXPECT_GT(tr.filter_active_steps, 0);
  for (int k = 0; k <= 5; ++k) {
    EXPECT_EQ(tr.metrics.states[k].violations.sum(), 0) << "order " << k;
  }
}

// A start off the path: the reference starts at q0, the state (and the filters) at the start,
// which strict mode checks against its viable set; the simulator's start_offset goes the same way.
TEST(RobustCascade, AStartOffThePathIsCheckedAgainstTheViableSet) {
  rrnn::RrnnConfig c = robust(5);
  c.strict = true;  // box_limits: ±2 rad on every angle
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  Eigen::VectorXd start = theta0();
  start(3) += 0.3;
  const rrnn::JointState s = ctl->initial_state(theta0(), start);
  EXPECT_EQ(s.derivatives.row(0).transpose(), start);
  EXPECT_TRUE((s.derivatives.bottomRows(5).array() == 0).all());
  const auto& rc = dynamic_cast<const rrnn::RobustCascade<5>&>(*ctl);
  EXPECT_EQ(rc.reference().theta(), theta0());
  start(3) = -2.05;  // outside the angle bound of joint 4, inside the model's ±2.0944 rad
  EXPECT_THAT(error_of([&] { ctl->initial_state(theta0(), start); }),
              testing::HasSubstr("joint 4 order 0 (angle) value -2.05 rad is outside its bounds "
                                 "[-2, 2] rad"));
  rrnn::SimulationOptions o;
  o.q0 = theta0();
  o.start_offset = start - theta0();
  o.limits = c.limits;
  const rrnn::Path path = rrnn::Path::circle(tip_at(theta0()), 0.15, 30.0, rrnn::Timing::Smooth);
  EXPECT_THAT(error_of([&] { rrnn::simulate(*ctl, path, o); }),
              testing::HasSubstr("simulate: the start q0 + start_offset: viability: joint 4 "
                                 "order 0 (angle) value -2.05 rad"));
  // Not strict, the same start runs (and the metrics show the bound broken at the start).
  c.strict = false;
  auto loose = rrnn::make_rrnn(iiwa(), c);
  o.duration = 0.1;
  const rrnn::Trace tr = rrnn::simulate(*loose, path, o);
  ASSERT_EQ(tr.result, rrnn::Result::Finished) << tr.message;
  EXPECT_GT(tr.metrics.states[0].violations.sum(), 0);
}

TEST(RobustCascade, StepWithoutHigherDerivativesIsInvalidInput) {
  auto ctl = rrnn::make_rrnn(iiwa(), robust(3));
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::StepOutput out = ctl->make_output();
  rrnn::TaskReference ref;  // order 1: no r_d^(2..4)
  ref.position = tip_at(theta0());
  EXPECT_EQ(ctl->step(ref, s, out), rrnn::Result::ErrorInvalidInput);
}

TEST(RobustCascade, RefusesAnUnknownStructure) {
  rrnn::RrnnConfig c = robust(5);
  c.structure = "fast";
  EXPECT_THAT(error_of([&] { rrnn::make_rrnn(iiwa(), c); }),
              testing::HasSubstr("structure must be 'robust' or 'paper', got 'fast'"));
}

}  // namespace
