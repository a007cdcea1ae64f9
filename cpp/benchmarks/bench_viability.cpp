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
#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>
#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

#include <algorithm>
#include <array>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <memory>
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

// ---- The worst-case step, replayed ------------------------------------------------------------
//
// BM_FilterWorstStep7's maximum is the machine's (interrupts, page faults, caches emptied by a
// preemption), not the filter's. The question "how long does the worst input take" is answered
// here by finding the worst inputs first and then timing each of them many times: the median of
// its replays is the input's cost, its 99th percentile what the machine adds.

constexpr int kKeep = 32;            // cases kept per criterion (most work, slowest by the clock)
constexpr int kDriveSteps = 120000;  // per drive
constexpr int kWarmReplays = 2000;   // per case
constexpr int kColdReplays = 200;    // per case; each needs an eviction (~1-3 ms)
constexpr int kLlcReplays = 31;  // per case, for the few cases replayed after an LLC-sized sweep
constexpr int kLlcCases = 8;

// One 7-joint step as the drive met it. The filters are copied whole, not only x and the
// nominal: the warm rows and the current set decide where the search starts, so x and u alone
// would replay a different (usually cheaper) search.
struct StepCase {
  std::vector<rrnn::ViabilityFilter> filters;  // each joint's filter just before the step
  std::array<Vec, kJoints> x{};                // rad, rad/s^k
  std::array<double, kJoints> u_nominal{};     // rad/s^5
  std::array<double, kJoints> u_out{};         // what the filter answered in the drive
  long work = 0;                               // rows + tree nodes over the 7 joints
  double clock_us = 0;                         // thread CPU time of the step in the drive
  long step = 0;
  const char* drive = "";
  const char* kept_for = "";
};

// Random bang-bang: each joint holds ±{0.5, 1, 2} b_N for an exponential time (mean 0.4 s),
// its sign pushed towards the nearer angle bound 2 times in 3, so the joints that start near
// ±2 rad keep pressing against the angle rows.
struct RandomDrive {
  std::mt19937_64 rng{20261213};
  std::array<long, kJoints> until{};
  std::array<double, kJoints> level{};
  double operator()(long step, int joint, double theta) {
    if (step >= until[joint]) {
      std::exponential_distribution<double> hold(1.0 / 400);
      std::uniform_int_distribution<int> amp(0, 2);
      std::bernoulli_distribution outward(2.0 / 3);
      const double toward = theta >= 0 ? 1 : -1;
      level[joint] = (outward(rng) ? toward : -toward) * 0.2 * (0.5 * (1 << amp(rng)));
      until[joint] = step + 1 + static_cast<long>(hold(rng));
    }
    return level[joint];
  }
};

// Keeps the kKeep largest by a key; a new case replaces the smallest kept one.
struct TopK {
  std::vector<StepCase> kept;
  std::vector<double> key;
  bool wants(double k) const {
    return kept.size() < kKeep || k > *std::min_element(key.begin(), key.end());
  }
  void add(double k, const StepCase& c) {
    if (kept.size() < kKeep) {
      kept.push_back(c), key.push_back(k);
      return;
    }
    const auto i = std::min_element(key.begin(), key.end()) - key.begin();
    kept[i] = c, key[i] = k;
  }
};

// The visits filter() needs from pre's state with the budget lifted.
long unbudgeted_visits(const rrnn::ViabilityFilter& pre, const Vec& x, double u) {
  rrnn::ViabilityFilter f = pre;
  f.set_budget(LONG_MAX);
  double out;
  f.filter(x.data(), u, out);
  return f.visited();
}

// The joint call of a drive that needed the most visits without a budget, among those that ran
// out of it: visited() stops at the budget, so the work ranking cannot see how far beyond it a
// call would have gone.
struct HeaviestCall {
  std::vector<rrnn::ViabilityFilter> pre;  // one filter (no default constructor to hold it bare)
  Vec x = Vec::Zero();
  double u = 0;
  long visits = 0;
};

