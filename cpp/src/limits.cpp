#include "rrnn/limits.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>

#include "format.hpp"
#include "rrnn/error.hpp"

namespace rrnn {

namespace {

constexpr int kNamedOrders = 128;  // order_name() needs static storage for every name it returns

using detail::fmt;

std::string order_label(int k) { return "order " + std::to_string(k) + " (" + order_name(k) + ")"; }

std::string joint_label(int j, const std::vector<std::string>& names) {
  std::string s = "joint " + std::to_string(j + 1);
  if (!names.empty()) s += " (" + names[static_cast<std::size_t>(j)] + ")";
  return s;
}

std::string list(const Eigen::VectorXd& v) {
  std::string s = "[";
  for (Eigen::Index i = 0; i < v.size(); ++i) s += (i ? ", " : "") + fmt(v(i));
  return s + "]";
}

}  // namespace

const char* order_name(int k) {
  static const std::array<std::string, kNamedOrders> names = [] {
    std::array<std::string, kNamedOrders> n;
    // The names of the log's joint-state fields (d6, d7, … past crackle), so a message, a
    // summary and a log name an order the same way.
    const char* named[] = {"angle", "velocity", "acceleration", "jerk", "snap", "crackle"};
    for (int i = 0; i < kNamedOrders; ++i) n[i] = i < 6 ? named[i] : "d" + std::to_string(i);
    return n;
  }();
  if (k < 0) return "invalid order";
  if (k >= kNamedOrders) return "order >127";
  return names[static_cast<std::size_t>(k)].c_str();
}

std::string order_unit(int k) {
  if (k < 0) return "?";
  if (k == 0) return "rad";
  if (k == 1) return "rad/s";
  return "rad/s^" + std::to_string(k);
}

Limits::Limits(int n_joints, int orders) {
  if (n_joints < 0)
    throw Error("limits: n_joints " + std::to_string(n_joints) + " must be >= 0", "limits");
  if (orders < 0)
    throw Error("limits: orders " + std::to_string(orders) + " must be >= 0", "limits");
  const double inf = std::numeric_limits<double>::infinity();
  lower.assign(static_cast<std::size_t>(orders) + 1, Eigen::VectorXd::Constant(n_joints, -inf));
  upper.assign(static_cast<std::size_t>(orders) + 1, Eigen::VectorXd::Constant(n_joints, inf));
}

Limits Limits::symmetric(int n_joints, const std::vector<double>& bound_per_order) {
  if (bound_per_order.empty())
    throw Error("limits: symmetric() needs at least one bound (order 0, the angle), got none",
                "limits");
  const int orders = static_cast<int>(bound_per_order.size()) - 1;
  Limits l(n_joints, orders);
  for (int k = 0; k <= orders; ++k) {
    const double b = bound_per_order[static_cast<std::size_t>(k)];
    // A negative b would give lower > upper; NaN would silently disable every comparison.
    if (std::isnan(b) || b < 0)
      throw Error("limits: " + order_label(k) + ": symmetric bound " + fmt(b) + " " +
                      order_unit(k) + " must be >= 0 (use inf for no limit)",
                  "limits");
    l.lower[static_cast<std::size_t>(k)].setConstant(-b);
    l.upper[static_cast<std::size_t>(k)].setConstant(b);
  }
  return l;
}

int Limits::orders() const { return static_cast<int>(lower.size()) - 1; }

int Limits::n_joints() const { return lower.empty() ? 0 : static_cast<int>(lower[0].size()); }

void Limits::validate(int n_joints, int orders, const std::vector<std::string>& joint_names) const {
  if (n_joints < 0)
    throw Error("limits: n_joints " + std::to_string(n_joints) + " must be >= 0", "limits");
  if (orders < 0)
    throw Error("limits: orders " + std::to_string(orders) + " must be >= 0", "limits");
  if (!joint_names.empty() && static_cast<int>(joint_names.size()) != n_joints)
    throw Error("limits: expected " + std::to_string(n_joints) + " joint names, got " +
                    std::to_string(joint_names.size()),
                "limits");

  const std::size_t want = static_cast<std::size_t>(orders) + 1;
  const std::string range = "(orders 0.." + std::to_string(orders) + ")";
  if (lower.size() != want)
    throw Error("limits: expected " + std::to_string(want) + " lower-bound vectors " + range +
                    ", got " + std::to_string(lower.size()),
                "limits");
  if (upper.size() != want)
    throw Error("limits: expected " + std::to_string(want) + " upper-bound vectors " + range +
                    ", got " + std::to_string(upper.size()),
                "limits");

  for (int k = 0; k <= orders; ++k) {
    const Eigen::VectorXd& lo = lower[static_cast<std::size_t>(k)];
    const Eigen::VectorXd& up = upper[static_cast<std::size_t>(k)];
    if (lo.size() != n_joints)
      throw Error("limits: " + order_label(k) + ": expected " + std::to_string(n_joints) +
                      " lower bounds (one per joint), got " + std::to_string(lo.size()),
                  "limits");
    if (up.size() != n_joints)
      throw Error("limits: " + order_label(k) + ": expected " + std::to_string(n_joints) +
                      " upper bounds (one per joint), got " + std::to_string(up.size()),
                  "limits");
  }

  for (int k = 0; k <= orders; ++k) {
    const Eigen::VectorXd& lo = lower[static_cast<std::size_t>(k)];
    const Eigen::VectorXd& up = upper[static_cast<std::size_t>(k)];
    const std::string unit = " " + order_unit(k);
    for (int j = 0; j < n_joints; ++j) {
      const double l = lo(j), u = up(j);
      const std::string where = "limits: " + order_label(k) + ", " + joint_label(j, joint_names);
      if (std::isnan(l)) throw Error(where + ": lower bound is NaN", "limits");
      if (std::isnan(u)) throw Error(where + ": upper bound is NaN", "limits");
      // Infinity may only widen a box to "no limit"; these two would make it empty.
      if (l == std::numeric_limits<double>::infinity())
        throw Error(where + ": lower bound is +inf" + unit + " (only -inf means no lower limit)",
                    "limits");
      if (u == -std::numeric_limits<double>::infinity())
        throw Error(where + ": upper bound is -inf" + unit + " (only +inf means no upper limit)",
                    "limits");
      if (l > u)
        throw Error(
            where + ": lower bound " + fmt(l) + unit + " is above the upper bound " + fmt(u) + unit,
            "limits");
      if (k >= 1 && l > 0)
        throw Error(where + ": lower bound " + fmt(l) + unit +
                        " is above 0; a box without 0 cannot be held at rest",
                    "limits");
      if (k >= 1 && u < 0)
        throw Error(where + ": upper bound " + fmt(u) + unit +
                        " is below 0; a box without 0 cannot be held at rest",
                    "limits");
    }
  }
}

std::string Limits::to_string() const {
  // Written for possibly invalid objects too: it is what one prints when validate() complains.
  std::ostringstream os;
  const std::size_t n = std::max(lower.size(), upper.size());
  if (n == 0) return "Limits: empty (no orders)";
  os << "Limits: " << n_joints() << " joints, orders 0.." << n - 1;
  for (std::size_t k = 0; k < n; ++k) {
    const int ki = static_cast<int>(k);
    os << "\n  order " << k << " (" << order_name(ki) << ", " << order_unit(ki) << "): lower "
       << (k < lower.size() ? list(lower[k]) : "missing") << ", upper "
       << (k < upper.size() ? list(upper[k]) : "missing");
  }
  return os.str();
}

}  // namespace rrnn
