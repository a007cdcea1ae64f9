#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>
#include <random>
#include <string>
#include <type_traits>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/path.hpp"

namespace rrnn {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr Timing kAllTimings[] = {Timing::Smooth, Timing::Sin2, Timing::Const};

/// Success iff f throws rrnn::Error whose message carries the "rrnn: " prefix and every part.
template <class F>
::testing::AssertionResult throws_error_with(F&& f, std::initializer_list<std::string> parts) {
  try {
    f();
  } catch (const Error& e) {
    const std::string message = e.what();
    if (message.rfind("rrnn: ", 0) != 0) {
      return ::testing::AssertionFailure() << "message lacks the rrnn prefix: " << message;
    }
    for (const std::string& part : parts) {
      if (message.find(part) == std::string::npos) {
        return ::testing::AssertionFailure()
               << "message \"" << message << "\" lacks \"" << part << "\"";
      }
    }
    return ::testing::AssertionSuccess() << message;
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "threw a non-rrnn exception: " << e.what();
  }
  return ::testing::AssertionFailure() << "nothing was thrown";
}

/// Central difference of f at x; the step is taken as the representable (x+h) - (x-h) so that
/// rounding of x +- h does not enter the quotient.
template <class F>
auto central_difference(F&& f, double x, double h) {
  const double xp = x + h;
  const double xm = x - h;
  return ((f(xp) - f(xm)) / (xp - xm)).eval();
}

double smooth_monomial(double tau) {
  // The expanded form of the degree-11 smoothstep, only to show the symmetry test has teeth.
  const double t2 = tau * tau;
  const double t6 = t2 * t2 * t2;
  return t6 * (462.0 +
               tau * (-1980.0 + tau * (3465.0 + tau * (-3080.0 + tau * (1386.0 - 252.0 * tau)))));
}

/// max over [0,1] of |d^j s / d tau^j|, j = 0..7, an upper bound (rounded up) of each law.
/// Smooth: s' = 2772 w^5 with w = tau (1 - tau); j = 6, 7 from the same expansion
/// (s^(6) = 332640 (1 - 28 w + 126 w^2)(1 - 2 tau), s^(7) = -9979200 (1 - 14 w + 42 w^2)), both
/// largest at the ends; j <= 5 from dense sampling of the exact polynomial.
double derivative_bound(Timing timing, int j) {
  static const double smooth[8] = {1.0, 2.71, 11.27, 108.3, 945.8, 10395.0, 332640.0, 9979200.0};
  switch (timing) {
    case Timing::Smooth:
      return smooth[j];
    case Timing::Sin2:
      return j == 0 ? 1.0 : 0.5 * std::pow(kPi, j);
    case Timing::Const:
      return j <= 1 ? 1.0 : 0.0;
  }
  return 0.0;
}

// ---------------------------------------------------------------------------------------------
// Timing laws

TEST(PathTiming, EndValuesAreExact) {
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    EXPECT_EQ(timing_derivative(timing, 0.0, 0), 0.0);
    EXPECT_EQ(timing_derivative(timing, 1.0, 0), 1.0);
  }
}

TEST(PathTiming, SmoothDerivativesVanishAtBothEnds) {
  for (int k = 1; k <= 5; ++k) {
    SCOPED_TRACE(k);
    EXPECT_LE(std::abs(timing_derivative(Timing::Smooth, 0.0, k)), 1e-12);
    EXPECT_LE(std::abs(timing_derivative(Timing::Smooth, 1.0, k)), 1e-12);
    // ... and not trivially so: each one is far from zero somewhere inside.
    double largest = 0.0;
    for (int i = 1; i < 100; ++i) {
      largest = std::max(largest, std::abs(timing_derivative(Timing::Smooth, i / 100.0, k)));
    }
    EXPECT_GT(largest, 1.0);
  }
}

TEST(PathTiming, Sin2AndConstEndDerivatives) {
  // Sin2: velocity exactly zero at both ends, acceleration pi^2/2 at the start (the jump).
  EXPECT_EQ(timing_derivative(Timing::Sin2, 0.0, 1), 0.0);
  EXPECT_EQ(timing_derivative(Timing::Sin2, 1.0, 1), 0.0);
  EXPECT_NEAR(timing_derivative(Timing::Sin2, 0.0, 2), 0.5 * kPi * kPi, 1e-14);
  EXPECT_NEAR(timing_derivative(Timing::Sin2, 1.0, 2), -0.5 * kPi * kPi, 1e-14);
  // Const: one-sided derivative from inside the interval.
  EXPECT_EQ(timing_derivative(Timing::Const, 0.0, 1), 1.0);
  EXPECT_EQ(timing_derivative(Timing::Const, 1.0, 1), 1.0);
  EXPECT_EQ(timing_derivative(Timing::Const, 0.3, 2), 0.0);
  EXPECT_EQ(timing_derivative(Timing::Const, 0.3, 0), 0.3);
}

TEST(PathTiming, ClampedOutsideUnitIntervalHoldsStill) {
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    EXPECT_EQ(timing_derivative(timing, -0.5, 0), 0.0);
    EXPECT_EQ(timing_derivative(timing, 1.5, 0), 1.0);
    for (int k = 1; k <= 5; ++k) {
      EXPECT_EQ(timing_derivative(timing, -1e-12, k), 0.0);
      EXPECT_EQ(timing_derivative(timing, 1.0 + 1e-12, k), 0.0);
    }
  }
}

TEST(PathTiming, DerivativesMatchFiniteDifferences) {
  // Central difference of s^(k-1) with step h: truncation error <= h^2/6 max|s^(k+2)|, rounding
  // error <= c eps max|s^(k-1)| / h with c ~ 4 ulp per evaluation (8 used); twice that sum as
  // tolerance. With h = 1e-5 this is < 4e-8 of max|s^(k)| for every law and order, while a
  // wrong coefficient or a missing term is an O(1) relative error.
  constexpr double h = 1e-5;
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> tau_dist(2 * h, 1.0 - 2 * h);
  for (Timing timing : kAllTimings) {
    for (int k = 1; k <= 5; ++k) {
      SCOPED_TRACE(std::string(to_string(timing)) + " k=" + std::to_string(k));
      const double tolerance = 2.0 * (h * h / 6.0 * derivative_bound(timing, k + 2) +
                                      8.0 * kEps * derivative_bound(timing, k - 1) / h);
      for (int i = 0; i < 200; ++i) {
        const double tau = tau_dist(rng);
        const auto lower = [&](double x) {
          return Eigen::Matrix<double, 1, 1>(timing_derivative(timing, x, k - 1));
        };
        const double fd = central_difference(lower, tau, h)(0);
        ASSERT_NEAR(timing_derivative(timing, tau, k), fd, tolerance) << "tau=" << tau;
      }
    }
  }
}

