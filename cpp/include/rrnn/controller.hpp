#pragma once
#include <Eigen/Core>
#include <memory>
#include <string>

#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/result.hpp"

namespace rrnn {

/// What the tool point should do now: position (m) and velocity (m/s) in the base frame.
struct TaskReference {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
};

/// Joint state of every order a controller commands, owned by the caller and preallocated by
/// `Controller::initial_state`, so `step` never allocates.
struct JointState {
  /// Row k = θ^(k) (rad/s^k), k = 0..orders, one column per joint. Rows 0..orders-1 are the state
  /// at the start of the next step; row `orders` is the top derivative commanded over the last
  /// step (held constant during it).
  Eigen::MatrixXd derivatives;
  /// θ(t + dt) − θ(t) of the last step (rad), computed directly rather than as a difference of
  /// two large angles, so finite-difference metrics of it are not round-off.
  Eigen::VectorXd increment;
  /// Compensated-summation residual of θ (rad): with gain products near 1e13 an increment can
  /// fall below one ulp of θ, and plain summation then drifts (METHOD-NOTES §2).
  Eigen::VectorXd compensation;
  /// Tip position at the start of the last step (m) and the task error r − r_d there (m).
  Eigen::Vector3d tip_position = Eigen::Vector3d::Zero();
  Eigen::Vector3d task_error = Eigen::Vector3d::Zero();
  /// Simulated time at the start of the next step (s).
  double time = 0.0;

  int orders() const { return static_cast<int>(derivatives.rows()) - 1; }
  int n_joints() const { return static_cast<int>(derivatives.cols()); }
  Eigen::VectorXd position() const { return derivatives.row(0).transpose(); }
};

namespace detail {

/// Compensated (Kahan) sum + value; `compensation` carries the rounding of earlier additions.
inline double kahan_add(double sum, double value, double& compensation) {
  const double y = value - compensation;
  const double t = sum + y;
  compensation = (t - sum) - y;
  return t;
}

/// The state has the shape a controller of `orders` orders for `n` joints writes into.
inline bool state_fits(const JointState& s, int orders, int n) {
  return s.derivatives.rows() == orders + 1 && s.derivatives.cols() == n &&
         s.compensation.size() == n && s.increment.size() == n;
}

/// What every controller records after its step: tip and task error at the step's start (m).
inline void finish_step(JointState& s, const Eigen::Vector3d& tip, const Eigen::Vector3d& error,
                        double dt) {
  s.tip_position = tip;
  s.task_error = error;
  s.time += dt;
}

}  // namespace detail

/// One interface for the RRNN and both baselines. A controller is built for a fixed step dt (its
/// discrete-time matrices are precomputed) and owns a kinematics workspace; it is not
/// thread-safe, one per thread.
class Controller {
 public:
  virtual ~Controller() = default;
  /// Highest derivative order the controller commands (N for the cascade, 1 for the baselines).
  virtual int orders() const = 0;
  virtual const char* name() const = 0;
  virtual double dt() const = 0;
  virtual const RobotModel& model() const = 0;
  /// At rest at q0 (rad): every derivative of order ≥ 1 zero. Throws rrnn::Error on a size
  /// mismatch or a non-finite entry.
  virtual JointState initial_state(const Eigen::VectorXd& q0) const;
  /// One control period: reads the state at time t, writes the state at t + dt. Real-time safe:
  /// no allocation, no exception. ErrorInvalidInput for a state of the wrong shape or a
  /// non-finite reference, ErrorNonFinite if the result is not finite (the state is then left
  /// as it was).
  virtual Result step(const TaskReference& reference, JointState& state) noexcept = 0;
  virtual std::string to_string() const = 0;
  /// Cascade gains k1..kN (1/s) that check_gains can judge; empty for controllers without them.
  virtual Eigen::VectorXd gains() const { return Eigen::VectorXd(); }
};

/// The paper's cascade (eq. 5–8, 10): targets w1 = P_Ω1(−k1 Jᵀ(r − r_d) [+ J⁺ ṙ_d]),
/// w(i+1) = P_Ω(i+1)(−k(i+1)(x_i − w_i)), top derivative u = w_N, chain integrated exactly under a
/// zero-order hold of u.
struct RrnnConfig {
  int orders = 5;            ///< N, 1..8
  Eigen::VectorXd gains;     ///< k1..kN (1/s)
  Limits limits;             ///< orders 0..N
  double dt = 1e-3;          ///< s
  double kappa = 1.0;        ///< 1/s: angle box → velocity box, Ω1 ∩ [κ(θ⁻ − θ), κ(θ⁺ − θ)]
  bool feedforward = false;  ///< add J⁺ ṙ_d inside the first target
  double damping = 1e-3;     ///< m: singular-value threshold of the damped J⁺ (feed-forward only)
};
std::unique_ptr<Controller> make_rrnn(const RobotModel& model, const RrnnConfig& config);

/// Baseline 1: θ̇ = J⁺(ṙ_d + K(r_d − r)), no joint limits at all (the paper's comparison).
/// J⁺ is damped least squares with damping that switches on only near a singularity:
/// μ² = μ_max² (1 − (σ_min/σ_0)²) when σ_min < σ_0, else 0 (Maciejewski & Klein).
struct PseudoinverseConfig {
  double gain = 100.0;        ///< K (1/s)
  double dt = 1e-3;           ///< s
  double sigma0 = 0.05;       ///< m: σ_0, where damping starts
  double max_damping = 0.05;  ///< m: μ_max
};
std::unique_ptr<Controller> make_pseudoinverse(const RobotModel& model,
                                               const PseudoinverseConfig& config);

/// Baseline 2: the conventional projection RNN of the paper's eq. 2–3,
/// ε ẇ = −w + P_Ω0(−k Jᵀ(r − r_d)), θ̇ = w, with Ω0 = velocity box ∩ κ-converted angle box.
/// The filter is integrated exactly with P held over the step: w⁺ = P + (w − P) e^(−dt/ε), and θ
/// by the exact integral of w, so it is stable for any ε (explicit Euler needs dt < 2ε).
struct ProjectionRnnConfig {
  double gain = 100.0;    ///< k (1/s), the paper's κ in front of Jᵀ
  double epsilon = 1e-4;  ///< ε (s), the paper's ε1
  double kappa = 1.0;     ///< 1/s, angle box conversion
  double dt = 1e-3;       ///< s
  Limits limits;          ///< orders 0 and 1 used (more may be given; they are ignored)
  bool feedforward = false;
};
std::unique_ptr<Controller> make_projection_rnn(const RobotModel& model,
                                                const ProjectionRnnConfig& config);

}  // namespace rrnn
