#include <cmath>
#include <sstream>

#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/task_space.hpp"

namespace rrnn {
namespace {

void require_positive(double value, const char* what) {
  if (!(std::isfinite(value) && value > 0)) {
    std::ostringstream o;
    o << what << " must be finite and > 0, got " << value;
    throw Error(o.str());
  }
}

double kahan_add(double theta, double delta, double& compensation) {
  const double y = delta - compensation;
  const double t = theta + y;
  compensation = (t - theta) - y;
  return t;
}

bool state_fits(const JointState& s, int orders, int n) {
  return s.derivatives.rows() == orders + 1 && s.derivatives.cols() == n &&
         s.compensation.size() == n && s.increment.size() == n;
}

class Pseudoinverse final : public Controller {
 public:
  Pseudoinverse(const RobotModel& model, const PseudoinverseConfig& c)
      : c_(c), task_(model), n_(model.n_joints()), q_(n_), qd_(n_) {}
  int orders() const override { return 1; }
  const char* name() const override { return "pinv"; }
  double dt() const override { return c_.dt; }
  const RobotModel& model() const override { return task_.model(); }

  Result step(const TaskReference& ref, JointState& s) noexcept override {
    if (!state_fits(s, 1, n_) || !ref.position.allFinite() || !ref.velocity.allFinite()) {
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
      s.derivatives(0, j) = kahan_add(s.derivatives(0, j), delta, s.compensation(j));
      s.derivatives(1, j) = qd_(j);
      s.increment(j) = delta;
    }
    s.tip_position = task_.position();
    s.task_error = e;
    s.time += c_.dt;
    return Result::Working;
  }

  std::string to_string() const override {
    std::ostringstream o;
    o << "Pseudoinverse(gain=" << c_.gain << " 1/s, dt=" << c_.dt << " s, sigma0=" << c_.sigma0
      << " m, max_damping=" << c_.max_damping << " m)";
    return o.str();
  }

 private:
  PseudoinverseConfig c_;
  TaskSpace task_;
  int n_;
  Eigen::VectorXd q_, qd_;
};

class ProjectionRnn final : public Controller {
 public:
  ProjectionRnn(const RobotModel& model, const ProjectionRnnConfig& c)
      : c_(c), task_(model), n_(model.n_joints()), q_(n_), drive_(n_), next_(2, n_), inc_(n_),
        decay_(std::exp(-c.dt / c.epsilon)) {}
  int orders() const override { return 1; }
  const char* name() const override { return "rnn"; }
  double dt() const override { return c_.dt; }
  const RobotModel& model() const override { return task_.model(); }

  Result step(const TaskReference& ref, JointState& s) noexcept override {
    if (!state_fits(s, 1, n_) || !ref.position.allFinite() || !ref.velocity.allFinite()) {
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
      s.derivatives(0, j) = kahan_add(s.derivatives(0, j), inc_(j), s.compensation(j));
      s.derivatives(1, j) = next_(1, j);
    }
    s.increment = inc_;
    s.tip_position = task_.position();
    s.task_error = e;
    s.time += c_.dt;
    return Result::Working;
  }

  std::string to_string() const override {
    std::ostringstream o;
    o << "ProjectionRnn(gain=" << c_.gain << " 1/s, epsilon=" << c_.epsilon
      << " s, kappa=" << c_.kappa << " 1/s, dt=" << c_.dt << " s)";
    return o.str();
  }

 private:
  ProjectionRnnConfig c_;
  TaskSpace task_;
  int n_;
  Eigen::VectorXd q_, drive_;
  Eigen::MatrixXd next_;
  Eigen::VectorXd inc_;
  double decay_;
};

template <int N>
std::unique_ptr<Controller> cascade(const RobotModel& m, const RrnnConfig& c) {
  return std::make_unique<Cascade<N>>(m, c);
}

}  // namespace

JointState Controller::initial_state(const Eigen::VectorXd& q0) const {
  const int n = model().n_joints();
  if (q0.size() != n) {
    throw Error("initial state: q0 has " + std::to_string(q0.size()) + " entries, the model has " +
                std::to_string(n) + " joints");
  }
  for (int j = 0; j < n; ++j) {
    if (!std::isfinite(q0(j))) {
      throw Error("initial state: q0 of joint " + std::to_string(j + 1) + " (" +
                  model().joint_names()[j] + ") is not finite");
    }
  }
  JointState s;
  s.derivatives = Eigen::MatrixXd::Zero(orders() + 1, n);
  s.derivatives.row(0) = q0.transpose();
  s.increment = Eigen::VectorXd::Zero(n);
  s.compensation = Eigen::VectorXd::Zero(n);
  return s;
}

std::unique_ptr<Controller> make_rrnn(const RobotModel& model, const RrnnConfig& c) {
  if (c.orders < 1 || c.orders > 8) {
    throw Error("cascade: orders must be 1..8, got " + std::to_string(c.orders));
  }
  if (c.gains.size() != c.orders) {
    throw Error("cascade: " + std::to_string(c.orders) + " orders need " + std::to_string(c.orders) +
                " gains k1..k" + std::to_string(c.orders) + ", got " +
                std::to_string(c.gains.size()));
  }
  for (int i = 0; i < c.gains.size(); ++i) {
    const std::string what = "cascade: gain k" + std::to_string(i + 1) + " (1/s)";
    require_positive(c.gains(i), what.c_str());
  }
  require_positive(c.dt, "cascade: dt (s)");
  require_positive(c.kappa, "cascade: kappa (1/s)");
  if (c.feedforward) require_positive(c.damping, "cascade: damping (m)");
  c.limits.validate(model.n_joints(), c.orders, model.joint_names());
  switch (c.orders) {
    case 1: return cascade<1>(model, c);
    case 2: return cascade<2>(model, c);
    case 3: return cascade<3>(model, c);
    case 4: return cascade<4>(model, c);
    case 5: return cascade<5>(model, c);
    case 6: return cascade<6>(model, c);
    case 7: return cascade<7>(model, c);
    default: return cascade<8>(model, c);
  }
}

std::unique_ptr<Controller> make_pseudoinverse(const RobotModel& model,
                                               const PseudoinverseConfig& c) {
  require_positive(c.gain, "pinv: gain K (1/s)");
  require_positive(c.dt, "pinv: dt (s)");
  require_positive(c.sigma0, "pinv: sigma0 (m)");
  require_positive(c.max_damping, "pinv: max_damping (m)");
  return std::make_unique<Pseudoinverse>(model, c);
}

std::unique_ptr<Controller> make_projection_rnn(const RobotModel& model,
                                                const ProjectionRnnConfig& c) {
  require_positive(c.gain, "rnn: gain k (1/s)");
  require_positive(c.epsilon, "rnn: epsilon (s)");
  require_positive(c.kappa, "rnn: kappa (1/s)");
  require_positive(c.dt, "rnn: dt (s)");
  const int orders = c.limits.orders();
  if (orders < 1) throw Error("rnn: limits must give orders 0 and 1 (angle and velocity)");
  c.limits.validate(model.n_joints(), orders, model.joint_names());
  return std::make_unique<ProjectionRnn>(model, c);
}

}  // namespace rrnn