// Runs one drive, timing every step as BM_FilterWorstStep7 does, and keeps the steps with the
// most work and the slowest ones.
template <class Nominal>
void record_drive(const char* name, Arm& arm, Nominal nominal, TopK& by_work, TopK& by_clock,
                  long& budget_hits, long& max_joint, HeaviestCall& heaviest) {
  StepCase pre;
  pre.filters = arm.filters;
  pre.drive = name;
  for (long i = 0; i < kDriveSteps; ++i) {
    for (int j = 0; j < kJoints; ++j) {
      pre.filters[j] = arm.filters[j];
      pre.x[j] = arm.x[j];
      pre.u_nominal[j] = nominal(i, j, arm.x[j](0));
    }
    const double t0 = thread_cpu_us();
    long work = 0;
    for (int j = 0; j < kJoints; ++j) {
      arm.filters[j].filter(arm.x[j].data(), pre.u_nominal[j], pre.u_out[j]);
      work += arm.filters[j].visited();
      arm.integrate(j, pre.u_out[j]);
    }
    pre.clock_us = thread_cpu_us() - t0;
    for (int j = 0; j < kJoints; ++j) {
      max_joint = std::max(max_joint, arm.filters[j].visited());
      if (arm.filters[j].visited() <= arm.filters[j].budget()) continue;
      ++budget_hits;
      const long v = unbudgeted_visits(pre.filters[j], pre.x[j], pre.u_nominal[j]);
      if (v > heaviest.visits) {
        heaviest.pre.assign(1, pre.filters[j]);
        heaviest.x = pre.x[j], heaviest.u = pre.u_nominal[j], heaviest.visits = v;
      }
    }
    pre.work = work;
    pre.step = i;
    if (by_work.wants(double(work))) by_work.add(double(work), pre);
    if (by_clock.wants(pre.clock_us)) by_clock.add(pre.clock_us, pre);
  }
}

struct Recorded {
  std::vector<StepCase> cases;  // kKeep by work, then kKeep by clock
  long drive_brakes = 0;        // Brake or Infeasible outcomes over both drives
  long drive_budget_hits = 0;   // of them, calls that ran out of the node budget
  long drive_max_joint = 0;     // the most visits of one filter() call in the drives
  HeaviestCall heaviest;        // of the calls out of budget, the one needing the most visits
};

const Recorded& recorded() {
  static const Recorded r = [] {
    Recorded out;
    TopK by_work, by_clock;
    {
      Arm arm(0.25);
      long hits = 0, most = 0, brakes = 0;
      record_drive(
          "bang-bang", arm, [](long i, int j, double) { return drive(i, j); }, by_work, by_clock,
          hits, most, out.heaviest);
      for (const auto& f : arm.filters) brakes += f.counts().brake + f.counts().infeasible;
      std::fprintf(stderr,
                   "drive bang-bang: %ld brakes, %ld of them out of budget, most visits %ld\n",
                   brakes, hits, most);
      out.drive_brakes += brakes, out.drive_budget_hits += hits;
      out.drive_max_joint = std::max(out.drive_max_joint, most);
    }
    {
      // Every joint at rest 5-20 mrad inside an angle bound (alternating sides).
      Arm arm(0.0);
      for (int j = 0; j < kJoints; ++j) {
        arm.x[j].setZero();
        arm.x[j](0) = (j % 2 ? -1 : 1) * (1.995 - 0.0025 * j);
        if (!arm.filters[j].reset(arm.x[j].data()))
          std::abort();  // a start outside S is a bug here
      }
      RandomDrive random;
      long hits = 0, most = 0, brakes = 0;
      record_drive(
          "random near the angle bound", arm,
          [&](long i, int j, double theta) { return random(i, j, theta); }, by_work, by_clock, hits,
          most, out.heaviest);
      for (const auto& f : arm.filters) brakes += f.counts().brake + f.counts().infeasible;
      std::fprintf(stderr,
                   "drive random near the angle bound: %ld brakes, %ld of them out of "
                   "budget, most visits %ld\n",
                   brakes, hits, most);
      out.drive_brakes += brakes, out.drive_budget_hits += hits;
      out.drive_max_joint = std::max(out.drive_max_joint, most);
    }
    std::vector<std::size_t> order(kKeep);
    for (auto* top : {&by_work, &by_clock}) {
      order.resize(top->kept.size());
      for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
      std::sort(order.begin(), order.end(),
                [&](std::size_t a, std::size_t b) { return top->key[a] > top->key[b]; });
      for (std::size_t i : order) {
        out.cases.push_back(top->kept[i]);
        out.cases.back().kept_for = top == &by_work ? "work" : "clock";
      }
    }
    return out;
  }();
  return r;
}

