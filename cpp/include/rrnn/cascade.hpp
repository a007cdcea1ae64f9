#pragma once
// The fixed-size cascade: N (1..8) is a template parameter, so each joint's chain of states is an
// Eigen fixed-size vector and the zero-order-hold matrices live on the stack.
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <sstream>
#include <string>

#include "rrnn/controller.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/reference.hpp"
#include "rrnn/task_space.hpp"

namespace rrnn {

/// The cascade of the paper (eq. 5–8, 10), in one of two structures:
/// - "robust" (default, robust_cascade.hpp): a joint reference θ_d from exact higher-order
///   differential IK (IkReference), feed-forward θ_d^(k) at every order, a joint-space first
///   stage, and pole-placement gains sized from the bounds; holds from perturbed starts.
/// - "paper": targets w1 = P_Ω1(−k1 Jᵀ(r − r_d) [+ J⁺ ṙ_d]), w(i+1) = P_Ω(i+1)(−k(i+1)(x_i − w_i)),
///   as published (for the reproduction; fragile off the nominal trajectory, docs/method.md §9).
/// In both, u = w_N and the chain is integrated exactly under a zero-order hold of u. Every default
/// of the cascade is stated here and nowhere else.
struct RrnnConfig {
  int orders = 5;                    ///< N, 1..8
  std::string structure = "robust";  ///< "robust" or "paper"
  /// k1..kN (1/s). Empty: designed — robust: pole_placement_gains(N, p) with p = `pole` or
  /// choose_pole(limits, reference_shares, dt, start_error, pole_max); paper: design_gains for
  /// max(dt, design_min_dt) with `design_ratio` and λmax at the model's home configuration (k1 is
  /// then in 1/s per unit of λ(J Jᵀ)).
  Eigen::VectorXd gains;
  Limits limits;     ///< orders 0..N
  double dt = 1e-3;  ///< s
  double kappa = 1.0;  ///< 1/s: angle box → velocity box, Ω1 ∩ [κ(θ⁻ − θ), κ(θ⁺ − θ)]
  bool feedforward = false;  ///< add J⁺ ṙ_d inside the first target
  double damping = 1e-3;     ///< m: singular-value threshold of the damped J⁺ (feed-forward only)
  /// Ratio of consecutive designed gains: N = 5 needs more than ≈ 1.466 for the linear loop; 2
  /// leaves margin for λ(J Jᵀ) drifting along the path.
  double design_ratio = 2.0;
  /// s: designed gains use max(dt, this). Π k ∝ dt^−N, so below ~0.5 ms (N = 5) the float64
  /// round-off of r alone times Π k saturates the top bound (docs/method.md §9).
  double design_min_dt = 1e-3;
  /// λmax(J Jᵀ) the gains are designed and checked for; 0: at the model's home configuration.
  double lambda_max = 0.0;
  /// The stability check covers λ ∈ [0, lambda_margin · lambda_max]: λ changes along a path.
  double lambda_margin = 1.25;
  /// Build even if check_gains proves the gains unstable (to reproduce the paper's gains).
  bool allow_unstable = false;
  /// Robust structure: the pole p (1/s) of every designed gain's loop; 0: choose_pole.
  double pole = 0.0;
  double pole_max = 1.0;     ///< 1/s: cap of the chosen pole
  double start_error = 0.1;  ///< rad: the largest joint start error the linear zone absorbs
  /// s_k = max|θ_d^(k)|/b_k (k = 1..N) the reference itself uses (profile_reference); empty: 0.
  Eigen::VectorXd reference_shares;
  /// K_r (1/s) of the joint reference's IK. Lower than IkReference's own default (10): K_r^k
  /// multiplies a kink of r_d in θ_d^(k), and at 10 a 1e-8 m step of r_d drives θ_d^(5) to its
  /// bound (7.8 µm of error, against 0.01 µm at 1); the reference is exact, so K_r only corrects
  /// round-off and a start off the path.
  double ik_gain = 1.0;
  double null_gain = IkReferenceConfig{}.null_gain;  ///< 1/s: joint centring in the null space
  Eigen::VectorXd null_target;  ///< rad: the centring target; empty: middle of the joint limits
  /// Robust structure: pass the top derivative through the viability filter (viability.hpp), so
  /// every order 0..N of every joint stays inside its bound at every sample (recursively
  /// feasible from a viable start). On by default; the paper structure has no filter and needs
  /// strict = false.
  bool strict = true;
  /// Paste-able C++ (`RrnnConfig{orders=5, …}` style) with round-trip numbers.
  std::string to_string() const;
};

/// Validates `config` (rrnn::Error naming the field, value and bound), designs the gains if none
/// are given, and refuses gains check_gains proves unstable unless config.allow_unstable.
std::unique_ptr<Controller> make_rrnn(const RobotModel& model, const RrnnConfig& config);

/// The gains make_rrnn would run (designed or given) and their check: for reports.
struct ResolvedGains {
  Eigen::VectorXd gains;    ///< k1..kN (1/s)
  double lambda_max = 0.0;  ///< λmax(J Jᵀ) used (m²/rad²); paper structure only
  /// Paper: check_gains over λ ∈ [0, lambda_margin · lambda_max]. Robust: the joint-space loop
  /// (Routh–Hurwitz and the discrete spectral radius of one joint's error chain).
  GainReport report;
  bool designed = false;  ///< the library designed them
  PoleChoice pole;        ///< robust, designed: how p was chosen
};
ResolvedGains resolve_gains(const RobotModel& model, const RrnnConfig& config);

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
  template <typename Derived>
  double increment(const Eigen::MatrixBase<Derived>& x, double u) const {
    double d = gamma(0) * u;
    for (int j = N - 1; j >= 1; --j) d += phi(0, j) * x(j);
    return d;
  }
};

