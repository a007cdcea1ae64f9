#pragma once
// The two methods the paper compares against (its Figs. 4, 5, 7, 8), behind the same Controller
// interface as the cascade. Their configs and make_* factories are in controller.hpp.
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "rrnn/controller.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/task_space.hpp"

namespace rrnn {
/// θ̇ = J⁺(ṙ_d + K(r_d − r)), J⁺ damped near singularities (PseudoinverseConfig); no limits.
class Pseudoinverse final : public Controller {
 public:
  /// Throws rrnn::Error for a gain, dt or damping that is not finite and > 0.
  Pseudoinverse(const RobotModel& model, const PseudoinverseConfig& c)
      : c_(validated(c)), task_(model), n_(model.n_joints()), q_(n_), qd_(n_) {}
  int orders() const override { return 1; }
  const char* name() const override { return "pinv"; }
  double dt() const override { return c_.dt; }
  const RobotModel& model() const override { return task_.model(); }

  Result step(const TaskReference& ref, JointState& s) noexcept override {
    if (!detail::state_fits(s, 1, n_) || !ref.position.allFinite() || !ref.velocity.allFinite()) {
      return Result::ErrorInvalidInput;
    }
    q_ = s.derivatives.row(0).transpose();
    task_.update(q_);
    task_.update_pseudoinverse(c_.sigma0, c_.max_damping);
    const Eigen::Vector3d e = task_.position() - ref.position;
    qd_.noalias() = task_.pseudoinverse() * (ref.velocity - c_.gain * e);
    if (!qd_.allFinite()) return Result::ErrorNonFinite;
    for (int j = 0; j < n_; ++j) {
      const double delta = c_.dt * qd_(j);
      s.derivatives(0, j) = detail::kahan_add(s.derivatives(0, j), delta, s.compensation(j));
      s.derivatives(1, j) = qd_(j);
      s.increment(j) = delta;
    }
    detail::finish_step(s, task_.position(), e, c_.dt);
    return Result::Working;
  }

  std::string to_string() const override {
    std::ostringstream o;
    o << "Pseudoinverse(gain=" << c_.gain << " 1/s, dt=" << c_.dt << " s, sigma0=" << c_.sigma0
      << " m, max_damping=" << c_.max_damping << " m)";
    return o.str();
  }

 private:
  static PseudoinverseConfig validated(const PseudoinverseConfig& c);
  PseudoinverseConfig c_;
  TaskSpace task_;
  int n_;
  Eigen::VectorXd q_, qd_;
};

/// ε ẇ = −w + P_Ω0(−k Jᵀ(r − r_d)), θ̇ = w (eq. 2–3), integrated exactly over each step.
class ProjectionRnn final : public Controller {
 public:
  /// Throws rrnn::Error for a bad gain, ε, κ or dt, or limits without orders 0 and 1.
  ProjectionRnn(const RobotModel& model, const ProjectionRnnConfig& c)
      : c_(validated(model, c)), task_(model), n_(model.n_joints()), q_(n_), drive_(n_),
        next_(2, n_), inc_(n_), decay_(std::exp(-c.dt / c.epsilon)) {}
  int orders() const override { return 1; }
  const char* name() const override { return "rnn"; }
  double dt() const override { return c_.dt; }
  const RobotModel& model() const override { return task_.model(); }

  Result step(const TaskReference& ref, JointState& s) noexcept override {
    if (!detail::state_fits(s, 1, n_) || !ref.position.allFinite() || !ref.velocity.allFinite()) {
      return Result::ErrorInvalidInput;
    }
    q_ = s.derivatives.row(0).transpose();
    task_.update(q_);
    const Eigen::Vector3d e = task_.position() - ref.position;
    drive_.noalias() = -c_.gain * (task_.jacobian().transpose() * e);
    if (c_.feedforward) {
      task_.update_pseudoinverse(1e-3, 1e-3);
      drive_.noalias() += task_.pseudoinverse() * ref.velocity;
    }
    const Limits& L = c_.limits;
    for (int j = 0; j < n_; ++j) {
      const double theta = s.derivatives(0, j), w = s.derivatives(1, j);
      double lo, hi;
      velocity_box(theta, L.lower[0](j), L.upper[0](j), L.lower[1](j), L.upper[1](j), c_.kappa,
                   lo, hi);
      const double p = std::clamp(drive_(j), lo, hi);
      // Exact solution of ε w' = −w + p over the step, and of θ' = w.
      inc_(j) = c_.dt * p + (w - p) * c_.epsilon * (1.0 - decay_);
      next_(1, j) = p + (w - p) * decay_;
    }
    if (!next_.row(1).allFinite() || !inc_.allFinite()) return Result::ErrorNonFinite;
    for (int j = 0; j < n_; ++j) {
      s.derivatives(0, j) = detail::kahan_add(s.derivatives(0, j), inc_(j), s.compensation(j));
      s.derivatives(1, j) = next_(1, j);
    }
    s.increment = inc_;
    detail::finish_step(s, task_.position(), e, c_.dt);
    return Result::Working;
  }

  std::string to_string() const override {
    std::ostringstream o;
    o << "ProjectionRnn(gain=" << c_.gain << " 1/s, epsilon=" << c_.epsilon
      << " s, kappa=" << c_.kappa << " 1/s, dt=" << c_.dt << " s)";
    return o.str();
  }

 private:
  static ProjectionRnnConfig validated(const RobotModel& model, const ProjectionRnnConfig& c);
  ProjectionRnnConfig c_;
  TaskSpace task_;
  int n_;
  Eigen::VectorXd q_, drive_;
  Eigen::MatrixXd next_;
  Eigen::VectorXd inc_;
  double decay_;
};

}  // namespace rrnn