// The last-level cache from sysfs (the largest level cpu0 reports), bytes; 0 if unreadable.
std::size_t llc_bytes(int* level_out = nullptr) {
  std::size_t best = 0;
  int best_level = 0;
  for (int i = 0; i < 8; ++i) {
    const std::string dir = "/sys/devices/system/cpu/cpu0/cache/index" + std::to_string(i) + "/";
    FILE* fl = std::fopen((dir + "level").c_str(), "r");
    FILE* fs = std::fopen((dir + "size").c_str(), "r");
    int level = 0;
    char size[32] = {0};
    if (fl && fs && std::fscanf(fl, "%d", &level) == 1 && std::fscanf(fs, "%31s", size) == 1 &&
        level >= best_level) {
      char* end = nullptr;
      std::size_t v = std::strtoull(size, &end, 10);
      if (*end == 'K') v <<= 10;
      if (*end == 'M') v <<= 20;
      best = v, best_level = level;
    }
    if (fl) std::fclose(fl);
    if (fs) std::fclose(fs);
  }
  if (level_out) *level_out = best_level;
  return best;
}

// A buffer read once per replay, to push everything else out of the caches it covers.
struct Sweep {
  char* p = nullptr;
  std::size_t n = 0;
  explicit Sweep(std::size_t bytes) : n(bytes) {
    p = static_cast<char*>(
        mmap(nullptr, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0));
    if (p == MAP_FAILED) p = nullptr, n = 0;
    for (std::size_t i = 0; i < n; i += 4096) p[i] = char(i);  // resident before any timing
  }
  ~Sweep() {
    if (p) munmap(p, n);
  }
  Sweep(const Sweep&) = delete;
  Sweep& operator=(const Sweep&) = delete;
  void run() const {
    std::uint64_t s = 0;
    for (std::size_t i = 0; i < n; i += 64) s += static_cast<unsigned char>(p[i]);
    benchmark::DoNotOptimize(s);
  }
};

// Every region the filter reads: the table's rows, bounds and tree, for flushing and locking.
std::vector<std::pair<const void*, std::size_t>> table_regions(const rrnn::ViabilityTable& t) {
  std::vector<std::pair<const void*, std::size_t>> r;
  auto add = [&](const auto& v) {
    if (!v.empty()) r.emplace_back(v.data(), v.size() * sizeof(v[0]));
  };
  for (int i = 0; i < t.sets(); ++i) {
    const auto& s = t.set(i);
    add(s.w), add(s.lo), add(s.hi), add(s.step), add(s.order), add(s.nodes), add(s.next),
        add(s.box), add(s.walk);
    r.emplace_back(s.gain.data(), s.gain.size() * sizeof(double));
  }
  r.emplace_back(&t, sizeof(t));
  return r;
}

#if defined(__x86_64__) || defined(__i386__)
// clflushopt where the CPU has it: the same eviction from every level, without clflush's
// serialisation (a few times faster over the 7 MB table, and the cold replays are mostly that).
__attribute__((target("clflushopt"))) void flush_opt(char* c, std::size_t n) {
  for (std::size_t i = 0; i < n; i += 64) _mm_clflushopt(c + i);
  if (n) _mm_clflushopt(c + n - 1);
}
#endif

void flush(const std::vector<std::pair<const void*, std::size_t>>& regions) {
#if defined(__x86_64__) || defined(__i386__)
  static const bool opt = __builtin_cpu_supports("clflushopt");
  for (const auto& [p, n] : regions) {
    const char* c = static_cast<const char*>(p);
    if (opt) {
      flush_opt(const_cast<char*>(c), n);  // clflushopt takes void*; it does not write
      continue;
    }
    for (std::size_t i = 0; i < n; i += 64) _mm_clflush(c + i);
    if (n) _mm_clflush(c + n - 1);
  }
  _mm_mfence();
#else
  (void)regions;  // no portable flush: the cold replays then rely on the L2-sized sweep alone
#endif
}

