#pragma once
#include <Eigen/Core>
#include <atomic>
#include <string>
#include <vector>

#include "rrnn/controller.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/path.hpp"

namespace rrnn {

struct SimulationOptions {
  double duration = 0.0;     ///< s; 0 means the path's duration
  int record_every = 1;      ///< keep every k-th control step in the trace (metrics use all)
  double fd_spacing = 0.01;  ///< H (s): spacing of the finite-difference metrics, a multiple of dt
  double tolerance = 1e-9;   ///< relative: |x| > bound (1 + tol) counts as a violation
  Limits limits;             ///< bounds the metrics compare against, orders 0..N
  Eigen::VectorXd q0;        ///< start (rad), at rest
  /// rad, one per joint or empty: the arm starts at rest at q0 + start_offset while the
  /// controller's reference (and the path, placed by the caller) start at q0.
  Eigen::VectorXd start_offset;
  /// rad: white noise of this standard deviation on the measured θ the controller feeds back
  /// (JointState::measured); 0: none. Seeded by noise_seed, so a run is repeatable.
  double noise_sigma = 0.0;
  unsigned long noise_seed = 0;
  /// s: from this time on, the desired position is moved by reference_step (m); < 0: never.
  double reference_step_time = -1.0;
  Eigen::Vector3d reference_step = Eigen::Vector3d::Zero();
  /// m: the error below which a run counts as settled (Metrics::settle_time).
  double settle_error = 1e-4;
  /// If set, the number of control steps done so far is stored here every 1024 steps (relaxed
  /// atomic), so another thread can show progress while the loop runs.
  std::atomic<long>* progress = nullptr;
  /// If set, polled every 256 steps (< 1 ms of computing at 1 kHz): once true, the run stops
  /// with result Cancelled (a signal handler on another thread sets it).
  const std::atomic<bool>* cancel = nullptr;
};

/// Statistics of one derivative order, per joint.
struct OrderStats {
  bool available = false;   ///< false where a method has no state of that order
  Eigen::VectorXd max_abs;  ///< max |θ^(k)| (rad/s^k)
  Eigen::VectorXd ratio;  ///< max of θ^(k)/upper (θ^(k) > 0) or θ^(k)/lower (< 0); 0 for no bound
  Eigen::VectorXi violations;      ///< samples beyond the bound
  Eigen::VectorXd violation_time;  ///< s: violations × sample spacing
  /// Finite differences only (0 for states): the largest round-off floor of a sample, rad/s^k —
  /// 2^(k−1)·(K + 1)·ε·Σ|δ|/H^k for order k, Σ|δ| the absolute increments of one window, K the
  /// controller's order. Excess over a bound smaller than this is not counted as a violation.
  Eigen::VectorXd resolution;
};

struct Metrics {
  double max_error = 0.0;    ///< m, tool-point position error
  double rms_error = 0.0;    ///< m
  double final_error = 0.0;  ///< m, at the last step
  /// s: the time after which the error stays below options.settle_error (0: always below).
  double settle_time = 0.0;
  /// Share of the steps in the last 30 % of the run in which some joint's top order was at its
  /// bound (|u| ≥ b_N (1 − 1e-9)): near 1 in a relay limit cycle, 0 when tracking.
  double relay_fraction = 0.0;
  double fd_spacing = 0.0;  ///< H (s) used for `finite_differences`
  /// m: max over the run of the tool point's distance from the geometric path (Path::distance_to),
  /// whatever the timing.
  double contour_error = 0.0;
  /// s: how much later than the path's own timing the reference reaches the path's end (the
  /// governor's re-timing; 0 without one).
  double end_lag = 0.0;
  /// Index k = 0..N. (a) From the controller's own states (exact derivatives for the cascade).
  std::vector<OrderStats> states;
  /// (b) From finite differences of the interval-mean velocity at spacing H, with the arm at rest
  /// before t = 0; the same measure for every method.
  std::vector<OrderStats> finite_differences;
};

struct Trace {
  Result result = Result::Working;  ///< Finished, or the error that stopped the run
  std::string message;              ///< why it stopped early (empty when Finished)
  double dt = 0.0;
  int steps = 0;      ///< control steps completed
  Eigen::VectorXd t;  ///< s, (T)
  Eigen::MatrixXd q;  ///< rad, (T × n)
  /// derivatives[k] (T × n), k = 0..orders of the controller: state at t, top order the value
  /// commanded over [t, t + dt).
  std::vector<Eigen::MatrixXd> derivatives;
  Eigen::MatrixXd ee, ee_desired;    ///< m, (T × 3)
  Eigen::VectorXd error;             ///< m, |ee − ee_desired|, (T)
  long bound_active_steps = 0;       ///< steps in which some clamp of the controller acted
  long filter_active_steps = 0;      ///< steps in which the strict filter changed some u
  long filter_infeasible_steps = 0;  ///< steps in which it had no admissible u (expected: 0)
  Metrics metrics;
};

/// Fills `ref` at t (s) from `path`: position, velocity and, for order > 1, r_d^(0..order) at t
/// and at t + dt (s). No allocation.
void sample_reference(const Path& path, double t, double dt, int order,
                      TaskReference& ref) noexcept;

/// The finite-difference spacing rule: H (s) must be a positive whole multiple of dt (to 1e-9
/// relative). Returns H / dt; throws rrnn::Error naming both otherwise.
long fd_steps(double fd_spacing_s, double dt_s);

/// Runs `controller` along `path` from rest at options.q0 with the controller's fixed step.
/// Arrays are allocated once up front; the loop allocates nothing. Throws rrnn::Error for bad
/// options; a controller error (e.g. a non-finite state) ends the run early with `result` set
/// and the trace cut at the last finite sample.
Trace simulate(Controller& controller, const Path& path, const SimulationOptions& options);

class Governor;
/// The same along the governor's re-timed path: the run lasts options.duration (0: the path's
/// duration) plus the governor's end lag, and Metrics::end_lag reports that lag.
Trace simulate(Controller& controller, const Governor& governor, const SimulationOptions& options);

}  // namespace rrnn
