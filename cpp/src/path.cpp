#include "rrnn/path.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <sstream>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/taylor.hpp"

namespace rrnn {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kTwoPi = 2.0 * kPi;
/// Tolerance on |u| - 1 and u.v for the plane of circle and square; loose enough for vectors
/// typed in by hand or normalised in another program, tight enough that R stays R to 1e-9.
constexpr double kBasisTolerance = 1e-9;

using detail::fmt;

std::string fmt(const Eigen::Vector3d& p) {
  return "(" + fmt(p.x()) + ", " + fmt(p.y()) + ", " + fmt(p.z()) + ")";
}

void check_finite(const char* where, const char* name, const Eigen::Vector3d& p) {
  if (!p.allFinite()) {
    throw Error(std::string(where) + ": " + name + " must be finite, got " + fmt(p));
  }
}

void check_positive(const char* where, const char* name, double value, const char* unit) {
  if (!std::isfinite(value)) {
    throw Error(std::string(where) + ": " + name + " must be finite, got " + fmt(value));
  }
  if (!(value > 0.0)) {
    throw Error(std::string(where) + ": " + name + " must be > 0 " + unit + ", got " +
                fmt(value));
  }
}

void check_basis(const char* where, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  check_finite(where, "u", u);
  check_finite(where, "v", v);
  const auto check_unit = [where](const char* name, const Eigen::Vector3d& w) {
    const double norm = w.norm();
    if (!(std::abs(norm - 1.0) <= kBasisTolerance)) {
      throw Error(std::string(where) + ": " + name + " must be a unit vector (| |" + name +
                  "| - 1 | <= " + fmt(kBasisTolerance) + "), got |" + name + "| = " +
                  fmt(norm) + " for " + name + " = " + fmt(w));
    }
  };
  check_unit("u", u);
  check_unit("v", v);
  const double dot = u.dot(v);
  if (!(std::abs(dot) <= kBasisTolerance)) {
    throw Error(std::string(where) + ": u and v must be orthogonal (|u.v| <= " +
                fmt(kBasisTolerance) + "), got u.v = " + fmt(dot));
  }
}

/// s and ds/dtau of the law on tau already clamped to [0,1]; one call per sample().
void law(Timing timing, double tau, double& s, double& ds) noexcept {
  switch (timing) {
    case Timing::Smooth: {
      const double m = 1.0 - tau;
      const double tau2 = tau * tau;
      // Factored form: near tau = 1 it is 1 * (1 + small), where the monomial form cancels
      // terms of size ~3465 and leaves ~1e-12 of noise that downstream differentiation amplifies.
      const double tail = 1.0 + m * (6.0 + m * (21.0 + m * (56.0 + m * (126.0 + m * 252.0))));
      s = tau2 * tau2 * tau2 * tail;
      const double w = tau * m;
      const double w2 = w * w;
      ds = 2772.0 * w2 * w2 * w;
      return;
    }
    case Timing::Sin2: {
      // Reflect onto [0, 1/2] so that tau = 1 gives exactly s = 1 and ds = 0 (sin(pi) != 0).
      if (tau <= 0.5) {
        const double h = std::sin(0.5 * kPi * tau);
        s = h * h;
        ds = 0.5 * kPi * std::sin(kPi * tau);
      } else {
        const double r = 1.0 - tau;
        const double h = std::cos(0.5 * kPi * r);
        s = h * h;
        ds = 0.5 * kPi * std::sin(kPi * r);
      }
      return;
    }
    case Timing::Const:
      s = tau;
      ds = 1.0;
      return;
  }
  s = tau;  // unreachable for valid enum values; keeps the outputs defined
  ds = 0.0;
}

/// d^k s / d tau^k for k >= 6 of the degree-11 smoothstep, s' = 2772 tau^5 (1 - tau)^5, by the
/// Leibniz rule on that product: every term keeps its tau^a (1 - tau)^b factors, so the values
/// near the ends do not come from cancelling large monomial coefficients.
double smooth_high_derivative(double tau, int k) noexcept {
  const int j = k - 1;  // order of the derivative of tau^5 (1 - tau)^5
  if (j > 10) return 0.0;
  const double m = 1.0 - tau;
  static constexpr double kFalling[6] = {1.0, 5.0, 20.0, 60.0, 120.0, 120.0};  // 5!/(5-q)!
  double tau_pow[6], m_pow[6];                                                 // tau^e, (1 - tau)^e
  tau_pow[0] = m_pow[0] = 1.0;
  for (int e = 1; e < 6; ++e) {
    tau_pow[e] = tau_pow[e - 1] * tau;
    m_pow[e] = m_pow[e - 1] * m;
  }
  double sum = 0.0;
  double binom = 1.0;  // C(j, i), updated as i grows
  for (int i = 0; i <= j; ++i) {
    if (i > 0) binom = binom * (j - i + 1) / i;
    const int q = j - i;  // derivatives falling on (1 - tau)^5
    if (i > 5 || q > 5) continue;
    const double sign = (q % 2) ? -1.0 : 1.0;
    sum += sign * binom * kFalling[i] * tau_pow[5 - i] * kFalling[q] * m_pow[5 - q];
  }
  return 2772.0 * sum;
}

/// s^(k)(tau) for k = 0..order into d[0..order]; tau already in [0,1], order in 1..kMaxPathOrder
/// (d must hold at least 2 entries). Orders 0..5 use the closed forms this file has always used.
void derivatives_in_range(Timing timing, double tau, int order, double* d) noexcept {
  law(timing, tau, d[0], d[1]);
  switch (timing) {
    case Timing::Smooth: {
      // With w = tau (1 - tau) every derivative up to 5 is a polynomial in w times
      // (1 - 2 tau)^{0 or 1} (use (1 - 2 tau)^2 = 1 - 4 w); the w factors make the zeros at both
      // ends exact.
      const double w = tau * (1.0 - tau);
      const double dd = 1.0 - 2.0 * tau;
      for (int k = 2; k <= order; ++k) {
        switch (k) {
          case 2:
            d[k] = 13860.0 * (w * w) * (w * w) * dd;
            break;
          case 3:
            d[k] = 27720.0 * (w * w * w) * (2.0 - 9.0 * w);
            break;
          case 4:
            d[k] = 166320.0 * (w * w) * (1.0 - 6.0 * w) * dd;
            break;
          case 5:
            d[k] = 332640.0 * w * (1.0 - 14.0 * w + 42.0 * w * w);
            break;
          default:
            d[k] = smooth_high_derivative(tau, k);
            break;
        }
      }
      return;
    }
    case Timing::Sin2: {
      // s^(k) = -(pi^k / 2) cos(pi tau + k pi / 2); evaluated on the reflected argument for the
      // same exact end values as law().
      const bool reflect = tau > 0.5;
      const double x = kPi * (reflect ? 1.0 - tau : tau);
      const double sin_pt = std::sin(x);                          // sin(pi tau)
      const double cos_pt = reflect ? -std::cos(x) : std::cos(x);  // cos(pi tau)
      for (int k = 2; k <= order; ++k) {
        const double pk = 0.5 * std::pow(kPi, k);
        switch (k % 4) {
          case 2:
            d[k] = pk * cos_pt;
            break;
          case 3:
            d[k] = -pk * sin_pt;
            break;
          case 0:
            d[k] = -pk * cos_pt;
            break;
          default:
            d[k] = pk * sin_pt;
            break;
        }
      }
      return;
    }
    case Timing::Const:
      for (int k = 2; k <= order; ++k) d[k] = 0.0;
      return;
  }
  for (int k = 2; k <= order; ++k) d[k] = 0.0;  // unreachable for valid enum values
}

}  // namespace