/// The per-joint zero-order-hold step both cascade structures share: θ accumulated with
/// compensation, the new state buffered until the whole step is known to be finite.
template <int N>
class ChainStepper {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;
  ChainStepper(double dt, int n) : chain_(dt), next_(N + 1, n), increment_(n), compensation_(n) {}
  const ZohChain<N>& chain() const { return chain_; }
  /// Joint j from state x (orders 0..N−1) with u held over the step; `compensation` is the joint's
  /// Kahan residual before the step.
  void integrate(int j, const Vec& x, double u, double compensation) {
    integrate(j, x.data(), u, compensation);
  }
  /// The same with x read from N contiguous doubles (a column of JointState::derivatives), so
  /// the caller need not copy the state out first.
  void integrate(int j, const double* x, double u, double compensation) {
    if (j == 0) finite_ = true;
    const Eigen::Map<const Vec> xv(x);
    const double delta = chain_.increment(xv, u);
    double* next = next_.data() + static_cast<Eigen::Index>(j) * (N + 1);
    double c = compensation;
    next[0] = detail::kahan_add(x[0], delta, c);
    // Rows 1..N−1 of Φ x + Γ u; Φ is upper triangular with a unit diagonal, so the terms below
    // the diagonal (exact zeros) are skipped.
    for (int i = 1; i < N; ++i) {
      double y = x[i];
      for (int k = i + 1; k < N; ++k) y += chain_.phi(i, k) * x[k];
      next[i] = y + chain_.gamma(i) * u;
    }
    next[N] = u;
    // Finite iff |v| ≤ DBL_MAX (false for NaN): branch-free, checked as the step is formed
    // rather than by a second pass over the whole state.
    bool ok = true;
    for (int i = 0; i <= N; ++i) ok &= std::abs(next[i]) <= std::numeric_limits<double>::max();
    finite_ = finite_ && ok;
    compensation_(j) = c;
    increment_(j) = delta;
  }
  /// Writes the step into the state and the output; false (both untouched) if not finite.
  /// Call after integrate() for every joint 0..n−1 of the step.
  bool commit(JointState& s, StepOutput& out) {
    if (!finite_) return false;
    s.derivatives = next_;
    s.compensation = compensation_;
    out.increment = increment_;
    return true;
  }

 private:
  ZohChain<N> chain_;
  Eigen::MatrixXd next_;
  Eigen::VectorXd increment_, compensation_;
  bool finite_ = false;
};

