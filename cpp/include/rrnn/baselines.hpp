#pragma once
// The two methods the paper compares against (its Figs. 4, 5, 7, 8), behind the same Controller
// interface as the cascade, each with its config (every default stated once, here) and factory.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include "rrnn/controller.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/task_space.hpp"

namespace rrnn {

/// Baseline 1: θ̇ = J⁺(ṙ_d + K(r_d − r)), no joint limits at all (the paper's comparison).
/// J⁺ is damped least squares with damping that switches on only near a singularity:
/// μ² = μ_max² (1 − (σ_min/σ_0)²) when σ_min < σ_0, else 0 (Maciejewski & Klein).
struct PseudoinverseConfig {
  double gain = 100.0;        ///< K (1/s); explicit Euler of the task loop needs K·dt < 2
  double dt = 1e-3;           ///< s
  double sigma0 = 0.05;       ///< m: σ_0, where damping starts
  double max_damping = 0.05;  ///< m: μ_max
  std::string to_string() const;
};
/// Throws rrnn::Error for a gain, dt or damping that is not finite and > 0, or K·dt ≥ 2.
std::unique_ptr<Controller> make_pseudoinverse(const RobotModel& model,
                                               const PseudoinverseConfig& config);

/// Baseline 2: the conventional projection RNN of the paper's eq. 2–3,
/// ε ẇ = −w + P_Ω0(−k Jᵀ(r − r_d)), θ̇ = w, with Ω0 = velocity box ∩ κ-converted angle box.
/// The filter is integrated exactly with P held over the step: w⁺ = P + (w − P) e^(−dt/ε), and θ
/// by the exact integral of w, so it is stable for any ε (explicit Euler needs dt < 2ε).
struct ProjectionRnnConfig {
  double gain = 100.0;       ///< k (1/s per unit of λ(J Jᵀ)), the paper's κ in front of Jᵀ
  double epsilon = 1e-4;     ///< ε (s), the paper's ε1
  double kappa = 1.0;        ///< 1/s, angle box conversion
  double dt = 1e-3;          ///< s
  Limits limits;             ///< orders 0 and 1 used (more may be given; they are ignored)
  bool feedforward = false;  ///< add J⁺ ṙ_d inside the projection
  double feedforward_damping = 1e-3;  ///< m: singular-value threshold of that damped J⁺
  std::string to_string() const;
};
/// Throws rrnn::Error for a bad gain, ε, κ or dt, or limits without orders 0 and 1.
std::unique_ptr<Controller> make_projection_rnn(const RobotModel& model,
                                                const ProjectionRnnConfig& config);

namespace detail {

/// What both baselines share: a first-order state (θ, θ̇), the tool-point task, and the start and
/// end of a step.
class FirstOrderController : public Controller {
 public:
  int orders() const override { return 1; }
  const RobotModel& model() const override { return task_.model(); }

 protected:
  explicit FirstOrderController(const RobotModel& model)
      : task_(model), n_(model.n_joints()), q_(n_) {}
  /// Checks shapes and reference and evaluates the task at θ; false for invalid input.
  bool begin_step(const TaskReference& ref, const JointState& s, const StepOutput& out,
                  Eigen::Vector3d& error) noexcept {
    if (!shapes_fit(s, out, 1, n_) || !reference_finite(ref)) return false;
    q_ = s.derivatives.row(0).transpose();
    task_.update(q_);
    error = task_.position() - ref.position;
    return true;
  }
  void end_step(StepOutput& out, const Eigen::Vector3d& error, bool active) const noexcept {
    out.tip_position = task_.position();
    out.task_error = error;
    out.bound_active = active;
  }
  TaskSpace task_;
  int n_;
  Eigen::VectorXd q_;
};

}  // namespace detail

/// θ̇ = J⁺(ṙ_d + K(r_d − r)), J⁺ damped near singularities (PseudoinverseConfig); no limits.
class Pseudoinverse final : public detail::FirstOrderController {
 public:
  /// Throws rrnn::Error for a gain, dt or damping that is not finite and > 0.
  Pseudoinverse(const RobotModel& model, const PseudoinverseConfig& c)
      : FirstOrderController(model), c_(validated(c)), qd_(n_) {}
  const char* name() const override { return "pinv"; }
  double dt() const override { return c_.dt; }

