#pragma once
// Joint-space reference from a task-space path: closed-loop differential IK whose joint
// derivatives of every order come out exactly, by Taylor-mode (truncated power-series)
// propagation of the IK ODE through the kinematic chain. See IkReference.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <string>
#include <vector>

#include "rrnn/chain_geometry.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/result.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn {

class Path;

/// Parameters of an IkReference; defaults in one place.
struct IkReferenceConfig {
  /// N, 1..8: the generator reports theta_d^(k) for k = 0..N and the step mean of order N.
  int orders = 5;
  double dt = 1e-3;  ///< s: step h of advance()
  /// K_r (1/s): gain of the task-error feedback K_r (r_d - f(theta_d)) that keeps theta_d on the
  /// path despite integration and rounding error. 0 is allowed (open-loop IK).
  double task_gain = 10.0;
  /// mu (m): J+ = J^T (J J^T + mu^2 I)^-1. 0 (default) is the exact pseudoinverse, which tracking
  /// to 1e-9 m needs (mu = 1e-3 m would leave ~1e-7 m); > 0 only near singularities.
  double damping = 0.0;
  /// k_null (1/s): with > 0, theta_d' gains (I - J+ J)(-k_null (theta_d - q_c)), pulling the
  /// redundant joints towards q_c without moving the tip. 0 (default): off.
  double null_gain = 0.0;
  /// q_c (rad or m), n entries; empty means the middle of each joint's position limits (0 for a
  /// joint without finite limits). Used only when null_gain > 0.
  Eigen::VectorXd null_target;
  std::string to_string() const;  ///< paste-able, round-trip precision
};

/// Joint reference theta_d(t) (n joints, rad or m) for a position task, advanced by the
/// closed-loop IK ODE
///
///   theta_d' = J+(theta_d) (r_d' + K_r (r_d - f(theta_d))) [+ (I - J+ J)(-k_null (theta_d - q_c))]
///
/// with f the tip position and J the 3 x n position Jacobian. At each step the solution through
/// the current theta_d is expanded as a power series theta_d(t + tau) = sum_m a_m tau^m to degree
/// N + 1, with r_d(t + tau) = sum_m c_m tau^m from the path's derivatives (c_m = r_d^(m) / m!):
/// the series of sin/cos of every joint angle, of every frame through the chain
/// (ChainGeometry), of f and J, and of y in (J J^T + mu^2 I) y = rhs (constant term factored
/// once, each higher coefficient one back-substitution) give a_(m+1) = (series of theta_d')_m /
/// (m + 1), one degree at a time. So theta_d^(k)(t) = k! a_k are exact up to rounding for
/// k = 1..N (no finite differences), and the step theta_d(t + h) = sum_(m <= N+1) a_m h^m is a
/// Taylor method of order N + 1 (local error O(h^(N+2))).
///
/// It runs one step ahead: advance() from t also expands the series at t + h, so that the top
/// stage of a cascade can use the step mean u_d = (theta_d^(N-1)(t + h) - theta_d^(N-1)(t)) / h
/// (its bias with theta_d^(N)(t) instead: docs/method.md §11, item 1), and the next advance()
/// reuses that expansion.
///
/// Every buffer is sized in the constructor; advance() does not allocate and does not throw.
/// One object per thread; the model must outlive it.
class IkReference {
 public:
  /// Throws rrnn::Error unless orders is in 1..8, dt is finite > 0, task_gain, damping and
  /// null_gain are finite >= 0, null_target is empty or has n finite entries, and the model has
  /// at least 3 joints unless damping > 0 (J J^T of fewer is singular everywhere).
  IkReference(const RobotModel& model, const IkReferenceConfig& config = {});

  /// Restarts at theta0 (n entries, rad or m, finite; else rrnn::Error). derivatives() then holds
  /// theta0 in row 0 and zeros until the first advance().
  void reset(const Eigen::VectorXd& theta0);

  /// One step along `path` from t (s) to t + h: expands the series at t (or reuses the one the
  /// previous call made at its t + h, when t is within 1e-9 h of it), samples r_d^(k) at t and
  /// t + h with Path::sample_derivatives, moves theta_d to t + h and expands there. Returns
  /// ErrorInvalidInput for a non-finite t, ErrorNonFinite if a series is not finite (J J^T
  /// singular with damping 0, or theta_d blown up); the state is then left as it was.
  Result advance(const Path& path, double t) noexcept;
  /// The same with the caller's own reference: r_now and r_next hold r_d^(k) (m/s^k) in columns
  /// k = 0..N+1 at t and t + h (extra columns are ignored). The expansion at t made by the
  /// previous call is reused when r_now equals that call's r_next bit for bit; otherwise theta_d
  /// is re-expanded with r_now. ErrorInvalidInput if either has fewer than N + 2 columns or a
  /// non-finite entry.
  Result advance(const Eigen::Ref<const Eigen::Matrix3Xd>& r_now,
                 const Eigen::Ref<const Eigen::Matrix3Xd>& r_next) noexcept;

