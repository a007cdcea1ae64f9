#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <sstream>
#include <vector>

#include "format.hpp"
#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/robust_cascade.hpp"
#include "rrnn/task_lambda.hpp"

namespace rrnn {
namespace {

using detail::fmt;

void require_positive(double value, const std::string& what, const std::string& field) {
  if (!(std::isfinite(value) && value > 0)) {
    throw Error(what + " must be finite and > 0, got " + fmt(value), field);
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
  if (c.structure == "paper") return std::make_unique<Cascade<N>>(m, c);
  return std::make_unique<RobustCascade<N>>(m, c);
}

/// One joint's error chain under the joint-space cascade's linear zone: e^(N) = −Σ a_m e^(m),
/// continuous (Routh–Hurwitz, largest real part) and under the zero-order hold at dt (spectral
/// radius of Φ + Γ K).
GainReport joint_space_report(const Eigen::VectorXd& gains, double dt) {
  const int N = static_cast<int>(gains.size());
  const Eigen::VectorXd poly = joint_characteristic_polynomial(gains);  // highest power first
  GainReport r;
  r.orders = N;
  r.dt_s = dt;
  r.routh_sign_changes = routh_hurwitz_rhp_roots(poly);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(N, N), Ad = Eigen::MatrixXd::Zero(N, N);
  for (int i = 0; i + 1 < N; ++i) A(i, i + 1) = 1.0;
  for (int m = 0; m < N; ++m) A(N - 1, m) = -poly(N - m);
  r.max_real_part = Eigen::EigenSolver<Eigen::MatrixXd>(A, false).eigenvalues().real().maxCoeff();
  // Φ_ij = dt^(j−i)/(j−i)!, Γ_i = dt^(N−i)/(N−i)!, u = −Σ a_m e^(m).
  std::vector<double> p(N + 1, 1.0);
  for (int m = 1; m <= N; ++m) p[m] = p[m - 1] * dt / m;
  for (int i = 0; i < N; ++i) {
    for (int j = i; j < N; ++j) Ad(i, j) = p[j - i];
    for (int m = 0; m < N; ++m) Ad(i, m) -= p[N - i] * poly(N - m);
  }
  r.spectral_radius =
      Eigen::EigenSolver<Eigen::MatrixXd>(Ad, false).eigenvalues().cwiseAbs().maxCoeff();
  r.inner_max_real_part = -std::numeric_limits<double>::infinity();
  r.continuous_stable = r.routh_sign_changes == 0 && r.max_real_part < 0;
  r.discrete_stable = r.spectral_radius < 1.0;
  return r;
}

}  // namespace

namespace {

void require_angles(const RobotModel& model, const Eigen::VectorXd& q, const char* what,
                    const std::string& field) {
  const int n = model.n_joints();
  if (q.size() != n) {
    throw Error(std::string("initial state: ") + what + " has " + std::to_string(q.size()) +
                    " entries, the model has " + std::to_string(n) + " joints",
                field);
  }
  for (int j = 0; j < n; ++j) {
    if (!std::isfinite(q(j))) {
      throw Error(std::string("initial state: ") + what + " of joint " + std::to_string(j + 1) +
                      " (" + model.joint_names()[j] + ") is not finite",
                  field);
    }
  }
}

}  // namespace

JointState Controller::initial_state(const Eigen::VectorXd& q0,
                                     const Eigen::VectorXd& start) const {
  // The base's own q0 state (not the virtual one): an override of both calls this.
  JointState s = Controller::initial_state(q0);
  require_angles(model(), start, "start", "start_offset");
  s.derivatives.row(0) = start.transpose();
  return s;
}

JointState Controller::initial_state(const Eigen::VectorXd& q0) const {
  const int n = model().n_joints();
  require_angles(model(), q0, "q0", "q0");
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
  o << "orders=" << orders << ", structure=" << structure << ", gains=" << list(gains)
    << ", dt=" << fmt(dt) << " s, kappa=" << fmt(kappa) << " 1/s, feedforward=" << yes(feedforward)
    << ", damping=" << fmt(damping) << " m, design_ratio=" << fmt(design_ratio)
    << ", design_min_dt=" << fmt(design_min_dt) << " s, lambda_max=" << fmt(lambda_max)
    << ", lambda_margin=" << fmt(lambda_margin) << ", allow_unstable=" << yes(allow_unstable)
    << ", pole=" << fmt(pole) << " 1/s, pole_max=" << fmt(pole_max)
    << " 1/s, start_error=" << fmt(start_error)
    << " rad, reference_shares=" << list(reference_shares) << ", ik_gain=" << fmt(ik_gain)
    << " 1/s, null_gain=" << fmt(null_gain) << " 1/s, strict=" << yes(strict);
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

namespace {

void require_gains(const RrnnConfig& c) {
  if (c.gains.size() != c.orders) {
    throw Error("cascade: " + std::to_string(c.orders) + " orders need " +
                    std::to_string(c.orders) + " gains k1..k" + std::to_string(c.orders) +
                    ", got " + std::to_string(c.gains.size()),
                "gains");
  }
  for (int i = 0; i < c.gains.size(); ++i) {
    require_positive(c.gains(i), "cascade: gain k" + std::to_string(i + 1) + " (1/s)", "gains");
  }
}

ResolvedGains resolve_robust(const RobotModel& model, const RrnnConfig& c) {
  ResolvedGains r;
  if (c.gains.size() == 0) {
    double p = c.pole;
    if (p == 0.0) {
      const Eigen::VectorXd shares =
          c.reference_shares.size() == 0 ? Eigen::VectorXd::Zero(c.orders) : c.reference_shares;
      if (shares.size() != c.orders) {
        throw Error("cascade: reference_shares has " + std::to_string(shares.size()) +
                        " entries; " + std::to_string(c.orders) + " orders need s_1..s_" +
                        std::to_string(c.orders),
                    "reference_shares");
      }
      c.limits.validate(model.n_joints(), c.orders, model.joint_names());
      r.pole = choose_pole(c.limits, shares, c.dt, c.start_error, c.pole_max);
      p = r.pole.p;
    }
    require_positive(p, "cascade: pole p (1/s)", "pole");
    r.gains = pole_placement_gains(c.orders, p);
    r.designed = true;
  } else {
    require_gains(c);
    r.gains = c.gains;
  }
  r.report = joint_space_report(r.gains, c.dt);
  return r;
}

}  // namespace

ResolvedGains resolve_gains(const RobotModel& model, const RrnnConfig& c) {
  if (c.orders < 1 || c.orders > 8) {
    throw Error("cascade: orders N must be 1..8, got " + std::to_string(c.orders), "orders");
  }
  require_positive(c.dt, "cascade: dt (s)", "dt");
  if (c.structure != "robust" && c.structure != "paper") {
    throw Error("cascade: structure must be 'robust' or 'paper', got '" + c.structure + "'",
                "structure");
  }
  if (c.structure == "robust") return resolve_robust(model, c);
  require_positive(c.lambda_margin, "cascade: lambda_margin", "lambda_margin");
  if (!(std::isfinite(c.lambda_max) && c.lambda_max >= 0)) {
    throw Error("cascade: lambda_max must be finite and >= 0 (0: at the home configuration), got " +
                    fmt(c.lambda_max),
                "lambda_max");
  }
  ResolvedGains r;
  r.lambda_max = c.lambda_max > 0 ? c.lambda_max : task_lambda_max(model, model.home());
  if (!(r.lambda_max > 0)) {
    throw Error(
        "cascade: λmax(J Jᵀ) is 0 at the home configuration (a singular pose); give "
        "lambda_max or gains",
        "lambda_max");
  }
  if (c.gains.size() == 0) {
    require_positive(c.design_min_dt, "cascade: design_min_dt (s)", "design_min_dt");
    r.gains = design_gains(c.orders, std::max(c.dt, c.design_min_dt), c.design_ratio, r.lambda_max);
    r.designed = true;
  } else {
    require_gains(c);
    r.gains = c.gains;
  }
  r.report = check_gains(r.gains, c.dt, c.lambda_margin * r.lambda_max);
  return r;
}

std::unique_ptr<Controller> make_rrnn(const RobotModel& model, const RrnnConfig& config) {
  const ResolvedGains resolved = resolve_gains(model, config);
  require_positive(config.kappa, "cascade: kappa (1/s)", "kappa");
  if (config.feedforward) require_positive(config.damping, "cascade: damping (m)", "damping");
  config.limits.validate(model.n_joints(), config.orders, model.joint_names());
  if (!resolved.report.stable() && !config.allow_unstable) {
    const std::string why =
        config.structure == "paper"
            ? resolved.report.to_string()
            : "joint-space loop: largest real part " + fmt(resolved.report.max_real_part) +
                  " 1/s, discrete spectral radius " + fmt(resolved.report.spectral_radius);
    throw Error("cascade: gains k1..k" + std::to_string(config.orders) + " = " +
                    list(resolved.gains) + " are proven unstable at dt = " + fmt(config.dt) +
                    " s (they run only if unstable gains are allowed): " + why,
                "gains");
  }
  if (config.strict && config.structure != "robust") {
    throw Error(
        "cascade: strict mode (the viability filter) needs the robust structure; set "
        "strict = false for the paper structure",
        "strict");
  }
  if (config.structure == "robust") {
    if (!(std::isfinite(config.ik_gain) && config.ik_gain >= 0)) {
      throw Error("cascade: ik_gain (1/s) must be finite and >= 0, got " + fmt(config.ik_gain),
                  "ik_gain");
    }
    if (!(std::isfinite(config.null_gain) && config.null_gain >= 0)) {
      throw Error("cascade: null_gain (1/s) must be finite and >= 0, got " + fmt(config.null_gain),
                  "null_gain");
    }
  }
  RrnnConfig c = config;
  c.gains = resolved.gains;
  c.lambda_max = resolved.lambda_max;
  switch (c.orders) {
    case 1:
      return cascade<1>(model, c);
    case 2:
      return cascade<2>(model, c);
    case 3:
      return cascade<3>(model, c);
    case 4:
      return cascade<4>(model, c);
    case 5:
      return cascade<5>(model, c);
    case 6:
      return cascade<6>(model, c);
    case 7:
      return cascade<7>(model, c);
    default:
      return cascade<8>(model, c);
  }
}

PseudoinverseConfig Pseudoinverse::validated(const PseudoinverseConfig& c) {
  require_positive(c.gain, "pinv: gain K (1/s)", "gain");
  require_positive(c.dt, "pinv: dt (s)", "dt");
  require_positive(c.sigma0, "pinv: sigma0 (m)", "sigma0");
  require_positive(c.max_damping, "pinv: max_damping (m)", "max_damping");
  // The task error obeys e⁺ = (1 − K dt) e away from singularities: it diverges for K dt ≥ 2.
  if (!(c.gain * c.dt < 2.0)) {
    throw Error("pinv: gain K = " + fmt(c.gain) + " 1/s at dt = " + fmt(c.dt) + " s gives K·dt = " +
                    fmt(c.gain * c.dt) + "; the loop is unstable unless K·dt < 2",
                "gain");
  }
  return c;
}

std::unique_ptr<Controller> make_pseudoinverse(const RobotModel& model,
                                               const PseudoinverseConfig& c) {
  return std::make_unique<Pseudoinverse>(model, c);
}

ProjectionRnnConfig ProjectionRnn::validated(const RobotModel& model,
                                             const ProjectionRnnConfig& c) {
  require_positive(c.gain, "rnn: gain k (1/s)", "gain");
  require_positive(c.epsilon, "rnn: epsilon (s)", "epsilon");
  require_positive(c.kappa, "rnn: kappa (1/s)", "kappa");
  require_positive(c.dt, "rnn: dt (s)", "dt");
  if (c.feedforward)
    require_positive(c.feedforward_damping, "rnn: feedforward_damping (m)", "feedforward_damping");
  const int orders = c.limits.orders();
  if (orders < 1)
    throw Error("rnn: limits must give orders 0 and 1 (angle and velocity)", "limits");
  c.limits.validate(model.n_joints(), orders, model.joint_names());
  return c;
}

std::unique_ptr<Controller> make_projection_rnn(const RobotModel& model,
                                                const ProjectionRnnConfig& c) {
  return std::make_unique<ProjectionRnn>(model, c);
}

}  // namespace rrnn
