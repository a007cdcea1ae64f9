#include "rrnn/path.hpp"

#include <Eigen/Geometry>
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
    throw Error(std::string(where) + ": " + name + " must be > 0 " + unit + ", got " + fmt(value));
  }
}

void check_basis(const char* where, const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  check_finite(where, "u", u);
  check_finite(where, "v", v);
  const auto check_unit = [where](const char* name, const Eigen::Vector3d& w) {
    const double norm = w.norm();
    if (!(std::abs(norm - 1.0) <= kBasisTolerance)) {
      throw Error(std::string(where) + ": " + name + " must be a unit vector (| |" + name +
                  "| - 1 | <= " + fmt(kBasisTolerance) + "), got |" + name + "| = " + fmt(norm) +
                  " for " + name + " = " + fmt(w));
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
      const double sin_pt = std::sin(x);                           // sin(pi tau)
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

/// ∫_0^y S(v) dv (S the degree-11 smoothstep) for y in [0, 1/2], where the factored monomial
/// form has no cancellation: the corner rounding's offset from the polyline, per unit window.
double smooth_integral(double y) noexcept {
  const double y2 = y * y;
  const double y7 = y2 * y2 * y2 * y;
  return y7 * (66.0 + y * (-247.5 + y * (385.0 + y * (-308.0 + y * (126.0 - 21.0 * y)))));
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
    case Timing::Smooth:
      return "smooth";
    case Timing::Sin2:
      return "sin2";
    case Timing::Const:
      return "const";
  }
  return "unknown";
}

const char* to_string(PathKind kind) {
  switch (kind) {
    case PathKind::Circle:
      return "circle";
    case PathKind::Square:
      return "square";
    case PathKind::Line:
      return "line";
    case PathKind::Waypoints:
      return "waypoints";
  }
  return "unknown";
}

double timing_derivative(Timing timing, double tau, int k) {
  if (k < 0 || k > kMaxPathOrder) {
    throw Error("timing derivative: order k must be in 0.." + std::to_string(kMaxPathOrder) +
                ", got " + std::to_string(k));
  }
  if (!std::isfinite(tau)) throw Error("timing derivative: tau must be finite, got " + fmt(tau));
  if (tau < 0.0) return 0.0;                 // s = 0 held before the start
  if (tau > 1.0) return k == 0 ? 1.0 : 0.0;  // s = 1 held after the end
  double d[kMaxPathOrder + 1];
  derivatives_in_range(timing, tau, std::max(k, 1), d);
  return d[k];
}

Path::Path(PathKind kind, Timing timing, double duration_s)
    : kind_(kind), timing_(timing), duration_(duration_s), start_(), end_() {}

Path Path::circle(const Eigen::Vector3d& start, double radius_m, double duration_s, Timing timing,
                  const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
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

Path Path::waypoints(const std::vector<Eigen::Vector3d>& points, double duration_s, Timing timing,
                     double blend_m) {
  constexpr const char* kWhere = "path waypoints";
  if (points.size() < 2) {
    throw Error(std::string(kWhere) + ": need at least 2 points, got " +
                std::to_string(points.size()));
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    check_finite(kWhere, ("point " + std::to_string(i)).c_str(), points[i]);
  }
  check_positive(kWhere, "duration", duration_s, "s");
  if (!(std::isfinite(blend_m) && blend_m >= 0.0)) {
    throw Error(std::string(kWhere) +
                ": blend (the corner tolerance) must be finite and >= 0 m, "
                "got " +
                fmt(blend_m) + " m");
  }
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
  path.blend_ = blend_m;
  if (blend_m > 0.0 && n >= 2) path.round_corners(cumulative);
  return path;
}

namespace {

/// Douglas–Peucker: the indices first..last of `points` to keep so that every dropped point lies
/// within `tolerance` (m) of the chord between the kept points around it.
std::vector<std::size_t> simplify(const std::vector<Eigen::Vector3d>& points, std::size_t first,
                                  std::size_t last, double tolerance) {
  std::vector<char> keep(last - first + 1, 0);
  keep.front() = keep.back() = 1;
  std::vector<std::pair<std::size_t, std::size_t>> stack{{first, last}};
  while (!stack.empty()) {
    const auto [i, j] = stack.back();
    stack.pop_back();
    const Eigen::Vector3d chord = points[j] - points[i];
    const double length2 = chord.squaredNorm();
    double worst = -1.0;
    std::size_t at = i;
    for (std::size_t k = i + 1; k < j; ++k) {
      // A closed polyline's chord has zero length: the distance is then to its end point.
      const double s =
          length2 > 0.0 ? std::clamp((points[k] - points[i]).dot(chord) / length2, 0.0, 1.0) : 0.0;
      const double d = (points[k] - (points[i] + s * chord)).norm();
      if (d > worst) {
        worst = d;
        at = k;
      }
    }
    if (worst > tolerance) {
      keep[at - first] = 1;
      stack.push_back({i, at});
      stack.push_back({at, j});
    }
  }
  std::vector<std::size_t> kept;
  for (std::size_t k = first; k <= last; ++k) {
    if (keep[k - first]) kept.push_back(k);
  }
  return kept;
}

}  // namespace

void Path::round_corners(const std::vector<double>& cumulative) {
  const std::size_t n = segments_.size();
  // Half the tolerance thins the polyline first: a dense or noisy one keeps only the points that
  // shape it, so that its turns are the path's own (not its sampling noise's), the corner
  // windows can be wide and the path's high derivatives small. The rounding gets what the
  // measured deviation leaves.
  const std::vector<std::size_t> kept = simplify(vertices_, 0, n, 0.5 * blend_);
  std::vector<Eigen::Vector3d> direction(kept.size() - 1);
  for (std::size_t i = 0; i + 1 < kept.size(); ++i) {
    direction[i] = (vertices_[kept[i + 1]] - vertices_[kept[i]]).normalized();
  }
  // Pieces end at the ends and at every corner of the thinned polyline sharper than
  // kMaxBlendTurn between sides longer than kMinStopSide tolerances (a sharp turn between
  // short sides is a feature of the tolerance's own size, noise included: it is rounded).
  std::vector<std::size_t> stops{0};  // indices into kept
  for (std::size_t i = 1; i + 1 < kept.size(); ++i) {
    const double turn = std::acos(std::clamp(direction[i - 1].dot(direction[i]), -1.0, 1.0));
    const double side = std::min((vertices_[kept[i]] - vertices_[kept[i - 1]]).norm(),
                                 (vertices_[kept[i + 1]] - vertices_[kept[i]]).norm());
    if (turn > kMaxBlendTurn && side > kMinStopSide * blend_) stops.push_back(i);
  }
  stops.push_back(kept.size() - 1);
  if (kept.size() == n + 1 && stops.size() == n + 1) return;  // nothing to round: exact stops
  source_lambda_ = cumulative;
  for (std::size_t k = 0; k < kept.size(); ++k) {
    geo_points_.push_back(vertices_[kept[k]]);
    geo_source_.push_back(kept[k]);
  }
  for (std::size_t p = 0; p + 1 < stops.size(); ++p) {
    Piece piece;
    piece.first = stops[p];
    piece.last = stops[p + 1];
    pieces_.push_back(piece);
  }
  const std::size_t m = geo_points_.size() - 1;
  geo_lambda_.assign(m + 1, 0.0);
  geo_direction_.resize(m);
  for (std::size_t i = 0; i < m; ++i) {
    const Eigen::Vector3d delta = geo_points_[i + 1] - geo_points_[i];
    geo_lambda_[i + 1] = geo_lambda_[i] + delta.norm();
    geo_direction_[i] = delta / delta.norm();
  }
  const double total = geo_lambda_[m];
  const double half_integral = smooth_integral(0.5);
  for (std::size_t p = 0; p < pieces_.size(); ++p) {
    Piece& piece = pieces_[p];
    piece.lambda_begin = geo_lambda_[piece.first];
    piece.length = geo_lambda_[piece.last] - piece.lambda_begin;
    piece.t_begin = p == 0 ? 0.0 : duration_ * (piece.lambda_begin / total);
    const double t_end =
        p + 1 == pieces_.size() ? duration_ : duration_ * (geo_lambda_[piece.last] / total);
    piece.inv_duration = 1.0 / std::max(t_end - piece.t_begin, std::numeric_limits<double>::min());
    // An isolated corner turning by φ in a window w lies w I(1/2) sin φ off the polyline: start
    // from the window that puts the sharpest corner at the tolerance, then shrink while the
    // measured deviation from the given polyline (overlapping windows add up) exceeds it.
    double sharpest = 0.0;
    const std::size_t first_corner = corners_.size();
    for (std::size_t i = piece.first + 1; i < piece.last; ++i) {
      sharpest = std::max(sharpest, geo_direction_[i - 1].cross(geo_direction_[i]).norm());
      corners_.push_back({geo_lambda_[i], geo_direction_[i] - geo_direction_[i - 1], 0.0});
    }
    if (corners_.size() == first_corner) continue;
    double width = std::min(blend_ / (half_integral * std::max(sharpest, 1e-12)), piece.length);
    double deviation = 0.0;
    for (int attempt = 0; attempt < 60; ++attempt) {
      for (std::size_t c = first_corner; c < corners_.size(); ++c) {
        const double from_ends =
            2.0 * std::min(corners_[c].lambda - piece.lambda_begin,
                           piece.lambda_begin + piece.length - corners_[c].lambda);
        corners_[c].width = std::min(width, from_ends);
      }
      max_width_ = 0.0;
      for (const Corner& c : corners_) max_width_ = std::max(max_width_, c.width);
      deviation = piece_deviation(piece, first_corner);
      if (deviation <= 0.95 * blend_) break;
      width *= std::clamp(0.9 * blend_ / deviation, 0.5, 0.9);
    }
    if (!(deviation <= blend_)) {
      throw Error("path waypoints: could not round the corners between point " +
                  std::to_string(geo_source_[piece.first]) + " and point " +
                  std::to_string(geo_source_[piece.last]) + " within blend " + fmt(blend_) +
                  " m (deviation " + fmt(deviation) + " m)");
    }
    blend_deviation_ = std::max(blend_deviation_, deviation);
  }
}

double Path::piece_deviation(const Piece& piece, std::size_t first_corner) const {
  double worst = 0.0;
  Eigen::Vector3d g[1];
  const double reach = max_width_ + blend_;
  const auto check = [&](double lambda) {
    lambda = std::clamp(lambda, piece.lambda_begin, piece.lambda_begin + piece.length);
    blended_geometry(piece, lambda, 0, g);
    // The given polyline around the thinned segment λ lies on: an upper bound on the distance
    // to all of it.
    const std::size_t a = thinned_segment(piece, lambda);
    const double from = source_lambda_[geo_source_[a]] - reach;
    const double to = source_lambda_[geo_source_[a + 1]] + reach;
    const auto lo = std::upper_bound(source_lambda_.begin(), source_lambda_.end(), from);
    std::size_t k = lo == source_lambda_.begin()
                        ? 0
                        : static_cast<std::size_t>(lo - source_lambda_.begin()) - 1;
    double best = std::numeric_limits<double>::infinity();
    for (; k < segments_.size() && source_lambda_[k] <= to; ++k) {
      const Segment& seg = segments_[k];
      const double s =
          std::clamp((g[0] - seg.from).dot(seg.delta) / seg.delta.squaredNorm(), 0.0, 1.0);
      best = std::min(best, (g[0] - ((1.0 - s) * seg.from + s * seg.to)).norm());
    }
    worst = std::max(worst, best);
  };
  for (std::size_t c = first_corner; c < corners_.size(); ++c) {
    if (corners_[c].lambda > piece.lambda_begin + piece.length) break;
    for (int q = -8; q <= 8; ++q) check(corners_[c].lambda + 0.0625 * q * corners_[c].width);
  }
  for (std::size_t i = piece.first; i < piece.last; ++i) {
    // The dropped points themselves, at their share of the thinned segment.
    for (std::size_t k = geo_source_[i] + 1; k < geo_source_[i + 1]; ++k) {
      const double share = (source_lambda_[k] - source_lambda_[geo_source_[i]]) /
                           (source_lambda_[geo_source_[i + 1]] - source_lambda_[geo_source_[i]]);
      check(geo_lambda_[i] + share * (geo_lambda_[i + 1] - geo_lambda_[i]));
    }
    check(0.5 * (geo_lambda_[i] + geo_lambda_[i + 1]));
  }
  return worst;
}

std::size_t Path::thinned_segment(const Piece& piece, double lambda) const noexcept {
  const auto after = std::upper_bound(geo_lambda_.begin(), geo_lambda_.end(), lambda);
  const std::size_t a =
      after == geo_lambda_.begin() ? 0 : static_cast<std::size_t>(after - geo_lambda_.begin()) - 1;
  return std::clamp(a, piece.first, piece.last - 1);
}

void Path::blended_geometry(const Piece& piece, double lambda, int order,
                            Eigen::Vector3d* g) const noexcept {
  const std::size_t a = thinned_segment(piece, lambda);
  g[0] = geo_points_[a] + geo_direction_[a] * (lambda - geo_lambda_[a]);
  if (order >= 1) g[1] = geo_direction_[a];
  for (int l = 2; l <= order; ++l) g[l].setZero();
  const auto first =
      std::lower_bound(corners_.begin(), corners_.end(), lambda - 0.5 * max_width_,
                       [](const Corner& c, double value) { return c.lambda < value; });
  double d[kMaxPathOrder + 1];
  for (auto c = first; c != corners_.end() && c->lambda <= lambda + 0.5 * max_width_; ++c) {
    const double x = (lambda - c->lambda) / c->width;
    if (!(std::abs(x) < 0.5)) continue;
    const double y = 0.5 - std::abs(x);
    g[0] += (c->width * smooth_integral(y)) * c->turn;
    if (order < 1) continue;
    double s_y = 0.0, ds_y = 0.0;
    law(Timing::Smooth, y, s_y, ds_y);
    g[1] += (x < 0.0 ? s_y : -s_y) * c->turn;
    if (order < 2) continue;
    derivatives_in_range(Timing::Smooth, x + 0.5, order - 1, d);
    double scale = 1.0;  // w^(1 - l)
    for (int l = 2; l <= order; ++l) {
      scale /= c->width;
      g[l] += (scale * d[l - 1]) * c->turn;
    }
  }
}

void Path::sample_blended(double t, int order,
                          Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> out) const noexcept {
  const auto after =
      std::upper_bound(pieces_.begin(), pieces_.end(), t,
                       [](double time, const Piece& piece) { return time < piece.t_begin; });
  const Piece& piece = *(after - 1);
  const double tau = std::min(1.0, (t - piece.t_begin) * piece.inv_duration);
  double d[kMaxPathOrder + 2];
  derivatives_in_range(timing_, tau, std::max(order, 1), d);
  // λ(t) = λ_begin + L s(τ): its time derivatives, then Faà di Bruno through the geometry.
  double lam[kMaxPathOrder + 2];
  double rate = 1.0;
  for (int m = 1; m <= order; ++m) {
    rate *= piece.inv_duration;
    lam[m] = piece.length * d[m] * rate;
  }
  const double lambda = piece.lambda_begin + piece.length * d[0];
  Eigen::Vector3d g[kMaxPathOrder + 1];
  blended_geometry(piece, lambda, order, g);
  out.col(0) = g[0];
  if (order >= 1) out.col(1) = g[1] * lam[1];
  if (order < 2) return;
  double bell[kMaxPathOrder + 2][kMaxPathOrder + 2];
  taylor::partial_bell(lam, order, bell);
  for (int k = 2; k <= order; ++k) {
    Eigen::Vector3d v = Eigen::Vector3d::Zero();
    for (int l = 1; l <= k; ++l) v += bell[k][l] * g[l];
    out.col(k) = v;
  }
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
  if (!pieces_.empty()) {
    Eigen::Matrix<double, 3, 2> cols;
    sample_blended(t, 1, cols);
    position = cols.col(0);
    velocity = cols.col(1);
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
  const auto after =
      std::upper_bound(segments_.begin(), segments_.end(), t,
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
  if (!pieces_.empty()) {
    sample_blended(t, order, cols);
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
  if (!pieces_.empty()) {
    for (std::size_t i = 1; i < pieces_.size(); ++i) times.push_back(pieces_[i].t_begin);
    times.push_back(duration_);
    return times;
  }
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
  if (blend_ > 0.0) out << ", blend=" << fmt(blend_) << " m";
  if (kind_ == PathKind::Circle || kind_ == PathKind::Square) {
    if (u_ != Eigen::Vector3d::UnitY()) out << ", u=" << fmt(u_);
    if (v_ != Eigen::Vector3d::UnitZ()) out << ", v=" << fmt(v_);
  }
  out << ")";
  return out.str();
}

}  // namespace rrnn