// No page fault may land in a timed replay: it would time the kernel, not the filter. The table
// is written once by build() and only read afterwards, so its pages are resident; what could
// still fault is reclaim (no swap here, but page cache pressure can unmap file-backed pages of
// the binary) and a first touch of the replay buffers. So: lock every current page if
// RLIMIT_MEMLOCK allows it (mlockall; not MCL_FUTURE, which would also pin the LLC-sized sweep),
// else lock the table alone, and in either case read every page once. The replays allocate
// nothing. Returns 2 (mlockall), 1 (table locked), 0 (pages touched only); undone by munlockall().
int prefault_and_lock(const std::vector<std::pair<const void*, std::size_t>>& regions) {
  int locked = mlockall(MCL_CURRENT) == 0 ? 2 : 1;
  for (const auto& [p, n] : regions) {
    if (locked == 1 && mlock(p, n) != 0) locked = 0;
    const volatile char* c = static_cast<const volatile char*>(p);
    for (std::size_t i = 0; i < n; i += 4096) (void)c[i];
  }
  return locked;
}

long thread_faults() {
  rusage ru;
  getrusage(RUSAGE_THREAD, &ru);
  return ru.ru_minflt + ru.ru_majflt;
}

struct Replayed {
  double median_us = 0, p99_us = 0, max_us = 0;
  long work = 0;
  bool same = true;  // the replay did the recorded work and gave the recorded u, bit for bit
};

// Replays one case `reps` times: restore the 7 filters, `before()` (untimed), then time the
// step (7 filter() calls + chain steps) on the thread CPU clock. The clock call itself
// (~0.1-0.5 µs, a syscall) is inside the sample: the numbers are upper bounds.
template <class Before>
Replayed replay(const StepCase& c, int reps, std::vector<rrnn::ViabilityFilter>& f,
                std::vector<double>& t, Before before) {
  rrnn::ZohChain<kN> chain{kDt};
  Replayed r;
  t.clear();
  for (int rep = 0; rep < reps; ++rep) {
    for (int j = 0; j < kJoints; ++j) f[j] = c.filters[j];
    std::array<Vec, kJoints> x = c.x;
    std::array<double, kJoints> u{};
    before();
    const double t0 = thread_cpu_us();
    for (int j = 0; j < kJoints; ++j) {
      f[j].filter(x[j].data(), c.u_nominal[j], u[j]);
      x[j] = chain.phi * x[j] + chain.gamma * u[j];
    }
    t.push_back(thread_cpu_us() - t0);
    benchmark::DoNotOptimize(x);
    long work = 0;
    for (int j = 0; j < kJoints; ++j) work += f[j].visited();
    r.work = work;
    for (int j = 0; j < kJoints; ++j)
      r.same = r.same && work == c.work && std::memcmp(&u[j], &c.u_out[j], sizeof(double)) == 0;
  }
  std::sort(t.begin(), t.end());
  r.median_us = t[t.size() / 2];
  r.p99_us = t[std::min(t.size() - 1, static_cast<std::size_t>(0.99 * t.size()))];
  r.max_us = t.back();
  return r;
}

