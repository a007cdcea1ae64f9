#include <cmath>
#include <sstream>

#include "rrnn/baselines.hpp"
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

PseudoinverseConfig Pseudoinverse::validated(const PseudoinverseConfig& c) {
  require_positive(c.gain, "pinv: gain K (1/s)");
  require_positive(c.dt, "pinv: dt (s)");
  require_positive(c.sigma0, "pinv: sigma0 (m)");
  require_positive(c.max_damping, "pinv: max_damping (m)");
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
