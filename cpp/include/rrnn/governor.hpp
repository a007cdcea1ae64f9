#pragma once
// The reference governor (docs/method.md §12): re-times a path whose own timing would need more
// than the joint bounds, or is not smooth enough at its rest points, so that the tool stays on the
// geometric path and stops exactly at each rest point instead of being clipped by the bounds.
#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "rrnn/controller.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/path.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn {

/// Parameters of a Governor; defaults in one place.
struct GovernorConfig {
  /// Fraction of each bound b_k (orders 1..N) the re-timed joint reference may use; the rest is
  /// the cascade's room to correct errors. In (0, 1].
  double share = 0.8;
  /// s: the smallest box of a speed ramp. The last box sets only θ_d^(N+1), which no bound
  /// limits, so it is short; ≥ one control step.
  double min_box = 0.05;
  /// Samples per ramp at which the composed joint reference is checked against share · b_k.
  int check_samples = 400;
  /// K_r (1/s) of the IK that profiles the path (that of the controller's joint reference).
  double ik_gain = 1.0;
  /// k_null (1/s) and q_c (rad or m; empty: the middle of the joint limits) of the controller's
  /// null-space centring (IkReferenceConfig), so that the plan is made for the very reference
  /// the controller runs. 0: off.
  double null_gain = 0.0;
  Eigen::VectorXd null_target;
  /// Keep every joint's reference state (derivatives scaled by 1.02) inside the strict filter's
  /// viable sets (viability_table of the same bounds, N and dt), so that the filter stays idle
  /// while the cascade tracks: the sets are an inner approximation, smaller than the bound box.
  bool viable = true;
  /// ṡ at most (≥ 1): where the path's own speed fits the bounds, a piece's cruise may run up to
  /// this much faster than the path's timing to make up the time its speed ramps lost, so that
  /// the piece ends on schedule (or as near as the bounds and max_speed allow). 1: never faster
  /// than the path's own timing.
  double max_speed = 1.25;
  /// m/rad: the smallest singular value of the 3 × n position Jacobian the reference may reach;
  /// a path that passes nearer a singular configuration is refused (its joint speeds grow as
  /// 1/σ_min, and the exact IK reference with them). > 0.
  double min_singular_value = 0.01;
  /// m: the largest IK error |r_d − f(θ_d)| of the joint reference along the path; a larger one
  /// (a stretch the arm cannot reach or follow) is refused. > 0. The profile runs at the path's
  /// own timing: on the paper's tasks the error stays below 1e-9 m, but a path asked to run far
  /// faster than the bounds allow (a 0.2 s circle at 10 ms: 1.3e-6 m) reaches more from the
  /// Taylor step's truncation alone, which the re-timed run does not see; a singular stretch
  /// reaches 0.1–1 m.
  double max_ik_error = 1e-4;
  /// A plan longer than max_plan_ratio × the path's own duration and more than max_plan_extra
  /// beyond it is refused, naming its slowest stretch, instead of running for hours. (The slack
  /// lets a path of a fraction of a second take the few seconds its speed ramps need.)
  double max_plan_ratio = 10.0;   ///< ≥ 1
  double max_plan_extra = 30.0;   ///< s, ≥ 0
  std::string to_string() const;  ///< paste-able, round-trip precision
};

/// A stretch of a piece's cruise run slower: where the reference at the cruise speed would leave
/// the strict filter's viable sets (an approached angle bound; the sets are an inner
/// approximation), ṡ ramps down to `speed` ending at s_begin, cruises there to s_end, and ramps
/// back up starting at s_end. Each ramp is a step through boxes, as the piece's own ramps.
struct GovernorSlowdown {
  double s_begin = 0, s_end = 0;  ///< s of the path's own time: the slow cruise
  double t_begin = 0, t_end = 0;  ///< s of wall time at s_begin and s_end
  double speed = 1;               ///< ṡ of the slow cruise (< the piece's speed)
  std::vector<double> down, up;   ///< box widths (s) of the ramps into and out of it
};

/// Path progress s(t) (s of the path's own time) for one rest-to-rest piece of the path:
/// a speed ramp 0 → v, a cruise at ṡ = v, a ramp v → 0 that lands exactly on the piece's end.
/// A ramp is ṡ = v · (step ∗ box_T1 ∗ … ∗ box_TN): N boxes make s a C^N function whose
/// derivatives 1..N vanish at both ends of the piece, and every derivative has a closed form.
struct GovernorPiece {
  double s_begin = 0, s_end = 0;            ///< s of the path's own time at the rest points
  double t_begin = 0, t_end = 0;            ///< s of wall time
  double speed = 1;                         ///< v: cruise ṡ (> 1 only to catch up: ≤ max_speed)
  std::vector<double> up, down;             ///< box widths (s) of the ramps up and down
  std::vector<GovernorSlowdown> slowdowns;  ///< slower stretches of the cruise, in order
  double up_duration() const;               ///< Σ up (s)
  double down_duration() const;             ///< Σ down (s)
};

