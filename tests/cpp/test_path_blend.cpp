// Rounded waypoints (Path::waypoints with blend > 0): the corner tolerance, the exact ends, the
// derivatives' consistency, and the corners that stay exact stops.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/path.hpp"

namespace rrnn {
namespace {

const Eigen::Vector3d kStart(0.6916, 0.0, 0.5078);

/// n points on an arc of radius R (m) turning by `angle` (rad) in the base y-z plane, with
/// `noise` (m) of seeded uniform noise on the interior points.
std::vector<Eigen::Vector3d> arc(int n, double radius = 0.065, double angle = 2.0,
                                 double noise = 0.0) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-noise, noise);
  std::vector<Eigen::Vector3d> points;
  const Eigen::Vector3d centre = kStart - radius * Eigen::Vector3d::UnitY();
  for (int i = 0; i < n; ++i) {
    const double phi = angle * i / (n - 1);
    Eigen::Vector3d p = centre + radius * Eigen::Vector3d(0.0, std::cos(phi), std::sin(phi));
    if (i > 0 && i + 1 < n && noise > 0)
      p += Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng));
    points.push_back(p);
  }
  points.front() = kStart;
  return points;
}

Path without_blend(const std::vector<Eigen::Vector3d>& points, double duration) {
  return Path::waypoints(points, duration, Timing::Smooth);
}

TEST(PathBlend, DenseArcRunsWithoutStoppingWithinTheTolerance) {
  for (int n : {20, 300, 2000}) {
    for (double noise : {0.0, 2e-4}) {
      const std::vector<Eigen::Vector3d> points = arc(n, 0.065, 2.0, noise);
      const double blend = 1e-3, duration = 6.7;
      const Path path = Path::waypoints(points, duration, Timing::Smooth, blend);
      const Path exact = without_blend(points, duration);
      EXPECT_EQ(path.rest_times().size(), 2u) << n;  // only the ends
      EXPECT_GT(path.blended_corners(), 0) << n;
      EXPECT_LE(path.blend_deviation(), blend);
      Eigen::Vector3d r, v;
      double worst = 0.0;
      for (int i = 0; i <= 20000; ++i) {
        path.sample(duration * i / 20000.0, r, v);
        worst = std::max(worst, exact.distance_to(r));
      }
      EXPECT_LE(worst, blend) << "n = " << n << ", noise = " << noise;
      path.sample(0.0, r, v);
      EXPECT_EQ(r, points.front());
      EXPECT_EQ(v, Eigen::Vector3d::Zero());
      path.sample(duration, r, v);
      EXPECT_EQ(r, points.back());
      path.sample(duration * (1.0 - 1e-12), r, v);
      EXPECT_LT((r - points.back()).norm(), 1e-12);
    }
  }
}

TEST(PathBlend, DerivativesAreTheDerivativesOfTheLowerOrders) {
  const Path path = Path::waypoints(arc(300, 0.065, 2.0, 1e-4), 6.7, Timing::Smooth, 1e-3);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> when(0.05, 6.65);
  const int order = 7;
  const double h = 1e-5;
  Eigen::Matrix<double, 3, Eigen::Dynamic> lo(3, order + 1), mid(3, order + 1), hi(3, order + 1);
  for (int trial = 0; trial < 200; ++trial) {
    const double t = when(rng);
    path.sample_derivatives(t - h, order, lo);
    path.sample_derivatives(t, order, mid);
    path.sample_derivatives(t + h, order, hi);
    Eigen::Vector3d r, v;
    path.sample(t, r, v);
    EXPECT_EQ(r, mid.col(0));  // sample() is columns 0 and 1, bit for bit
    EXPECT_EQ(v, mid.col(1));
    for (int k = 1; k <= order - 1; ++k) {
      // Central difference of order k - 1: error h^2/6 |r^(k+2)| plus round-off.
      const Eigen::Vector3d fd = (hi.col(k - 1) - lo.col(k - 1)) / (2 * h);
      const double scale = mid.col(k).norm() + hi.col(k).norm() + 1e-3;
      EXPECT_LT((fd - mid.col(k)).norm(), 1e-4 * scale) << "t = " << t << ", order " << k;
    }
  }
}

TEST(PathBlend, SharpCornersStayExactStops) {
  // 90° corners (the square given as waypoints) and one 30° corner between them.
  const Eigen::Vector3d u = Eigen::Vector3d::UnitY(), v = Eigen::Vector3d::UnitZ();
  const std::vector<Eigen::Vector3d> points = {
      kStart, kStart + 0.2 * u, kStart + 0.2 * u + 0.1 * v,
      kStart + 0.2 * u + 0.1 * v + 0.1 * (std::cos(0.5236) * v - std::sin(0.5236) * u),
      kStart + 0.1 * v};
  const Path path = Path::waypoints(points, 20.0, Timing::Smooth, 2e-3);
  const Path exact = without_blend(points, 20.0);
  EXPECT_EQ(path.blended_corners(), 1);
  // Stops: the ends, the two 90° corners and the last (turning by more than 45°).
  EXPECT_EQ(path.rest_times().size(), exact.rest_times().size() - 1);
  for (double t : path.rest_times()) {
    Eigen::Vector3d r, vel;
    path.sample(t, r, vel);
    EXPECT_LT(vel.norm(), 1e-15) << "t = " << t;
    EXPECT_LT(exact.distance_to(r), 1e-15);
  }
  // The square itself: nothing to round, the path is the exact one bit for bit.
  const std::vector<Eigen::Vector3d> square = {kStart, kStart + 0.2 * u, kStart + 0.2 * u + 0.2 * v,
                                               kStart + 0.2 * v, kStart};
  const Path rounded = Path::waypoints(square, 40.0, Timing::Smooth, 5e-3);
  const Path stops = without_blend(square, 40.0);
  EXPECT_EQ(rounded.blended_corners(), 0);
  EXPECT_EQ(rounded.rest_times(), stops.rest_times());
  for (int i = 0; i <= 400; ++i) {
    Eigen::Vector3d a, va, b, vb;
    rounded.sample(0.1 * i, a, va);
    stops.sample(0.1 * i, b, vb);
    EXPECT_EQ(a, b);
    EXPECT_EQ(va, vb);
  }
}

TEST(PathBlend, BadToleranceIsRefused) {
  for (double blend : {-1e-3, std::nan(""), std::numeric_limits<double>::infinity()}) {
    try {
      Path::waypoints(arc(10), 5.0, Timing::Smooth, blend);
      ADD_FAILURE() << "blend " << blend << " accepted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("blend"), std::string::npos) << e.what();
    }
  }
  EXPECT_EQ(Path::waypoints(arc(10), 5.0, Timing::Smooth, 0.0).blended_corners(), 0);
}

}  // namespace
}  // namespace rrnn