TEST(PathTiming, SmoothIsSymmetricToRoundoffNearTheEnd) {
  // s(tau) = 1 - s(1 - tau) exactly in real arithmetic. tau in [0.5, 1] makes 1 - tau exact, so
  // any mismatch is evaluation error. The factored form stays within a few ulp; the monomial
  // form misses by ~1e-13..1e-12 (checked below, so the bound is known to be discriminating).
  constexpr double tolerance = 1e-15;
  std::vector<double> taus = {0.5, 0.75, 0.9, 0.99, 0.999, 1.0 - 1e-6, 1.0 - 1e-9, 1.0 - kEps};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> tail(0.5, 1.0);
  for (int i = 0; i < 20000; ++i) taus.push_back(tail(rng));
  double worst_monomial = 0.0;
  for (double tau : taus) {
    const double s = timing_derivative(Timing::Smooth, tau, 0);
    const double mirror = 1.0 - timing_derivative(Timing::Smooth, 1.0 - tau, 0);
    ASSERT_NEAR(s, mirror, tolerance) << "tau=" << tau;
    ASSERT_LE(s, 1.0 + kEps) << "tau=" << tau;  // at most an ulp of overshoot
    worst_monomial =
        std::max(worst_monomial, std::abs(smooth_monomial(tau) - (1.0 - smooth_monomial(1 - tau))));
  }
  EXPECT_GT(worst_monomial, 10 * tolerance);
}

TEST(PathTiming, InvalidArgumentsThrow) {
  EXPECT_TRUE(
      throws_error_with([] { timing_derivative(Timing::Smooth, 0.5, 13); }, {"k", "0..12", "13"}));
  EXPECT_TRUE(throws_error_with([] { timing_derivative(Timing::Sin2, 0.5, -1); }, {"k", "-1"}));
  EXPECT_TRUE(throws_error_with(
      [] { timing_derivative(Timing::Smooth, std::numeric_limits<double>::quiet_NaN(), 0); },
      {"tau", "nan"}));
  EXPECT_TRUE(throws_error_with(
      [] { timing_derivative(Timing::Const, std::numeric_limits<double>::infinity(), 1); },
      {"tau", "inf"}));
}

TEST(PathTiming, NamesRoundTrip) {
  for (Timing timing : kAllTimings) EXPECT_EQ(timing_from_string(to_string(timing)), timing);
  EXPECT_STREQ(to_string(Timing::Smooth), "smooth");
  EXPECT_STREQ(to_string(Timing::Sin2), "sin2");
  EXPECT_STREQ(to_string(Timing::Const), "const");
  EXPECT_TRUE(throws_error_with([] { timing_from_string("Smooth"); },
                                {"'Smooth'", "smooth", "sin2", "const"}));
  EXPECT_TRUE(throws_error_with([] { timing_from_string(""); }, {"''", "sin2"}));
}

// ---------------------------------------------------------------------------------------------
// Paths

const Eigen::Vector3d kTiltedU(0.6, 0.8, 0.0);
const Eigen::Vector3d kTiltedV(-0.48, 0.36, 0.8);  // unit, orthogonal to kTiltedU

struct Case {
  std::string name;
  Path path;
  std::vector<double> kink_times;  ///< s; where Const timing makes the velocity jump
  double length;                   ///< m, for the speed scale of tolerances
  Eigen::Vector3d start;
  Eigen::Vector3d end;
};

std::vector<Case> all_cases(Timing timing) {
  constexpr double T = 2.0;  // short, so that velocities and their errors are large
  std::vector<Case> cases;
  cases.push_back({"circle",
                   Path::circle({0.4, -0.1, 0.5}, 0.15, T, timing, kTiltedU, kTiltedV),
                   {},
                   2 * kPi * 0.15,
                   {0.4, -0.1, 0.5},
                   {0.4, -0.1, 0.5}});
  cases.push_back({"square",
                   Path::square({0.3, 0.1, 0.4}, 0.2, T, timing),
                   {T / 4, T / 2, 3 * T / 4},
                   0.8,
                   {0.3, 0.1, 0.4},
                   {0.3, 0.1, 0.4}});
  cases.push_back({"line",
                   Path::line({0.3, 0.0, 0.5}, {0.5, 0.2, 0.3}, T, timing),
                   {},
                   std::sqrt(0.12),
                   {0.3, 0.0, 0.5},
                   {0.5, 0.2, 0.3}});
  // Segment lengths 0.1, 0.3, 0.2 m: kinks at T/6, 4T/6.
  cases.push_back(
      {"waypoints",
       Path::waypoints({{0.3, 0.0, 0.4}, {0.4, 0.0, 0.4}, {0.4, 0.3, 0.4}, {0.4, 0.3, 0.2}}, T,
                       timing),
       {T / 6, 4 * T / 6},
       0.6,
       {0.3, 0.0, 0.4},
       {0.4, 0.3, 0.2}});
  return cases;
}

Eigen::Vector3d position_at(const Path& path, double t) {
  Eigen::Vector3d p, v;
  path.sample(t, p, v);
  return p;
}

Eigen::Vector3d velocity_at(const Path& path, double t) {
  Eigen::Vector3d p, v;
  path.sample(t, p, v);
  return v;
}

double distance_to_polyline(const Eigen::Vector3d& p, const std::vector<Eigen::Vector3d>& poly) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i + 1 < poly.size(); ++i) {
    const Eigen::Vector3d d = poly[i + 1] - poly[i];
    const double a = std::clamp((p - poly[i]).dot(d) / d.squaredNorm(), 0.0, 1.0);
    best = std::min(best, (poly[i] + a * d - p).norm());
  }
  return best;
}

