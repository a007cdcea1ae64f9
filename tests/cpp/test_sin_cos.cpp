// rrnn::detail::sin_cos, the joint-angle sin/cos of the kinematics kernels, against libm: a few
// 1e-16 absolute over the angles a joint can have, exact quadrants, libm's values beyond 1e5 rad
// and for inf and NaN.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "rrnn/kinematics.hpp"

namespace {

TEST(SinCos, AgreesWithLibmToAFewUlpsOfOne) {
  std::mt19937_64 rng(3);
  std::vector<double> x;
  for (double range : {1e-8, 1.0, 4.0, 40.0, 1e4}) {
    std::uniform_real_distribution<double> u(-range, range);
    for (int i = 0; i < 50000; ++i) x.push_back(u(rng));
  }
  // Multiples of π/4 and their neighbours: quadrant boundaries and the edge of the kernels.
  for (int k = -64; k <= 64; ++k) {
    const double b = k * 0.78539816339744830962;
    x.insert(x.end(), {b, std::nextafter(b, -10.0), std::nextafter(b, 10.0)});
  }
  x.insert(x.end(), {0.0, -0.0, 99999.9, -99999.9});
  std::vector<double> s(x.size()), c(x.size());
  rrnn::detail::sin_cos(x.data(), static_cast<int>(x.size()), s.data(), c.data());
  double worst = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double es = std::abs(s[i] - std::sin(x[i])), ec = std::abs(c[i] - std::cos(x[i]));
    worst = std::max({worst, es, ec});
    ASSERT_LE(std::max(es, ec), 4e-16)
        << "x = " << x[i] << " rad: sin " << s[i] << " vs " << std::sin(x[i]) << ", cos " << c[i]
        << " vs " << std::cos(x[i]);
  }
  RecordProperty("worst_abs_error", std::to_string(worst));
}

TEST(SinCos, SmallBatchesOfJointAnglesMatchTheBigBatch) {
  const double q[7] = {0.1, -2.9, 3.14159, 1.5707963267948966, -0.7, 2.2, -1.3};
  double s[7], c[7];
  rrnn::detail::sin_cos(q, 7, s, c);
  for (int j = 0; j < 7; ++j) {
    double sj, cj;
    rrnn::detail::sin_cos(&q[j], 1, &sj, &cj);
    EXPECT_EQ(sj, s[j]);
    EXPECT_EQ(cj, c[j]);
    EXPECT_NEAR(s[j], std::sin(q[j]), 4e-16);
    EXPECT_NEAR(c[j], std::cos(q[j]), 4e-16);
  }
}

TEST(SinCos, HugeInfiniteAndNanArgumentsAreLibms) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const double x[4] = {0.5, 1e7, inf, nan};
  double s[4], c[4];
  rrnn::detail::sin_cos(x, 4, s, c);
  EXPECT_EQ(s[0], std::sin(0.5));  // the batch took libm's path for every entry
  EXPECT_EQ(c[0], std::cos(0.5));
  EXPECT_EQ(s[1], std::sin(1e7));
  EXPECT_EQ(c[1], std::cos(1e7));
  EXPECT_TRUE(std::isnan(s[2]) && std::isnan(c[2]));
  EXPECT_TRUE(std::isnan(s[3]) && std::isnan(c[3]));
}

}  // namespace
