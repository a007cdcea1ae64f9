#pragma once
#include <Eigen/Core>
#include <string>
#include <vector>

namespace rrnn {

/// Timing law s(tau) that maps normalised time tau in [0,1] to normalised progress s in [0,1].
enum class Timing {
  Smooth,  ///< degree-11 smoothstep: derivatives 1..5 vanish at both ends
  Sin2,    ///< sin^2(pi tau / 2): velocity vanishes at the ends, acceleration does not
  Const,   ///< s = tau: constant speed, velocity jumps at the ends
};

/// Parses "smooth" | "sin2" | "const" (exact, lower case); throws Error listing the valid names.
Timing timing_from_string(const std::string& name);
/// The name timing_from_string accepts; "unknown" for a value outside the enum.
const char* to_string(Timing timing);

/// Highest derivative order that timing_derivative and Path::sample_derivatives provide.
constexpr int kMaxPathOrder = 12;

/// d^k s / d tau^k of the timing law s(tau), k = 0..kMaxPathOrder.
/// Smooth: degree-11 smoothstep s(tau) = tau^6 * sum_{k=0..5} C(5+k,k) (1-tau)^k, whose derivatives
///   1..5 vanish at both ends.
/// Sin2: s = sin^2(pi tau / 2)  (velocity zero at ends, acceleration jumps at tau = 0).
/// Const: s = tau.
/// tau is clamped to [0,1]: outside it the law holds still (s = 0 or 1, every derivative 0), so
/// that the caller sees the same rest state Path::sample reports before the start and after the
/// end. At tau = 0 and tau = 1 themselves the one-sided derivative from inside [0,1] is returned
/// (e.g. Const gives 1, Sin2 gives pi^2/2 for k = 2 at tau = 0).
/// Every order is analytic: smooth is a polynomial of degree 11 (orders >= 12 are 0), sin2 a
/// sinusoid, const linear. Orders 0..5 are evaluated as before this function went beyond 5.
/// Note that smooth is C^5, not C^infinity, at tau = 0 and 1: s^(6) = 332640 there, so from
/// order 6 on the derivatives of a path jump at its start, end, corners and waypoints.
/// Throws Error for k outside 0..kMaxPathOrder or non-finite tau.
double timing_derivative(Timing timing, double tau, int k);

enum class PathKind { Circle, Square, Line, Waypoints };
/// "circle" | "square" | "line" | "waypoints"; "unknown" for a value outside the enum.
const char* to_string(PathKind kind);

/// Cartesian reference path r_d(t) (m) with its analytic velocity (m/s), for t in [0, duration].
/// Immutable after construction; every quantity sample() needs is precomputed by the factory.
class Path {
 public:
  /// Circle of radius R (m) through `start` in the plane spanned by unit vectors u, v (default
  /// base y and z): centre c = start - R u, r_d = c + R (cos(phi) u + sin(phi) v),
  /// phi = 2 pi s(t/T). One full turn, so the path ends where it started.
  static Path circle(const Eigen::Vector3d& start, double radius_m, double duration_s,
                     Timing timing, const Eigen::Vector3d& u = Eigen::Vector3d::UnitY(),
                     const Eigen::Vector3d& v = Eigen::Vector3d::UnitZ());
  /// Square of side L (m): corners start -> start+L u -> start+L u+L v -> start+L v -> start;
  /// each side a rest-to-rest segment of duration T/4 with the timing law applied per segment.
  static Path square(const Eigen::Vector3d& start, double side_m, double duration_s, Timing timing,
                     const Eigen::Vector3d& u = Eigen::Vector3d::UnitY(),
                     const Eigen::Vector3d& v = Eigen::Vector3d::UnitZ());
  /// Straight rest-to-rest line from start to end (m) in duration_s (s).
  static Path line(const Eigen::Vector3d& start, const Eigen::Vector3d& end, double duration_s,
                   Timing timing);
  /// Polyline through >= 2 points (m), durations proportional to arc length so that the peak
  /// speed is the same on every rest-to-rest piece.
  /// blend_m = 0: every segment is a rest-to-rest piece (the arm stops exactly at each point).
  /// blend_m > 0 (m, the corner tolerance, as a blend radius or zone): the polyline is thinned
  /// within blend_m / 2 (Douglas–Peucker), and every corner left is rounded instead of stopped
  /// at, except one turning by more than kMaxBlendTurn between sides longer than kMinStopSide ×
  /// blend_m: the pieces run from one such corner (or the ends) to the next without stopping,
  /// the timing law applied once per piece along its arc length. The rounding is a convolution of
  /// the polyline with a smooth kernel of compact support (the derivative of the degree-11
  /// smoothstep), one window per corner: the path is C^6 in arc length, exact (on the polyline)
  /// outside the windows, and every point of it lies within blend_m of the polyline (checked when
  /// built, the windows shrunk until it holds). Throws Error for blend_m < 0 or not finite.
  static Path waypoints(const std::vector<Eigen::Vector3d>& points, double duration_s,
                        Timing timing, double blend_m = 0.0);
  /// rad: the sharpest turn of the direction at a waypoint that blending rounds; sharper corners
  /// stay exact stops (a one-speed-per-piece re-timing would otherwise run the whole piece at
  /// the speed the tight corner allows).
  static constexpr double kMaxBlendTurn = 0.7853981633974483;  // 45 degrees
  /// m: the corner tolerance a waypoints path gets where the user does not choose one (as a
  /// controller's zone or blend radius would): a polyline sampled from a smooth curve then runs
  /// without stopping at its samples.
  static constexpr double kDefaultBlend = 1e-3;
  /// A sharp corner stops only between sides longer than this many tolerances (blend_m).
  static constexpr double kMinStopSide = 10.0;