static_assert(noexcept(std::declval<const Path&>().sample(0.0, std::declval<Eigen::Vector3d&>(),
                                                          std::declval<Eigen::Vector3d&>())),
              "sample() runs in the control step and must not throw");

TEST(PathSample, VelocityMatchesFiniteDifferenceOfPosition) {
  // Step h = 1e-5 s on T = 2 s: truncation h^2/6 |r'''| is ~1e-9 of the speed scale L/T for
  // these paths (|r'''| <= ~5e3 L/T^3 for the circle, where phi' cubes), rounding eps |r| / h
  // ~ 1e-10 m/s; 1e-7 of (|v| + L/T) leaves an order of magnitude margin, while a wrong factor
  // (2 pi, 1/T, a segment duration) or a missing chain-rule term is an O(1) error.
  constexpr double h = 1e-5;
  std::mt19937_64 rng(42);
  for (Timing timing : kAllTimings) {
    for (const Case& c : all_cases(timing)) {
      SCOPED_TRACE(c.name + " " + to_string(timing));
      const double T = c.path.duration();
      std::uniform_real_distribution<double> time(2 * h, T - 2 * h);
      int checked = 0;
      while (checked < 300) {
        const double t = time(rng);
        const bool near_kink = std::any_of(c.kink_times.begin(), c.kink_times.end(),
                                           [&](double k) { return std::abs(t - k) < 2 * h; });
        if (near_kink && timing == Timing::Const) continue;
        const Eigen::Vector3d v = velocity_at(c.path, t);
        const Eigen::Vector3d fd =
            central_difference([&](double x) { return position_at(c.path, x); }, t, h);
        const double tolerance = 1e-7 * (v.norm() + c.length / T);
        ASSERT_LE((v - fd).norm(), tolerance)
            << "t=" << t << " v=" << v.transpose() << " fd=" << fd.transpose();
        ++checked;
      }
    }
  }
}

TEST(PathSample, RestBeforeStartAndAfterEnd) {
  for (Timing timing : kAllTimings) {
    for (const Case& c : all_cases(timing)) {
      SCOPED_TRACE(c.name + " " + to_string(timing));
      const double T = c.path.duration();
      for (double t : {-1e-9, -1.0, -std::numeric_limits<double>::infinity()}) {
        Eigen::Vector3d p, v;
        c.path.sample(t, p, v);
        EXPECT_EQ(p, c.start) << "t=" << t;
        EXPECT_EQ(v, Eigen::Vector3d::Zero()) << "t=" << t;
      }
      for (double t : {T, T + 1e-9, T + 5.0, std::numeric_limits<double>::infinity()}) {
        Eigen::Vector3d p, v;
        c.path.sample(t, p, v);
        EXPECT_EQ(p, c.end) << "t=" << t;
        EXPECT_EQ(v, Eigen::Vector3d::Zero()) << "t=" << t;
      }
      // No jump into or out of the rest states.
      EXPECT_LE((position_at(c.path, 0.0) - c.start).norm(), 1e-15);
      EXPECT_LE((position_at(c.path, T * (1 - 1e-12)) - c.end).norm(), 1e-11);
    }
  }
}

TEST(PathSample, NanTimeGivesNanOutputs) {
  const Path path = Path::line({0, 0, 0}, {1, 0, 0}, 1.0, Timing::Smooth);
  Eigen::Vector3d p, v;
  path.sample(std::numeric_limits<double>::quiet_NaN(), p, v);
  EXPECT_TRUE(p.array().isNaN().all());
  EXPECT_TRUE(v.array().isNaN().all());
}

TEST(PathCircle, StaysOnTheCircleInItsPlane) {
  const Eigen::Vector3d start(0.4, -0.1, 0.5);
  constexpr double R = 0.15;
  const Eigen::Vector3d centre = start - R * kTiltedU;
  const Eigen::Vector3d normal = kTiltedU.cross(kTiltedV);
  std::mt19937_64 rng(3);
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    const Path path = Path::circle(start, R, 3.0, timing, kTiltedU, kTiltedV);
    std::uniform_real_distribution<double> time(0.0, 3.0);
    for (int i = 0; i < 500; ++i) {
      const double t = time(rng);
      Eigen::Vector3d p, v;
      path.sample(t, p, v);
      const Eigen::Vector3d radial = p - centre;
      ASSERT_NEAR(radial.norm(), R, 1e-12) << "t=" << t;
      ASSERT_NEAR(radial.dot(normal), 0.0, 1e-12) << "t=" << t;
      ASSERT_NEAR(v.dot(normal), 0.0, 1e-12) << "t=" << t;
      ASSERT_NEAR(v.dot(radial), 0.0, 1e-12 * (1 + v.norm())) << "t=" << t;  // tangential
    }
  }
}

TEST(PathCircle, SmoothHalfwayIsTheOppositePoint) {
  const Eigen::Vector3d start(0.5, 0.0, 0.3);
  const Path path = Path::circle(start, 0.15, 30.0, Timing::Smooth);
  // s(1/2) = 1/2 by symmetry, so phi = pi: start - 2 R u with the default u = base y.
  EXPECT_LE((position_at(path, 15.0) - Eigen::Vector3d(0.5, -0.3, 0.3)).norm(), 1e-12);
  // Counter-clockwise about u x v = base x: a quarter turn reaches c + R v = (0.5, -0.15, 0.45).
  const double quarter = [] {  // s(tau) = 1/4
    double lo = 0.0, hi = 0.5;
    for (int i = 0; i < 200; ++i) {
      const double mid = 0.5 * (lo + hi);
      (timing_derivative(Timing::Smooth, mid, 0) < 0.25 ? lo : hi) = mid;
    }
    return lo;
  }();
  EXPECT_LE((position_at(path, 30.0 * quarter) - Eigen::Vector3d(0.5, -0.15, 0.45)).norm(), 1e-9);
}

