#include <cmath>
#include <sstream>

#include "format.hpp"
#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/task_lambda.hpp"

namespace rrnn {
namespace {

using detail::fmt;

void require_positive(double value, const std::string& what) {
  if (!(std::isfinite(value) && value > 0)) {
    throw Error(what + " must be finite and > 0, got " + fmt(value));
  }
}

std::string list(const Eigen::VectorXd& v) {
  std::string s = "[";
  for (int i = 0; i < v.size(); ++i) s += (i ? ", " : "") + fmt(v(i));
  return s + "]";
}

const char* yes(bool b) { return b ? "true" : "false"; }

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
  s.compensation = Eigen::VectorXd::Zero(n);
  return s;
}

StepOutput Controller::make_output() const {
  StepOutput out;
  out.increment = Eigen::VectorXd::Zero(model().n_joints());
  return out;
}

std::string RrnnConfig::to_string() const {
  std::ostringstream o;
  o << "orders=" << orders << ", gains=" << list(gains) << ", dt=" << fmt(dt)
    << " s, kappa=" << fmt(kappa) << " 1/s, feedforward=" << yes(feedforward)
    << ", damping=" << fmt(damping) << " m, design_ratio=" << fmt(design_ratio)
    << ", design_min_dt=" << fmt(design_min_dt) << " s, lambda_max=" << fmt(lambda_max)
    << ", lambda_margin=" << fmt(lambda_margin) << ", allow_unstable=" << yes(allow_unstable);
  return o.str();
}

std::string PseudoinverseConfig::to_string() const {
  return "gain=" + fmt(gain) + " 1/s, dt=" + fmt(dt) + " s, sigma0=" + fmt(sigma0) +
         " m, max_damping=" + fmt(max_damping) + " m";
}

std::string ProjectionRnnConfig::to_string() const {
  return "gain=" + fmt(gain) + " 1/s, epsilon=" + fmt(epsilon) + " s, kappa=" + fmt(kappa) +
         " 1/s, dt=" + fmt(dt) + " s, feedforward=" + yes(feedforward) +
         ", feedforward_damping=" + fmt(feedforward_damping) + " m";
}

ResolvedGains resolve_gains(const RobotModel& model, const RrnnConfig& c) {
  if (c.orders < 1 || c.orders > 8) {
    throw Error("cascade: orders N must be 1..8, got " + std::to_string(c.orders));
  }
  require_positive(c.dt, "cascade: dt (s)");
  require_positive(c.lambda_margin, "cascade: lambda_margin");
  if (!(std::isfinite(c.lambda_max) && c.lambda_max >= 0)) {
    throw Error("cascade: lambda_max must be finite and >= 0 (0: at the home configuration), got " +
                fmt(c.lambda_max));
  }
  ResolvedGains r;
  r.lambda_max = c.lambda_max > 0 ? c.lambda_max : task_lambda_max(model, model.home());
  if (!(r.lambda_max > 0)) {
    throw Error("cascade: λmax(J Jᵀ) is 0 at the home configuration (a singular pose); give "
                "lambda_max or gains");
  }
  if (c.gains.size() == 0) {
    require_positive(c.design_min_dt, "cascade: design_min_dt (s)");
    r.gains = design_gains(c.orders, std::max(c.dt, c.design_min_dt), c.design_ratio,
                           r.lambda_max);
    r.designed = true;
  } else {
    if (c.gains.size() != c.orders) {
      throw Error("cascade: " + std::to_string(c.orders) + " orders need " +
                  std::to_string(c.orders) + " gains k1..k" + std::to_string(c.orders) + ", got " +
                  std::to_string(c.gains.size()));
    }
    for (int i = 0; i < c.gains.size(); ++i) {
      require_positive(c.gains(i), "cascade: gain k" + std::to_string(i + 1) + " (1/s)");
    }
    r.gains = c.gains;
  }
  r.report = check_gains(r.gains, c.dt, c.lambda_margin * r.lambda_max);
  return r;
}

std::unique_ptr<Controller> make_rrnn(const RobotModel& model, const RrnnConfig& config) {
  const ResolvedGains resolved = resolve_gains(model, config);
  require_positive(config.kappa, "cascade: kappa (1/s)");
  if (config.feedforward) require_positive(config.damping, "cascade: damping (m)");
  config.limits.validate(model.n_joints(), config.orders, model.joint_names());
  if (!resolved.report.stable() && !config.allow_unstable) {
    throw Error("cascade: gains k1..k" + std::to_string(config.orders) + " = " +
                list(resolved.gains) + " are proven unstable at dt = " + fmt(config.dt) +
                " s (they run only if unstable gains are allowed): " + resolved.report.to_string());
  }
  RrnnConfig c = config;
  c.gains = resolved.gains;
  c.lambda_max = resolved.lambda_max;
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

PseudoinverseConfig Pseudoinverse::validated(const PseudoinverseConfig& c) {
  require_positive(c.gain, "pinv: gain K (1/s)");
  require_positive(c.dt, "pinv: dt (s)");
  require_positive(c.sigma0, "pinv: sigma0 (m)");
  require_positive(c.max_damping, "pinv: max_damping (m)");
  // The task error obeys e⁺ = (1 − K dt) e away from singularities: it diverges for K dt ≥ 2.
  if (!(c.gain * c.dt < 2.0)) {
    throw Error("pinv: gain K = " + fmt(c.gain) + " 1/s at dt = " + fmt(c.dt) + " s gives K·dt = " +
                fmt(c.gain * c.dt) + "; the loop is unstable unless K·dt < 2");
  }
  return c;
}

std::unique_ptr<Controller> make_pseudoinverse(const RobotModel& model,
                                               const PseudoinverseConfig& c) {
  return std::make_unique<Pseudoinverse>(model, c);
}

ProjectionRnnConfig ProjectionRnn::validated(const RobotModel& model,
                                             const ProjectionRnnConfig& c) {
  require_positive(c.gain, "rnn: gain k (1/s)");
  require_positive(c.epsilon, "rnn: epsilon (s)");
  require_positive(c.kappa, "rnn: kappa (1/s)");
  require_positive(c.dt, "rnn: dt (s)");
  if (c.feedforward) require_positive(c.feedforward_damping, "rnn: feedforward_damping (m)");
  const int orders = c.limits.orders();
  if (orders < 1) throw Error("rnn: limits must give orders 0 and 1 (angle and velocity)");
  c.limits.validate(model.n_joints(), orders, model.joint_names());
  return c;
}

std::unique_ptr<Controller> make_projection_rnn(const RobotModel& model,
                                                const ProjectionRnnConfig& c) {
  return std::make_unique<ProjectionRnn>(model, c);
}

}  // namespace rrnn
