// The governor refuses, before the run, a path the arm cannot follow, in one message that names
// the path time, the tool position and the cause (governor.hpp: the checks of the profile).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/governor.hpp"
#include "rrnn/paper.hpp"
#include "rrnn/path.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;
using rrnn::Governor;
using rrnn::GovernorConfig;
using rrnn::Path;
using rrnn::Timing;

rrnn::Limits circle_limits(double angle) {
  std::vector<double> b = rrnn::paper::circle_bounds();
  b[0] = angle;
  return rrnn::Limits::symmetric(7, b);
}

Path circle(Timing timing = Timing::Smooth) {
  return Path::circle(tip_at(theta0()), rrnn::paper::circle_radius_m,
                      rrnn::paper::circle_duration_s, timing);
}

/// The message of the rrnn::Error that building the governor throws ("" if it plans).
std::string refusal(const Path& path, const rrnn::Limits& limits, const GovernorConfig& c = {}) {
  try {
    Governor g(iiwa(), path, theta0(), limits, 5, 1e-3, c);
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "";
}

void expect_parts(const std::string& message, const std::vector<std::string>& parts) {
  EXPECT_EQ(message.find('\n'), std::string::npos) << message;
  for (const std::string& part : parts) {
    EXPECT_NE(message.find(part), std::string::npos) << "'" << part << "' not in: " << message;
  }
}

TEST(GovernorRefusal, AReferenceAcrossAnAngleBoundNamesTheJointThePlaceAndTheBound) {
  // The elbow's reference reaches -1.2461 rad on the circle: inside ±1.25, past ±1.21.
  EXPECT_EQ(refusal(circle(), circle_limits(1.25)), "");
  expect_parts(refusal(circle(), circle_limits(1.21)),
               {"path time t = ", "tool at (", "joint 4 (iiwa_joint_4)", "angle bound -1.21 rad"});
}

TEST(GovernorRefusal, ALineThatFoldsTheElbowPastItsBoundIsRefused) {
  const Eigen::Vector3d r0 = tip_at(theta0());
  const Path across = Path::line(r0, r0 - Eigen::Vector3d(0.69, 0, 0), 10.0, Timing::Smooth);
  expect_parts(refusal(across, circle_limits(2.0)), {"joint 4", "angle bound -2 rad"});
}

TEST(GovernorRefusal, AStretchedArmIsRefusedByItsIkErrorOrSingularValue) {
  const Eigen::Vector3d r0 = tip_at(theta0());
  const Path out = Path::line(r0, r0 + Eigen::Vector3d(0.5, 0, 0), 10.0, Timing::Smooth);
  const std::string m = refusal(out, circle_limits(2.0));
  expect_parts(m, {"path time t = ", "tool at ("});
  EXPECT_TRUE(m.find("off the path") != std::string::npos ||
              m.find("smallest singular value") != std::string::npos)
      << m;
}

TEST(GovernorRefusal, TheSingularValueFloorIsChecked) {
  GovernorConfig c;
  c.min_singular_value = 0.5;  // above the circle's ≈ 0.27 m/rad
  expect_parts(refusal(circle(), circle_limits(2.0), c),
               {"smallest singular value falls to", "at least 0.5 m/rad"});
}

TEST(GovernorRefusal, APlanPastItsCapNamesItsSlowestStretch) {
  GovernorConfig c;
  c.max_plan_ratio = 1.0;
  c.max_plan_extra = 0.0;
  // sin2 corners start with a jump of acceleration: the square's ramps make the plan 1.4 s
  // longer than the path's 40 s.
  const Path square = Path::square(tip_at(theta0()), rrnn::paper::square_side_m,
                                   rrnn::paper::square_duration_s, Timing::Sin2);
  const rrnn::Limits limits = rrnn::Limits::symmetric(7, rrnn::paper::square_bounds());
  expect_parts(refusal(square, limits, c),
               {"plan would take", "more than 1 x the path's 40 s", "slowest from path time"});
  c.max_plan_extra = 60.0;
  EXPECT_EQ(refusal(square, limits, c), "");
}

TEST(GovernorRefusal, AProfileTooLargeToHoldIsRefusedBeforeItIsAllocated) {
  const Eigen::Vector3d r0 = tip_at(theta0());
  const Path long_line =
      Path::line(r0, r0 + Eigen::Vector3d(0, 0.2, 0), 1e12, Timing::Smooth);  // s
  expect_parts(refusal(long_line, circle_limits(2.0)),
               {"profiling the path's 1000000000000 s", "GB the profile may hold"});
}

TEST(GovernorRefusal, TheSettingsAreRangeChecked) {
  for (int which = 0; which < 4; ++which) {
    GovernorConfig c;
    if (which == 0) c.min_singular_value = 0.0;
    if (which == 1) c.max_ik_error = -1.0;
    if (which == 2) c.max_plan_ratio = 0.5;
    if (which == 3) c.max_plan_extra = -1.0;
    const std::string m = refusal(circle(), circle_limits(2.0), c);
    EXPECT_NE(m.find("governor: "), std::string::npos) << which << ": " << m;
    EXPECT_EQ(m.find("path time"), std::string::npos) << which << ": " << m;
  }
}

}  // namespace