TEST(PathCircle, Sin2CompletesExactlyOneTurn) {
  const Eigen::Vector3d start(0.5, 0.0, 0.3);
  constexpr double R = 0.15;
  constexpr double T = 12.0;
  const Path path = Path::circle(start, R, T, Timing::Sin2);
  const Eigen::Vector3d centre = start - R * Eigen::Vector3d::UnitY();
  const auto angle = [&](double t) {
    const Eigen::Vector3d radial = position_at(path, t) - centre;
    return std::atan2(radial.z(), radial.y());
  };
  // sin^2(pi/6) = 1/4, sin^2(pi/4) = 1/2, sin^2(pi/3) = 3/4: phi = pi/2, pi, 3 pi/2.
  EXPECT_LE((position_at(path, T / 3) - (centre + R * Eigen::Vector3d::UnitZ())).norm(), 1e-12);
  EXPECT_LE((position_at(path, T / 2) - (centre - R * Eigen::Vector3d::UnitY())).norm(), 1e-12);
  EXPECT_LE((position_at(path, 2 * T / 3) - (centre - R * Eigen::Vector3d::UnitZ())).norm(), 1e-12);
  // Unwrapped angle over dense samples up to T: exactly one positive turn, never backwards.
  constexpr int n = 20000;
  double previous = angle(0.0);
  double unwrapped = 0.0;
  for (int i = 1; i <= n; ++i) {
    const double t = T * i / n;
    const double current = i == n ? angle(T * (1 - 1e-15)) : angle(t);
    double step = current - previous;
    if (step > kPi) step -= 2 * kPi;
    if (step < -kPi) step += 2 * kPi;
    ASSERT_GE(step, -1e-12) << "t=" << t;
    unwrapped += step;
    previous = current;
  }
  EXPECT_NEAR(unwrapped, 2 * kPi, 1e-9);
}

TEST(PathSquare, VisitsCornersAtQuarterPeriodsAtRest) {
  const Eigen::Vector3d start(0.3, 0.1, 0.4);
  constexpr double L = 0.2;
  constexpr double T = 20.0;
  const std::vector<Eigen::Vector3d> corners = {start, start + Eigen::Vector3d(0, L, 0),
                                                start + Eigen::Vector3d(0, L, L),
                                                start + Eigen::Vector3d(0, 0, L), start};
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    const Path path = Path::square(start, L, T, timing);
    ASSERT_EQ(path.vertices().size(), 5u);
    for (std::size_t k = 0; k < 5; ++k) {
      SCOPED_TRACE(k);
      EXPECT_LE((path.vertices()[k] - corners[k]).norm(), 1e-15);
      Eigen::Vector3d p, v;
      path.sample(static_cast<double>(k) * T / 4, p, v);
      EXPECT_LE((p - corners[k]).norm(), 1e-15);
      if (timing != Timing::Const) {
        EXPECT_LE(v.norm(), 1e-15);
      }
      if (k < 4) {
        // Halfway along each side: at the midpoint for the symmetric laws, moving along it.
        path.sample((static_cast<double>(k) + 0.5) * T / 4, p, v);
        EXPECT_LE((p - 0.5 * (corners[k] + corners[k + 1])).norm(), 1e-12);
        const Eigen::Vector3d side = corners[k + 1] - corners[k];
        EXPECT_NEAR(v.dot(side) / (v.norm() * side.norm()), 1.0, 1e-12);
      }
    }
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> time(0.0, T);
    for (int i = 0; i < 500; ++i) {
      const double t = time(rng);
      ASSERT_LE(distance_to_polyline(position_at(path, t), corners), 1e-12) << "t=" << t;
    }
  }
}

TEST(PathSquare, FollowsTheGivenPlane) {
  const Path path = Path::square({0, 0, 0}, 1.0, 4.0, Timing::Smooth, Eigen::Vector3d::UnitX(),
                                 Eigen::Vector3d::UnitY());
  EXPECT_LE((position_at(path, 1.0) - Eigen::Vector3d(1, 0, 0)).norm(), 1e-15);
  EXPECT_LE((position_at(path, 2.0) - Eigen::Vector3d(1, 1, 0)).norm(), 1e-15);
  EXPECT_LE((position_at(path, 3.0) - Eigen::Vector3d(0, 1, 0)).norm(), 1e-15);
}

TEST(PathLine, MovesMonotonicallyAlongTheSegment) {
  const Eigen::Vector3d a(0.3, 0.0, 0.5);
  const Eigen::Vector3d b(0.5, 0.2, 0.3);
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    const Path path = Path::line(a, b, 5.0, timing);
    EXPECT_LE((position_at(path, 2.5) - 0.5 * (a + b)).norm(), 1e-12);
    double previous = 0.0;
    for (int i = 1; i < 1000; ++i) {
      const Eigen::Vector3d p = position_at(path, 5.0 * i / 1000);
      ASSERT_LE(distance_to_polyline(p, {a, b}), 1e-15);
      const double progress = (p - a).dot(b - a) / (b - a).squaredNorm();
      ASSERT_GE(progress, previous);
      previous = progress;
    }
  }
}

TEST(PathWaypoints, HitsEveryPointAtLengthProportionalTimes) {
  // Segment lengths 0.1, 0.3, 0.2 m of 0.6 m: points at T/6, 4T/6 and T.
  const std::vector<Eigen::Vector3d> points = {
      {0.3, 0.0, 0.4}, {0.4, 0.0, 0.4}, {0.4, 0.3, 0.4}, {0.4, 0.3, 0.2}};
  constexpr double T = 6.0;
  const double times[] = {0.0, 1.0, 4.0, 6.0};
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    const Path path = Path::waypoints(points, T, timing);
    ASSERT_EQ(path.vertices().size(), points.size());
    for (std::size_t k = 0; k < points.size(); ++k) {
      SCOPED_TRACE(k);
      EXPECT_EQ(path.vertices()[k], points[k]);
      Eigen::Vector3d p, v;
      path.sample(times[k], p, v);
      EXPECT_LE((p - points[k]).norm(), 1e-12);
      if (timing != Timing::Const) {
        EXPECT_LE(v.norm(), 1e-12);
      }
    }
    // Equal peak speed on every segment: Const gives the same speed L/T everywhere.
    if (timing == Timing::Const) {
      for (double t : {0.5, 2.0, 5.5}) EXPECT_NEAR(velocity_at(path, t).norm(), 0.1, 1e-12);
    }
    Eigen::Vector3d p, v;
    path.sample(T + 1.0, p, v);
    EXPECT_EQ(p, points.back());
    EXPECT_EQ(v, Eigen::Vector3d::Zero());
  }
}