Timing timing_from_string(const std::string& name) {
  if (name == "smooth") return Timing::Smooth;
  if (name == "sin2") return Timing::Sin2;
  if (name == "const") return Timing::Const;
  throw Error("timing: unknown name '" + name + "', valid names are smooth, sin2, const");
}

const char* to_string(Timing timing) {
  switch (timing) {
    case Timing::Smooth: return "smooth";
    case Timing::Sin2: return "sin2";
    case Timing::Const: return "const";
  }
  return "unknown";
}

const char* to_string(PathKind kind) {
  switch (kind) {
    case PathKind::Circle: return "circle";
    case PathKind::Square: return "square";
    case PathKind::Line: return "line";
    case PathKind::Waypoints: return "waypoints";
  }
  return "unknown";
}

double timing_derivative(Timing timing, double tau, int k) {
  if (k < 0 || k > kMaxPathOrder) {
    throw Error("timing derivative: order k must be in 0.." + std::to_string(kMaxPathOrder) +
                ", got " + std::to_string(k));
  }
  if (!std::isfinite(tau)) throw Error("timing derivative: tau must be finite, got " + fmt(tau));
  if (tau < 0.0) return 0.0;  // s = 0 held before the start
  if (tau > 1.0) return k == 0 ? 1.0 : 0.0;  // s = 1 held after the end
  double d[kMaxPathOrder + 1];
  derivatives_in_range(timing, tau, std::max(k, 1), d);
  return d[k];
}

