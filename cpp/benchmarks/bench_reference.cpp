// Cost of one IkReference::advance (Taylor-mode IK reference, one step ahead) for the iiwa 14
// along the circle preset, beside the kinematics it replaces, in the same binary and run.
//
// BM_Kdl_FkJacobian (KDL's ChainFkSolverPos_recursive + ChainJntToJacSolver, one FK + Jacobian)
// is the baseline: after the run a table prints every benchmark's time over the baseline's. The
// machine is shared, so read the ratios; absolute times are noisy. Target: the robust step
// (reference + cascade) <= 10 us, i.e. advance at N = 5 well below that.
//
// Each advance benchmark also counts heap allocations inside the timed loop (this binary replaces
// operator new and, on glibc, the malloc family) and fails with an error if there is any: the
// reference is meant for the real-time path.
#include <benchmark/benchmark.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <iomanip>
#include <iostream>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <new>
#include <string>
#include <utility>
#include <vector>

#include "rrnn/kinematics.hpp"
#include "rrnn/path.hpp"
#include "rrnn/reference.hpp"

// The allocation counter of the real-time tests (it replaces the allocation functions of this
// binary; see its header).
#include "../../tests/cpp/allocation_counter.hpp"

namespace {

const rrnn::RobotModel& iiwa() {
  static const rrnn::RobotModel model =
      rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  return model;
}

Eigen::VectorXd theta0() {
  Eigen::VectorXd q(7);
  q << 0, 0.6, 0, -1.2, 0, 0.8, 0;
  return q;
}

const rrnn::Path& circle() {
  static const rrnn::Path path = [] {
    rrnn::Kinematics kin(iiwa());
    Eigen::Vector3d r0;
    kin.tip_position(theta0(), r0);
    return rrnn::Path::circle(r0, 0.15, 30.0, rrnn::Timing::Smooth);
  }();
  return path;
}

constexpr double kDt = 1e-3;
constexpr int kSteps = 30000;  // one circle; then the run starts over (untimed reset)

/// Joint configurations along the circle, so FK + J see the same angles as the reference.
const std::vector<Eigen::VectorXd>& circle_configurations() {
  static const std::vector<Eigen::VectorXd> qs = [] {
    std::vector<Eigen::VectorXd> out;
    rrnn::IkReference ref(iiwa());
    ref.reset(theta0());
    for (int i = 0; i < kSteps; i += 29) {
      for (int k = 0; k < 29; ++k) ref.advance(circle(), (i + k) * kDt);
      out.push_back(ref.theta());
    }
    return out;
  }();
  return qs;
}

void BM_Kdl_FkJacobian(benchmark::State& state) {
  const auto& qs = circle_configurations();
  KDL::ChainFkSolverPos_recursive fk(iiwa().chain());
  KDL::ChainJntToJacSolver jac(iiwa().chain());
  KDL::JntArray q(7);
  KDL::Jacobian j(7);
  KDL::Frame f;
  std::size_t i = 0;
  for (auto _ : state) {
    q.data = qs[i];
    if (++i == qs.size()) i = 0;
    fk.JntToCart(q, f);
    jac.JntToJac(q, j);
    benchmark::DoNotOptimize(f.p.data);
    benchmark::DoNotOptimize(j.data.data());
  }
}
BENCHMARK(BM_Kdl_FkJacobian);

void BM_Rrnn_PositionJacobian(benchmark::State& state) {
  const auto& qs = circle_configurations();
  rrnn::Kinematics kin(iiwa());
  Eigen::Vector3d p;
  rrnn::Matrix3Xd jac(3, 7);
  std::size_t i = 0;
  for (auto _ : state) {
    kin.position_jacobian(qs[i], p, jac);
    if (++i == qs.size()) i = 0;
    benchmark::DoNotOptimize(p.data());
    benchmark::DoNotOptimize(jac.data());
  }
}
BENCHMARK(BM_Rrnn_PositionJacobian);

/// r_d^(k), k = 0..N+1, of the circle: what advance() samples at t + h every step.
void BM_Path_SampleDerivatives(benchmark::State& state) {
  const int order = static_cast<int>(state.range(0));
  Eigen::Matrix3Xd out(3, order + 1);
  int i = 0;
  for (auto _ : state) {
    circle().sample_derivatives((i++ % kSteps) * kDt, order, out);
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_Path_SampleDerivatives)->ArgName("order")->Arg(2)->Arg(6)->Arg(9);

/// One advance along the circle at N orders: path sampling at t + h, the Taylor step and the
/// series at t + h (the one at t is reused from the previous call).
void BM_IkReference_Advance(benchmark::State& state) {
  rrnn::IkReferenceConfig config;
  config.orders = static_cast<int>(state.range(0));
  config.null_gain = state.range(1) ? 0.5 : 0.0;
  rrnn::IkReference ref(iiwa(), config);
  ref.reset(theta0());
  ref.advance(circle(), 0.0);  // warm-up outside the count
  int i = 1;
  long errors = 0, allocations = 0;
  for (auto _ : state) {
    AllocationCounter counter;
    const rrnn::Result r = ref.advance(circle(), i * kDt);
    counter.stop();
    allocations += counter.total();
    errors += rrnn::is_error(r);
    benchmark::DoNotOptimize(ref.derivatives().data());
    if (++i == kSteps) {
      state.PauseTiming();
      ref.reset(theta0());
      ref.advance(circle(), 0.0);
      i = 1;
      state.ResumeTiming();
    }
  }
  state.counters["allocations"] = static_cast<double>(allocations);
  if (errors) state.SkipWithError("advance returned an error");
  if (allocations) state.SkipWithError("advance allocated on the heap");
}
BENCHMARK(BM_IkReference_Advance)
    ->ArgNames({"N", "null"})
    ->Args({1, 0})
    ->Args({3, 0})
    ->Args({5, 0})
    ->Args({5, 1})
    ->Args({8, 0});

/// The streaming variant with a fresh r_now every call (no reuse): two series per step, the
/// cost after a re-plan.
void BM_IkReference_AdvanceNoReuse(benchmark::State& state) {
  rrnn::IkReferenceConfig config;
  config.orders = 5;
  rrnn::IkReference ref(iiwa(), config);
  ref.reset(theta0());
  std::vector<Eigen::Matrix3Xd> samples;
  for (int i = 0; i <= kSteps; ++i) {
    Eigen::Matrix3Xd r(3, config.orders + 2);
    circle().sample_derivatives(i * kDt, config.orders + 1, r);
    samples.push_back(r);
  }
  Eigen::Matrix3Xd now = samples[0];
  int i = 0;
  long allocations = 0;
  for (auto _ : state) {
    now = samples[i];
    now(0, 0) = std::nextafter(now(0, 0), 1.0);  // 1 ulp off: defeats the reuse check
    AllocationCounter counter;
    benchmark::DoNotOptimize(ref.advance(now, samples[i + 1]));
    counter.stop();
    allocations += counter.total();
    if (++i == kSteps) {
      state.PauseTiming();
      ref.reset(theta0());
      i = 0;
      state.ResumeTiming();
    }
  }
  state.counters["allocations"] = static_cast<double>(allocations);
  if (allocations) state.SkipWithError("advance allocated on the heap");
}
BENCHMARK(BM_IkReference_AdvanceNoReuse);

/// The console output, then every benchmark's time over BM_Kdl_FkJacobian's.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type != Run::RT_Iteration || r.error_occurred) continue;
      times_.emplace_back(r.benchmark_name(), r.GetAdjustedRealTime());
      if (r.benchmark_name() == "BM_Kdl_FkJacobian") baseline_ = r.GetAdjustedRealTime();
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    if (!(baseline_ > 0)) return;
    std::cout << "\nratio to BM_Kdl_FkJacobian (same run):\n";
    for (const auto& [name, t] : times_)
      std::cout << "  " << std::left << std::setw(50) << name << std::fixed << std::setprecision(3)
                << t / baseline_ << "\n";
  }

 private:
  std::vector<std::pair<std::string, double>> times_;
  double baseline_ = 0;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
