// The reference governor (cpp/include/rrnn/governor.hpp): a re-timed square and line at N = 3
// and 5, and a circle slowed down near an approached angle bound, land exactly on every rest
// point with derivatives 1..N zero, progress is monotone and C^N across every box switch, the
// re-timed reference lies on the geometric path; for smooth timing the governor is the identity,
// bit for bit sample_reference.
//
// Allocation-freedom of Governor::sample is not tested here: the counter
// (allocation_counter.hpp) is included by test_realtime.cpp, and its state has internal linkage,
// so this translation unit cannot arm or read it.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "rrnn/controller.hpp"
#include "rrnn/governor.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/paper.hpp"
#include "rrnn/path.hpp"
#include "rrnn/simulator.hpp"
#include "support.hpp"

namespace {

using namespace rrnn_test;
using rrnn::Governor;
using rrnn::GovernorConfig;
using rrnn::Path;
using rrnn::Timing;

constexpr double kDt = 1e-3;  // s
// The presets' geometry and bounds: the paper's square, one of its sides as a line at the
// square's speed.
constexpr double kSide = rrnn::paper::square_side_m;            // m
constexpr double kSquareTime = rrnn::paper::square_duration_s;  // s
constexpr double kLineTime = kSquareTime / 4;                   // s

/// The paper's square bounds of orders 0..orders (rad/s^k).
rrnn::Limits square_limits(int orders) {
  const std::vector<double>& b = rrnn::paper::square_bounds();
  return rrnn::Limits::symmetric(7, std::vector<double>(b.begin(), b.begin() + orders + 1));
}

/// "circle125": the paper's circle (smooth timing, whatever `timing` says) with its bounds but
/// |θ| ≤ 1.25 rad, which the elbow's reference approaches to 4 mrad: on the way its states leave
/// the filter's viable sets, so the governor slows that stretch down.
Path make_path(const std::string& kind, Timing timing) {
  const Eigen::Vector3d start = tip_at(theta0());
  if (kind == "square") return Path::square(start, kSide, kSquareTime, timing);
  if (kind == "circle125") {
    return Path::circle(start, rrnn::paper::circle_radius_m, rrnn::paper::circle_duration_s,
                        Timing::Smooth);
  }
  return Path::line(start, start + kSide * Eigen::Vector3d::UnitY(), kLineTime, timing);
}

rrnn::Limits limits_for(const std::string& kind, int orders) {
  if (kind != "circle125") return square_limits(orders);
  std::vector<double> b = rrnn::paper::circle_bounds();
  b[0] = 1.25;  // rad
  b.resize(orders + 1);
  return rrnn::Limits::symmetric(7, b);
}

Governor make_governor(const std::string& kind, int orders, Timing timing,
                       const GovernorConfig& config = {}) {
  return Governor(iiwa(), make_path(kind, timing), theta0(), limits_for(kind, orders), orders, kDt,
                  config);
}

/// Every time (s) of a piece where s^(N+1) may jump: the subset sums of each ramp's box widths,
/// from the piece's start up and from its end down.
std::vector<double> knots(const rrnn::GovernorPiece& piece) {
  auto sums = [](const std::vector<double>& widths) {
    std::set<double> out{0.0};
    for (double w : widths) {
      std::set<double> more;
      for (double x : out) more.insert(x + w);
      out.insert(more.begin(), more.end());
    }
    return out;
  };
  std::vector<double> t;
  for (double x : sums(piece.up)) t.push_back(piece.t_begin + x);
  for (double x : sums(piece.down)) t.push_back(piece.t_end - x);
  for (const rrnn::GovernorSlowdown& z : piece.slowdowns) {
    double in = 0;
    for (double w : z.down) in += w;
    for (double x : sums(z.down)) t.push_back(z.t_begin - in + x);
    for (double x : sums(z.up)) t.push_back(z.t_end + x);
  }
  return t;
}

struct Case {
  std::string kind;
  int orders;
};

std::string case_name(const testing::TestParamInfo<Case>& info) {
  return info.param.kind + "N" + std::to_string(info.param.orders);
}

class RetimedPath : public testing::TestWithParam<Case> {
 protected:
  // Const timing: the path's own speed jumps at every rest point, so the governor re-times it.
  Governor governor_ = make_governor(GetParam().kind, GetParam().orders, Timing::Const);
  int N() const { return GetParam().orders; }
};

TEST_P(RetimedPath, LandsExactlyOnEveryRestPointWithDerivativesZero) {
  const Governor& g = governor_;
  ASSERT_FALSE(g.identity());
  const std::vector<double> rests = g.path().rest_times();
  ASSERT_EQ(g.pieces().size(), rests.size() - 1);
  double s[rrnn::kMaxPathOrder + 1];
  for (std::size_t p = 0; p < g.pieces().size(); ++p) {
    const rrnn::GovernorPiece& piece = g.pieces()[p];
    EXPECT_EQ(piece.s_end, rests[p + 1]);
    g.progress(piece.t_end, N() + 1, s);
    EXPECT_EQ(s[0], piece.s_end) << "piece " << p;
    for (int k = 1; k <= N(); ++k) EXPECT_EQ(s[k], 0.0) << "piece " << p << ", s^(" << k << ")";
  }
  EXPECT_EQ(g.pieces().back().t_end, g.end_time());
}

TEST_P(RetimedPath, CatchesUpButNeverEndsAPieceBeforeItsSchedule) {
  // Where the path's own speed fits, the cruise runs faster (≤ max_speed) to make up what the
  // ramps lost; a piece still never ends before the path's timing reaches its rest point.
  const Governor& g = governor_;
  const double max_speed = g.config().max_speed;
  ASSERT_GT(max_speed, 1.0);
  for (std::size_t p = 0; p < g.pieces().size(); ++p) {
    const rrnn::GovernorPiece& piece = g.pieces()[p];
    EXPECT_GE(piece.t_end, piece.s_end - 1e-9) << "piece " << p;
    EXPECT_LE(piece.speed, max_speed) << "piece " << p;
    double s[2];
    g.progress(0.5 * (piece.t_begin + piece.t_end), 1, s);
    EXPECT_LE(s[1], max_speed * (1 + 1e-12)) << "piece " << p;
  }
  GovernorConfig never_faster;
  never_faster.max_speed = 1.0;
  if (!g.pieces()[0].slowdowns.empty()) {
    EXPECT_EQ(g.pieces()[0].speed, 1.0);  // a piece that slows down does not also catch up
  }
  const Governor slow = make_governor(GetParam().kind, N(), Timing::Const, never_faster);
  for (const rrnn::GovernorPiece& piece : slow.pieces()) EXPECT_LE(piece.speed, 1.0);
  EXPECT_GT(slow.end_lag(), 0.0);
  EXPECT_LE(g.end_lag(), slow.end_lag());
}

TEST(GovernorSlowdown, SlowsOnlyTheStretchNearAnApproachedAngleBound) {
  // The elbow's reference leaves the viable sets for s ≈ 12.4–16.2 s of the path's timing
  // (and, at the speeds a ramp passes through, a little beyond): that stretch is run slower,
  // the rest of the circle at the path's own speed. One speed for the whole piece needed
  // v = 0.26, 84 s of lag; measured with the slowdown: 22.9 s.
  const Governor g = make_governor("circle125", 5, Timing::Smooth);
  ASSERT_FALSE(g.identity());
  ASSERT_EQ(g.pieces().size(), 1u);
  const rrnn::GovernorPiece& piece = g.pieces()[0];
  EXPECT_EQ(piece.speed, 1.0);
  ASSERT_EQ(piece.slowdowns.size(), 1u);
  const rrnn::GovernorSlowdown& z = piece.slowdowns[0];
  EXPECT_LT(z.speed, 1.0);
  EXPECT_LE(z.s_begin, 12.4);
  EXPECT_GE(z.s_end, 16.2);
  EXPECT_GT(z.t_begin, piece.t_begin);
  EXPECT_LT(z.t_end, piece.t_end);
  double s[2];
  g.progress(0.5 * (z.t_begin + z.t_end), 1, s);
  EXPECT_NEAR(s[1], z.speed, 1e-12);
  EXPECT_NEAR(s[0], 0.5 * (z.s_begin + z.s_end), 1e-9);
  EXPECT_LT(g.end_lag(), 25.0);
}

TEST_P(RetimedPath, ProgressIsMonotoneNonDecreasing) {
  const Governor& g = governor_;
  const int samples = 200000;
  double s[2], previous = -1;
  for (int i = 0; i <= samples; ++i) {
    const double t = (g.end_time() + 1.0) * i / samples;
    g.progress(t, 1, s);
    ASSERT_GE(s[0], previous) << "t = " << t;
    ASSERT_GE(s[1], 0.0) << "t = " << t;
    previous = s[0];
  }
  EXPECT_EQ(previous, g.path().duration());
}

TEST_P(RetimedPath, DerivativesOneToNContinuousAcrossEverySwitch) {
  const Governor& g = governor_;
  const int K = N() + 1;
  // Largest |s^(k)| over the run: a derivative's jump over 2 eps is at most 2 eps max|s^(k+1)|
  // when s^(k) is continuous; the factor 2 covers round-off.
  std::vector<double> peak(K + 1, 0.0);
  double s[rrnn::kMaxPathOrder + 1];
  for (int i = 0; i <= 20000; ++i) {
    g.progress(g.end_time() * i / 20000, K, s);
    for (int k = 0; k <= K; ++k) peak[k] = std::max(peak[k], std::abs(s[k]));
  }
  for (int k = 1; k <= K; ++k) ASSERT_GT(peak[k], 0.0) << "s^(" << k << ") never moves";
  const double eps = 1e-9;  // s
  double below[rrnn::kMaxPathOrder + 1], above[rrnn::kMaxPathOrder + 1];
  std::size_t checked = 0;
  for (const rrnn::GovernorPiece& piece : g.pieces()) {
    for (double t : knots(piece)) {
      g.progress(t - eps, K, below);
      g.progress(t + eps, K, above);
      for (int k = 1; k <= N(); ++k) {
        EXPECT_LE(std::abs(above[k] - below[k]), 2 * (2 * eps * peak[k + 1]))
            << "t = " << t << " s, s^(" << k << ")";
      }
      ++checked;
    }
  }
  EXPECT_GE(checked, g.pieces().size() * 4);
}

TEST_P(RetimedPath, ReferenceLiesOnTheGeometricPath) {
  const Governor& g = governor_;
  rrnn::TaskReference ref;
  double worst = 0;
  for (int i = 0; i < 1000; ++i) {
    g.sample(g.end_time() * i / 999, kDt, N() + 1, ref);
    worst = std::max(worst, g.path().distance_to(ref.position));
  }
  EXPECT_LE(worst, 1e-12);
}

INSTANTIATE_TEST_SUITE_P(Governor, RetimedPath,
                         testing::Values(Case{"square", 3}, Case{"square", 5}, Case{"line", 3},
                                         Case{"line", 5}, Case{"circle125", 5}),
                         case_name);

class SmoothPath : public testing::TestWithParam<Case> {};

TEST_P(SmoothPath, IsTheIdentityBitForBitSampleReference) {
  const Case c = GetParam();
  const Governor g = make_governor(c.kind, c.orders, Timing::Smooth);
  ASSERT_TRUE(g.identity());
  EXPECT_EQ(g.end_lag(), 0.0);
  EXPECT_TRUE(g.pieces().empty());
  const Path& path = g.path();
  const int order = c.orders + 1;  // what the robust cascade samples
  rrnn::TaskReference governed, own;
  for (int i = 0; i <= 2000; ++i) {
    const double t = path.duration() * 1.1 * i / 2000;  // past the end too
    g.sample(t, kDt, order, governed);
    rrnn::sample_reference(path, t, kDt, order, own);
    ASSERT_EQ(governed.order, own.order);
    ASSERT_TRUE((governed.position.array() == own.position.array()).all()) << "t = " << t;
    ASSERT_TRUE((governed.velocity.array() == own.velocity.array()).all()) << "t = " << t;
    ASSERT_TRUE((governed.now.array() == own.now.array()).all()) << "t = " << t;
    ASSERT_TRUE((governed.next.array() == own.next.array()).all()) << "t = " << t;
  }
}

INSTANTIATE_TEST_SUITE_P(Governor, SmoothPath,
                         testing::Values(Case{"square", 3}, Case{"square", 5}, Case{"line", 3},
                                         Case{"line", 5}),
                         case_name);

}  // namespace