TEST(PathWaypoints, TwoPointsAreALine) {
  const Path a = Path::waypoints({{0, 0, 0}, {1, 2, 3}}, 2.0, Timing::Sin2);
  const Path b = Path::line({0, 0, 0}, {1, 2, 3}, 2.0, Timing::Sin2);
  for (double t : {0.1, 0.7, 1.3, 1.9}) {
    EXPECT_EQ(position_at(a, t), position_at(b, t));
    EXPECT_EQ(velocity_at(a, t), velocity_at(b, t));
  }
}

TEST(PathAccessors, KindTimingDurationVertices) {
  const Path circle = Path::circle({0.5, 0, 0.3}, 0.15, 30.0, Timing::Smooth);
  EXPECT_EQ(circle.kind(), PathKind::Circle);
  EXPECT_EQ(circle.timing(), Timing::Smooth);
  EXPECT_EQ(circle.duration(), 30.0);
  EXPECT_TRUE(circle.vertices().empty());
  const Path square = Path::square({0, 0, 0}, 0.1, 8.0, Timing::Const);
  EXPECT_EQ(square.kind(), PathKind::Square);
  EXPECT_EQ(square.timing(), Timing::Const);
  EXPECT_EQ(square.duration(), 8.0);
  const Path line = Path::line({0, 0, 0}, {0, 0, 1}, 3.0, Timing::Sin2);
  EXPECT_EQ(line.kind(), PathKind::Line);
  ASSERT_EQ(line.vertices().size(), 2u);
  EXPECT_EQ(line.vertices()[1], Eigen::Vector3d(0, 0, 1));
  const Path way = Path::waypoints({{0, 0, 0}, {1, 0, 0}, {1, 1, 0}}, 4.0, Timing::Smooth);
  EXPECT_EQ(way.kind(), PathKind::Waypoints);
  EXPECT_EQ(way.vertices().size(), 3u);
  EXPECT_STREQ(to_string(PathKind::Waypoints), "waypoints");
}