// The plain ZOH step of 7 chains on the same clock, per step, as BM_ZohChainStep7 does it: the
// baseline of the ratios, measured in this same process.
double zoh_step7_us() {
  Arm arm(0.1);
  std::vector<double> t;
  for (int rep = 0; rep < 21; ++rep) {
    const double t0 = thread_cpu_us();
    for (long i = 0; i < 100000; ++i) {
      const double u = (i / 500) % 2 ? 1e-3 : -1e-3;
      for (int j = 0; j < kJoints; ++j) arm.integrate(j, u);
      benchmark::DoNotOptimize(arm.x);
    }
    t.push_back((thread_cpu_us() - t0) / 100000);
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

// Pins the thread to the CPU it is on while it lives: a migration would move a replay to the
// other core's cold L1/L2 in the middle of a "warm" series.
struct Pin {
  cpu_set_t old;
  bool ok = false;
  Pin() {
    ok = sched_getaffinity(0, sizeof(old), &old) == 0;
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(sched_getcpu(), &one);
    if (ok) sched_setaffinity(0, sizeof(one), &one);
  }
  ~Pin() {
    if (ok) sched_setaffinity(0, sizeof(old), &old);
  }
};

// Each stored case replayed warm (the previous replay of the same case left the caches full) and
// cold. Cold, for every case: before each replay the table is flushed from every cache level
// (clflush/clflushopt) and an 8 MiB buffer (4x L2) is read, which also empties the L1/L2 of the
// filters, the stack, the code, and the TLB. That does not reach what stays in the LLC beside the
// table (page-table entries, code); a sweep larger than the LLC does, but the LLC sysfs reports
// here is hundreds of MB (~0.05-0.1 s per sweep), so the kLlcCases slowest cases by the first
// cold measure are replayed again after a sweep of 1.25x the LLC plus the flush: the coldest
// state there is short of a cross-core or a page-table eviction.
void BM_FilterWorstCase7(benchmark::State& state) {
  const Recorded& rec = recorded();
  const auto regions = table_regions(*table());
  const std::size_t llc = llc_bytes();
  std::vector<rrnn::ViabilityFilter> f = rec.cases.front().filters;
  std::vector<double> t;
  t.reserve(kWarmReplays);
  int locked = 0;
  const std::size_t n = rec.cases.size();
  std::vector<Replayed> warm(n), cold(n), llc_cold(n);
  std::vector<bool> llc_done(n, false);
  double zoh_us = 0;
  long faults = 0, mismatches = 0;
  for (auto _ : state) {
    Sweep l2_sweep(8u << 20);
    Sweep big(llc > 0 ? llc + llc / 4 : 0);
    locked = prefault_and_lock(regions);
    Pin pin;
    zoh_us = zoh_step7_us();
    const long faults0 = thread_faults();
    for (std::size_t i = 0; i < n; ++i) {
      replay(rec.cases[i], 20, f, t, [] {});  // fill the caches for this case
      warm[i] = replay(rec.cases[i], kWarmReplays, f, t, [] {});
      cold[i] = replay(rec.cases[i], kColdReplays, f, t, [&] {
        l2_sweep.run();
        flush(regions);
      });
      mismatches += !warm[i].same + !cold[i].same;
    }
    if (big.n > 0) {
      std::vector<std::size_t> idx(n);
      for (std::size_t i = 0; i < n; ++i) idx[i] = i;
      std::sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
        return cold[a].median_us > cold[b].median_us;
      });
      for (int k = 0; k < kLlcCases && k < int(n); ++k) {
        const std::size_t i = idx[k];
        llc_cold[i] = replay(rec.cases[i], kLlcReplays, f, t, [&] {
          big.run();
          flush(regions);
        });
        llc_done[i] = true;
        mismatches += !llc_cold[i].same;
      }
    }
    faults = thread_faults() - faults0;
    munlockall();
    state.SetIterationTime(1e-6 * std::max_element(warm.begin(), warm.end(), [](auto& a, auto& b) {
                                    return a.median_us < b.median_us;
                                  })->median_us);
  }
  auto worst = [](const std::vector<Replayed>& v, double Replayed::*m) {
    double w = 0;
    for (const auto& r : v) w = std::max(w, r.*m);
    return w;
  };
  const double worst_warm = worst(warm, &Replayed::median_us);
  const double flush_cold = worst(cold, &Replayed::median_us);
  const double sweep_cold = worst(llc_cold, &Replayed::median_us);
  const double worst_cold = std::max(flush_cold, sweep_cold);
  // worst_step_*: the largest median over the stored cases, the cost of the worst input.
  state.counters["worst_step_warm_us"] = worst_warm;
  state.counters["worst_step_cold_us"] = worst_cold;
  state.counters["worst_p99_warm_us"] = worst(warm, &Replayed::p99_us);
  state.counters["worst_p99_cold_us"] =
      std::max(worst(cold, &Replayed::p99_us), worst(llc_cold, &Replayed::p99_us));
  state.counters["flush_cold_us"] = flush_cold;
  state.counters["llc_sweep_cold_us"] = sweep_cold;
  state.counters["llc_MiB"] = double(llc) / (1 << 20);
  state.counters["zoh_step7_us"] = zoh_us;
  state.counters["warm_ratio_to_zoh"] = worst_warm / zoh_us;
  state.counters["cold_ratio_to_zoh"] = worst_cold / zoh_us;
  long most_work = 0;
  double recorded_max = 0;
  for (const auto& c : rec.cases) {
    most_work = std::max(most_work, c.work);
    recorded_max = std::max(recorded_max, c.clock_us);
  }
  state.counters["most_work"] = double(most_work);
  state.counters["drive_max_us"] = recorded_max;
  state.counters["page_faults"] = double(faults);
  state.counters["locked"] = locked;
  state.counters["replay_mismatches"] = double(mismatches);
  state.counters["drive_brakes"] = double(rec.drive_brakes);
  state.counters["drive_budget_hits"] = double(rec.drive_budget_hits);
  state.counters["drive_max_joint_visits"] = double(rec.drive_max_joint);
  // Per case, on stderr (stdout may be the JSON reporter's).
  std::fprintf(stderr,
               "BM_FilterWorstCase7: %zu cases (LLC %.0f MiB from sysfs), thread CPU time, µs\n"
               "  kept  drive                        step   work  drive_us | warm med   p99 |"
               " cold med   p99 | LLC-swept med  p99\n",
               rec.cases.size(), double(llc) / (1 << 20));
  for (std::size_t i = 0; i < rec.cases.size(); ++i) {
    const StepCase& c = rec.cases[i];
    std::fprintf(stderr, "  %-5s %-28s %6ld %6ld %9.2f | %8.2f %5.2f | %8.2f %6.2f", c.kept_for,
                 c.drive, c.step, c.work, c.clock_us, warm[i].median_us, warm[i].p99_us,
                 cold[i].median_us, cold[i].p99_us);
    if (llc_done[i])
      std::fprintf(stderr, " | %8.2f %6.2f\n", llc_cold[i].median_us, llc_cold[i].p99_us);
    else
      std::fprintf(stderr, " |\n");
  }
}
BENCHMARK(BM_FilterWorstCase7)->Iterations(1)->UseManualTime()->Unit(benchmark::kMicrosecond);