  /// Desired position (m) and velocity (m/s) at time t (s). Motion covers the half-open interval
  /// [0, duration): t < 0 gives the start at rest, t >= duration the end at rest. A NaN t gives
  /// NaN outputs, so the caller's finiteness check reports it instead of a silent hold.
  /// No heap allocation, noexcept: this runs inside a 1 kHz control step.
  void sample(double t, Eigen::Vector3d& position, Eigen::Vector3d& velocity) const noexcept;
  /// Derivatives r_d^(k)(t) for k = 0..order into columns 0..order of `out` (k = 0 in m, order
  /// k in m/s^k), analytically for every path kind and timing law (chain rule through the timing
  /// law; for the circle through cos and sin of phi(t) by power-series composition, exact in
  /// real arithmetic). Columns 0 and 1 are bit for bit what sample() gives. Same conventions as
  /// sample(): motion on [0, duration), start at rest before, end at rest from duration on (every
  /// k >= 1 zero); a segment boundary (square corner, waypoint) belongs to the segment it starts,
  /// so derivatives there are one-sided from the right. A NaN t, an order outside
  /// 0..kMaxPathOrder or fewer than order + 1 columns in `out` fill all of `out` with NaN.
  /// No heap allocation, noexcept.
  void sample_derivatives(double t, int order,
                          Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> out) const noexcept;
  /// Total duration T (s).
  double duration() const noexcept;
  /// Times (s) at which the path is at rest, in order: 0, each square corner or waypoint, T.
  /// The circle has only its two ends.
  std::vector<double> rest_times() const;
  /// Distance (m) from `point` (m) to the geometric path, the set of every r_d(t): for the circle
  /// the distance to the circle in its plane, otherwise to the nearest segment. No allocation.
  double distance_to(const Eigen::Vector3d& point) const noexcept;
  PathKind kind() const noexcept;
  Timing timing() const noexcept;
  /// m: the corner tolerance the path was built with (0: exact stops at every waypoint).
  double blend() const noexcept { return blend_; }
  /// Waypoints rounded (not stopped at); 0 unless blend() > 0.
  int blended_corners() const noexcept { return static_cast<int>(corners_.size()); }
  /// m: the largest distance of the rounded path from the polyline, measured when it was built
  /// (≤ blend()); 0 without rounding.
  double blend_deviation() const noexcept { return blend_deviation_; }
  /// The corner/waypoint list (m) for plotting and logs: square gives its 5 corners as a closed
  /// polyline (start repeated at the end), line {start, end}, waypoints the points; circle: empty.
  const std::vector<Eigen::Vector3d>& vertices() const noexcept;
  /// Paste-able description with round-trip precision, e.g.
  /// "Path::circle(start=(0.5, 0, 0.3), radius=0.15 m, duration=30 s, timing=smooth)";
  /// u and v are listed only when they differ from the defaults.
  std::string to_string() const;

