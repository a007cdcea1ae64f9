// Cost of one control step of each controller, and of a whole simulated circle. Compare within one
// run: BM_Step_Pinv (the pseudoinverse baseline) is the reference every other step is divided by
// (benchmarks/step_cost.py does that). The machine this runs on is shared and noisy, so absolute
// times mean little; ratios measured in the same run are what to read.
//
// Every step benchmark drives the controller in closed loop along the "circle" task (radius
// 0.15 m in the base y-z plane through the tool point at the home pose, 30 s, smooth timing,
// 1 kHz), so the reference moves between iterations and the joint state is the one a real run would
// have (saturations included). The reference samples are precomputed, so a step's time is the
// controller's alone; the path is repeated (the circle ends where it starts, at rest).
#include <benchmark/benchmark.h>
#include <time.h>

#include <algorithm>
#include <cmath>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "rrnn/baselines.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/path.hpp"
#include "rrnn/simulator.hpp"
#include "rrnn/task_space.hpp"

namespace {

constexpr double kDt = 1e-3;         // s, 1 kHz
constexpr double kDuration = 30.0;   // s
constexpr double kRadius = 0.15;     // m
constexpr double kRatio = 2.0;       // design_gains ratio (the "tuned" gains)
constexpr double kLambdaMax = 0.72;  // λmax(J Jᵀ) at the home pose, ≈ 0.724 m²/rad²

const rrnn::RobotModel& model() {
  static const rrnn::RobotModel m = rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  return m;
}

Eigen::VectorXd home() {
  Eigen::VectorXd q(7);
  q << 0, 0.6, 0, -1.2, 0, 0.8, 0;
  return q;
}

const rrnn::Path& circle() {
  static const rrnn::Path p = [] {
    rrnn::Kinematics kin(model());
    Eigen::Vector3d start;
    kin.tip_position(home(), start);
    return rrnn::Path::circle(start, kRadius, kDuration, rrnn::Timing::Smooth);
  }();
  return p;
}

/// The circle sampled at every control step, t = 0, dt, ..., T − dt.
const std::vector<rrnn::TaskReference>& references() {
  static const std::vector<rrnn::TaskReference> refs = [] {
    const long steps = static_cast<long>(kDuration / kDt + 0.5);
    std::vector<rrnn::TaskReference> r(steps);
    // Every order the robust cascade reads (r_d^(0..9) at t and t + dt); the others read two.
    for (long i = 0; i < steps; ++i) {
      rrnn::sample_reference(circle(), i * kDt, kDt, rrnn::kMaxReferenceOrder, r[i]);
    }
    return r;
  }();
  return refs;
}

constexpr double kAngleBound = 2.0;  // rad

/// ±(2, 0.2, 0.1, 0.1, 0.2, 0.2) for orders 0..5 (the paper's circle), ±`high` (default 1) for
/// orders 6..8.
rrnn::Limits limits(int orders, double high = 1.0) {
  std::vector<double> b = {kAngleBound, 0.2, 0.1, 0.1, 0.2, 0.2, high, high, high};
  b.resize(orders + 1);
  return rrnn::Limits::symmetric(7, b);
}

std::unique_ptr<rrnn::Controller> make_rrnn(int orders, bool feedforward, double high = 1.0) {
  rrnn::RrnnConfig c;
  c.structure = "paper";  // these tests are about the paper's structure
  c.strict = false;       // the paper structure has no viability filter
  c.orders = orders;
  c.gains = rrnn::design_gains(orders, kDt, kRatio, kLambdaMax);
  c.limits = limits(orders, high);
  c.dt = kDt;
  c.feedforward = feedforward;
  return rrnn::make_rrnn(model(), c);
}

/// The robust structure (the default): IkReference + joint-space cascade, all poles at -1 1/s;
/// `strict`: with the viability filter on the top derivative (set explicitly, whatever
/// RrnnConfig's default, so that each benchmark measures one thing).
std::unique_ptr<rrnn::Controller> make_robust(int orders, bool strict = false) {
  rrnn::RrnnConfig c;
  c.strict = strict;
  c.orders = orders;
  c.limits = limits(orders);
  c.dt = kDt;
  c.pole = 1.0;
  return rrnn::make_rrnn(model(), c);
}

std::unique_ptr<rrnn::Controller> make_pinv() {
  rrnn::PseudoinverseConfig c;
  c.dt = kDt;
  return rrnn::make_pseudoinverse(model(), c);
}

std::unique_ptr<rrnn::Controller> make_rnn() {
  rrnn::ProjectionRnnConfig c;
  c.dt = kDt;
  c.limits = limits(1);
  return rrnn::make_projection_rnn(model(), c);
}

/// One untimed circle from rest at home: does the controller track (max |r − r_d|, m) and keep
/// θ in the ±2 rad box (max |θ| / 2 rad)? A step's cost is only meaningful for a sane trajectory
/// (a diverging joint angle makes KDL's sin/cos take libm's slow huge-argument path).
struct CircleCheck {
  double max_error_m = 0.0;
  double angle_ratio = 0.0;
};

CircleCheck check_circle(rrnn::Controller& controller) {
  CircleCheck c;
  rrnn::JointState s = controller.initial_state(home());
  rrnn::StepOutput out = controller.make_output();
  for (const auto& r : references()) {
    if (rrnn::is_error(controller.step(r, s, out))) return {INFINITY, INFINITY};
    c.max_error_m = std::max(c.max_error_m, out.task_error.norm());
    const double angle = s.derivatives.row(0).cwiseAbs().maxCoeff();
    c.angle_ratio = std::max(c.angle_ratio, angle / kAngleBound);
  }
  return c;
}

/// Closed-loop steps along the repeated circle; fails the benchmark on any controller error.
/// Counters (from one untimed circle, computed once per configuration): circle_max_err_mm and
/// angle_box_ratio (> 1: θ left the ±2 rad box, the run diverged).
void run_steps(benchmark::State& state, rrnn::Controller& controller, const std::string& key) {
  static std::map<std::string, CircleCheck> checks;
  auto it = checks.find(key);
  if (it == checks.end()) it = checks.emplace(key, check_circle(controller)).first;
  state.counters["circle_max_err_mm"] = 1e3 * it->second.max_error_m;
  state.counters["angle_box_ratio"] = it->second.angle_ratio;

  const std::vector<rrnn::TaskReference>& refs = references();
  rrnn::JointState s = controller.initial_state(home());
  rrnn::StepOutput out = controller.make_output();
  std::size_t k = 0;
  long errors = 0;
  for (auto _ : state) {
    const rrnn::Result r = controller.step(refs[k], s, out);
    benchmark::DoNotOptimize(r);
    benchmark::DoNotOptimize(s.derivatives.data());
    errors += rrnn::is_error(r);
    if (++k == refs.size()) k = 0;
  }
  if (errors > 0) state.SkipWithError("controller step returned an error");
  state.SetItemsProcessed(state.iterations());
}

void BM_Step_Pinv(benchmark::State& state) {
  auto c = make_pinv();
  run_steps(state, *c, "pinv");
}
BENCHMARK(BM_Step_Pinv);

void BM_Step_ProjectionRnn(benchmark::State& state) {
  auto c = make_rnn();
  run_steps(state, *c, "rnn");
}
BENCHMARK(BM_Step_ProjectionRnn);

/// N orders, ff = feed-forward J⁺ ṙ_d, orders 6..8 bounded by ±1.
void BM_Step_Rrnn(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const bool ff = state.range(1) != 0;
  auto c = make_rrnn(n, ff);
  run_steps(state, *c, "rrnn/" + std::to_string(n) + "/" + std::to_string(ff) + "/1");
}
BENCHMARK(BM_Step_Rrnn)
    ->ArgNames({"N", "ff"})
    ->Args({1, 0})
    ->Args({2, 0})
    ->Args({3, 0})
    ->Args({4, 0})
    ->Args({5, 0})
    ->Args({5, 1})
    ->Args({6, 0})
    ->Args({7, 0})
    ->Args({8, 0});

/// The robust step beside the paper-structure step above: reference generator (Taylor series of
/// the IK through the chain) + cascade, per 7-joint step.
void BM_Step_Robust(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  auto c = make_robust(n);
  run_steps(state, *c, "robust/" + std::to_string(n));
}
BENCHMARK(BM_Step_Robust)->ArgName("N")->Arg(1)->Arg(3)->Arg(5)->Arg(8);

/// The same with orders 6..8 bounded by ±high (1/s^k) instead of ±1. With ±1, the N = 8 cascade
/// saturates its top order and diverges on this circle (θ leaves its box: angle_box_ratio > 1),
/// and the step then costs more for a reason unrelated to N (KDL's sin/cos of huge angles take
/// libm's slow argument reduction); ±10 keeps the loop sane, so N = 8 can be compared with 1..7.
void BM_Step_Rrnn_High(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const bool ff = state.range(1) != 0;
  const double high = static_cast<double>(state.range(2));
  auto c = make_rrnn(n, ff, high);
  run_steps(state, *c,
            "rrnn/" + std::to_string(n) + "/" + std::to_string(ff) + "/" + std::to_string(high));
}
BENCHMARK(BM_Step_Rrnn_High)->Name("BM_Step_Rrnn")->ArgNames({"N", "ff", "high"})->Args({8, 0, 10});

/// KDL FK + Jacobian (ChainFkSolverPos_recursive + ChainJntToJacSolver), the baseline, in
/// this binary: the same 1024 seeded random configurations inside the joint limits as
/// bench_kinematics' BM_Kdl_FkJacobian.
class KdlFkJacobian {
 public:
  KdlFkJacobian() : fk_(model().chain()), jac_(model().chain()), q_(7), J_(7) {
    std::mt19937_64 rng(1234);
    for (int i = 0; i < 1024; ++i) {
      Eigen::VectorXd q(7);
      for (int j = 0; j < 7; ++j) {
        q[j] = std::uniform_real_distribution<double>(model().position_lower()[j],
                                                      model().position_upper()[j])(rng);
      }
      qs_.push_back(q);
    }
  }
  void run() {
    q_.data = qs_[i_++ & 1023];
    fk_.JntToCart(q_, f_);
    jac_.JntToJac(q_, J_);
    benchmark::DoNotOptimize(f_.p.data);
    benchmark::DoNotOptimize(J_.data.data());
  }

