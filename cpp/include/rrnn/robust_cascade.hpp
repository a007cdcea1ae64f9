#pragma once
// The robust cascade (docs/method.md §11): the paper's structure — one clamped target per order,
// u = w_N, exact zero-order hold — fed by an exact higher-order joint reference θ_d (IkReference)
// with feed-forward at every order, and a joint-space first stage.
#include <Eigen/Core>
#include <algorithm>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "rrnn/cascade.hpp"
#include "rrnn/reference.hpp"
#include "rrnn/viability.hpp"

namespace rrnn {

/// Per joint, i = 2..N (θ_d^(k) from the reference, ū_d its step mean of order N):
///   w_1 = P_Ω1(θ̇_d − k_1(θ − θ_d)),   Ω1 = velocity box ∩ κ-converted angle box
///   w_i = clamp(θ_d^(i) − k_i(θ^(i−1) − w_{i−1}), ±b_i),   with ū_d in place of θ_d^(N) at i = N
/// and u = w_N. In the linear zone every joint's error e = θ − θ_d obeys the joint-space
/// polynomial with all poles at −p for pole-placement gains, whatever the arm does: the reference
/// fixes the redundancy, the task error stays a monitored output.
template <int N>
class RobustCascade final : public Controller {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;

  /// `config` as make_rrnn resolved it (gains set, validated).
  RobustCascade(const RobotModel& model, const RrnnConfig& config)
      : config_(config),
        task_(model),
        reference_(model, reference_config(config)),
        n_(model.n_joints()),
        stepper_(config.dt, n_),
        lower_(N + 1, n_),
        upper_(N + 1, n_),
        q_(n_) {
    for (int i = 0; i < N; ++i) gains_(i) = config.gains(i);
    for (int k = 0; k <= N; ++k) {
      lower_.row(k) = config.limits.lower[k].transpose();
      upper_.row(k) = config.limits.upper[k].transpose();
    }
    reference_.reset(model.home());
    if (config.strict) {
      // One table per distinct bound set: joints with equal bounds share it.
      std::map<std::uint64_t, std::shared_ptr<const ViabilityTable>> tables;
      for (int j = 0; j < n_; ++j) {
        const ViabilityBounds b = ViabilityBounds::from_limits(config.limits, j, config.dt);
        auto& table = tables[ViabilityTable::key_for(b)];
        if (!table) table = viability_table(b);  // process, disk cache, or built
        filters_.emplace_back(table);
      }
    }
  }

  int orders() const override { return N; }
  const char* name() const override { return "rrnn"; }
  double dt() const override { return config_.dt; }
  const RobotModel& model() const override { return task_.model(); }
  int reference_order() const override { return N + 1; }
  const RrnnConfig& config() const { return config_; }
  const IkReference& reference() const { return reference_; }

  /// Also restarts the joint reference at q0: θ_d(0) = q0, so a start on the path has no error.
  JointState initial_state(const Eigen::VectorXd& q0) const override {
    return initial_state(q0, q0);
  }
  /// The reference restarts at q0 and the filters at `start`, which must be viable.
  JointState initial_state(const Eigen::VectorXd& q0, const Eigen::VectorXd& start) const override {
    JointState s = Controller::initial_state(q0, start);
    reference_.reset(q0);
    for (int j = 0; j < static_cast<int>(filters_.size()); ++j) {
      const Vec x = s.derivatives.col(j).template head<N>();
      filters_[j].table().require_viable(x.data(), j);  // rrnn::Error naming order and bound
      filters_[j].reset(x.data());
    }
    return s;
  }
  /// Restarts the joint reference at `theta_d` (rad) without touching a state: for a start off
  /// the reference (the cascade then absorbs the difference).
  void reset_reference(const Eigen::VectorXd& theta_d) { reference_.reset(theta_d); }

  Result step(const TaskReference& ref, JointState& s, StepOutput& out) noexcept override {
    if (!detail::shapes_fit(s, out, N, n_) || ref.order < N + 1 || !ref.now.allFinite() ||
        !ref.next.allFinite()) {
      return Result::ErrorInvalidInput;
    }
    const Result r = reference_.advance(ref.now.leftCols(N + 2), ref.next.leftCols(N + 2));
    if (is_error(r)) return r;
    const Eigen::MatrixXd& d = reference_.derivatives();  // row k = θ_d^(k)(t)
    const Eigen::VectorXd& top = reference_.step_mean_top();
    // The tool point reported is that of the commanded θ (row 0); a measured θ, noise and all,
    // is what the first stage feeds back.
    q_ = s.derivatives.row(0).transpose();
    task_.update_position_only(q_);
    if (s.measured.size() == n_) q_ = s.measured;
    bool active = false, filtered = false, infeasible = false;
    for (int j = 0; j < n_; ++j) {
      const Vec x = s.derivatives.col(j).template head<N>();
      double lo, hi;
      velocity_box(q_(j), lower_(0, j), upper_(0, j), lower_(1, j), upper_(1, j), config_.kappa, lo,
                   hi);
      const double first = (N == 1 ? top(j) : d(1, j)) - gains_(0) * (q_(j) - d(0, j));
      double w = std::clamp(first, lo, hi);
      active |= w != first;
      for (int i = 2; i <= N; ++i) {
        const double feedforward = i == N ? top(j) : d(i, j);
        const double target = feedforward - gains_(i - 1) * (x(i - 1) - w);
        w = std::clamp(target, lower_(i, j), upper_(i, j));
        active |= w != target;
      }
      if (!filters_.empty()) {
        double u = w;
        const FilterOutcome outcome = filters_[j].filter(x.data(), w, u);
        filtered |= u != w;
        infeasible |= outcome == FilterOutcome::Infeasible;
        w = u;
      }
      stepper_.integrate(j, x, w, s.compensation(j));
    }
    if (!stepper_.commit(s, out)) return Result::ErrorNonFinite;
    out.filter_active = filtered;
    out.filter_infeasible = infeasible;
    out.tip_position = task_.position();
    out.task_error = task_.position() - ref.now.col(0);
    out.bound_active = active;
    return Result::Working;
  }

  std::string to_string() const override {
    return "RobustCascade<" + std::to_string(N) + ">(" + config_.to_string() + ")";
  }

 private:
  static IkReferenceConfig reference_config(const RrnnConfig& c) {
    IkReferenceConfig r;
    r.orders = N;
    r.dt = c.dt;
    r.task_gain = c.ik_gain;
    r.null_gain = c.null_gain;
    r.null_target = c.null_target;
    return r;
  }

  RrnnConfig config_;
  TaskSpace task_;
  // The reference is the controller's own memory of the path (like the integrator state of a
  // filter), restarted by initial_state: hence mutable.
  mutable IkReference reference_;
  mutable std::vector<ViabilityFilter> filters_;  // strict mode: one per joint, warm-started
  int n_;
  ChainStepper<N> stepper_;
  Vec gains_;
  Eigen::MatrixXd lower_, upper_;
  Eigen::VectorXd q_;
};

}  // namespace rrnn