 private:
  /// One rest-to-rest straight piece r = (1 - s) from + s to, s = s((t - t_begin) / duration).
  struct Segment {
    Eigen::Vector3d from;
    Eigen::Vector3d to;
    Eigen::Vector3d delta;      ///< to - from (m)
    double t_begin = 0.0;       ///< s
    double inv_duration = 0.0;  ///< 1/s
  };

  /// A rounded corner: the polyline plus turn · w · I(1/2 − |x|), x = (λ − lambda) / w, inside
  /// the window |x| < 1/2 (λ the arc length, I the integral of the smoothstep).
  struct Corner {
    double lambda = 0.0;                             ///< m: arc length of the waypoint
    Eigen::Vector3d turn = Eigen::Vector3d::Zero();  ///< d_after − d_before (unit directions)
    double width = 0.0;                              ///< m: w, the window's length in arc length
  };
  /// A rest-to-rest stretch of a rounded polyline: λ = lambda_begin + length · s(τ).
  struct Piece {
    double t_begin = 0.0;             ///< s
    double inv_duration = 0.0;        ///< 1/s
    double lambda_begin = 0.0;        ///< m
    double length = 0.0;              ///< m
    std::size_t first = 0, last = 0;  ///< its first and last point of the thinned polyline
  };

  Path(PathKind kind, Timing timing, double duration_s);
  /// The segment of the thinned polyline that λ (m) lies on, within `piece` (one that starts at
  /// λ owns it).
  std::size_t thinned_segment(const Piece& piece, double lambda) const noexcept;
  /// Arc-length derivatives d^l p / dλ^l, l = 0..order, of the rounded polyline at λ (m) in
  /// piece `piece`, into g[l].
  void blended_geometry(const Piece& piece, double lambda, int order,
                        Eigen::Vector3d* g) const noexcept;
  /// Rounds the corners (blend_ > 0): pieces, corner windows, the measured deviation.
  void round_corners(const std::vector<double>& cumulative);
  /// m: the largest distance from the polyline, over samples of each window and segment middle,
  /// of the rounded piece whose corners start at corners_[first_corner].
  double piece_deviation(const Piece& piece, std::size_t first_corner) const;
  void sample_blended(double t, int order,
                      Eigen::Ref<Eigen::Matrix<double, 3, Eigen::Dynamic>> out) const noexcept;

  PathKind kind_;
  Timing timing_;
  double duration_;
  Eigen::Vector3d start_;  ///< held for t < 0
  Eigen::Vector3d end_;    ///< held for t >= duration
  // Circle and square: the factory arguments, kept for to_string().
  double size_ = 0.0;  ///< radius (circle) or side (square), m
  Eigen::Vector3d u_ = Eigen::Vector3d::UnitY();
  Eigen::Vector3d v_ = Eigen::Vector3d::UnitZ();
  // Circle only, precomputed so that sample() is a handful of flops and one sincos.
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d radius_u_ = Eigen::Vector3d::Zero();  ///< R u (m)
  Eigen::Vector3d radius_v_ = Eigen::Vector3d::Zero();  ///< R v (m)
  std::vector<Segment> segments_;  ///< square, line, waypoints; sorted by t_begin
  std::vector<Eigen::Vector3d> vertices_;
  // Rounded waypoints only (blend_ > 0 and at least one corner rounded).
  double blend_ = 0.0;
  double blend_deviation_ = 0.0;
  double max_width_ = 0.0;  ///< m: the widest corner window
  // The thinned polyline the rounding is built on: its points, their arc length (m) along it,
  // segment directions, and each point's index among the given points.
  std::vector<Eigen::Vector3d> geo_points_;
  std::vector<double> geo_lambda_;
  std::vector<Eigen::Vector3d> geo_direction_;
  std::vector<std::size_t> geo_source_;
  std::vector<double> source_lambda_;  ///< m: arc length of the given points
  std::vector<Corner> corners_;        ///< sorted by lambda
  std::vector<Piece> pieces_;          ///< sorted by t_begin
};

}  // namespace rrnn
