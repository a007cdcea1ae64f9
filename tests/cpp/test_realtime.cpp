// Real-time safety: Controller::step (cascade N = 1, 5, 8 with and without feed-forward, both
// baselines), Kinematics::forward / jacobian / tip_position and Path::sample must not touch the
// heap once warmed up.
//
// How allocations are counted: allocation_counter.hpp (included here, once in this binary)
// replaces the allocation functions and counts while a counter is armed; the canary tests prove
// that both paths, operator new and the malloc family, are seen.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <cerrno>
#include <cmath>
#include <cstddef>
#include <cstdlib>
#include <memory>
#include <new>
#include <string>
#include <vector>

#include "allocation_counter.hpp"
#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/governor.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/paper.hpp"
#include "rrnn/path.hpp"
#include "rrnn/robot_model.hpp"
#include "rrnn/simulator.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;

}  // namespace

namespace {

Eigen::Vector3d start_tip() {
  rrnn::Kinematics kin(iiwa());
  Eigen::Vector3d r;
  kin.tip_position(theta0(), r);
  return r;
}

// Runs `steps` control periods along a circle, the first one (warm-up) unarmed; returns the
// counter, and how many steps failed (must be 0 so that the step really ran its full path).
struct StepRun {
  long new_count = 0, malloc_count = 0, errors = 0;
};

StepRun run_steps(rrnn::Controller& ctl, int steps = 200) {
  const rrnn::Path path = rrnn::Path::circle(start_tip(), 0.15, 1.0, rrnn::Timing::Sin2);
  rrnn::JointState s = ctl.initial_state(theta0());
  rrnn::StepOutput step_out = ctl.make_output();
  rrnn::TaskReference ref;
  rrnn::sample_reference(path, 0.0, ctl.dt(), ctl.reference_order(), ref);
  StepRun out;
  if (rrnn::is_error(ctl.step(ref, s, step_out))) ++out.errors;  // warm-up
  {
    AllocationCounter counter;
    for (int m = 1; m < steps; ++m) {
      // Sampling r_d^(0..N+1) at t and t + dt is part of the loop, so it is counted too.
      rrnn::sample_reference(path, m * ctl.dt(), ctl.dt(), ctl.reference_order(), ref);
      if (rrnn::is_error(ctl.step(ref, s, step_out))) ++out.errors;
    }
    counter.stop();
    out.new_count = counter.operator_new();
    out.malloc_count = counter.malloc_family();
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Canaries: the counter sees what it must see, and only while armed
// ---------------------------------------------------------------------------------------------

TEST(RealtimeCounter, SeesOperatorNewOnlyWhileArmed) {
  {
    AllocationCounter counter;
    std::unique_ptr<int> p(new int(3));
    std::vector<double> v(100);
    std::string s(200, 'x');  // beyond any small-string buffer
    counter.stop();
    EXPECT_GE(counter.operator_new(), 3);
    EXPECT_EQ(*p + static_cast<int>(v.size() + s.size()), 303);
  }
  AllocationCounter counter;
  counter.stop();
  std::vector<double> unseen(100);
  EXPECT_EQ(counter.total(), 0) << "counted while disarmed";
  EXPECT_EQ(unseen.size(), 100u);
}

TEST(RealtimeCounter, SeesEigenHeapAllocations) {
#ifndef RRNN_TEST_COUNT_MALLOC
  GTEST_SKIP() << "malloc is not interposed here (not glibc, or a sanitizer owns it)";
#else
  Eigen::VectorXd a = Eigen::VectorXd::Random(50), b = Eigen::VectorXd::Random(50);
  double sum = 0;
  {
    AllocationCounter counter;
    Eigen::VectorXd tmp = a + b;  // a heap temporary, through std::malloc
    Eigen::MatrixXd m(8, 8);
    m.setZero();
    sum = tmp.sum() + m.sum();
    void* raw = std::malloc(16);
    std::free(raw);
    counter.stop();
    EXPECT_GE(counter.malloc_family(), 3) << "Eigen's / malloc's allocations were not seen";
  }
  EXPECT_TRUE(std::isfinite(sum));
#endif
}

// A controller with the classic mistake (an Eigen temporary per step) must be caught by the very
// harness the real controllers go through.
class AllocatingController final : public rrnn::Controller {
 public:
  int orders() const override { return 1; }
  const char* name() const override { return "allocating"; }
  double dt() const override { return 1e-3; }
  const rrnn::RobotModel& model() const override { return iiwa(); }
  rrnn::Result step(const rrnn::TaskReference&, rrnn::JointState& s,
                    rrnn::StepOutput&) noexcept override {
    const Eigen::VectorXd q = s.derivatives.row(0).transpose();  // heap, via std::malloc
    s.derivatives.row(0) = q.transpose();
    return rrnn::Result::Working;
  }
  std::string to_string() const override { return "AllocatingController"; }
};

class NewingController final : public rrnn::Controller {
 public:
  int orders() const override { return 1; }
  const char* name() const override { return "newing"; }
  double dt() const override { return 1e-3; }
  const rrnn::RobotModel& model() const override { return iiwa(); }
  rrnn::Result step(const rrnn::TaskReference&, rrnn::JointState& s,
                    rrnn::StepOutput&) noexcept override {
    const std::unique_ptr<double> box(new (std::nothrow) double(s.derivatives(0, 0)));
    s.derivatives(0, 0) = box ? *box : 0.0;
    return rrnn::Result::Working;
  }
  std::string to_string() const override { return "NewingController"; }
};

TEST(RealtimeCounter, CatchesAllocatingSteps) {
  NewingController newing;
  const StepRun a = run_steps(newing, 50);
  EXPECT_GE(a.new_count, 49);
#ifdef RRNN_TEST_COUNT_MALLOC
  AllocatingController allocating;
  const StepRun b = run_steps(allocating, 50);
  EXPECT_GE(b.malloc_count, 49);
#endif
}

// ---------------------------------------------------------------------------------------------
// Controllers
// ---------------------------------------------------------------------------------------------

void expect_allocation_free(rrnn::Controller& ctl) {
  const StepRun r = run_steps(ctl);
  EXPECT_EQ(r.errors, 0) << ctl.to_string();
  EXPECT_EQ(r.new_count, 0) << ctl.to_string() << ": operator new called inside step()";
  EXPECT_EQ(r.malloc_count, 0) << ctl.to_string() << ": malloc called inside step()";
}

void check_cascade(int orders, bool feedforward) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = orders;
  c.gains = rrnn::design_gains(orders, 1e-3, 2.0, lambda_max());
  c.limits = box_limits(orders);
  c.feedforward = feedforward;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  expect_allocation_free(*ctl);
}

// The robust structure: IkReference's Taylor series, the cascade and the reference sampling of
// every order, per step.
void check_robust(int orders, double null_gain, bool strict = false) {
  rrnn::RrnnConfig c;
  c.orders = orders;
  c.limits = box_limits(orders, 1.0);
  c.null_gain = null_gain;
  c.strict = strict;
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  ASSERT_EQ(ctl->reference_order(), orders + 1);
  expect_allocation_free(*ctl);
}

TEST(RealtimeStep, RobustN1) { check_robust(1, 0.0); }
TEST(RealtimeStep, RobustN5) { check_robust(5, 0.0); }
TEST(RealtimeStep, RobustN5NullSpace) { check_robust(5, 0.5); }
TEST(RealtimeStep, RobustN8) { check_robust(8, 0.0); }
TEST(RealtimeStep, RobustN5Strict) { check_robust(5, 0.0, true); }

TEST(RealtimeStep, CascadeN1) { check_cascade(1, false); }
TEST(RealtimeStep, CascadeN5) { check_cascade(5, false); }
TEST(RealtimeStep, CascadeN8) { check_cascade(8, false); }
TEST(RealtimeStep, CascadeN1FeedForward) { check_cascade(1, true); }
TEST(RealtimeStep, CascadeN5FeedForward) { check_cascade(5, true); }
TEST(RealtimeStep, CascadeN8FeedForward) { check_cascade(8, true); }

// The governor's sample() and progress() run inside the control loop too (re-timed ramps and the
// identity alike).
TEST(RealtimeStep, GovernorSampleDoesNotAllocate) {
  for (int N : {3, 5}) {
    for (rrnn::Timing timing : {rrnn::Timing::Const, rrnn::Timing::Smooth}) {
      const std::vector<double>& b = rrnn::paper::square_bounds();
      const rrnn::Governor g(iiwa(), rrnn::Path::square(start_tip(), 0.2, 40.0, timing), theta0(),
                             rrnn::Limits::symmetric(7, {b.begin(), b.begin() + N + 1}), N, 1e-3);
      rrnn::TaskReference ref;
      double s[rrnn::kMaxPathOrder + 1];
      g.sample(0.0, 1e-3, N + 1, ref);
      AllocationCounter counter;
      for (int i = 0; i < 60000; ++i) {
        g.sample(i * 1e-3, 1e-3, N + 1, ref);
        g.progress(i * 1e-3, N + 1, s);
      }
      counter.stop();
      EXPECT_EQ(counter.total(), 0) << "N = " << N << ", timing " << rrnn::to_string(timing);
    }
  }
}

TEST(RealtimeStep, Pseudoinverse) {
  auto ctl = rrnn::make_pseudoinverse(iiwa(), rrnn::PseudoinverseConfig{});
  expect_allocation_free(*ctl);
}

TEST(RealtimeStep, ProjectionRnn) {
  for (bool ff : {false, true}) {
    rrnn::ProjectionRnnConfig c;
    c.limits = box_limits(1);
    c.feedforward = ff;
    auto ctl = rrnn::make_projection_rnn(iiwa(), c);
    expect_allocation_free(*ctl);
  }
}

// The rejection paths are real-time too: an invalid input must not allocate either.
TEST(RealtimeStep, InvalidInputDoesNotAllocate) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = 5;
  c.gains = rrnn::design_gains(5, 1e-3, 2.0, lambda_max());
  c.limits = box_limits(5);
  auto ctl = rrnn::make_rrnn(iiwa(), c);
  rrnn::JointState s = ctl->initial_state(theta0());
  rrnn::JointState wrong = ctl->initial_state(Eigen::VectorXd::Zero(7));
  wrong.derivatives.conservativeResize(3, Eigen::NoChange);
  rrnn::TaskReference ref;
  ref.position = start_tip();
  rrnn::StepOutput out = ctl->make_output();
  ASSERT_EQ(ctl->step(ref, s, out), rrnn::Result::Working);
  rrnn::TaskReference nan_ref = ref;
  nan_ref.position.x() = std::nan("");
  rrnn::Result a, b;
  long count;
  {
    AllocationCounter counter;
    a = ctl->step(nan_ref, s, out);
    b = ctl->step(ref, wrong, out);
    counter.stop();
    count = counter.total();
  }
  EXPECT_EQ(a, rrnn::Result::ErrorInvalidInput);
  EXPECT_EQ(b, rrnn::Result::ErrorInvalidInput);
  EXPECT_EQ(count, 0);
}

// ---------------------------------------------------------------------------------------------
// Kinematics and the path
// ---------------------------------------------------------------------------------------------

TEST(RealtimeKinematics, ForwardJacobianAndTipPosition) {
  rrnn::Kinematics kin(iiwa());
  Eigen::VectorXd q = theta0();
  Eigen::Isometry3d pose;
  Eigen::Vector3d r;
  rrnn::Matrix6Xd J(6, 7);
  kin.forward(q, pose);  // warm-up
  kin.jacobian(q, J);
  kin.tip_position(q, r);
  long fwd, jac, tip;
  double checksum = 0;
  {
    AllocationCounter counter;
    for (int i = 0; i < 100; ++i) {
      q(i % 7) += 1e-3;
      kin.forward(q, pose);
      checksum += pose.translation().sum();
    }
    counter.stop();
    fwd = counter.total();
  }
  {
    AllocationCounter counter;
    for (int i = 0; i < 100; ++i) {
      q(i % 7) -= 1e-3;
      kin.jacobian(q, J);
      checksum += J.sum();
    }
    counter.stop();
    jac = counter.total();
  }
  {
    AllocationCounter counter;
    for (int i = 0; i < 100; ++i) {
      q(i % 7) += 2e-3;
      kin.tip_position(q, r);
      checksum += r.sum();
    }
    counter.stop();
    tip = counter.total();
  }
  // A block of a larger vector goes through the Eigen::Ref without a copy.
  Eigen::MatrixXd states = Eigen::MatrixXd::Zero(7, 3);
  states.col(1) = theta0();
  long ref_count;
  {
    AllocationCounter counter;
    kin.tip_position(states.col(1), r);
    kin.jacobian(states.col(1), J);
    counter.stop();
    ref_count = counter.total();
  }
  EXPECT_EQ(fwd, 0) << "Kinematics::forward allocated";
  EXPECT_EQ(jac, 0) << "Kinematics::jacobian allocated";
  EXPECT_EQ(tip, 0) << "Kinematics::tip_position allocated";
  EXPECT_EQ(ref_count, 0) << "a column block as q allocated";
  EXPECT_TRUE(std::isfinite(checksum));
}

TEST(RealtimePath, SampleDoesNotAllocate) {
  const Eigen::Vector3d r0 = start_tip();
  const std::vector<rrnn::Path> paths = {
      rrnn::Path::circle(r0, 0.15, 30.0, rrnn::Timing::Smooth),
      rrnn::Path::square(r0, 0.2, 40.0, rrnn::Timing::Sin2),
      rrnn::Path::line(r0, r0 + Eigen::Vector3d(0, 0.1, 0.1), 5.0, rrnn::Timing::Const)};
  Eigen::Vector3d p, v;
  for (const rrnn::Path& path : paths) {
    path.sample(0.0, p, v);
    long count;
    double checksum = 0;
    {
      AllocationCounter counter;
      for (int i = -10; i < 500; ++i) {
        path.sample(i * path.duration() / 450, p, v);
        checksum += p.sum() + v.sum();
      }
      counter.stop();
      count = counter.total();
    }
    EXPECT_EQ(count, 0) << path.to_string();
    EXPECT_TRUE(std::isfinite(checksum));
  }
}

}  // namespace