TEST(PathAccessors, ToStringIsPasteable) {
  EXPECT_EQ(Path::circle({0.5, 0, 0.3}, 0.15, 30.0, Timing::Smooth).to_string(),
            "Path::circle(start=(0.5, 0, 0.3), radius=0.15 m, duration=30 s, timing=smooth)");
  EXPECT_EQ(Path::square({0, 0.1, 0}, 0.2, 8.0, Timing::Sin2, kTiltedU, kTiltedV).to_string(),
            "Path::square(start=(0, 0.1, 0), side=0.2 m, duration=8 s, timing=sin2, "
            "u=(0.6, 0.8, 0), v=(-0.48, 0.36, 0.8))");
  EXPECT_EQ(Path::line({0, 0, 0}, {1, 2, 3}, 2.5, Timing::Const).to_string(),
            "Path::line(start=(0, 0, 0), end=(1, 2, 3), duration=2.5 s, timing=const)");
  EXPECT_EQ(Path::waypoints({{0, 0, 0}, {1, 0, 0}}, 4.0, Timing::Smooth).to_string(),
            "Path::waypoints(points=[(0, 0, 0), (1, 0, 0)], duration=4 s, timing=smooth)");
  // Round-trip precision: default stream precision would print "0.123457".
  EXPECT_NE(Path::circle({0.5, 0, 0.3}, 0.123456789012345, 30.0, Timing::Smooth)
                .to_string()
                .find("radius=0.123456789012345 m"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Derivatives of every order

/// max over tau in [0,1] of |s^(j)(tau)|, from 20001 samples plus 10 %: these are polynomials or
/// sinusoids with a handful of extrema, so the grid maximum is within far less than 10 %.
double sampled_bound(Timing timing, int j) {
  double m = 0.0;
  for (int i = 0; i <= 20000; ++i) m = std::max(m, std::abs(timing_derivative(timing, i / 2e4, j)));
  return 1.1 * m + 1e-300;
}

TEST(PathTiming, HighOrdersMatchFiniteDifferences) {
  // As DerivativesMatchFiniteDifferences, orders 6..10 (the order k + 2 in the truncation bound
  // stays within 12). Rounding of s^(k-1) is taken as 64 ulp: its terms are up to 1e9.
  constexpr double h = 1e-5;
  std::mt19937_64 rng(20261216);
  std::uniform_real_distribution<double> tau_dist(2 * h, 1.0 - 2 * h);
  for (Timing timing : kAllTimings) {
    for (int k = 6; k <= 10; ++k) {
      SCOPED_TRACE(std::string(to_string(timing)) + " k=" + std::to_string(k));
      const double tolerance = 2.0 * (h * h / 6.0 * sampled_bound(timing, k + 2) +
                                      64.0 * kEps * sampled_bound(timing, k - 1) / h);
      for (int i = 0; i < 200; ++i) {
        const double tau = tau_dist(rng);
        const auto lower = [&](double x) {
          return Eigen::Matrix<double, 1, 1>(timing_derivative(timing, x, k - 1));
        };
        const double fd = central_difference(lower, tau, h)(0);
        ASSERT_NEAR(timing_derivative(timing, tau, k), fd, tolerance) << "tau=" << tau;
      }
    }
  }
}

TEST(PathTiming, SmoothHighOrdersInClosedForm) {
  // s^(6) = 332640 (1 - 28 w + 126 w^2)(1 - 2 tau), s^(7) = -9979200 (1 - 14 w + 42 w^2) with
  // w = tau (1 - tau); s^(11) = -2772 * 10! (s' = 2772 tau^5 (1 - tau)^5 has leading term
  // -2772 tau^10); s^(12) = 0.
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> tau_dist(0.0, 1.0);
  for (int i = 0; i < 500; ++i) {
    const double tau = i == 0 ? 0.0 : i == 1 ? 1.0 : tau_dist(rng);
    const double w = tau * (1 - tau);
    const double s6 = 332640.0 * (1 - 28 * w + 126 * w * w) * (1 - 2 * tau);
    const double s7 = -9979200.0 * (1 - 14 * w + 42 * w * w);
    ASSERT_NEAR(timing_derivative(Timing::Smooth, tau, 6), s6, 1e-12 * 332640.0) << tau;
    ASSERT_NEAR(timing_derivative(Timing::Smooth, tau, 7), s7, 1e-12 * 9979200.0) << tau;
    ASSERT_NEAR(timing_derivative(Timing::Smooth, tau, 11), -2772.0 * 3628800.0, 1e-3) << tau;
    ASSERT_EQ(timing_derivative(Timing::Smooth, tau, 12), 0.0) << tau;
  }
  // Not C^infinity at the ends: the 6th derivative jumps from 0 (held still) to 332640.
  EXPECT_EQ(timing_derivative(Timing::Smooth, -1e-12, 6), 0.0);
  EXPECT_NEAR(timing_derivative(Timing::Smooth, 0.0, 6), 332640.0, 1e-9);
}

TEST(PathTiming, Sin2HighOrdersInClosedForm) {
  std::mt19937_64 rng(100);
  std::uniform_real_distribution<double> tau_dist(0.0, 1.0);
  const long double pi = 3.141592653589793238462643383279502884L;
  for (int k = 1; k <= kMaxPathOrder; ++k) {
    const long double amplitude = 0.5L * std::pow(pi, static_cast<long double>(k));
    for (int i = 0; i < 200; ++i) {
      const double tau = tau_dist(rng);
      const long double exact = -amplitude * std::cos(pi * tau + k * pi / 2);
      ASSERT_NEAR(timing_derivative(Timing::Sin2, tau, k), static_cast<double>(exact),
                  1e-14 * static_cast<double>(amplitude))
          << "k=" << k << " tau=" << tau;
    }
  }
}

// noexcept is part of the function type in C++17 (a call expression would also test the
// conversion to Eigen::Ref, which Eigen does not declare noexcept).
static_assert(
    std::is_same_v<decltype(&Path::sample_derivatives),
                   void (Path::*)(double, int, Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>>)
                       const noexcept>,
    "sample_derivatives() runs in the control step and must not throw");

using Derivatives = Eigen::Matrix<double, 3, kMaxPathOrder + 1>;

Derivatives derivatives_at(const Path& path, double t, int order = kMaxPathOrder) {
  Derivatives d;
  d.setConstant(-12345.0);  // columns past `order` must stay untouched
  path.sample_derivatives(t, order, d);
  return d;
}

/// Times where a segment starts or ends (0, corners/waypoints, T): derivatives jump there.
std::vector<double> boundaries(const Case& c) {
  std::vector<double> b = c.kink_times;
  b.push_back(0.0);
  b.push_back(c.path.duration());
  return b;
}

/// The cases of all_cases with duration T instead of 2 s (kink times scaled with it).
std::vector<Case> cases_with_duration(Timing timing, double T) {
  std::vector<Case> cases = all_cases(timing);
  for (Case& c : cases) {
    const double scale = T / c.path.duration();
    for (double& k : c.kink_times) k *= scale;
    if (c.name == "circle") {
      c.path = Path::circle(c.start, 0.15, T, timing, kTiltedU, kTiltedV);
    } else if (c.name == "square") {
      c.path = Path::square(c.start, 0.2, T, timing);
    } else if (c.name == "line") {
      c.path = Path::line(c.start, c.end, T, timing);
    } else {
      c.path = Path::waypoints(c.path.vertices(), T, timing);
    }
  }
  return cases;
}

TEST(PathDerivatives, OrdersZeroAndOneAreSampleBitForBit) {
  std::mt19937_64 rng(17);
  for (Timing timing : kAllTimings) {
    for (const Case& c : all_cases(timing)) {
      SCOPED_TRACE(c.name + " " + to_string(timing));
      const double T = c.path.duration();
      std::uniform_real_distribution<double> time(-0.1 * T, 1.1 * T);
      std::vector<double> times = boundaries(c);
      for (int i = 0; i < 500; ++i) times.push_back(time(rng));
      for (double t : times) {
        Eigen::Vector3d p, v;
        c.path.sample(t, p, v);
        for (int order : {1, 5, kMaxPathOrder}) {
          const Derivatives d = derivatives_at(c.path, t, order);
          ASSERT_EQ(Eigen::Vector3d(d.col(0)), p) << "t=" << t;
          ASSERT_EQ(Eigen::Vector3d(d.col(1)), v) << "t=" << t;
          if (order < kMaxPathOrder) {
            ASSERT_EQ(d(0, order + 1), -12345.0);
          }
        }
        Eigen::Matrix<double, 3, 1> only(0, 0, 0);
        c.path.sample_derivatives(t, 0, only);
        ASSERT_EQ(Eigen::Vector3d(only), p) << "t=" << t;
      }
    }
  }
}

TEST(PathDerivatives, EachOrderIsTheDerivativeOfTheOneBelow) {
  // Central difference, formed in long double, of the computed r^(k-1) against r^(k), k = 1..9,
  // at interior points at least 2h from every segment boundary. Error bound as for the timing
  // laws: truncation h^2/6 M_(k+2) plus rounding 64 eps M_(k-1)/h, with M_j the largest |r^(j)|
  // over the path (sampled, plus 10 %); twice that as tolerance. With h = 1e-5 T this is a small
  // fraction of M_k in every case, against O(1) for a wrong chain-rule term. Order 0 is anchored
  // to sample() above, so by induction every order is the derivative of the position.
  std::mt19937_64 rng(23);
  for (double duration : {2.0, 30.0}) {
    for (Timing timing : kAllTimings) {
      for (const Case& c : cases_with_duration(timing, duration)) {
        SCOPED_TRACE(c.name + " " + to_string(timing) + " T=" + std::to_string(duration));
        const double T = c.path.duration();
        Eigen::Matrix<double, kMaxPathOrder + 1, 1> M;
        M.setZero();
        for (int i = 0; i < 20000; ++i) {
          const Derivatives d = derivatives_at(c.path, T * i / 20000.0);
          for (int j = 0; j <= kMaxPathOrder; ++j) M(j) = std::max(M(j), d.col(j).norm());
        }
        M = (1.1 * M.array() + 1e-300).matrix();
        const double h = 1e-5 * T;
        const std::vector<double> kinks = boundaries(c);
        std::uniform_real_distribution<double> time(0.0, T);
        int checked = 0;
        while (checked < 100) {
          const double t = time(rng);
          if (std::any_of(kinks.begin(), kinks.end(),
                          [&](double k) { return std::abs(t - k) < 2 * h; }))
            continue;
          const double tp = t + h, tm = t - h;
          const Derivatives d = derivatives_at(c.path, t);
          const Derivatives dp = derivatives_at(c.path, tp);
          const Derivatives dm = derivatives_at(c.path, tm);
          for (int k = 1; k <= 9; ++k) {
            const double tolerance = 2.0 * (h * h / 6.0 * M(k + 2) + 64.0 * kEps * M(k - 1) / h);
            for (int axis = 0; axis < 3; ++axis) {
              const long double fd = (static_cast<long double>(dp(axis, k - 1)) - dm(axis, k - 1)) /
                                     (static_cast<long double>(tp) - tm);
              ASSERT_NEAR(d(axis, k), static_cast<double>(fd), tolerance)
                  << "t=" << t << " k=" << k << " axis=" << axis << " M_k=" << M(k);
            }
          }
          ++checked;
        }
      }
    }
  }
}

TEST(PathDerivatives, CircleSecondAndThirdOrderInClosedForm) {
  // r = c + R e with e = cos(phi) u + sin(phi) v and e_perp = -sin(phi) u + cos(phi) v:
  //   second derivative R (phi2 e_perp - phi1^2 e),
  //   third derivative  R ((phi3 - phi1^3) e_perp - 3 phi1 phi2 e),
  // phi_k the k-th time derivative of phi.
  constexpr double R = 0.15, T = 3.0;
  const Eigen::Vector3d start(0.4, -0.1, 0.5);
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> time(0.0, T);
  for (Timing timing : kAllTimings) {
    SCOPED_TRACE(to_string(timing));
    const Path path = Path::circle(start, R, T, timing, kTiltedU, kTiltedV);
    for (int i = 0; i < 300; ++i) {
      const double t = time(rng), tau = t / T;
      const double phi = 2 * kPi * timing_derivative(timing, tau, 0);
      const double p1 = 2 * kPi * timing_derivative(timing, tau, 1) / T;
      const double p2 = 2 * kPi * timing_derivative(timing, tau, 2) / (T * T);
      const double p3 = 2 * kPi * timing_derivative(timing, tau, 3) / (T * T * T);
      const Eigen::Vector3d e = std::cos(phi) * kTiltedU + std::sin(phi) * kTiltedV;
      const Eigen::Vector3d ep = -std::sin(phi) * kTiltedU + std::cos(phi) * kTiltedV;
      const Eigen::Vector3d r2 = R * (p2 * ep - p1 * p1 * e);
      const Eigen::Vector3d r3 = R * ((p3 - p1 * p1 * p1) * ep - 3 * p1 * p2 * e);
      const Derivatives d = derivatives_at(path, t, 3);
      ASSERT_LE((Eigen::Vector3d(d.col(2)) - r2).norm(), 1e-14 * (1 + r2.norm())) << t;
      ASSERT_LE((Eigen::Vector3d(d.col(3)) - r3).norm(), 1e-14 * (1 + r3.norm())) << t;
    }
  }
}

TEST(PathDerivatives, CornersAreOneSidedFromTheNextSegment) {
  // At a square corner the derivatives are those of the side that starts there. For smooth
  // timing orders 1..5 vanish and order 6 is the first non-zero one: 332640 / T_side^6 * side.
  constexpr double L = 0.2, T = 8.0;
  const Eigen::Vector3d start(0.3, 0.1, 0.4);
  const Path path = Path::square(start, L, T, Timing::Smooth);
  const Eigen::Vector3d sides[4] = {L * Eigen::Vector3d::UnitY(), L * Eigen::Vector3d::UnitZ(),
                                    -L * Eigen::Vector3d::UnitY(), -L * Eigen::Vector3d::UnitZ()};
  const double t_side = T / 4;
  for (int corner = 0; corner < 4; ++corner) {
    const Derivatives d = derivatives_at(path, corner * t_side);
    for (int k = 1; k <= 5; ++k) EXPECT_LE(d.col(k).norm(), 1e-12) << corner << " k=" << k;
    const Eigen::Vector3d expected = 332640.0 / std::pow(t_side, 6) * sides[corner];
    EXPECT_LE((Eigen::Vector3d(d.col(6)) - expected).norm(), 1e-12 * expected.norm()) << corner;
    // Just before the corner the previous side ends with s^(6)(1) = -332640 along its own
    // direction.
    if (corner > 0) {
      const Derivatives before = derivatives_at(path, std::nextafter(corner * t_side, 0.0));
      const Eigen::Vector3d previous = -332640.0 / std::pow(t_side, 6) * sides[corner - 1];
      EXPECT_LE((Eigen::Vector3d(before.col(6)) - previous).norm(), 1e-6 * previous.norm());
    }
  }
}

TEST(PathDerivatives, RestBeforeAndAfterAndInvalidRequests) {
  const double inf = std::numeric_limits<double>::infinity();
  for (Timing timing : kAllTimings) {
    for (const Case& c : all_cases(timing)) {
      SCOPED_TRACE(c.name + " " + to_string(timing));
      const double T = c.path.duration();
      for (double t : {-1.0, -1e-300, T, T + 1.0, inf}) {
        const Derivatives d = derivatives_at(c.path, t);
        EXPECT_EQ(Eigen::Vector3d(d.col(0)), t < 0 ? c.start : c.end) << t;
        EXPECT_EQ(d.rightCols(kMaxPathOrder).norm(), 0.0) << t;
      }
      EXPECT_TRUE(derivatives_at(c.path, std::nan("")).array().isNaN().all());
      EXPECT_TRUE(derivatives_at(c.path, 0.5, -1).array().isNaN().all());
      Eigen::Matrix<double, 3, kMaxPathOrder + 2> big;
      c.path.sample_derivatives(0.5, kMaxPathOrder + 1, big);
      EXPECT_TRUE(big.array().isNaN().all());
      Eigen::Matrix3Xd narrow(3, 3);
      c.path.sample_derivatives(0.5, 3, narrow);  // needs 4 columns
      EXPECT_TRUE(narrow.array().isNaN().all());
      // A block of a larger matrix works as the output.
      Eigen::Matrix<double, 3, 8> wide = Eigen::Matrix<double, 3, 8>::Constant(7.0);
      c.path.sample_derivatives(0.5, 3, wide.middleCols(2, 4));
      EXPECT_EQ(Eigen::Vector3d(wide.col(2)), position_at(c.path, 0.5));
      EXPECT_EQ(wide(0, 1), 7.0);
      EXPECT_EQ(wide(0, 6), 7.0);
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Validation

constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(PathValidation, Circle) {
  const Eigen::Vector3d s(0.5, 0, 0.3);
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  const auto circle = [&](Eigen::Vector3d start, double r, double T, Eigen::Vector3d u,
                          Eigen::Vector3d v) {
    return [=] { Path::circle(start, r, T, Timing::Smooth, u, v); };
  };
  EXPECT_TRUE(
      throws_error_with(circle(s, -0.1, 1, y, z), {"path circle", "radius", "> 0 m", "-0.1"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.0, 1, y, z), {"radius", "> 0 m", "got 0"}));
  EXPECT_TRUE(throws_error_with(circle(s, kNan, 1, y, z), {"radius", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(circle(s, kInf, 1, y, z), {"radius", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 0.0, y, z), {"duration", "> 0 s", "got 0"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, -2.0, y, z), {"duration", "-2"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, kNan, y, z), {"duration", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(circle({0.5, kNan, 0}, 0.1, 1, y, z), {"start", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, {0, kInf, 0}, z), {"u", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, y, {kNan, 0, 1}), {"v", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, 2 * y, z), {"u", "unit", "1e-09", "= 2"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, y, 0.5 * z), {"v", "unit", "0.5"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, (1 + 1e-8) * y, z), {"u", "1.00000001"}));
  EXPECT_TRUE(
      throws_error_with(circle(s, 0.1, 1, y, {0, 0.6, 0.8}), {"orthogonal", "1e-09", "u.v = 0.6"}));
  EXPECT_TRUE(throws_error_with(circle(s, 0.1, 1, y, {0, 2e-9, 1}), {"orthogonal", "2e-09"}));
  // Just inside the tolerances is accepted.
  EXPECT_NO_THROW(circle(s, 0.1, 1, (1 + 1e-10) * y, z)());
  EXPECT_NO_THROW(circle(s, 0.1, 1, y, Eigen::Vector3d(0, 1e-10, 1))());
}

TEST(PathValidation, Square) {
  const Eigen::Vector3d s(0.5, 0, 0.3);
  const Eigen::Vector3d y = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
  const auto square = [&](Eigen::Vector3d start, double side, double T, Eigen::Vector3d u,
                          Eigen::Vector3d v) {
    return [=] { Path::square(start, side, T, Timing::Sin2, u, v); };
  };
  EXPECT_TRUE(
      throws_error_with(square(s, -0.1, 1, y, z), {"path square", "side", "> 0 m", "-0.1"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.0, 1, y, z), {"side", "got 0"}));
  EXPECT_TRUE(throws_error_with(square(s, kInf, 1, y, z), {"side", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, -1e-3, y, z), {"duration", "> 0 s", "-0.001"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, kInf, y, z), {"duration", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(square({kInf, 0, 0}, 0.1, 1, y, z), {"start", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, 1, 3 * y, z), {"u", "unit", "3"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, 1, y, {1, 1, 0}), {"v", "unit", "1.414"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, 1, y, y), {"orthogonal", "u.v = 1"}));
  EXPECT_TRUE(throws_error_with(square(s, 0.1, 1, {kNan, 0, 0}, z), {"u", "finite"}));
}

TEST(PathValidation, Line) {
  const Eigen::Vector3d a(0.1, 0.2, 0.3);
  const Eigen::Vector3d b(0.2, 0.2, 0.3);
  EXPECT_TRUE(throws_error_with([&] { Path::line(a, a, 1.0, Timing::Smooth); },
                                {"path line", "start and end", "differ", "(0.1, 0.2, 0.3)"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::line({kNan, 0, 0}, b, 1.0, Timing::Smooth);
      },
      {"start", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::line(a, {0, 0, -kInf}, 1.0, Timing::Smooth);
      },
      {"end", "finite", "-inf"}));
  EXPECT_TRUE(throws_error_with([&] { Path::line(a, b, 0.0, Timing::Smooth); },
                                {"duration", "> 0 s", "got 0"}));
  EXPECT_TRUE(
      throws_error_with([&] { Path::line(a, b, -3.5, Timing::Smooth); }, {"duration", "-3.5"}));
  EXPECT_TRUE(throws_error_with([&] { Path::line(a, b, kNan, Timing::Smooth); },
                                {"duration", "finite", "nan"}));
}

TEST(PathValidation, Waypoints) {
  const Eigen::Vector3d a(0, 0, 0);
  const Eigen::Vector3d b(1, 0, 0);
  const Eigen::Vector3d c(1, 1, 0);
  EXPECT_TRUE(throws_error_with([&] { Path::waypoints({}, 1.0, Timing::Smooth); },
                                {"path waypoints", "at least 2", "got 0"}));
  EXPECT_TRUE(throws_error_with([&] { Path::waypoints({a}, 1.0, Timing::Smooth); },
                                {"at least 2", "got 1"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, b, b, c}, 1.0, Timing::Smooth);
      },
      {"segment 1", "point 1 -> point 2", "zero length", "(1, 0, 0)"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, a}, 1.0, Timing::Smooth);
      },
      {"segment 0", "zero length"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, b, Eigen::Vector3d(0, kNan, 0)}, 1.0, Timing::Smooth);
      },
      {"point 2", "finite", "nan"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, b, c}, -1.0, Timing::Smooth);
      },
      {"duration", "> 0 s", "-1"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, b, c}, kInf, Timing::Smooth);
      },
      {"duration", "finite", "inf"}));
  EXPECT_TRUE(throws_error_with(
      [&] {
        Path::waypoints({a, Eigen::Vector3d(1e308, 0, 0), Eigen::Vector3d(-1e308, 0, 0)}, 1.0,
                        Timing::Smooth);
      },
      {"total length", "finite", "inf"}));
}

}  // namespace
}  // namespace rrnn