// ---- The node budget --------------------------------------------------------------------------
//
// The budget (650 visits per filter() call by default) is what bounds the worst case in the
// documentation: 7 joints x 650 visits. The drives above rarely reach it, so a search looks for
// a joint state that does, with the budget lifted: (a) every joint of the stored cases, (b) random
// states on the boundary of the viable set (a random direction, bisected against contains(); the
// union of convex sets around the origin is star-shaped about it) with a nominal pushing outwards
// at 2 b_N, and states just inside an angle bound, (c) a hill climb from the heaviest found. The
// 7-joint step with every joint in that state, at the default budget, is then timed like the cases
// above. (a) includes the drives' calls that ran out of the budget, replayed without it.
struct BudgetSearch {
  rrnn::ViabilityFilter pre{table()};  // the filter before the heaviest call found
  Vec x = Vec::Zero();
  double u = 0;
  long visits = 0;  // unbudgeted
  long tried = 0;
};

const BudgetSearch& budget_search() {
  static const BudgetSearch best = [] {
    BudgetSearch b;
    auto consider = [&](const rrnn::ViabilityFilter& pre, const Vec& x, double u) {
      const long v = unbudgeted_visits(pre, x, u);
      ++b.tried;
      if (v > b.visits) b.visits = v, b.pre = pre, b.x = x, b.u = u;
      return v;
    };
    // Only the work-ranked cases: the clock-ranked ones change from run to run.
    for (const StepCase& c : recorded().cases)
      if (std::string(c.kept_for) == "work")
        for (int j = 0; j < kJoints; ++j) consider(c.filters[j], c.x[j], c.u_nominal[j]);
    const HeaviestCall& h = recorded().heaviest;
    if (!h.pre.empty()) consider(h.pre[0], h.x, h.u);
    const double bound[kN] = {2, 0.2, 0.1, 0.1, 0.2};  // rad, rad/s^k: circle_bounds()
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> U(-1, 1);
    rrnn::ViabilityFilter fresh(table());
    for (int trial = 0; trial < 4000; ++trial) {
      Vec d;
      for (int k = 0; k < kN; ++k) d(k) = U(rng) * bound[k];
      double in = 0, out = 1;
      if (table()->contains(Vec(d).data())) continue;  // the whole box direction is viable
      for (int it = 0; it < 30; ++it) {
        const double mid = 0.5 * (in + out);
        (table()->contains(Vec(mid * d).data()) ? in : out) = mid;
      }
      const Vec x = in * d;
      if (!fresh.reset(x.data())) continue;
      // Both bang-bang signs (one of them presses outwards) and a random one.
      for (double u : {0.4, -0.4, 0.2 * U(rng)}) consider(fresh, x, u);
    }
    // At rest or slow just inside an angle bound, where the slow brake's long horizon lies: the
    // drives' calls out of budget are there.
    for (int trial = 0; trial < 3000; ++trial) {
      Vec x;
      x(0) = (trial % 2 ? 1 : -1) * (1.99 + 0.009 * (0.5 + 0.5 * U(rng)));
      for (int k = 1; k < kN; ++k) x(k) = 0.05 * bound[k] * U(rng);
      if (!fresh.reset(x.data())) continue;
      for (double u : {0.4, -0.4, 0.2 * U(rng)}) consider(fresh, x, u);
    }
    std::normal_distribution<double> G(0, 1);
    for (int it = 0; it < 6000; ++it) {
      const double scale = it % 2 ? 1e-3 : 1e-5;
      Vec x = b.x;
      for (int k = 0; k < kN; ++k) x(k) += scale * bound[k] * G(rng);
      const double u = std::clamp(b.u + scale * 0.4 * G(rng), -0.4, 0.4);
      if (!table()->contains(x.data())) continue;
      consider(b.pre, x, u);
    }
    return b;
  }();
  return best;
}

