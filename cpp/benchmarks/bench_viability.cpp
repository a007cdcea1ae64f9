// Cost of the strict viability filter on a 7-joint arm, N = 5 at h = 1 ms with the paper's circle
// bounds (2 rad, 0.2, 0.1, 0.1, 0.2, 0.2 rad/s^k) on every joint, one table shared by the joints.
// Read the ratios to BM_ZohChainStep7 (a plain exact ZOH step of the 7 chains, the cheapest thing
// a control step does), measured in the same run; the machine is shared, absolute times are noisy.
//
//   BM_ZohChainStep7       baseline: ZohChain<5> step of 7 joints
//   BM_FilterInactive7     7 filter() calls, nominal deep inside (the pass-through path)
//   BM_FilterActive7       7 filter() calls + chain steps, nominal bang-bang ±2 b_N, so the joints
//                          ride the boundary of the viable set (counter: clamped fraction)
//   BM_FilterWorstStep7    the same drive, timing every 7-joint step: counters worst_us (clock),
//                          the most rows + nodes one joint / one step visited, and the time of
//                          that step (most_visited_step_us: the worst step by work)
//   BM_TableBuild/N        build() of the table for N = 3, 5, 8 at 1 ms (counters: bytes, rows)
//   BM_TableLoad           load() of the N = 5 table from a file, as the disk cache does
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <ctime>
#include <memory>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include "rrnn/cascade.hpp"
#include "rrnn/viability.hpp"