/// A re-timed reference: r_d(t) = p(s(t)) with p the path at its own timing and s(t) planned
/// once, before the run, from a profile of the joint reference along the path:
/// - the path is cut at its rest points (start, square corners, waypoints, end);
/// - per piece the cruise speed v is the largest ≤ 1 at which v^k |θ_p^(k)(s)| ≤ share · b_k for
///   every order k = 1..N and joint, θ_p the joint reference along the path at its own timing;
///   where v = 1 fits, v up to max_speed makes up the ramps' lag, so the piece ends on schedule;
/// - where the reference at v would leave the strict filter's viable sets, the cruise slows
///   down over that stretch only (GovernorSlowdown), or, failing that, the whole piece does;
/// - each ramp's boxes are chosen so that the composed joint derivatives
///   θ_d^(k) = Σ_l θ_p^(l)(s) B_{k,l}(ṡ, s̈, …) (Faà di Bruno), evaluated on the ramp, stay within
///   share · b_k; shorter ramps (smaller lag) are searched over a family of box shapes.
/// When the path's own timing is smooth (derivatives 1..5 vanish at the rest points), N ≤ 5 and
/// the profile needs no more than share · b_k, the governor is the identity: sample() is then
/// bit for bit sample_reference().
/// Immutable after construction; sample() allocates nothing and does not throw.
class Governor {
 public:
  /// Profiles `path` from q0 (rad) with the joint reference of an N-order robust cascade at step
  /// dt (s) and plans s(t). `limits` must cover orders 0..N for the model's joints. Throws
  /// rrnn::Error for bad arguments, and refuses a path it cannot follow, naming the path time
  /// and tool position: where the joint reference is not finite, its IK error exceeds
  /// config.max_ik_error, the position Jacobian's smallest singular value falls below
  /// config.min_singular_value, or a joint's reference leaves its angle bound (or the strict
  /// filter's viable set of it); and a plan longer than config.max_plan_ratio × the path's
  /// duration (and config.max_plan_extra beyond it), naming its slowest stretch.
  Governor(const RobotModel& model, const Path& path, const Eigen::VectorXd& q0,
           const Limits& limits, int orders, double dt, const GovernorConfig& config = {});

  /// Fills `ref` at t (s) like sample_reference, with r_d^(k) of p(s(t)) at t and t + dt.
  void sample(double t, double dt, int order, TaskReference& ref) const noexcept;
  /// s(t) and its derivatives s^(k)(t), k = 0..K (K ≤ kMaxPathOrder), into out[0..K].
  void progress(double t, int K, double* out) const noexcept;

  bool identity() const { return identity_; }
  /// s (wall time) at which the re-timed reference reaches the path's end and stays.
  double end_time() const { return end_time_; }
  /// end_time() − the path's duration (s): 0 for the identity.
  double end_lag() const { return end_time_ - path_.duration(); }
  const Path& path() const { return path_; }
  const std::vector<GovernorPiece>& pieces() const { return pieces_; }
  const GovernorConfig& config() const { return config_; }
  /// Largest ratio |θ_d^(k)| / b_k over the checked ramp samples and cruises, per order
  /// k = 1..N (index k − 1): the planning's own account of the share used.
  const Eigen::VectorXd& planned_shares() const { return planned_shares_; }
  std::string to_string() const;

 private:
  void plan(const RobotModel& model, const Eigen::VectorXd& q0, const Limits& limits);

  Path path_;
  GovernorConfig config_;
  int orders_;
  double dt_;
  bool identity_ = true;
  double end_time_ = 0;
  std::vector<GovernorPiece> pieces_;
  // Closed form of each ramp: signed subset sums of its box widths (2^N of them), 1 / Π widths.
  struct RampTable {
    std::vector<double> shift, sign;
    double inv_product = 0;
    double duration = 0;
  };
  std::vector<RampTable> up_, down_;
  // Between a piece's ramps: from t0 (wall time) on, s = s0 + v_from τ + a ramp to v_to (none:
  // a cruise at v_from), then a cruise at v_to until the next segment.
  struct Segment {
    double t0 = 0, s0 = 0, v_from = 0, v_to = 0;
    RampTable ramp;
  };
  std::vector<std::vector<Segment>> middle_;
  Eigen::VectorXd planned_shares_;
};

}  // namespace rrnn