Path::Path(PathKind kind, Timing timing, double duration_s)
    : kind_(kind), timing_(timing), duration_(duration_s), start_(), end_() {}

Path Path::circle(const Eigen::Vector3d& start, double radius_m, double duration_s,
                  Timing timing, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  constexpr const char* kWhere = "path circle";
  check_finite(kWhere, "start", start);
  check_positive(kWhere, "radius", radius_m, "m");
  check_positive(kWhere, "duration", duration_s, "s");
  check_basis(kWhere, u, v);
  Path path(PathKind::Circle, timing, duration_s);
  path.start_ = start;
  path.end_ = start;  // one full turn; exact, whereas c + R u would differ by rounding
  path.size_ = radius_m;
  path.u_ = u;
  path.v_ = v;
  path.centre_ = start - radius_m * u;
  path.radius_u_ = radius_m * u;
  path.radius_v_ = radius_m * v;
  return path;
}

Path Path::square(const Eigen::Vector3d& start, double side_m, double duration_s, Timing timing,
                  const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  constexpr const char* kWhere = "path square";
  check_finite(kWhere, "start", start);
  check_positive(kWhere, "side", side_m, "m");
  check_positive(kWhere, "duration", duration_s, "s");
  check_basis(kWhere, u, v);
  Path path(PathKind::Square, timing, duration_s);
  path.size_ = side_m;
  path.u_ = u;
  path.v_ = v;
  const Eigen::Vector3d a = start;
  const Eigen::Vector3d b = start + side_m * u;
  const Eigen::Vector3d c = b + side_m * v;
  const Eigen::Vector3d d = start + side_m * v;
  path.vertices_ = {a, b, c, d, a};
  path.start_ = start;
  path.end_ = start;
  const double quarter = 0.25 * duration_s;  // exact: a power-of-two scaling
  for (int i = 0; i < 4; ++i) {
    const Eigen::Vector3d& from = path.vertices_[static_cast<std::size_t>(i)];
    const Eigen::Vector3d& to = path.vertices_[static_cast<std::size_t>(i) + 1];
    path.segments_.push_back({from, to, to - from, quarter * i, 1.0 / quarter});
  }
  return path;
}

Path Path::line(const Eigen::Vector3d& start, const Eigen::Vector3d& end, double duration_s,
                Timing timing) {
  constexpr const char* kWhere = "path line";
  check_finite(kWhere, "start", start);
  check_finite(kWhere, "end", end);
  check_positive(kWhere, "duration", duration_s, "s");
  if (start == end) {
    throw Error(std::string(kWhere) + ": start and end must differ, both are " + fmt(start));
  }
  Path path(PathKind::Line, timing, duration_s);
  path.start_ = start;
  path.end_ = end;
  path.vertices_ = {start, end};
  path.segments_.push_back({start, end, end - start, 0.0, 1.0 / duration_s});
  return path;
}

