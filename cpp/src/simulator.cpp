#include "rrnn/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/governor.hpp"

namespace rrnn {
namespace {

using detail::fmt;

constexpr double kMaxSteps = 2e9;       // below the range of the int step counters
constexpr double kMaxTraceBytes = 8e9;  // a third of the 24 GiB machines this runs on

/// Online max / ratio / violation counting for one order.
struct StatsAccumulator {
  OrderStats s;
  Eigen::VectorXd lower, upper;
  double spacing = 0, tol = 0;

  void init(int n, const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, double spacing_s,
            double tolerance) {
    s.available = true;
    s.max_abs = Eigen::VectorXd::Zero(n);
    s.ratio = Eigen::VectorXd::Zero(n);
    s.violations = Eigen::VectorXi::Zero(n);
    s.violation_time = Eigen::VectorXd::Zero(n);
    s.resolution = Eigen::VectorXd::Zero(n);
    lower = lo;
    upper = hi;
    spacing = spacing_s;
    tol = tolerance;
  }

  /// `floor`: the round-off this sample cannot resolve (rad/s^k); a value beyond the bound by
  /// less than that is not counted as a violation, and the largest floor is reported.
  void add(int j, double v, double floor = 0.0) {
    s.resolution(j) = std::max(s.resolution(j), floor);
    s.max_abs(j) = std::max(s.max_abs(j), std::abs(v));
    double r = 0.0;
    if (v > 0 && std::isfinite(upper(j))) r = upper(j) > 0 ? v / upper(j) : INFINITY;
    if (v < 0 && std::isfinite(lower(j))) r = lower(j) < 0 ? v / lower(j) : INFINITY;
    s.ratio(j) = std::max(s.ratio(j), r);
    if (v > upper(j) + tol * std::abs(upper(j)) + floor ||
        v < lower(j) - tol * std::abs(lower(j)) - floor) {
      ++s.violations(j);
      s.violation_time(j) += spacing;
    }
  }
};

double binomial(int n, int k) {
  double r = 1;
  for (int i = 1; i <= k; ++i) r = r * (n - k + i) / i;
  return r;
}

}  // namespace

void sample_reference(const Path& path, double t, double dt, int order,
                      TaskReference& ref) noexcept {
  path.sample(t, ref.position, ref.velocity);
  ref.order = std::min(order, kMaxReferenceOrder);
  if (ref.order > 1) {
    path.sample_derivatives(t, ref.order, ref.now.leftCols(ref.order + 1));
    path.sample_derivatives(t + dt, ref.order, ref.next.leftCols(ref.order + 1));
  }
}

long fd_steps(double fd_spacing, double dt) {
  const double ratio = fd_spacing / dt;
  const long steps = std::isfinite(ratio) ? std::lround(ratio) : 0;
  if (!(fd_spacing > 0) || steps < 1 || std::abs(steps * dt - fd_spacing) > 1e-9 * fd_spacing) {
    throw Error("simulate: finite-difference spacing H = " + fmt(fd_spacing) +
                    " s must be a positive multiple of dt = " + fmt(dt) + " s",
                "fd_spacing");
  }
  return steps;
}

namespace {

Trace run(Controller& controller, const Path& path, const Governor* governor,
          const SimulationOptions& o) {
  const RobotModel& model = controller.model();
  const int n = model.n_joints();
  const int nc = controller.orders();
  const double dt = controller.dt();
  // 0 means "the path's duration"; anything else must be a real, positive time.
  if (o.duration != 0.0 && !(std::isfinite(o.duration) && o.duration > 0)) {
    throw Error(
        "simulate: duration must be > 0 s (or 0 for the path's duration), got " + fmt(o.duration),
        "duration");
  }
  // A re-timed reference reaches the path's end later: the run covers the same part of the path.
  const double duration =
      (o.duration > 0 ? o.duration : path.duration()) + (governor ? governor->end_lag() : 0.0);
  if (o.record_every < 1) {
    throw Error("simulate: record_every (samples kept per control step) must be >= 1, got " +
                    std::to_string(o.record_every),
                "record_every");
  }
  if (!(std::isfinite(o.tolerance) && o.tolerance >= 0)) {
    throw Error("simulate: tolerance must be finite and >= 0, got " + fmt(o.tolerance),
                "tolerance");
  }
  const int N = o.limits.orders();
  if (N < std::max(1, nc)) {
    throw Error("simulate: limits give orders 0.." + std::to_string(N) + "; the metrics need " +
                    "orders 0.." + std::to_string(std::max(1, nc)) +
                    " (at least angle and velocity, " + "and every order the controller " +
                    controller.name() + " commands)",
                "limits");
  }
  o.limits.validate(n, N, model.joint_names());
  const long fd_every = fd_steps(o.fd_spacing, dt);
  const double H = fd_every * dt;
  if (o.start_offset.size() != 0 && (o.start_offset.size() != n || !o.start_offset.allFinite())) {
    throw Error("simulate: start_offset must have one finite angle per joint (" +
                    std::to_string(n) + ", rad), got " + std::to_string(o.start_offset.size()),
                "start_offset");
  }
  JointState state;
  if (o.start_offset.size() == 0) {
    state = controller.initial_state(o.q0);
  } else {
    // Checked as a start (the strict filter's viable set), not added after the check.
    const Eigen::VectorXd start = o.q0 + o.start_offset;
    try {
      state = controller.initial_state(o.q0, start);
    } catch (const Error& e) {
      const std::string inner = e.what();
      const std::size_t skip = inner.rfind("rrnn: ", 0) == 0 ? 6 : 0;
      throw Error("simulate: the start q0 + start_offset: " + inner.substr(skip), "start_offset");
    }
  }
  // Where the arm starts (q0 plus the start offset): the order-0 finite difference adds its
  // displacement to this, not to q0, or an offset start reads as off by the offset.
  const Eigen::VectorXd theta_start = state.derivatives.row(0).transpose();
  if (!(std::isfinite(o.noise_sigma) && o.noise_sigma >= 0)) {
    throw Error("simulate: noise_sigma (rad) must be finite and >= 0, got " + fmt(o.noise_sigma),
                "noise_sigma");
  }
  if (!(std::isfinite(o.settle_error) && o.settle_error > 0)) {
    throw Error("simulate: settle_error (m) must be finite and > 0, got " + fmt(o.settle_error),
                "settle_error");
  }
  if (!std::isfinite(o.reference_step_time) || !o.reference_step.allFinite()) {
    throw Error("simulate: the reference step (time in s, size in m) must be finite",
                "reference_step");
  }
  std::mt19937_64 noise_rng(o.noise_seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  if (o.noise_sigma > 0) state.measured = state.derivatives.row(0).transpose();
  const int reference_order = controller.reference_order();
  // A run is bounded by what one process can step and hold: refuse more than kMaxSteps steps or
  // a trace larger than kMaxTraceBytes with a message, instead of overflowing the step count or
  // dying in the allocator.
  const double step_count = duration / dt;
  if (!(step_count < kMaxSteps)) {
    throw Error("simulate: duration " + fmt(duration) + " s at dt = " + fmt(dt) + " s is " +
                    fmt(step_count) + " steps; at most " + fmt(kMaxSteps) + " are supported",
                "duration");
  }
  const long steps = std::lround(step_count);
  if (steps < 1) {
    throw Error("simulate: duration " + fmt(duration) +
                    " s is shorter than one step (dt = " + fmt(dt) + " s)",
                "duration");
  }

  const long samples = (steps + o.record_every - 1) / o.record_every;
  const double trace_bytes = 8.0 * samples * (1.0 + n * (nc + 2.0) + 7.0);
  if (trace_bytes > kMaxTraceBytes) {
    throw Error("simulate: the trace would hold " + std::to_string(samples) + " samples (" +
                    fmt(trace_bytes / 1e9) + " GB, at most " + fmt(kMaxTraceBytes / 1e9) +
                    " GB); record fewer samples (record_every) or a shorter run",
                "duration");
  }
  Trace tr;
  tr.dt = dt;
  tr.t.resize(samples);
  tr.q.resize(samples, n);
  tr.derivatives.assign(nc + 1, Eigen::MatrixXd(samples, n));
  tr.ee.resize(samples, 3);
  tr.ee_desired.resize(samples, 3);
  tr.error.resize(samples);

  std::vector<StatsAccumulator> st(N + 1), fd(N + 1);
  for (int k = 0; k <= N; ++k) {
    if (k <= nc) st[k].init(n, o.limits.lower[k], o.limits.upper[k], dt, o.tolerance);
    fd[k].init(n, o.limits.lower[k], o.limits.upper[k], H, o.tolerance);
  }
  // Finite differences: each window of length H sums its own step increments (not differences
  // of θ, and not differences of a running total, whose ulp(|θ − θ0|)/H round-off the higher
  // differences would amplify by 2^(k−1)/H^(k−1)); v holds the last N interval-mean velocities,
  // zero before t = 0 (arm at rest). p, the displacement θ − θ(0), serves order 0 only.
  Eigen::VectorXd p = Eigen::VectorXd::Zero(n), pc = Eigen::VectorXd::Zero(n),
                  window = Eigen::VectorXd::Zero(n), wc = Eigen::VectorXd::Zero(n),
                  window_abs = Eigen::VectorXd::Zero(n);
  // Σ|δ| of the last N windows: each δ carries up to (orders + 1)·ε of it in rounding, which the
  // (k−1)-th difference amplifies by up to 2^(k−1) and the division by H^k scales.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(std::max(N, 1), n);
  const double rounding = (nc + 1) * std::numeric_limits<double>::epsilon();
  Eigen::MatrixXd v = Eigen::MatrixXd::Zero(std::max(N, 1), n);  // row 0 newest
  std::vector<std::vector<double>> binom(N + 1);
  std::vector<double> hpow(N + 1, 1.0);
  for (int k = 0; k <= N; ++k) {
    for (int m = 0; m <= k; ++m) binom[k].push_back(binomial(k, m));
    if (k > 0) hpow[k] = hpow[k - 1] * H;
  }

  double sum_sq = 0.0, max_err = 0.0, settle_time = 0.0, final_error = 0.0, contour = 0.0;
  const long relay_from = steps - static_cast<long>(std::ceil(0.3 * steps));
  long relay_steps = 0, relay_hits = 0;
  long err_count = 0;
  TaskReference ref;
  StepOutput out = controller.make_output();
  Eigen::Vector3d r_d, rd_dot;
  long recorded = 0;
  for (long i = 0; i < steps; ++i) {
    const double t = i * dt;
    const bool record = i % o.record_every == 0;
    // Rows below the top order are the state at t, before the step; the top order is what the
    // step commands over [t, t + dt).
    if (record) {
      tr.t(recorded) = t;
      tr.q.row(recorded) = state.derivatives.row(0);
      for (int k = 0; k < nc; ++k) tr.derivatives[k].row(recorded) = state.derivatives.row(k);
    }
    for (int k = 0; k < std::min(nc, N + 1); ++k) {
      for (int j = 0; j < n; ++j) st[k].add(j, state.derivatives(k, j));
    }
    if (governor) {
      governor->sample(t, dt, reference_order, ref);
    } else {
      sample_reference(path, t, dt, reference_order, ref);
    }
    if (o.reference_step_time >= 0) {
      // A step in the desired position: the derivatives do not see it (a kink of the reference).
      if (t >= o.reference_step_time) {
        ref.position += o.reference_step;
        ref.now.col(0) += o.reference_step;
      }
      if (t + dt >= o.reference_step_time) ref.next.col(0) += o.reference_step;
    }
    r_d = ref.position;
    if (o.noise_sigma > 0) {
      for (int j = 0; j < n; ++j) {
        state.measured(j) = state.derivatives(0, j) + o.noise_sigma * noise(noise_rng);
      }
    }
    if (o.cancel != nullptr && (i & 255) == 0 && o.cancel->load(std::memory_order_relaxed)) {
      tr.result = Result::Cancelled;
      tr.message = "cancelled at t = " + fmt(t) + " s";
      break;
    }
    const Result res = controller.step(ref, state, out);
    if (is_error(res)) {
      tr.result = res;
      tr.message =
          std::string("controller ") + controller.name() + " stopped at t = " + fmt(t) +
          " s: " + to_string(res) +
          (res == Result::ErrorNonFinite ? " (a state left the finite range: unstable gains?)"
                                         : "");
      break;
    }
    const double err = out.task_error.norm();
    contour = std::max(contour, path.distance_to(out.tip_position));
    tr.bound_active_steps += out.bound_active ? 1 : 0;
    tr.filter_active_steps += out.filter_active ? 1 : 0;
    tr.filter_infeasible_steps += out.filter_infeasible ? 1 : 0;
    if (err >= o.settle_error) settle_time = t + dt;
    final_error = err;
    if (i >= relay_from) {
      ++relay_steps;
      bool at_bound = false;
      for (int j = 0; j < n && !at_bound; ++j) {
        const double u = state.derivatives(nc, j);
        const double lo = nc <= N ? o.limits.lower[nc](j) : -INFINITY;
        const double hi = nc <= N ? o.limits.upper[nc](j) : INFINITY;
        at_bound = (std::isfinite(hi) && u >= hi * (1 - 1e-9) && hi > 0) ||
                   (std::isfinite(lo) && u <= lo * (1 - 1e-9) && lo < 0);
      }
      relay_hits += at_bound ? 1 : 0;
    }
    sum_sq += err * err;
    max_err = std::max(max_err, err);
    ++err_count;
    if (record) {
      tr.derivatives[nc].row(recorded) = state.derivatives.row(nc);
      tr.ee.row(recorded) = out.tip_position.transpose();
      tr.ee_desired.row(recorded) = r_d.transpose();
      tr.error(recorded) = err;
      ++recorded;
    }
    for (int j = 0; j < n; ++j) {
      if (nc <= N) st[nc].add(j, state.derivatives(nc, j));
      p(j) = detail::kahan_add(p(j), out.increment(j), pc(j));
      window(j) = detail::kahan_add(window(j), out.increment(j), wc(j));
      window_abs(j) += std::abs(out.increment(j));
    }
    if ((i + 1) % fd_every == 0) {
      for (int r = static_cast<int>(v.rows()) - 1; r > 0; --r) {
        v.row(r) = v.row(r - 1);
        a.row(r) = a.row(r - 1);
      }
      a.row(0) = window_abs.transpose();
      window_abs.setZero();
      v.row(0) = ((window - wc) / H).transpose();
      window.setZero();
      wc.setZero();
      for (int j = 0; j < n; ++j) {
        fd[0].add(j, theta_start(j) + p(j));
        for (int k = 1; k <= N; ++k) {
          // Backward difference of order k-1 of the interval-mean velocity, over H.
          double d = 0.0;
          for (int m = 0; m < k; ++m) d += ((m % 2) ? -1.0 : 1.0) * binom[k - 1][m] * v(m, j);
          const double floor =
              std::ldexp(rounding, k - 1) * a.col(j).head(k).maxCoeff() / (hpow[k - 1] * H);
          fd[k].add(j, d / hpow[k - 1], floor);
        }
      }
    }
    tr.steps = static_cast<int>(i + 1);
    if (o.progress != nullptr && (i & 1023) == 0) o.progress->store(i, std::memory_order_relaxed);
  }
  if (o.progress != nullptr) o.progress->store(tr.steps, std::memory_order_relaxed);
  if (tr.result == Result::Working) {
    // The state reached at the end counts too.
    for (int k = 0; k < std::min(nc, N + 1); ++k) {
      for (int j = 0; j < n; ++j) st[k].add(j, state.derivatives(k, j));
    }
  }
  if (tr.result == Result::Working) tr.result = Result::Finished;
  tr.t.conservativeResize(recorded);
  tr.q.conservativeResize(recorded, n);
  for (auto& d : tr.derivatives) d.conservativeResize(recorded, n);
  tr.ee.conservativeResize(recorded, 3);
  tr.ee_desired.conservativeResize(recorded, 3);
  tr.error.conservativeResize(recorded);
  tr.metrics.max_error = max_err;
  tr.metrics.rms_error = err_count ? std::sqrt(sum_sq / err_count) : 0.0;
  tr.metrics.final_error = final_error;
  tr.metrics.settle_time = settle_time;
  tr.metrics.relay_fraction = relay_steps ? static_cast<double>(relay_hits) / relay_steps : 0.0;
  tr.metrics.fd_spacing = H;
  tr.metrics.contour_error = contour;
  tr.metrics.end_lag = governor ? governor->end_lag() : 0.0;
  for (int k = 0; k <= N; ++k) {
    tr.metrics.states.push_back(st[k].s);
    tr.metrics.finite_differences.push_back(fd[k].s);
  }
  return tr;
}

}  // namespace

Trace simulate(Controller& controller, const Path& path, const SimulationOptions& options) {
  return run(controller, path, nullptr, options);
}

Trace simulate(Controller& controller, const Governor& governor, const SimulationOptions& options) {
  return run(controller, governor.path(), &governor, options);
}

}  // namespace rrnn