void BM_FilterBudgetStep7(benchmark::State& state) {
  const BudgetSearch& b = budget_search();
  StepCase c;
  c.filters.assign(kJoints, b.pre);  // default budget: the one the filter ships with
  for (int j = 0; j < kJoints; ++j) c.x[j] = b.x, c.u_nominal[j] = b.u;
  long brakes = 0;
  {
    std::vector<rrnn::ViabilityFilter> f = c.filters;
    for (int j = 0; j < kJoints; ++j) {
      const auto o = f[j].filter(c.x[j].data(), c.u_nominal[j], c.u_out[j]);
      brakes += o == rrnn::FilterOutcome::Brake;
      c.work += f[j].visited();
    }
  }
  const auto regions = table_regions(*table());
  std::vector<rrnn::ViabilityFilter> f = c.filters;
  std::vector<double> t;
  t.reserve(kWarmReplays);
  Replayed warm, cold, llc_cold;
  double zoh_us = 0;
  long faults = 0;
  int locked = 0;
  const std::size_t llc = llc_bytes();
  for (auto _ : state) {
    Sweep l2_sweep(8u << 20);
    Sweep big(llc > 0 ? llc + llc / 4 : 0);
    locked = prefault_and_lock(regions);
    Pin pin;
    zoh_us = zoh_step7_us();
    const long faults0 = thread_faults();
    replay(c, 20, f, t, [] {});
    warm = replay(c, kWarmReplays, f, t, [] {});
    cold = replay(c, kColdReplays, f, t, [&] {
      l2_sweep.run();
      flush(regions);
    });
    if (big.n > 0)
      llc_cold = replay(c, kLlcReplays, f, t, [&] {
        big.run();
        flush(regions);
      });
    faults = thread_faults() - faults0;
    munlockall();
    state.SetIterationTime(1e-6 * warm.median_us);
  }
  state.counters["unbudgeted_visits"] = double(b.visits);  // of the heaviest joint call found
  state.counters["searched_calls"] = double(b.tried);
  state.counters["budget"] = double(c.filters[0].budget());
  state.counters["step_work"] = double(c.work);  // 7 joints, at the default budget
  state.counters["brakes"] = double(brakes);     // joints that ran out of budget (of 7)
  state.counters["step_warm_us"] = warm.median_us;
  state.counters["step_cold_us"] = std::max(cold.median_us, llc_cold.median_us);
  state.counters["flush_cold_us"] = cold.median_us;
  state.counters["llc_sweep_cold_us"] = llc_cold.median_us;
  state.counters["p99_warm_us"] = warm.p99_us;
  state.counters["p99_cold_us"] = std::max(cold.p99_us, llc_cold.p99_us);
  state.counters["warm_ns_per_visit"] = 1e3 * warm.median_us / std::max(1l, c.work);
  state.counters["warm_ratio_to_zoh"] = warm.median_us / zoh_us;
  state.counters["page_faults"] = double(faults);
  state.counters["locked"] = locked;
  state.counters["replay_mismatches"] = double(!warm.same + !cold.same + !llc_cold.same);
  std::fprintf(stderr, "BM_FilterBudgetStep7: heaviest call x = [");
  for (int k = 0; k < kN; ++k) std::fprintf(stderr, "%s%.17g", k ? ", " : "", b.x(k));
  std::fprintf(stderr, "], u_nominal = %.17g, set %d, %ld visits unbudgeted\n", b.u,
               b.pre.current_set(), b.visits);
}
BENCHMARK(BM_FilterBudgetStep7)->Iterations(1)->UseManualTime()->Unit(benchmark::kMicrosecond);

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