Path Path::waypoints(const std::vector<Eigen::Vector3d>& points, double duration_s,
                     Timing timing) {
  constexpr const char* kWhere = "path waypoints";
  if (points.size() < 2) {
    throw Error(std::string(kWhere) + ": need at least 2 points, got " +
                std::to_string(points.size()));
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    check_finite(kWhere, ("point " + std::to_string(i)).c_str(), points[i]);
  }
  check_positive(kWhere, "duration", duration_s, "s");
  const std::size_t n = points.size() - 1;
  std::vector<double> cumulative(n + 1, 0.0);  // arc length up to point i, m
  for (std::size_t i = 0; i < n; ++i) {
    const double length = (points[i + 1] - points[i]).norm();
    if (!(length > 0.0)) {
      throw Error(std::string(kWhere) + ": segment " + std::to_string(i) + " (point " +
                  std::to_string(i) + " -> point " + std::to_string(i + 1) +
                  ") has zero length, both points are " + fmt(points[i]));
    }
    cumulative[i + 1] = cumulative[i] + length;
  }
  const double total = cumulative[n];
  if (!std::isfinite(total)) {
    throw Error(std::string(kWhere) + ": total length must be finite, got " + fmt(total) + " m");
  }
  Path path(PathKind::Waypoints, timing, duration_s);
  path.start_ = points.front();
  path.end_ = points.back();
  path.vertices_ = points;
  // Segment boundaries are shared between neighbours (end of i == begin of i + 1 bit for bit), so
  // sample() at a boundary time lands on tau = 0 of the next segment, i.e. exactly on the point.
  std::vector<double> boundary(n + 1);
  for (std::size_t i = 0; i <= n; ++i) boundary[i] = duration_s * (cumulative[i] / total);
  boundary[n] = duration_s;
  for (std::size_t i = 0; i < n; ++i) {
    const double span = boundary[i + 1] - boundary[i];
    // A segment far shorter than the rest can round to a zero time span; give it the smallest
    // positive one so that inv_duration stays finite (sample() then skips it in practice).
    const double safe_span = span > 0.0 ? span : std::numeric_limits<double>::min();
    path.segments_.push_back(
        {points[i], points[i + 1], points[i + 1] - points[i], boundary[i], 1.0 / safe_span});
  }
  return path;
}

void Path::sample(double t, Eigen::Vector3d& position, Eigen::Vector3d& velocity) const noexcept {
  if (std::isnan(t)) {
    position.setConstant(std::numeric_limits<double>::quiet_NaN());
    velocity.setConstant(std::numeric_limits<double>::quiet_NaN());
    return;
  }
  if (t < 0.0) {
    position = start_;
    velocity.setZero();
    return;
  }
  if (t >= duration_) {
    position = end_;
    velocity.setZero();
    return;
  }
  double s = 0.0;
  double ds = 0.0;
  if (kind_ == PathKind::Circle) {
    law(timing_, t / duration_, s, ds);
    const double phi = kTwoPi * s;
    const double c = std::cos(phi);
    const double sn = std::sin(phi);
    const double phi_dot = kTwoPi * ds / duration_;  // rad/s
    position = centre_ + c * radius_u_ + sn * radius_v_;
    velocity = phi_dot * (c * radius_v_ - sn * radius_u_);
    return;
  }
  // Last segment whose t_begin <= t; t >= 0 = segments_[0].t_begin, so it exists.
  const auto after = std::upper_bound(
      segments_.begin(), segments_.end(), t,
      [](double time, const Segment& segment) { return time < segment.t_begin; });
  const Segment& seg = *(after - 1);
  const double tau = std::min(1.0, (t - seg.t_begin) * seg.inv_duration);
  law(timing_, tau, s, ds);
  // (1 - s) from + s to is exact at both ends, so corners and waypoints are hit bit for bit.
  position = (1.0 - s) * seg.from + s * seg.to;
  velocity = (ds * seg.inv_duration) * seg.delta;
}

