#pragma once
// The numbers of the paper's §5.1, stated once: presets, tests and docs read them from here.
#include <vector>

namespace rrnn::paper {

/// Bounds of orders 0..5 (rad, rad/s, …, rad/s^5), symmetric, every joint.
inline const std::vector<double>& circle_bounds() {
  static const std::vector<double> b{2.0, 0.2, 0.1, 0.1, 0.2, 0.2};
  return b;
}
inline const std::vector<double>& square_bounds() {
  static const std::vector<double> b{2.0, 0.1, 0.15, 0.2, 0.4, 0.5};
  return b;
}
/// Gains k1..k5 (1/s) as written. The square lists k1..k6 for five orders; we read k1..k5 and
/// drop k6 (reading k3..k6 as k2..k5 instead is also unstable, more so: docs/method.md).
inline const std::vector<double>& circle_gains() {
  static const std::vector<double> k{100.0, 1e4, 2e4, 2e4, 2e4};
  return k;
}
inline const std::vector<double>& square_gains() {
  static const std::vector<double> k{100.0, 1e5, 1.5e5, 2e5, 2.5e5};
  return k;
}
constexpr double circle_radius_m = 0.15;
constexpr double circle_duration_s = 30.0;
constexpr double square_side_m = 0.20;
constexpr double square_duration_s = 40.0;

}  // namespace rrnn::paper