  Result step(const TaskReference& ref, JointState& s, StepOutput& out) noexcept override {
    Eigen::Vector3d e;
    if (!begin_step(ref, s, out, e)) return Result::ErrorInvalidInput;
    task_.update_pseudoinverse(c_.sigma0, c_.max_damping);
    qd_.noalias() = task_.pseudoinverse() * (ref.velocity - c_.gain * e);
    if (!qd_.allFinite()) return Result::ErrorNonFinite;
    for (int j = 0; j < n_; ++j) {
      const double delta = c_.dt * qd_(j);
      s.derivatives(0, j) = detail::kahan_add(s.derivatives(0, j), delta, s.compensation(j));
      s.derivatives(1, j) = qd_(j);
      out.increment(j) = delta;
    }
    end_step(out, e, false);
    return Result::Working;
  }

  std::string to_string() const override { return "Pseudoinverse(" + c_.to_string() + ")"; }

 private:
  static PseudoinverseConfig validated(const PseudoinverseConfig& c);
  PseudoinverseConfig c_;
  Eigen::VectorXd qd_;
};

/// ε ẇ = −w + P_Ω0(−k Jᵀ(r − r_d)), θ̇ = w (eq. 2–3), integrated exactly over each step.
class ProjectionRnn final : public detail::FirstOrderController {
 public:
  /// Throws rrnn::Error for a bad gain, ε, κ or dt, or limits without orders 0 and 1.
  ProjectionRnn(const RobotModel& model, const ProjectionRnnConfig& c)
      : FirstOrderController(model),
        c_(validated(model, c)),
        drive_(n_),
        next_(2, n_),
        inc_(n_),
        decay_(std::exp(-c.dt / c.epsilon)) {}
  const char* name() const override { return "rnn"; }
  double dt() const override { return c_.dt; }

  Result step(const TaskReference& ref, JointState& s, StepOutput& out) noexcept override {
    Eigen::Vector3d e;
    if (!begin_step(ref, s, out, e)) return Result::ErrorInvalidInput;
    drive_.noalias() = -c_.gain * (task_.jacobian().transpose() * e);
    if (c_.feedforward) {
      task_.update_pseudoinverse(c_.feedforward_damping, c_.feedforward_damping);
      drive_.noalias() += task_.pseudoinverse() * ref.velocity;
    }
    const Limits& L = c_.limits;
    bool active = false;
    for (int j = 0; j < n_; ++j) {
      const double theta = s.derivatives(0, j), w = s.derivatives(1, j);
      double lo, hi;
      velocity_box(theta, L.lower[0](j), L.upper[0](j), L.lower[1](j), L.upper[1](j), c_.kappa, lo,
                   hi);
      const double p = std::clamp(drive_(j), lo, hi);
      active |= p != drive_(j);
      // Exact solution of ε w' = −w + p over the step, and of θ' = w.
      inc_(j) = c_.dt * p + (w - p) * c_.epsilon * (1.0 - decay_);
      next_(1, j) = p + (w - p) * decay_;
    }
    if (!next_.row(1).allFinite() || !inc_.allFinite()) return Result::ErrorNonFinite;
    for (int j = 0; j < n_; ++j) {
      s.derivatives(0, j) = detail::kahan_add(s.derivatives(0, j), inc_(j), s.compensation(j));
      s.derivatives(1, j) = next_(1, j);
    }
    out.increment = inc_;
    end_step(out, e, active);
    return Result::Working;
  }

  std::string to_string() const override { return "ProjectionRnn(" + c_.to_string() + ")"; }

 private:
  static ProjectionRnnConfig validated(const RobotModel& model, const ProjectionRnnConfig& c);
  ProjectionRnnConfig c_;
  Eigen::VectorXd drive_;
  Eigen::MatrixXd next_;
  Eigen::VectorXd inc_;
  double decay_;
};

}  // namespace rrnn