  /// (N + 1) x n: row k is theta_d^(k)(t) (rad/s^k) at the t of the last advance().
  const Eigen::MatrixXd& derivatives() const { return derivatives_; }
  /// n: u_d = (theta_d^(N-1)(t + h) - theta_d^(N-1)(t)) / h (rad/s^N), the mean of theta_d^(N)
  /// over [t, t + h).
  const Eigen::VectorXd& step_mean_top() const { return step_mean_; }
  /// (N + 1) x n: row k is theta_d^(k)(t + h), the expansion made one step ahead.
  const Eigen::MatrixXd& lookahead() const { return lookahead_; }
  /// theta_d(t + h) (rad or m): the state the next advance() starts from.
  const Eigen::VectorXd& theta() const { return theta_; }
  /// f(theta_d(t)) (m): tip position at the t of the last advance() (the series' constant term).
  const Eigen::Vector3d& tip_position() const { return tip_; }
  /// r_d(t) - f(theta_d(t)) (m), the IK error at the t of the last advance().
  const Eigen::Vector3d& task_error() const { return task_error_; }

  int orders() const { return orders_; }
  int n_joints() const { return n_; }
  double dt() const { return config_.dt; }
  const IkReferenceConfig& config() const { return config_; }

 private:
  // Fills series_[slot] (rows a_0..a_M) for theta with the reference series of r (columns
  // r^(0..M)); false if anything is not finite or the 3 x 3 system is singular.
  bool expand(const Eigen::VectorXd& theta, const Eigen::Ref<const Eigen::Matrix3Xd>& r,
              int slot) noexcept;
  Result step(bool reuse, const Eigen::Ref<const Eigen::Matrix3Xd>& r_now,
              const Eigen::Ref<const Eigen::Matrix3Xd>& r_next) noexcept;

  IkReferenceConfig config_;
  ChainGeometry geometry_;
  int n_;       // joints
  int orders_;  // N
  int degree_;  // M = N + 1, degree of the series
  bool null_space_;
  Eigen::VectorXd null_target_;
  Eigen::VectorXd inverse_factorial_;  // 1/m!, m = 0..M

  // Per joint: R_j, R_j [a_j]x, R_j [a_j]x^2, R_j a_j and p_j (constants of the chain).
  std::vector<Eigen::Matrix3d> rot_, rot_k_, rot_k2_;
  std::vector<Eigen::Vector3d> rot_axis_, offset_;
  std::vector<char> prismatic_;  // not vector<bool>: read in the inner loops

  // Series workspace, index [j * (M + 1) + m]: joint angle, sin, cos; frame rotation after the
  // joint, joint motion E_j = R_j M_j(q_j), frame origin, world axis, tip minus origin.
  std::vector<double> q_, sin_, cos_;
  std::vector<Eigen::Matrix3d> frame_rot_, motion_;
  std::vector<Eigen::Vector3d> origin_, axis_, lever_;
  std::vector<Eigen::Vector3d> tip_series_, ref_series_, y_;  // index m
  std::vector<Eigen::Vector3d> motion_tip_;                   // E_last p_tip, index m
  std::vector<Eigen::Matrix3d> gram_;                         // J J^T, index m
  std::vector<Eigen::Matrix3Xd> jac_;                         // 3 x n, index m
  std::vector<Eigen::VectorXd> null_series_;                  // n, index m
  Eigen::LLT<Eigen::Matrix3d> gram0_;
  Eigen::Matrix3d gram0_inverse_;  // G_0^-1: every coefficient of y is then one product
  Eigen::MatrixXd series_[2];      // (M + 1) x n: a_0..a_M; [current] at t, [1 - current] at t + h
  int current_ = 0;

  Eigen::VectorXd theta_, compensation_, next_theta_, next_compensation_;
  Eigen::MatrixXd derivatives_, lookahead_;
  Eigen::VectorXd step_mean_;
  Eigen::Vector3d tip_ = Eigen::Vector3d::Zero(), task_error_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d slot_tip_[2], slot_error_[2];  // f(theta) and r_d - f(theta) of series_[slot]
  Eigen::Matrix3Xd r_now_, r_next_, cached_r_;
  bool primed_ = false;
  double next_t_ = 0.0;  // s: t + h of the last advance(path, t)
  bool next_t_valid_ = false;
};

/// What a reference run along a path asks of each derivative order: the input of choose_pole.
struct ReferenceProfile {
  int orders = 0;
  /// (N + 1) x n: max over the run of |theta_d^(k)| per joint (rad/s^k), row k = 0..N.
  Eigen::MatrixXd peak;
  /// s_k = max over joints of peak(k, j) / b_k(j), k = 1..N (index k - 1), with
  /// b_k(j) = min(-lower[k](j), upper[k](j)); 0 where the bound is infinite.
  Eigen::VectorXd shares;
  double max_task_error = 0;  ///< m: max over the run of |r_d - f(theta_d)|
  int steps = 0;              ///< advance() calls made
};

/// Runs an IkReference built from `config` along `path` from theta0, at t = i dt for
/// t in [0, duration + tail_s], and collects the peaks of theta_d^(k) and the shares of `limits`
/// (which must cover orders 1..N for the model's joints). Throws rrnn::Error for bad arguments or
/// if a step fails (singular Jacobian, non-finite reference). Allocates; not for the control loop.
ReferenceProfile profile_reference(const RobotModel& model, const Path& path,
                                   const Eigen::VectorXd& theta0, const Limits& limits,
                                   const IkReferenceConfig& config = {}, double tail_s = 1.0);

}  // namespace rrnn