/// The recursive RNN with N orders for an n-joint arm, tracking the tool-point position (m = 3).
template <int N>
class Cascade final : public Controller {
 public:
  using Vec = Eigen::Matrix<double, N, 1>;

  /// `config` as make_rrnn resolved it (gains set, validated).
  Cascade(const RobotModel& model, const RrnnConfig& config)
      : config_(config),
        task_(model),
        n_(model.n_joints()),
        stepper_(config.dt, n_),
        lower_(n_, N + 1),
        upper_(n_, N + 1),
        q_(n_),
        w_(n_) {
    static_assert(N >= 1 && N <= 8, "the cascade supports 1..8 orders");
    for (int i = 0; i < N; ++i) gains_(i) = config.gains(i);
    for (int k = 0; k <= N; ++k) {
      lower_.col(k) = config.limits.lower[k];
      upper_.col(k) = config.limits.upper[k];
    }
  }

  int orders() const override { return N; }
  const char* name() const override { return "rrnn"; }
  double dt() const override { return config_.dt; }
  const RobotModel& model() const override { return task_.model(); }
  const ZohChain<N>& chain() const { return stepper_.chain(); }
  const RrnnConfig& config() const { return config_; }

  Result step(const TaskReference& ref, JointState& s, StepOutput& out) noexcept override {
    if (!detail::shapes_fit(s, out, N, n_) || !detail::reference_finite(ref)) {
      return Result::ErrorInvalidInput;
    }
    // Column j of the (column-major) derivatives is joint j's θ..θ^(N), contiguous: read in place.
    const double* state = s.derivatives.data();
    if (s.measured.size() == n_) {
      q_ = s.measured;
    } else {
      for (int j = 0; j < n_; ++j) q_(j) = state[j * (N + 1)];
    }
    task_.update(q_);
    const Eigen::Vector3d e = task_.position() - ref.position;
    // −k1 Jᵀ e + J⁺ ṙ_d = Jᵀ g with one 3-vector g: J⁺ ṙ_d = Jᵀ (J Jᵀ + μ² I)⁻¹ ṙ_d.
    Eigen::Vector3d g = -gains_(0) * e;
    if (config_.feedforward) {
      g += task_.damped_gram_solve(config_.damping, config_.damping, ref.velocity);
    }
    const Matrix3Xd& J = task_.jacobian();
    const double kappa = config_.kappa;
    bool active = false;
    // Order by order across the joints rather than joint by joint: each joint's targets form a
    // chain of dependent clamps, and running the joints' chains side by side lets them overlap.
    double* w = w_.data();
    for (int j = 0; j < n_; ++j) {
      const double drive = J.col(j).dot(g);
      double lo, hi;
      velocity_box(q_(j), lower_(j, 0), upper_(j, 0), lower_(j, 1), upper_(j, 1), kappa, lo, hi);
      w[j] = std::clamp(drive, lo, hi);
      active |= w[j] != drive;
    }
    for (int i = 1; i < N; ++i) {
      const double k = gains_(i);
      const double* lo = lower_.col(i + 1).data();
      const double* hi = upper_.col(i + 1).data();
      for (int j = 0; j < n_; ++j) {
        const double target = -k * (state[j * (N + 1) + i] - w[j]);
        w[j] = std::clamp(target, lo[j], hi[j]);
        active |= w[j] != target;
      }
    }
    for (int j = 0; j < n_; ++j)
      stepper_.integrate(j, state + j * (N + 1), w[j], s.compensation(j));
    if (!stepper_.commit(s, out)) return Result::ErrorNonFinite;
    out.tip_position = task_.position();
    out.task_error = e;
    out.bound_active = active;
    return Result::Working;
  }

  std::string to_string() const override {
    return "Cascade<" + std::to_string(N) + ">(" + config_.to_string() + ")";
  }

 private:
  RrnnConfig config_;
  TaskSpace task_;
  int n_;
  ChainStepper<N> stepper_;
  Vec gains_;
  Eigen::MatrixXd lower_, upper_;  // n × (N+1), column k = order k (contiguous over joints)
  Eigen::VectorXd q_, w_;          // w_: the current target of every joint
};

}  // namespace rrnn