void Path::sample_derivatives(
    double t, int order, Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> out) const noexcept {
  if (std::isnan(t) || order < 0 || order > kMaxPathOrder || out.cols() < order + 1) {
    out.setConstant(std::numeric_limits<double>::quiet_NaN());
    return;
  }
  auto cols = out.leftCols(order + 1);
  cols.setZero();
  if (t < 0.0) {
    cols.col(0) = start_;
    return;
  }
  if (t >= duration_) {
    cols.col(0) = end_;
    return;
  }
  double d[kMaxPathOrder + 1];  // s^(k)(tau)
  if (kind_ == PathKind::Circle) {
    derivatives_in_range(timing_, t / duration_, std::max(order, 1), d);
    // phi(t + h) = sum_m phi_m h^m with phi_m = 2 pi s^(m) / (T^m m!); cos and sin of that series
    // give r = c + R (cos phi u + sin phi v) term by term.
    double phi[kMaxPathOrder + 1];
    double sn[kMaxPathOrder + 1];
    double cs[kMaxPathOrder + 1];
    const double inv_t = 1.0 / duration_;
    double scale = 1.0;  // 1 / (T^m m!)
    for (int m = 0; m <= order; ++m) {
      if (m > 0) scale *= inv_t / m;
      phi[m] = m == 0 ? kTwoPi * d[0] : kTwoPi * d[m] * scale;
      taylor::sincos(phi, sn, cs, m);
    }
    // Orders 0 and 1 exactly as sample() forms them.
    cols.col(0) = centre_ + cs[0] * radius_u_ + sn[0] * radius_v_;
    if (order >= 1) {
      const double phi_dot = kTwoPi * d[1] / duration_;  // rad/s
      cols.col(1) = phi_dot * (cs[0] * radius_v_ - sn[0] * radius_u_);
    }
    double factorial = 1.0;
    for (int m = 2; m <= order; ++m) {
      factorial *= m;
      cols.col(m) = factorial * (cs[m] * radius_u_ + sn[m] * radius_v_);
    }
    return;
  }
  const auto after =
      std::upper_bound(segments_.begin(), segments_.end(), t,
                       [](double time, const Segment& segment) { return time < segment.t_begin; });
  const Segment& seg = *(after - 1);
  const double tau = std::min(1.0, (t - seg.t_begin) * seg.inv_duration);
  derivatives_in_range(timing_, tau, std::max(order, 1), d);
  cols.col(0) = (1.0 - d[0]) * seg.from + d[0] * seg.to;
  if (order >= 1) cols.col(1) = (d[1] * seg.inv_duration) * seg.delta;
  double rate = seg.inv_duration;  // (1/duration)^m, 1/s^m
  for (int m = 2; m <= order; ++m) {
    rate *= seg.inv_duration;
    cols.col(m) = (d[m] * rate) * seg.delta;
  }
}

double Path::duration() const noexcept { return duration_; }

std::vector<double> Path::rest_times() const {
  std::vector<double> times{0.0};
  for (std::size_t i = 1; i < segments_.size(); ++i) times.push_back(segments_[i].t_begin);
  times.push_back(duration_);
  return times;
}

double Path::distance_to(const Eigen::Vector3d& point) const noexcept {
  if (kind_ == PathKind::Circle) {
    // radius_u_ = R u and radius_v_ = R v with u, v orthonormal.
    const double r = size_;
    const Eigen::Vector3d w = point - centre_;
    const double a = w.dot(radius_u_) / r;
    const double b = w.dot(radius_v_) / r;
    const double out_of_plane = (w - (a / r) * radius_u_ - (b / r) * radius_v_).norm();
    return std::hypot(out_of_plane, std::hypot(a, b) - r);
  }
  double best = std::numeric_limits<double>::infinity();
  for (const Segment& seg : segments_) {
    const double length2 = seg.delta.squaredNorm();
    double s = length2 > 0 ? (point - seg.from).dot(seg.delta) / length2 : 0.0;
    s = std::clamp(s, 0.0, 1.0);
    best = std::min(best, (point - ((1.0 - s) * seg.from + s * seg.to)).norm());
  }
  return best;
}
PathKind Path::kind() const noexcept { return kind_; }
Timing Path::timing() const noexcept { return timing_; }
const std::vector<Eigen::Vector3d>& Path::vertices() const noexcept { return vertices_; }

std::string Path::to_string() const {
  std::ostringstream out;
  out << "Path::" << rrnn::to_string(kind_) << "(";
  switch (kind_) {
    case PathKind::Circle:
      out << "start=" << fmt(start_) << ", radius=" << fmt(size_) << " m";
      break;
    case PathKind::Square:
      out << "start=" << fmt(start_) << ", side=" << fmt(size_) << " m";
      break;
    case PathKind::Line:
      out << "start=" << fmt(start_) << ", end=" << fmt(end_);
      break;
    case PathKind::Waypoints: {
      out << "points=[";
      for (std::size_t i = 0; i < vertices_.size(); ++i) {
        out << (i ? ", " : "") << fmt(vertices_[i]);
      }
      out << "]";
      break;
    }
  }
  out << ", duration=" << fmt(duration_) << " s, timing=" << rrnn::to_string(timing_);
  if (kind_ == PathKind::Circle || kind_ == PathKind::Square) {
    if (u_ != Eigen::Vector3d::UnitY()) out << ", u=" << fmt(u_);
    if (v_ != Eigen::Vector3d::UnitZ()) out << ", v=" << fmt(v_);
  }
  out << ")";
  return out.str();
}

}  // namespace rrnn