 private:
  KDL::ChainFkSolverPos_recursive fk_;
  KDL::ChainJntToJacSolver jac_;
  KDL::JntArray q_;
  KDL::Jacobian J_;
  KDL::Frame f_;
  std::vector<Eigen::VectorXd> qs_;
  unsigned i_ = 0;
};

void BM_Kdl_FkJacobian(benchmark::State& state) {
  KdlFkJacobian kdl;
  for (auto _ : state) kdl.run();
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_Kdl_FkJacobian);

double thread_cpu_s() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

/// A step against KDL FK + J paired, so that the ratio survives a shared, loaded machine: each
/// iteration times a block of 256 closed-loop steps and a block of 256 KDL FK + J (the order
/// within the pair random), each on the thread's CPU clock, and the counters are medians over
/// the pairs: x_kdl (step / KDL FK + J), step_ns and kdl_ns (per call). arg: 0 paper N = 5
/// without feed-forward, 1 paper N = 5 with feed-forward (the "full step"), 2 robust N = 5,
/// 3 robust N = 5 in strict mode (viability filter).
void BM_Paired(benchmark::State& state) {
  const int which = static_cast<int>(state.range(0));
  std::unique_ptr<rrnn::Controller> c =
      which >= 2 ? make_robust(5, which == 3) : make_rrnn(5, which == 1);
  KdlFkJacobian kdl;
  const std::vector<rrnn::TaskReference>& refs = references();
  rrnn::JointState s = c->initial_state(home());
  rrnn::StepOutput out = c->make_output();
  std::size_t k = 0;
  long errors = 0;
  constexpr int kBlock = 256;
  std::mt19937 coin(7);
  std::vector<double> ratio, step_ns, kdl_ns;
  for (auto _ : state) {
    double t_step = 0, t_kdl = 0;
    const bool kdl_first = coin() & 1;
    for (int half = 0; half < 2; ++half) {
      const double t0 = thread_cpu_s();
      if ((half == 0) == kdl_first) {
        for (int b = 0; b < kBlock; ++b) kdl.run();
        t_kdl = thread_cpu_s() - t0;
      } else {
        for (int b = 0; b < kBlock; ++b) {
          const rrnn::Result r = c->step(refs[k], s, out);
          benchmark::DoNotOptimize(s.derivatives.data());
          errors += rrnn::is_error(r);
          if (++k == refs.size()) k = 0;  // the circle ends where it starts, at rest
        }
        t_step = thread_cpu_s() - t0;
      }
    }
    ratio.push_back(t_step / t_kdl);
    step_ns.push_back(1e9 * t_step / kBlock);
    kdl_ns.push_back(1e9 * t_kdl / kBlock);
  }
  if (errors > 0) state.SkipWithError("controller step returned an error");
  auto median = [](std::vector<double> v) {
    if (v.empty()) return 0.0;
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    return v[v.size() / 2];
  };
  state.counters["x_kdl"] = median(ratio);
  state.counters["step_ns"] = median(step_ns);
  state.counters["kdl_ns"] = median(kdl_ns);
}
BENCHMARK(BM_Paired)->ArgName("step")->Arg(0)->Arg(1)->Arg(2)->Arg(3);

/// Joint angles along the circle (the pseudoinverse's closed-loop path, one per step), for the
/// kinematics-only benchmarks below.
const std::vector<Eigen::VectorXd>& joint_path() {
  static const std::vector<Eigen::VectorXd> qs = [] {
    auto c = make_pinv();
    rrnn::JointState s = c->initial_state(home());
    rrnn::StepOutput out = c->make_output();
    std::vector<Eigen::VectorXd> q;
    q.reserve(references().size());
    for (const auto& r : references()) {
      q.push_back(s.position().transpose());
      c->step(r, s, out);
    }
    return q;
  }();
  return qs;
}

/// The part of every step that no controller can skip: the 3×7 position Jacobian and the tip
/// position (TaskSpace::update, two KDL solvers). arg 1: also the damped pseudoinverse (3×3
/// J Jᵀ, its eigenvalues, inverse and Jᵀ(·)⁻¹), which the pseudoinverse baseline and
/// feed-forward pay on top.
void BM_TaskSpace(benchmark::State& state) {
  const std::vector<Eigen::VectorXd>& qs = joint_path();
  const bool pinv = state.range(0) != 0;
  rrnn::TaskSpace task(model());
  std::size_t k = 0;
  for (auto _ : state) {
    task.update(qs[k]);
    if (pinv) benchmark::DoNotOptimize(task.update_pseudoinverse(0.05, 0.05));
    benchmark::DoNotOptimize(task.jacobian().data());
    if (++k == qs.size()) k = 0;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_TaskSpace)->ArgName("pinv")->Arg(0)->Arg(1);

/// A whole 30 s circle at 1 kHz (30 000 steps) through rrnn::simulate, with the metrics and the
/// full trace recorded every step, as the Python rrnn.simulate(Scenario.preset("circle"), ...)
/// does (limits of orders 0..5 for the metrics, whatever the method).
void run_simulate(benchmark::State& state, rrnn::Controller& controller) {
  rrnn::SimulationOptions o;
  o.duration = kDuration;
  o.record_every = 1;
  o.fd_spacing = 0.01;
  o.tolerance = 1e-9;
  o.limits = limits(5);
  o.q0 = home();
  int steps = 0;
  for (auto _ : state) {
    rrnn::Trace tr = rrnn::simulate(controller, circle(), o);
    if (tr.result == rrnn::Result::Working || rrnn::is_error(tr.result)) {
      state.SkipWithError(tr.message.empty() ? "simulate did not finish" : tr.message.c_str());
      break;
    }
    steps = tr.steps;
    benchmark::DoNotOptimize(tr.metrics.max_error);
  }
  state.counters["steps"] = steps;
}

void BM_Simulate_Pinv(benchmark::State& state) {
  auto c = make_pinv();
  run_simulate(state, *c);
}
BENCHMARK(BM_Simulate_Pinv)->Unit(benchmark::kMillisecond);

void BM_Simulate_ProjectionRnn(benchmark::State& state) {
  auto c = make_rnn();
  run_simulate(state, *c);
}
BENCHMARK(BM_Simulate_ProjectionRnn)->Unit(benchmark::kMillisecond);

void BM_Simulate_Rrnn(benchmark::State& state) {
  auto c = make_rrnn(5, false);
  run_simulate(state, *c);
}
BENCHMARK(BM_Simulate_Rrnn)->Unit(benchmark::kMillisecond);

}  // namespace
