#pragma once
// The fixed-size cascade: N (1..8) is a template parameter, so each joint's chain of states is an
// Eigen fixed-size vector and the zero-order-hold matrices live on the stack.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "rrnn/controller.hpp"
#include "rrnn/task_space.hpp"

namespace rrnn {

/// Exact integration of the chain x0' = x1, …, x(N−1)' = u with u held over a step of h seconds:
/// x⁺ = Φ x + Γ u, Φ_ij = h^(j−i)/(j−i)!, Γ_i = h^(N−i)/(N−i)!. Every state is then the exact
/// derivative of the piecewise polynomial θ(t), so "order k is within its bound" is unambiguous.
template <int N>
struct ZohChain {
  static_assert(N >= 1 && N <= 8, "the cascade supports 1..8 orders");
  using Vec = Eigen::Matrix<double, N, 1>;
  using Mat = Eigen::Matrix<double, N, N>;
  Mat phi = Mat::Identity();
  Vec gamma = Vec::Zero();

  ZohChain() = default;
  explicit ZohChain(double h) {
    // h^m / m! for m = 0..N
    double p[N + 1];
    p[0] = 1.0;
    for (int m = 1; m <= N; ++m) p[m] = p[m - 1] * h / m;
    phi.setZero();
    for (int i = 0; i < N; ++i) {
      for (int j = i; j < N; ++j) phi(i, j) = p[j - i];
      gamma(i) = p[N - i];
    }
  }

  /// θ increment over the step, δ = Σ_{j≥1} Φ_0j x_j + Γ_0 u, formed without θ itself so it
  /// keeps its own precision.
  double increment(const Vec& x, double u) const {
    double d = gamma(0) * u;
    for (int j = N - 1; j >= 1; --j) d += phi(0, j) * x(j);
    return d;
  }
};

/// The recursive RNN with N orders for an n-joint arm, tracking the tool-point position (m = 3).
template <int N>
class Cascade final : public Controller {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;

  Cascade(const RobotModel& model, const RrnnConfig& config)
      : config_(config),
        task_(model),
        chain_(config.dt),
        n_(model.n_joints()),
        lower_(N + 1, n_),
        upper_(N + 1, n_),
        q_(n_),
        drive_(n_),
        next_(N + 1, n_),
        increment_(n_),
        compensation_(n_) {
    for (int i = 0; i < N; ++i) gains_(i) = config.gains(i);
    for (int k = 0; k <= N; ++k) {
      lower_.row(k) = config.limits.lower[k].transpose();
      upper_.row(k) = config.limits.upper[k].transpose();
    }
  }

  int orders() const override { return N; }
  const char* name() const override { return "rrnn"; }
  double dt() const override { return config_.dt; }
  const RobotModel& model() const override { return task_.model(); }
  const ZohChain<N>& chain() const { return chain_; }
  Eigen::VectorXd gains() const override { return gains_; }

  Result step(const TaskReference& ref, JointState& s) noexcept override {
    if (!detail::state_fits(s, N, n_) || !ref.position.allFinite() ||
        !ref.velocity.allFinite()) {
      return Result::ErrorInvalidInput;
    }
    q_ = s.derivatives.row(0).transpose();
    task_.update(q_);
    const Eigen::Vector3d e = task_.position() - ref.position;
    drive_.noalias() = -gains_(0) * (task_.jacobian().transpose() * e);
    if (config_.feedforward) {
      task_.update_pseudoinverse(config_.damping, config_.damping);
      drive_.noalias() += task_.pseudoinverse() * ref.velocity;
    }
    const double kappa = config_.kappa;
    for (int j = 0; j < n_; ++j) {
      const Vec x = s.derivatives.col(j).template head<N>();
      double lo, hi;
      velocity_box(x(0), lower_(0, j), upper_(0, j), lower_(1, j), upper_(1, j), kappa, lo, hi);
      double w = std::clamp(drive_(j), lo, hi);
      for (int i = 1; i < N; ++i) {
        w = std::clamp(-gains_(i) * (x(i) - w), lower_(i + 1, j), upper_(i + 1, j));
      }
      const double u = w;
      const double delta = chain_.increment(x, u);
      const Vec y = chain_.phi * x + chain_.gamma * u;
      // Compensated θ += δ, kept aside until the whole step is known to be finite.
      compensation_(j) = s.compensation(j);
      next_(0, j) = detail::kahan_add(x(0), delta, compensation_(j));
      for (int i = 1; i < N; ++i) next_(i, j) = y(i);
      next_(N, j) = u;
      increment_(j) = delta;
    }
    if (!next_.allFinite()) return Result::ErrorNonFinite;
    s.derivatives = next_;
    s.increment = increment_;
    s.compensation = compensation_;
    detail::finish_step(s, task_.position(), e, config_.dt);
    return Result::Working;
  }

  std::string to_string() const override {
    std::ostringstream o;
    o.precision(17);
    o << "Cascade<" << N << ">(gains=[";
    for (int i = 0; i < N; ++i) o << (i ? ", " : "") << gains_(i);
    o << "], dt=" << config_.dt << " s, kappa=" << config_.kappa
      << " 1/s, feedforward=" << (config_.feedforward ? "true" : "false") << ")";
    return o.str();
  }

 private:
  RrnnConfig config_;
  TaskSpace task_;
  ZohChain<N> chain_;
  int n_;
  Vec gains_;
  Eigen::MatrixXd lower_, upper_;  // (N+1) × n, row k = order k
  Eigen::VectorXd q_, drive_;
  Eigen::MatrixXd next_;
  Eigen::VectorXd increment_, compensation_;
};

}  // namespace rrnn
