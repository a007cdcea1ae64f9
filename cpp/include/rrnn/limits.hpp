#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <string>
#include <vector>

namespace rrnn {

/// Bounds per derivative order k = 0..N (k = 0 angle in rad, k = 1 velocity in rad/s, ...,
/// order k in rad/s^k), each a vector with one entry per joint: lower[k](j) <= theta_j^(k) <=
/// upper[k](j). An infinite bound (lower -inf, upper +inf) means "no limit at that order".
///
/// Messages number joints from 1 (joint 1 is index 0), as robot descriptions name them
/// (iiwa_joint_1..7); derivative orders are numbered from 0, as in the paper.
struct Limits {
  std::vector<Eigen::VectorXd> lower, upper;

  Limits() = default;
  /// Every bound +-infinity, orders 0..`orders`. Throws rrnn::Error for negative arguments.
  Limits(int n_joints, int orders);
  /// [-b_k, b_k] for every joint, k = 0..bound_per_order.size() - 1. Each b_k must be >= 0 and
  /// not NaN (b_k = +inf: no limit at order k). Throws rrnn::Error otherwise.
  static Limits symmetric(int n_joints, const std::vector<double>& bound_per_order);

  /// N = lower.size() - 1, so -1 when empty.
  int orders() const;
  /// Size of lower[0]; 0 when empty.
  int n_joints() const;

  /// Throws rrnn::Error unless: lower.size() == upper.size() == orders + 1; every vector has
  /// n_joints entries; no NaN; lower <= upper; for k >= 1 lower <= 0 <= upper (a box without 0
  /// cannot be held at rest); no lower bound +inf and no upper bound -inf. The angle box (k = 0)
  /// need not contain 0. joint_names is optional; when given it must have n_joints entries and
  /// the name appears next to the joint number in messages.
  void validate(int n_joints, int orders, const std::vector<std::string>& joint_names = {}) const;

  /// One line per order with name and unit. Values are printed in the shortest form that reads
  /// back to the same double ("inf"/"-inf" for no limit), as [a, b, c] lists, so they can be
  /// pasted into a test or a config without losing a bit.
  std::string to_string() const;
};

/// The paper's Ω1 for one joint (rad/s): the velocity box [lo1, hi1] intersected with the angle
/// box [lo0, hi0] converted by κ (1/s) into [κ(lo0 − θ), κ(hi0 − θ)]. Outside the angle box the
/// two can be disjoint; the velocity bound is physical, so it wins and the joint returns to the
/// box at full speed.
inline void velocity_box(double theta, double lo0, double hi0, double lo1, double hi1, double kappa,
                         double& lo, double& hi) {
  lo = std::min(std::max(lo1, kappa * (lo0 - theta)), hi1);
  hi = std::max(std::min(hi1, kappa * (hi0 - theta)), lo1);
}

/// "angle", "velocity", "acceleration", "jerk", "snap", "crackle", then "d6", "d7", ... (the
/// names of the log's joint-state fields).
/// The pointer is to static storage (valid for the whole program); k < 0 gives
/// "invalid order", k above 127 gives "order >127".
const char* order_name(int k);
/// "rad", "rad/s", "rad/s^2", ... ("?" for k < 0).
std::string order_unit(int k);

}  // namespace rrnn
