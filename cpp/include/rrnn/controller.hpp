#pragma once
// The one interface every controller implements. It knows no concrete controller: each one's
// config and factory live beside it (cascade.hpp, baselines.hpp).
#include <Eigen/Core>
#include <string>

#include "rrnn/result.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn {

/// Highest derivative of r_d a TaskReference carries: the robust cascade of N = 8 orders reads
/// r_d^(0..N+1).
constexpr int kMaxReferenceOrder = 9;
using ReferenceSeries = Eigen::Matrix<double, 3, kMaxReferenceOrder + 1>;

/// What the tool point should do now: position (m) and velocity (m/s) in the base frame, and, for
/// a controller whose reference_order() is above 1, the derivatives r_d^(k) (m/s^k, column k =
/// 0..order) at t (`now`) and at t + dt (`next`: such a controller runs its joint reference one
/// step ahead). Path::sample_reference fills all of it.
struct TaskReference {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  ReferenceSeries now = ReferenceSeries::Zero();
  ReferenceSeries next = ReferenceSeries::Zero();
  int order = 1;  ///< highest column of `now` and `next` that is filled (1: none beyond ṙ_d)
};

/// What a controller integrates (the input of its next step), owned by the caller and
/// preallocated by `Controller::initial_state`, so `step` never allocates.
struct JointState {
  /// Row k = θ^(k) (rad/s^k), k = 0..orders, one column per joint. Rows 0..orders-1 are the state
  /// at the start of the next step; row `orders` is the top derivative commanded over the last
  /// step (held constant during it).
  Eigen::MatrixXd derivatives;
  /// Compensated-summation residual of θ (rad): with gain products near 1e13 an increment can
  /// fall below one ulp of θ, and plain summation then drifts (docs/method.md §4).
  Eigen::VectorXd compensation;
  /// Optional measured θ (rad), one per joint: the cascades feed it back instead of row 0 (the
  /// commanded θ), e.g. encoder readings with their noise. Empty: feed back row 0.
  Eigen::VectorXd measured;

  int orders() const { return static_cast<int>(derivatives.rows()) - 1; }
  int n_joints() const { return static_cast<int>(derivatives.cols()); }
  /// θ (rad), a view of row 0: no copy.
  auto position() const { return derivatives.row(0); }
};

/// What one step reports, apart from the state it integrates (ruckig's OutputParameter):
/// preallocated by `Controller::make_output`.
struct StepOutput {
  /// θ(t + dt) − θ(t) of the step (rad), computed directly rather than as a difference of two
  /// large angles, so finite-difference metrics of it are not round-off.
  Eigen::VectorXd increment;
  /// Tip position at the start of the step (m) and the task error r − r_d there (m).
  Eigen::Vector3d tip_position = Eigen::Vector3d::Zero();
  Eigen::Vector3d task_error = Eigen::Vector3d::Zero();
  /// Some clamp of the step changed the value it was given (a bound was active).
  bool bound_active = false;
  /// The strict viability filter replaced some joint's top derivative.
  bool filter_active = false;
  /// Some joint's state was outside every viable set by more than round-off, so the filter had
  /// no admissible top derivative and applied its brake without a guarantee (never expected from
  /// a viable start).
  bool filter_infeasible = false;
};

namespace detail {

/// Compensated (Kahan) sum + value; `compensation` carries the rounding of earlier additions.
inline double kahan_add(double sum, double value, double& compensation) {
  const double y = value - compensation;
  const double t = sum + y;
  compensation = (t - sum) - y;
  return t;
}

/// State and output have the shape a controller of `orders` orders for `n` joints writes into.
inline bool shapes_fit(const JointState& s, const StepOutput& out, int orders, int n) {
  return s.derivatives.rows() == orders + 1 && s.derivatives.cols() == n &&
         s.compensation.size() == n && out.increment.size() == n &&
         (s.measured.size() == 0 || (s.measured.size() == n && s.measured.allFinite()));
}

inline bool reference_finite(const TaskReference& r) {
  return r.position.allFinite() && r.velocity.allFinite();
}

}  // namespace detail

/// A controller is built for a fixed step dt (its discrete-time matrices are precomputed) and
/// owns a kinematics workspace; it is not thread-safe, one per thread.
class Controller {
 public:
  virtual ~Controller() = default;
  /// Highest derivative order the controller commands (N for the cascade, 1 for the baselines).
  virtual int orders() const = 0;
  virtual const char* name() const = 0;
  virtual double dt() const = 0;
  virtual const RobotModel& model() const = 0;
  /// Highest derivative of r_d the step reads from its TaskReference (1: position and velocity).
  virtual int reference_order() const { return 1; }
  /// At rest at q0 (rad): every derivative of order ≥ 1 zero. Throws rrnn::Error on a size
  /// mismatch or a non-finite entry.
  virtual JointState initial_state(const Eigen::VectorXd& q0) const;
  /// At rest at `start` (rad) while the path starts at q0 (rad): a start off the path, which the
  /// loop then absorbs. Controllers that keep a joint reference (the robust RRNN) start it at q0.
  /// Throws as initial_state(q0) does, for either argument; the strict RRNN also when `start`
  /// lies outside its viable set (naming the joint, the order, the value and the bound). A
  /// controller that overrides one of the two overrides both.
  virtual JointState initial_state(const Eigen::VectorXd& q0, const Eigen::VectorXd& start) const;
  /// An output of the right size for `step`.
  StepOutput make_output() const;
  /// One control period: reads the state at time t, writes the state at t + dt and what the step
  /// did into `out`. Real-time safe: no allocation, no exception. ErrorInvalidInput for a state or
  /// output of the wrong shape or a non-finite reference, ErrorNonFinite if the result is not
  /// finite (the state is then left as it was).
  virtual Result step(const TaskReference& reference, JointState& state,
                      StepOutput& out) noexcept = 0;
  /// A paste-able description: every parameter the controller runs with.
  virtual std::string to_string() const = 0;
};

}  // namespace rrnn