namespace {

constexpr int kN = 5;
constexpr int kJoints = 7;
constexpr double kDt = 1e-3;  // s

rrnn::ViabilityBounds circle_bounds(int n = kN) {
  const double rate[8] = {0.2, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2};  // rad/s^k, orders 1..8
  rrnn::ViabilityBounds b;
  b.orders = n;
  b.dt = kDt;
  b.angle_lower = -2;
  b.angle_upper = 2;
  b.rate.resize(n);
  for (int k = 0; k < n; ++k) b.rate(k) = rate[k];
  return b;
}

const std::shared_ptr<const rrnn::ViabilityTable>& table() {
  static const std::shared_ptr<const rrnn::ViabilityTable> t =
      rrnn::ViabilityTable::build(circle_bounds());
  return t;
}

using Vec = rrnn::ZohChain<kN>::Vec;

struct Arm {
  std::vector<rrnn::ViabilityFilter> filters;
  std::array<Vec, kJoints> x;
  rrnn::ZohChain<kN> chain{kDt};
  explicit Arm(double spread) : filters(kJoints, rrnn::ViabilityFilter(table())) {
    for (int j = 0; j < kJoints; ++j) {
      x[j].setZero();
      x[j](0) = spread * (j - 3);  // rad, different start per joint
      filters[j].reset(x[j].data());
    }
  }
  void integrate(int j, double u) { x[j] = chain.phi * x[j] + chain.gamma * u; }
};

void BM_ZohChainStep7(benchmark::State& state) {
  Arm arm(0.1);
  long i = 0;
  for (auto _ : state) {
    const double u = (++i / 500) % 2 ? 1e-3 : -1e-3;
    for (int j = 0; j < kJoints; ++j) arm.integrate(j, u);
    benchmark::DoNotOptimize(arm.x);
  }
}
BENCHMARK(BM_ZohChainStep7);

void BM_FilterInactive7(benchmark::State& state) {
  Arm arm(0.1);
  // Small nominal inputs, different every step: the state stays deep inside.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> U(-1e-3, 1e-3);
  std::vector<double> nominal(4096);
  for (double& v : nominal) v = U(rng);
  long i = 0, passed = 0, calls = 0;
  for (auto _ : state) {
    for (int j = 0; j < kJoints; ++j) {
      double u;
      const auto o = arm.filters[j].filter(arm.x[j].data(), nominal[(i + j) & 4095], u);
      passed += o == rrnn::FilterOutcome::Passed;
      ++calls;
      benchmark::DoNotOptimize(u);
    }
    ++i;
  }
  state.counters["passed"] = double(passed) / std::max(1l, calls);
}
BENCHMARK(BM_FilterInactive7);

// Bang-bang ±2 b_N, then ±b_N, each joint on its own period, so the filter clamps most steps.
double drive(long step, int joint) {
  const long period = 1500 + 700 * joint;
  return ((step / period) % 2 ? 0.4 : -0.4) * ((step / (3 * period)) % 2 ? 1 : 0.5);
}

void BM_FilterActive7(benchmark::State& state) {
  Arm arm(0.25);
  long i = 0, clamped = 0, calls = 0;
  for (auto _ : state) {
    for (int j = 0; j < kJoints; ++j) {
      double u;
      const auto o = arm.filters[j].filter(arm.x[j].data(), drive(i, j), u);
      clamped += o == rrnn::FilterOutcome::Clamped;
      ++calls;
      arm.integrate(j, u);
    }
    ++i;
  }
  state.counters["clamped"] = double(clamped) / std::max(1l, calls);
}
BENCHMARK(BM_FilterActive7);

double thread_cpu_us() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

void BM_FilterWorstStep7(benchmark::State& state) {
  Arm arm(0.25);
  long i = 0, most_visited = 0, most_visited_step = 0, brakes = 0;
  double most_work_us = 0;  // thread CPU time of the step with the most visits
  std::vector<double> times;
  times.reserve(static_cast<std::size_t>(state.max_iterations));
  for (auto _ : state) {
    // Thread CPU time: on a shared machine wall time would measure preemption, not the filter.
    const double t0 = thread_cpu_us();
    long visited = 0;
    for (int j = 0; j < kJoints; ++j) {
      double u;
      const auto o = arm.filters[j].filter(arm.x[j].data(), drive(i, j), u);
      brakes += o == rrnn::FilterOutcome::Brake || o == rrnn::FilterOutcome::Infeasible;
      most_visited = std::max(most_visited, arm.filters[j].visited());
      visited += arm.filters[j].visited();
      arm.integrate(j, u);
    }
    times.push_back(thread_cpu_us() - t0);
    if (visited > most_visited_step) most_work_us = times.back();
    most_visited_step = std::max(most_visited_step, visited);
    ++i;
  }
  std::sort(times.begin(), times.end());
  auto quantile = [&](double q) {
    return times[std::min(times.size() - 1, static_cast<std::size_t>(q * times.size()))];
  };
  // The maximum includes interrupts and page faults charged to the thread; the high quantiles
  // and the most rows + nodes visited in one 7-joint step describe the filter itself.
  state.counters["worst_us"] = times.back();
  state.counters["p99.99_us"] = quantile(0.9999);
  state.counters["p99.9_us"] = quantile(0.999);
  state.counters["most_visited_joint"] = double(most_visited);
  state.counters["most_visited_step"] = double(most_visited_step);
  state.counters["most_visited_step_us"] = most_work_us;
  state.counters["brakes"] = double(brakes);
}
BENCHMARK(BM_FilterWorstStep7)->Iterations(120000);

void BM_TableBuild(benchmark::State& state) {
  std::shared_ptr<const rrnn::ViabilityTable> t;
  for (auto _ : state) {
    t = rrnn::ViabilityTable::build(circle_bounds(static_cast<int>(state.range(0))));
    benchmark::DoNotOptimize(t);
  }
  state.counters["bytes"] = double(t->bytes());
  state.counters["rows"] = double(t->rows());
}
BENCHMARK(BM_TableBuild)->Arg(3)->Arg(5)->Arg(8)->Unit(benchmark::kMillisecond)->Iterations(3);

// What a disk-cache hit costs instead of a build (page cache warm after the first iteration).
void BM_TableLoad(benchmark::State& state) {
  const std::string path = "/tmp/rrnn_bench_viability_" + std::to_string(getpid()) + ".bin";
  table()->save(path);
  std::shared_ptr<const rrnn::ViabilityTable> t;
  for (auto _ : state) {
    t = rrnn::ViabilityTable::load(path, table()->key());
    benchmark::DoNotOptimize(t);
  }
  std::remove(path.c_str());
  state.counters["bytes"] = double(t->bytes());
}
BENCHMARK(BM_TableLoad)->Unit(benchmark::kMillisecond)->Iterations(5);

}  // namespace
