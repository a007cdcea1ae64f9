// The strict viability filter: seeded randomized invariants (no order ever beyond its bound at a
// sample, inter-sample excess within the stated bound, an admissible input at every step),
// pass-through, minimality, the angle stop, tree = flat scan, the cache file, errors, and no heap
// allocation in filter().
//
// RRNN_VIABILITY_CASES=k multiplies the number of random bound sets per configuration (default 1;
// k = 10 takes about ten times as long), RRNN_VIABILITY_SEED changes the seed. A failing case
// prints its bounds, start and input mode so it can be replayed.
#include <gtest/gtest.h>
#include <malloc.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "rrnn/error.hpp"
#include "rrnn/viability.hpp"

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer) || \
    __has_feature(thread_sanitizer)
#define RRNN_VIA_SANITIZED 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define RRNN_VIA_SANITIZED 1
#endif

namespace {

using rrnn::FilterOutcome;
using rrnn::ViabilityBounds;
using rrnn::ViabilityFilter;
using rrnn::ViabilityTable;
constexpr double kInf = std::numeric_limits<double>::infinity();

int env_int(const char* name, int fallback) {
  const char* v = std::getenv(name);
  return v && *v ? std::atoi(v) : fallback;
}
int case_factor() { return std::max(1, env_int("RRNN_VIABILITY_CASES", 1)); }
unsigned seed() { return static_cast<unsigned>(env_int("RRNN_VIABILITY_SEED", 20221)); }

/// Exact zero-order hold of the chain, written out here (not the library's) so the test checks
/// the filter against an independent integrator. θ's increment is formed without θ.
struct Chain {
  int n;
  double h;
  double p[9];
  Chain(int orders, double dt) : n(orders), h(dt) {
    p[0] = 1;
    for (int m = 1; m <= n; ++m) p[m] = p[m - 1] * h / m;
  }
  void step(std::vector<double>& x, double u) const {
    std::vector<double> y(n);
    for (int i = 0; i < n; ++i) {
      double v = p[n - i] * u;
      for (int j = n - 1; j > i; --j) v += p[j - i] * x[j];
      y[i] = x[i] + v;
    }
    x = y;
  }
  /// x_k(τ) for τ in [0, h] under u held.
  double at(const std::vector<double>& x, double u, int k, double tau) const {
    double v = 0, c = 1;
    for (int j = k; j < n; ++j) {
      v += c * x[j];
      c *= tau / (j - k + 1);
    }
    return v + c * u;
  }
};

/// b_k for k = 0..N as a list (b_0 unused), +inf where unbounded.
double bound(const ViabilityBounds& b, int k) { return b.rate(k - 1); }

/// The stated inter-sample excess of order k over its bound: orders N−1 and N are exact between
/// samples (linear, constant); below, |x_k(t) − linear interpolant| <= h²/8·max|x_(k+2)|, and
/// x_(k+2) itself may exceed its bound by its own excess.
std::vector<double> stated_excess(const ViabilityBounds& b) {
  const int n = b.orders;
  std::vector<double> e(n + 1, 0.0);
  for (int k = n - 2; k >= 0; --k) e[k] = b.dt * b.dt / 8 * (bound(b, k + 2) + e[k + 2]);
  return e;
}

ViabilityBounds circle_bounds(int n, double dt) {
  // The paper's circle bounds ±(2, 0.2, 0.1, 0.1, 0.2, 0.2) for orders 0..5, 0.2 above.
  const double b[9] = {2, 0.2, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2};
  ViabilityBounds v;
  v.orders = n;
  v.dt = dt;
  v.angle_lower = -b[0];
  v.angle_upper = b[0];
  v.rate.resize(n);
  for (int k = 1; k <= n; ++k) v.rate(k - 1) = b[k];
  return v;
}

/// b_1 log-uniform in [0.1, 10] rad/s, each further order b_(k+1) = b_k / τ_k with the time
/// constant τ_k log-uniform over [10^-1.5, 10^tau_exp] s: bound ratios of consecutive orders over
/// 3 decades at tau_exp = 1.5. Angle box half-width log-uniform in [0.3, 10]·b_1·1 s around a
/// random centre; sometimes one-sided or absent; sometimes an unbounded order below N.
ViabilityBounds random_bounds(std::mt19937_64& rng, int n, double dt, double tau_exp) {
  std::uniform_real_distribution<double> U(0, 1);
  auto logu = [&](double a, double b) { return std::pow(10.0, a + (b - a) * U(rng)); };
  ViabilityBounds v;
  v.orders = n;
  v.dt = dt;
  v.rate.resize(n);
  v.rate(0) = logu(-1, 1);
  for (int k = 1; k < n; ++k) v.rate(k) = v.rate(k - 1) / logu(-1.5, tau_exp);
  const double half = v.rate(0) * logu(-0.5, 1), centre = U(rng) * 2 - 1;
  v.angle_lower = centre - half;
  v.angle_upper = centre + half;
  const double r = U(rng);
  if (n > 1 && r < 0.15) v.angle_lower = -kInf;                        // one-sided
  if (n > 1 && r > 0.92) v.angle_lower = -kInf, v.angle_upper = kInf;  // no angle box
  if (n > 2 && U(rng) < 0.2) v.rate(1 + static_cast<int>(U(rng) * (n - 2))) = kInf;
  return v;
}

/// A random state of the table's viable set, or the rest state at the box centre.
std::vector<double> random_start(std::mt19937_64& rng, const ViabilityTable& t) {
  const ViabilityBounds& b = t.bounds();
  std::uniform_real_distribution<double> U(-1, 1);
  std::vector<double> x(b.orders, 0.0);
  // Starts within 2 rad of a one-sided angle bound, within ±1 rad without one.
  const bool lf = std::isfinite(b.angle_lower), uf = std::isfinite(b.angle_upper);
  const double lo = lf ? b.angle_lower : uf ? b.angle_upper - 2 : -1;
  const double hi = uf ? b.angle_upper : lo + 2;
  for (int attempt = 0; attempt < 400; ++attempt) {
    x[0] = 0.5 * (lo + hi) + 0.5 * (hi - lo) * U(rng);
    const double shrink = attempt < 200 ? 1.0 : 0.1;
    for (int k = 1; k < b.orders; ++k) {
      const double bk = std::isfinite(b.rate(k - 1)) ? b.rate(k - 1) : t.scale()(k);
      x[k] = shrink * bk * U(rng);
    }
    if (t.contains(x.data())) return x;
  }
  std::fill(x.begin(), x.end(), 0.0);
  x[0] = 0.5 * (lo + hi);
  return x;
}

enum class Drive { BangBang, Random, PushUp, PushDown };
const char* drive_name(Drive d) {
  switch (d) {
    case Drive::BangBang:
      return "bang-bang";
    case Drive::Random:
      return "random";
    case Drive::PushUp:
      return "push-up";
    case Drive::PushDown:
      return "push-down";
  }
  return "?";
}

struct Tally {
  long steps = 0, violations = 0, inter_sample = 0, infeasible = 0, brake = 0, clamped = 0;
  long max_visited = 0;
  double worst_ratio = 0, worst_state = 0, worst_inter = 0, worst_inter_between = 0;
  std::string first_failure;
};

std::string describe(const ViabilityBounds& b, const std::vector<double>& x0, Drive d) {
  std::ostringstream o;
  o.precision(17);
  o << b.to_string() << ", start [";
  for (std::size_t k = 0; k < x0.size(); ++k) o << (k ? ", " : "") << x0[k];
  o << "], drive " << drive_name(d);
  return o.str();
}

/// Runs `steps` filtered steps from x under the drive; counts every sample of every order beyond
/// its bound, every inter-sample excess beyond the stated one, and every step without an
/// admissible input.
void run_case(const std::shared_ptr<const ViabilityTable>& t, const std::vector<double>& x0,
              Drive drive, long steps, std::mt19937_64& rng, Tally& tally) {
  const ViabilityBounds& b = t->bounds();
  const int n = b.orders;
  const double bn = b.rate(n - 1);
  const Chain chain(n, b.dt);
  // With between_samples every order stays within its bound between samples too (up to
  // round-off); without, within the stated excess.
  std::vector<double> excess = stated_excess(b);
  if (t->options().between_samples) {
    for (int k = 0; k < n; ++k) excess[k] = 1e-12 * (k == 0 ? 1 + std::abs(x0[0]) : bound(b, k));
  }
  std::uniform_real_distribution<double> U(-1, 1);
  std::uniform_int_distribution<int> hold(20, 600);
  ViabilityFilter f(t);
  std::vector<double> x = x0;
  if (!f.reset(x.data())) {
    ++tally.infeasible;
    if (tally.first_failure.empty())
      tally.first_failure = "start not viable: " + describe(b, x0, drive);
    return;
  }
  double sign = U(rng) < 0 ? -1 : 1;
  int left = hold(rng);
  auto fail = [&](const std::string& what, long step) {
    if (tally.first_failure.empty())
      tally.first_failure =
          what + " at step " + std::to_string(step) + ": " + describe(b, x0, drive);
  };
  for (long s = 0; s < steps; ++s) {
    if (--left <= 0) sign = -sign, left = hold(rng);
    double nominal = 0;
    switch (drive) {
      case Drive::BangBang:
        nominal = sign * bn;
        break;
      case Drive::Random:
        nominal = 1.5 * bn * U(rng);
        break;
      case Drive::PushUp:
        nominal = 2 * bn;
        break;
      case Drive::PushDown:
        nominal = -2 * bn;
        break;
    }
    double u = 0;
    const FilterOutcome o = f.filter(x.data(), nominal, u);
    ++tally.steps;
    tally.max_visited = std::max(tally.max_visited, f.visited());
    if (o == FilterOutcome::Infeasible) ++tally.infeasible, fail("infeasible", s);
    if (o == FilterOutcome::Brake) ++tally.brake;
    if (o == FilterOutcome::Clamped) ++tally.clamped;
    if (!(std::abs(u) <= bn)) ++tally.violations, fail("input beyond its bound", s);
    tally.worst_ratio = std::max(tally.worst_ratio, std::abs(u) / bn);
    // Inside the step, at a few points.
    for (double frac : {0.25, 0.5, 0.75}) {
      const double tau = frac * b.dt;
      const double th = chain.at(x, u, 0, tau);
      if (th > b.angle_upper + excess[0] || th < b.angle_lower - excess[0])
        ++tally.inter_sample, fail("angle between samples", s);
      for (int k = 1; k < n; ++k) {
        const double bk = bound(b, k);
        if (!std::isfinite(bk)) continue;
        const double v = std::abs(chain.at(x, u, k, tau));
        double& worst =
            t->options().between_samples ? tally.worst_inter_between : tally.worst_inter;
        worst = std::max(worst, (v - bk) / bk);
        if (v > bk + excess[k]) ++tally.inter_sample, fail("order between samples", s);
      }
    }
    chain.step(x, u);
    if (!(x[0] <= b.angle_upper && x[0] >= b.angle_lower)) ++tally.violations, fail("angle", s);
    if (std::isfinite(b.angle_lower) && std::isfinite(b.angle_upper)) {
      const double mid = 0.5 * (b.angle_lower + b.angle_upper);
      tally.worst_state = std::max(tally.worst_state,
                                   std::abs(x[0] - mid) / (0.5 * (b.angle_upper - b.angle_lower)));
    }
    for (int k = 1; k < n; ++k) {
      const double bk = bound(b, k);
      if (!(std::abs(x[k]) <= bk)) ++tally.violations, fail("order " + std::to_string(k), s);
      if (std::isfinite(bk)) tally.worst_state = std::max(tally.worst_state, std::abs(x[k]) / bk);
    }
  }
}

struct Config {
  int orders;
  double dt, tau_exp;
  int sets;  // random bound sets per RRNN_VIABILITY_CASES
  long steps;
};

// Every (N, h) the brief names; bounds of consecutive orders up to 3 decades apart at 10 ms (up
// to 30 s time constants) and up to 2 decades at 1 ms, where such slow chains need 1e5+ rows and
// seconds to build (measured in the benchmark instead).
TEST(Viability, RandomBoundsNeverLeaveTheBounds) {
  const std::vector<Config> configs = {{1, 1e-2, 1.5, 3, 3000}, {2, 1e-2, 1.5, 3, 3000},
                                       {3, 1e-2, 1.5, 3, 3000}, {5, 1e-2, 1.5, 3, 3000},
                                       {8, 1e-2, 0.5, 2, 3000}, {3, 1e-3, 0.5, 2, 4000},
                                       {5, 1e-3, 0.3, 2, 4000}};
  std::mt19937_64 rng(seed());
  const Drive drives[] = {Drive::BangBang, Drive::Random, Drive::PushUp, Drive::PushDown};
  for (const Config& c : configs) {
    Tally tally;
    long cases = 0;
    for (int i = 0; i < c.sets * case_factor(); ++i) {
      const ViabilityBounds b = random_bounds(rng, c.orders, c.dt, c.tau_exp);
      std::shared_ptr<const ViabilityTable> t;
      rrnn::ViabilityOptions options;
      options.between_samples = i % 2 == 0;  // both kinds of sets, alternately
      ASSERT_NO_THROW(t = ViabilityTable::build(b, options)) << b.to_string();
      for (Drive d : drives) {
        run_case(t, random_start(rng, *t), d, c.steps, rng, tally);
        ++cases;
      }
    }
    const std::string where = "N = " + std::to_string(c.orders) + ", h = " + std::to_string(c.dt) +
                              " s, " + std::to_string(cases) + " runs";
    EXPECT_EQ(tally.violations, 0) << where << "; first: " << tally.first_failure;
    EXPECT_EQ(tally.infeasible, 0) << where << "; first: " << tally.first_failure;
    EXPECT_EQ(tally.inter_sample, 0) << where << "; first: " << tally.first_failure;
    // The drives are adversarial: the filter must actually have acted.
    EXPECT_GT(tally.clamped, 0) << where;
    EXPECT_LE(tally.worst_ratio, 1.0) << where;
    // States keep the stated tightening: at most 1 − 1e-6 of a bound, less the row tolerance
    // (1e-12 of a row's terms; 1e-9 once the brake takes over from a state outside by round-off).
    EXPECT_LE(tally.worst_state, 1 - 1e-6 + 1e-9)
        << where << "; excess over 1 - 1e-6: " << tally.worst_state - (1 - 1e-6);
    std::printf(
        "[ viability ] %s: %ld steps, clamped %ld, brakes (budget or round-off) %ld, max "
        "visited %ld, worst state sample 1 - %.3g of its bound, worst inter-sample excess %.3g "
        "of a bound (sample-exact sets), %.3g (between_samples)\n",
        where.c_str(), tally.steps, tally.clamped, tally.brake, tally.max_visited,
        1 - tally.worst_state, tally.worst_inter, tally.worst_inter_between);
  }
}

TEST(Viability, DeepInsideTheNominalPassesBitIdentical) {
  std::mt19937_64 rng(seed() + 1);
  std::uniform_real_distribution<double> U(-1, 1);
  for (int n : {1, 2, 3, 5, 8}) {
    const auto t = ViabilityTable::build(circle_bounds(n, n == 8 ? 1e-2 : 1e-3));
    ViabilityFilter f(t);
    long passed = 0, trials = 0;
    for (int i = 0; i < 300; ++i) {
      // Each set is convex and holds the rest state at the box centre (θ = 0), so a viable
      // state shrunk towards it by 20 is deep inside.
      std::vector<double> x = random_start(rng, *t);
      for (double& v : x) v *= 0.05;
      ASSERT_TRUE(f.reset(x.data())) << "N = " << n;
      // Distinct bit patterns, not round numbers, so "unchanged" means bit-identical.
      const double nominal = 0.05 * t->bounds().rate(n - 1) * U(rng);
      double u = 12345;
      const FilterOutcome o = f.filter(x.data(), nominal, u);
      ++trials;
      EXPECT_EQ(o, FilterOutcome::Passed) << "N = " << n;
      if (o == FilterOutcome::Passed) ++passed;
      EXPECT_EQ(std::memcmp(&u, &nominal, sizeof u), 0) << "N = " << n;
    }
    EXPECT_EQ(passed, trials);
  }
}

// Admissible: some set contains x⁺. Checked with the table's own membership, which the filter
// does not use.
bool admissible(const ViabilityTable& t, const Chain& c, std::vector<double> x, double u) {
  if (!(std::abs(u) <= t.bounds().rate(t.orders() - 1))) return false;
  c.step(x, u);
  return t.contains(x.data());
}

TEST(Viability, ClampedInputIsTheClosestAdmissible) {
  std::mt19937_64 rng(seed() + 2);
  std::uniform_real_distribution<double> U(-1, 1);
  const std::vector<ViabilityBounds> cases = {circle_bounds(3, 1e-2), circle_bounds(5, 1e-3),
                                              circle_bounds(2, 1e-2)};
  for (const ViabilityBounds& b : cases) {
    const auto t = ViabilityTable::build(b);
    const int n = b.orders;
    const double bn = b.rate(n - 1);
    const Chain chain(n, b.dt);
    ViabilityFilter f(t);
    std::vector<double> x(n, 0.0);
    ASSERT_TRUE(f.reset(x.data()));
    int checked = 0;
    for (long s = 0; s < 40000 && checked < 12; ++s) {
      const double nominal = (s / 2500) % 2 ? -2 * bn : 2 * bn;
      double u;
      const FilterOutcome o = f.filter(x.data(), nominal, u);
      if (o == FilterOutcome::Clamped && s % 97 == 0) {
        ++checked;
        EXPECT_TRUE(admissible(*t, chain, x, u)) << b.to_string() << " step " << s;
        // A fine scan of u: no admissible grid value is closer to the nominal.
        const int grid = 4001;
        double closest = INFINITY;
        for (int i = 0; i < grid; ++i) {
          const double v = -bn + 2 * bn * i / (grid - 1);
          if (std::abs(v - nominal) < closest && admissible(*t, chain, x, v))
            closest = std::abs(v - nominal);
        }
        EXPECT_LE(std::abs(u - nominal), closest + 1e-12 * bn) << b.to_string() << " step " << s;
        // And the result is sharp: a little closer to the nominal is not admissible.
        const double closer = u + (nominal > u ? 1 : -1) * 1e-4 * bn;
        EXPECT_FALSE(admissible(*t, chain, x, closer)) << b.to_string() << " step " << s;
      }
      chain.step(x, u);
    }
    EXPECT_GE(checked, 6) << b.to_string();
  }
}

TEST(Viability, FullSpeedTowardsTheAngleBoundStopsInside) {
  for (int n : {1, 2, 3, 5}) {
    const ViabilityBounds b = circle_bounds(n, 1e-3);
    const auto t = ViabilityTable::build(b);
    const Chain chain(n, b.dt);
    ViabilityFilter f(t);
    std::vector<double> x(n, 0.0);
    ASSERT_TRUE(f.reset(x.data()));
    double top_speed = 0, highest = -INFINITY;
    long violations = 0;
    const double bn = b.rate(n - 1);
    for (long s = 0; s < 60000; ++s) {
      double u;
      f.filter(x.data(), 2 * bn, u);
      chain.step(x, u);
      top_speed = std::max(top_speed, n > 1 ? x[1] : u);
      highest = std::max(highest, x[0]);
      if (x[0] > b.angle_upper) ++violations;
      for (int k = 1; k < n; ++k)
        if (std::abs(x[k]) > b.rate(k - 1)) ++violations;
    }
    EXPECT_EQ(violations, 0) << "N = " << n;
    // It really went at full speed, and came to rest at the bound, not short of it: within the
    // G_∞ row's margin plus what the brakes' conservatism leaves (a few mrad here).
    EXPECT_GT(top_speed, 0.95 * b.rate(0)) << "N = " << n;
    EXPECT_LE(highest, b.angle_upper) << "N = " << n;
    EXPECT_GT(highest, b.angle_upper - 0.01 * (b.angle_upper - b.angle_lower)) << "N = " << n;
    for (int k = 1; k < n; ++k) EXPECT_LT(std::abs(x[k]), 1e-3 * b.rate(k - 1)) << "N = " << n;
  }
}

TEST(Viability, TreeSearchEqualsFlatScan) {
  std::mt19937_64 rng(seed() + 3);
  std::uniform_real_distribution<double> U(-1, 1);
  long compared = 0, clamped = 0;
  for (int n : {2, 3, 5}) {
    const ViabilityBounds b = random_bounds(rng, n, 1e-2, 1.0);
    const auto t = ViabilityTable::build(b);
    const Chain chain(n, b.dt);
    ViabilityFilter tree(t), flat(t);
    tree.set_budget(LONG_MAX);  // the budget's brake would be a legitimate difference
    std::vector<double> x = random_start(rng, *t);
    ASSERT_TRUE(tree.reset(x.data()));
    ASSERT_TRUE(flat.reset(x.data()));
    const double bn = b.rate(n - 1);
    for (long s = 0; s < 3000; ++s) {
      const double nominal = (s / 400) % 2 ? 1.5 * bn * U(rng) : ((s / 150) % 2 ? bn : -bn);
      double ut, uf;
      const FilterOutcome ot = tree.filter(x.data(), nominal, ut);
      const FilterOutcome of = flat.filter_flat(x.data(), nominal, uf);
      ++compared;
      if (ot == FilterOutcome::Clamped) ++clamped;
      ASSERT_EQ(ot, of) << b.to_string() << " step " << s;
      // Both compute the same interval end, possibly from a different one of two rows binding
      // at the same u: equal up to the round-off of the interval formula.
      ASSERT_NEAR(ut, uf, 1e-12 * bn) << b.to_string() << " step " << s;
      chain.step(x, ut);
    }
  }
  EXPECT_GT(clamped, compared / 10);
}

// The search prunes a node when its bound keeps every row below it inside [max lo, min hi]; that
// is rigorous only if the bound holds for each row. Checked for every node of every set of
// random tables, at random scaled states and at the sign patterns that maximise each term.
TEST(Viability, NodeBoundsHoldForEveryRowBelow) {
  std::mt19937_64 rng(seed() + 11);
  std::uniform_real_distribution<double> U(-1.5, 1.5);
  long nodes = 0, segments = 0, checks = 0;
  for (auto [n, dt] : {std::pair{2, 1e-2}, {3, 1e-3}, {5, 1e-2}, {5, 1e-3}, {8, 1e-2}}) {
    const auto t = ViabilityTable::build(random_bounds(rng, n, dt, 1.0));
    const int ns = rrnn::detail::walk_node_size(n), rs = rrnn::detail::walk_row_size(n);
    for (int i = 0; i < t->sets(); ++i) {
      const auto& S = t->set(i);
      ASSERT_EQ(S.walk.size(), S.nodes.size() * ns);
      ASSERT_EQ(S.walk_rows.size(), S.lo.size() * rs);
      for (std::size_t r = 0; r < S.lo.size(); ++r) {  // the rows' copy is exact
        for (int k = 0; k < n; ++k) ASSERT_EQ(S.walk_rows[r * rs + k], S.w[r * n + k]);
        ASSERT_EQ(S.walk_rows[r * rs + n], S.lo[r]);
        ASSERT_EQ(S.walk_rows[r * rs + n + 1], S.hi[r]);
      }
      // Rows below each node, from the leaves up (children follow their parent).
      std::vector<std::vector<int>> below(S.nodes.size());
      for (std::size_t id = S.nodes.size(); id-- > 0;) {
        const auto& nd = S.nodes[id];
        if (nd.leaf) {
          for (int r = nd.a; r < nd.a + nd.b; ++r) below[id].push_back(r);
          continue;
        }
        below[id] = below[nd.a];
        if (nd.b >= 0) below[id].insert(below[id].end(), below[nd.b].begin(), below[nd.b].end());
      }
      for (std::size_t id = 0; id < S.nodes.size(); ++id) {
        const double* b = &S.walk[id * ns];
        const double lo = b[1], hi = b[2], tmin = b[3], tmax = b[4];
        const double *c = b + 5, *d = c + n, *rad = d + n;
        ++nodes;
        segments += tmax > tmin;
        std::vector<std::vector<double>> ys;
        for (int q = 0; q < 6; ++q) {
          std::vector<double> y(n);
          for (int k = 0; k < n; ++k) y[k] = U(rng);
          ys.push_back(y);
        }
        for (int sign : {-1, 1}) {  // along ±d, where the segment term is largest
          std::vector<double> y(n);
          for (int k = 0; k < n; ++k) y[k] = 1.5 * sign * (d[k] >= 0 ? 1 : -1);
          ys.push_back(y);
        }
        for (const auto& y : ys) {
          double v = 0, vd = 0, spread = 0, scale = 1;
          for (int k = 0; k < n; ++k) {
            v += c[k] * y[k], vd += d[k] * y[k], spread += rad[k] * std::abs(y[k]);
            scale += std::abs(c[k] * y[k]) + std::abs(d[k] * y[k]) * std::max(-tmin, tmax);
          }
          const double up = v + std::max(tmin * vd, tmax * vd) + spread;
          const double down = v + std::min(tmin * vd, tmax * vd) - spread;
          for (int r : below[id]) {
            double w = 0;
            for (int k = 0; k < n; ++k) w += S.w[static_cast<std::size_t>(r) * n + k] * y[k];
            ++checks;
            // 1e-14 of the terms: the round-off of the two sums, far below the rows' 1e-12.
            ASSERT_LE(w, up + 1e-14 * scale) << "set " << i << " node " << id << " row " << r;
            ASSERT_GE(w, down - 1e-14 * scale) << "set " << i << " node " << id << " row " << r;
            ASSERT_LE(S.lo[r], lo);  // [max lo, min hi] lies inside every row's interval
            ASSERT_GE(S.hi[r], hi);
          }
        }
      }
    }
  }
  std::printf("[ viability ] node bounds: %ld nodes (%ld with a segment), %ld row checks\n", nodes,
              segments, checks);
  EXPECT_GT(segments, nodes / 2);  // the segment bound is the one in use, not the box fallback
}

std::string temp_path(const std::string& name) {
  return testing::TempDir() + "/rrnn_viability_" + name + ".bin";
}

TEST(Viability, SaveLoadRoundTripAndWrongKeyRefused) {
  const ViabilityBounds b = circle_bounds(5, 1e-2);
  const auto t = ViabilityTable::build(b);
  const std::string path = temp_path("roundtrip");
  t->save(path);
  EXPECT_EQ(ViabilityTable::key_for(b), t->key());
  const auto back = ViabilityTable::load(path, t->key());
  ASSERT_EQ(back->sets(), t->sets());
  EXPECT_EQ(back->key(), t->key());
  EXPECT_EQ(back->bytes(), t->bytes());
  for (int i = 0; i < t->sets(); ++i) {
    EXPECT_EQ(back->set(i).w, t->set(i).w);
    EXPECT_EQ(back->set(i).lo, t->set(i).lo);
    EXPECT_EQ(back->set(i).hi, t->set(i).hi);
    EXPECT_EQ(back->set(i).box, t->set(i).box);
    EXPECT_EQ(back->set(i).gain, t->set(i).gain);
    EXPECT_TRUE(back->set(i).walk == t->set(i).walk);  // derived on load exactly as on build
    EXPECT_TRUE(back->set(i).walk_rows == t->set(i).walk_rows);
  }
  // Same answers along a driven run.
  ViabilityFilter fa(t), fb(back);
  std::vector<double> x(5, 0.0);
  const Chain chain(5, b.dt);
  fa.reset(x.data());
  fb.reset(x.data());
  for (long s = 0; s < 2000; ++s) {
    double ua, ub;
    const double nominal = (s / 300) % 2 ? 0.2 : -0.2;
    EXPECT_EQ(fa.filter(x.data(), nominal, ua), fb.filter(x.data(), nominal, ub));
    ASSERT_EQ(ua, ub);
    chain.step(x, ua);
  }
  // Another step size, another key: refused with both keys in the message.
  ViabilityBounds other = b;
  other.dt = 2e-2;
  const std::uint64_t other_key = ViabilityTable::key_for(other);
  EXPECT_NE(other_key, t->key());
  try {
    ViabilityTable::load(path, other_key);
    ADD_FAILURE() << "a table with another key was accepted";
  } catch (const rrnn::Error& e) {
    EXPECT_NE(std::string(e.what()).find("key"), std::string::npos) << e.what();
  }
  // Construction parameters are in the key too.
  rrnn::ViabilityOptions o;
  o.position_margin = 2e-4;
  EXPECT_NE(ViabilityTable::key_for(b, o), t->key());
  // A truncated or foreign file is refused.
  {
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream cut(temp_path("cut"), std::ios::binary);
    cut.write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 2));
    std::string flipped = bytes;
    flipped[bytes.size() / 2] ^= 0x55;
    std::ofstream(temp_path("flip"), std::ios::binary)
        .write(flipped.data(), static_cast<std::streamsize>(flipped.size()));
  }
  EXPECT_THROW(ViabilityTable::load(temp_path("cut"), t->key()), rrnn::Error);
  EXPECT_THROW(ViabilityTable::load(temp_path("flip"), t->key()), rrnn::Error);
  std::ofstream(temp_path("foreign")) << "not a table";
  EXPECT_THROW(ViabilityTable::load(temp_path("foreign"), t->key()), rrnn::Error);
  EXPECT_THROW(ViabilityTable::load(temp_path("missing-file"), t->key()), rrnn::Error);
}

TEST(Viability, BuildReportsProgressUpToOne) {
  std::vector<double> seen;
  ViabilityTable::build(circle_bounds(3, 1e-2), {}, [&](double f) { seen.push_back(f); });
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_GE(seen.front(), 0.0);
  EXPECT_DOUBLE_EQ(seen.back(), 1.0);
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const rrnn::Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(Viability, BadBoundsAreRefusedNamingOrderValueAndBound) {
  ViabilityBounds b = circle_bounds(3, 1e-3);
  auto with = [&](auto edit) {
    ViabilityBounds c = b;
    edit(c);
    return error_of([&] { ViabilityTable::build(c); });
  };
  EXPECT_NE(with([](ViabilityBounds& c) { c.orders = 9; }).find("orders must be 1..8, got 9"),
            std::string::npos);
  EXPECT_NE(with([](ViabilityBounds& c) { c.dt = 0; }).find("dt must be finite and > 0 s, got 0"),
            std::string::npos);
  EXPECT_NE(with([](ViabilityBounds& c) { c.rate.resize(2); }).find("3 entries, got 2"),
            std::string::npos);
  const std::string neg = with([](ViabilityBounds& c) { c.rate(1) = -0.5; });
  EXPECT_NE(neg.find("order 2 (acceleration, rad/s^2) bound -0.5 must be > 0"), std::string::npos)
      << neg;
  const std::string top = with([](ViabilityBounds& c) { c.rate(2) = kInf; });
  EXPECT_NE(top.find("order 3 (jerk, rad/s^3) bound must be finite"), std::string::npos) << top;
  const std::string box = with([](ViabilityBounds& c) { c.angle_lower = 3; });
  EXPECT_NE(box.find("bounds [3, 2] must satisfy lower < upper"), std::string::npos) << box;
  // Asymmetric limits: the box of an order must contain 0; the joint is named from 1.
  rrnn::Limits limits = rrnn::Limits::symmetric(7, {2, 0.2, 0.1, 0.1});
  limits.lower[2](3) = 0.01;
  const std::string asym = error_of([&] { ViabilityBounds::from_limits(limits, 3, 1e-3); });
  EXPECT_NE(asym.find("joint 4 order 2 (acceleration, rad/s^2): the box [0.01, 0.1]"),
            std::string::npos)
      << asym;
  // From asymmetric limits the conservative symmetric box is taken.
  limits.lower[2](3) = -0.05;
  const ViabilityBounds from = ViabilityBounds::from_limits(limits, 3, 1e-3);
  EXPECT_EQ(from.rate(1), 0.05);
  EXPECT_EQ(from.rate(0), 0.2);
}

TEST(Viability, StartOutsideTheViableSetIsRefusedWithItsReason) {
  const auto t = ViabilityTable::build(circle_bounds(3, 1e-2));
  std::vector<double> fast = {0.0, 0.25, 0.0};
  const std::string a = error_of([&] { t->require_viable(fast.data(), 2); });
  EXPECT_NE(a.find("joint 3 order 1 (velocity) value 0.25 rad/s exceeds its bound 0.2 rad/s"),
            std::string::npos)
      << a;
  // Inside every bound, but too fast too close to the angle bound to stop before it.
  std::vector<double> late = {1.99, 0.19, 0.0};
  EXPECT_FALSE(t->contains(late.data()));
  const std::string b = error_of([&] { t->require_viable(late.data(), 0); });
  EXPECT_NE(b.find("joint 1 state [1.99, 0.19, 0]"), std::string::npos) << b;
  EXPECT_NE(b.find("not viable"), std::string::npos) << b;
  EXPECT_NE(b.find("bound"), std::string::npos) << b;
  ViabilityFilter f(t);
  EXPECT_FALSE(f.reset(late.data()));
  std::vector<double> rest = {1.0, 0.0, 0.0};
  EXPECT_NO_THROW(t->require_viable(rest.data(), 0));
  EXPECT_TRUE(f.reset(rest.data()));
}

TEST(Viability, TablesAreSharedBetweenJoints) {
  const auto t = ViabilityTable::build(circle_bounds(5, 1e-2));
  std::vector<ViabilityFilter> joints(7, ViabilityFilter(t));
  EXPECT_EQ(t.use_count(), 8);
  EXPECT_GT(t->bytes(), 0u);
  EXPECT_EQ(t->sets(), 3);
}

// ---- no heap allocation in filter() -----------------------------------------------------------
//
// test_realtime.cpp already replaces the global allocation functions for the whole binary, so
// this file cannot replace them again. It watches glibc's own accounting instead: mallinfo2()
// reports the bytes in use (uordblks) and counts blocks in glibc's per-thread cache (tcache) as
// in use. A block taken from a non-empty cache and returned to it would be invisible, so the probe
// first empties the cache of each of its 64 size classes (request sizes 24..1032 bytes) and
// disables the fast bins: from then on an allocation up to 1032 bytes comes from the arena and,
// even when freed again, stays counted in the cache. Emptying needs care: taking a block from a
// small bin refills the cache with that bin's other blocks, so the probe holds blocks of a class
// until one allocation grows the count by exactly its own size (neither from the cache nor
// refilling it). Larger blocks that are freed again are not seen (the canaries show what is).
#if defined(__GLIBC__) && !defined(RRNN_VIA_SANITIZED)
void* volatile g_sink = nullptr;

class HeapProbe {
 public:
  HeapProbe() {
    mallopt(M_MXFAST, 0);
    held_.reserve(64 * 4096);
    for (int c = 0; c < 64; ++c) {
      for (int i = 0; i < 4096; ++i) {
        const std::size_t before = mallinfo2().uordblks;
        void* p = std::malloc(24 + 16 * c);
        held_.push_back(p);
        const std::size_t grew = mallinfo2().uordblks - before;
        if (grew == malloc_usable_size(p) + sizeof(std::size_t)) break;
      }
    }
    before_ = mallinfo2().uordblks;
  }
  ~HeapProbe() {
    for (void* p : held_) std::free(p);
    mallopt(M_MXFAST, 64 * sizeof(std::size_t) / 4);  // glibc's default, for the other tests
  }
  HeapProbe(const HeapProbe&) = delete;
  HeapProbe& operator=(const HeapProbe&) = delete;
  long grown() const { return static_cast<long>(mallinfo2().uordblks) - long(before_); }

 private:
  std::vector<void*> held_;
  std::size_t before_ = 0;
};

TEST(Viability, HeapProbeSeesSmallAllocations) {
  {
    HeapProbe probe;
    double* p = new double[4];
    g_sink = p;  // escapes, so the new/delete pair cannot be elided
    delete[] p;
    EXPECT_GT(probe.grown(), 0) << "new[] of 32 bytes";
  }
  {
    HeapProbe probe;
    {
      std::vector<double> v(100, 1.0);
      g_sink = v.data();
    }
    EXPECT_GT(probe.grown(), 0) << "a vector of 800 bytes";
  }
  {
    HeapProbe probe;
    {
      Eigen::VectorXd v = Eigen::VectorXd::Ones(8);
      g_sink = v.data();
    }
    EXPECT_GT(probe.grown(), 0) << "an Eigen::VectorXd of 8";
  }
}

TEST(Viability, FilterDoesNotAllocate) {
  for (int n : {1, 3, 5}) {
    const ViabilityBounds b = circle_bounds(n, 1e-2);
    const auto t = ViabilityTable::build(b);
    const Chain chain(n, b.dt);
    ViabilityFilter f(t);
    double x[8] = {0};
    ASSERT_TRUE(f.reset(x));
    // The chain step below writes into a fixed array, so only filter() can allocate.
    long outcomes[4] = {0, 0, 0, 0};
    long grown;
    {
      HeapProbe probe;
      for (long s = 0; s < 3000; ++s) {
        double u;
        const double bn = b.rate(n - 1);
        const double nominal = (s / 400) % 2 ? 2 * bn : (s / 200) % 2 ? -2 * bn : 1e-3 * bn;
        ++outcomes[static_cast<int>(f.filter(x, nominal, u))];
        double y[8];
        for (int i = 0; i < n; ++i) {
          double v = chain.p[n - i] * u;
          for (int j = n - 1; j > i; --j) v += chain.p[j - i] * x[j];
          y[i] = x[i] + v;
        }
        std::copy(y, y + n, x);
      }
      grown = probe.grown();
    }
    EXPECT_EQ(grown, 0) << "N = " << n;
    EXPECT_GT(outcomes[static_cast<int>(FilterOutcome::Clamped)], 0) << "N = " << n;
    EXPECT_GT(outcomes[static_cast<int>(FilterOutcome::Passed)], 0) << "N = " << n;
  }
}
#endif

// ---- outcome counts ---------------------------------------------------------------------------

TEST(Viability, CountsTallyEveryOutcomeOfFilter) {
  const ViabilityBounds b = circle_bounds(5, 1e-2);
  const auto t = ViabilityTable::build(b);
  const Chain chain(5, b.dt);
  ViabilityFilter f(t);
  std::vector<double> x(5, 0.0);
  ASSERT_TRUE(f.reset(x.data()));
  long seen[4] = {0, 0, 0, 0};
  const double bn = b.rate(4);
  for (long s = 0; s < 3000; ++s) {
    double u;
    const double nominal = (s / 400) % 2 ? 2 * bn : (s / 200) % 2 ? -2 * bn : 1e-3 * bn;
    ++seen[static_cast<int>(f.filter(x.data(), nominal, u))];
    chain.step(x, u);
  }
  double u;
  f.filter_flat(x.data(), 0.0, u);  // the reference scan is not counted
  const rrnn::FilterCounts& c = f.counts();
  EXPECT_EQ(c.passed, static_cast<std::uint64_t>(seen[0]));
  EXPECT_EQ(c.clamped, static_cast<std::uint64_t>(seen[1]));
  EXPECT_EQ(c.brake, static_cast<std::uint64_t>(seen[2]));
  EXPECT_EQ(c.infeasible, 0u);
  EXPECT_EQ(c.calls(), 3000u);
  EXPECT_GT(c.clamped, 0u);
  EXPECT_GT(c.passed, 0u);
  // A state outside every set is counted as infeasible.
  std::vector<double> out = {0.0, 0.2 * 0.999, 0.1 * 0.999, 0.0, 0.0};
  ASSERT_FALSE(t->contains(out.data()));
  EXPECT_EQ(f.filter(out.data(), 0.0, u), FilterOutcome::Infeasible);
  EXPECT_EQ(f.counts().infeasible, 1u);
  f.reset_counts();
  EXPECT_EQ(f.counts().calls(), 0u);
}

// ---- the table cache ------------------------------------------------------------------------

/// Sets or unsets an environment variable for one scope.
class EnvVar {
 public:
  EnvVar(const char* name, const char* value) : name_(name) {
    if (const char* old = std::getenv(name)) had_ = true, old_ = old;
    if (value)
      setenv(name, value, 1);
    else
      unsetenv(name);
  }
  ~EnvVar() {
    if (had_)
      setenv(name_, old_.c_str(), 1);
    else
      unsetenv(name_);
  }

 private:
  const char* name_;
  bool had_ = false;
  std::string old_;
};

// Every scratch directory fresh_dir made, removed when the test program ends (they are per pid,
// so runs would otherwise leave one set each behind in the temporary directory).
std::vector<std::string>& scratch_dirs() {
  static std::vector<std::string> dirs;
  return dirs;
}

class RemoveScratchDirs : public testing::Environment {
 public:
  void TearDown() override {
    for (const std::string& d : scratch_dirs()) {
      const std::string cmd = "rm -rf '" + d + "'";
      EXPECT_EQ(std::system(cmd.c_str()), 0) << d;
    }
  }
};
testing::Environment* const kRemoveScratchDirs =
    testing::AddGlobalTestEnvironment(new RemoveScratchDirs);

std::string fresh_dir(const std::string& name) {
  const std::string d = testing::TempDir() + "/rrnn_cache_" + name + "_" +
                        std::to_string(static_cast<long>(getpid()));
  std::string cmd = "rm -rf '" + d + "'";
  EXPECT_EQ(std::system(cmd.c_str()), 0);
  scratch_dirs().push_back(d);
  return d;
}

void expect_same_table(const ViabilityTable& a, const ViabilityTable& b) {
  EXPECT_EQ(a.key(), b.key());
  ASSERT_EQ(a.sets(), b.sets());
  for (int i = 0; i < a.sets(); ++i) {
    EXPECT_EQ(a.set(i).w, b.set(i).w);
    EXPECT_EQ(a.set(i).lo, b.set(i).lo);
    EXPECT_EQ(a.set(i).hi, b.set(i).hi);
    EXPECT_EQ(a.set(i).box, b.set(i).box);
    EXPECT_EQ(a.set(i).next, b.set(i).next);
    EXPECT_EQ(a.set(i).gain, b.set(i).gain);
  }
}

bool file_exists(const std::string& path) { return std::ifstream(path).good(); }

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc)
      .write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(ViabilityCache, DirectoryFromTheEnvironment) {
  {
    EnvVar a("RRNN_CACHE_DIR", "/somewhere/tables"), b("XDG_CACHE_HOME", "/xdg");
    EXPECT_EQ(rrnn::viability_cache_dir(), "/somewhere/tables");
    EXPECT_EQ(rrnn::viability_cache_file(0xabcull),
              "/somewhere/tables/viability-0000000000000abc.bin");
  }
  {
    EnvVar a("RRNN_CACHE_DIR", nullptr), b("XDG_CACHE_HOME", "/xdg");
    EXPECT_EQ(rrnn::viability_cache_dir(), "/xdg/rrnn");
  }
  {
    EnvVar a("RRNN_CACHE_DIR", nullptr), b("XDG_CACHE_HOME", nullptr), c("HOME", "/tmp/fake-home");
    EXPECT_EQ(rrnn::viability_cache_dir(), "/tmp/fake-home/.cache/rrnn");
  }
  {
    EnvVar a("RRNN_CACHE_DIR", ""), b("XDG_CACHE_HOME", "/xdg");
    EXPECT_EQ(rrnn::viability_cache_dir(), "");  // set but empty: disabled
    EXPECT_EQ(rrnn::viability_cache_file(1), "");
  }
}

TEST(ViabilityCache, SecondRequestInTheProcessIsTheSameTable) {
  EnvVar off("RRNN_CACHE_DIR", "");
  rrnn::viability_forget_tables();
  rrnn::TableSource src;
  const auto a = rrnn::viability_table(circle_bounds(5, 1e-2), {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  const auto b = rrnn::viability_table(circle_bounds(5, 1e-2), {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Memory);
  EXPECT_EQ(a.get(), b.get());
  // Other bounds, other options: another table.
  rrnn::ViabilityOptions o;
  o.position_margin = 2e-3;
  const auto c = rrnn::viability_table(circle_bounds(5, 1e-2), o, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  EXPECT_NE(c.get(), a.get());
  EXPECT_TRUE(c->made_from(circle_bounds(5, 1e-2), o));
  EXPECT_FALSE(c->made_from(circle_bounds(5, 1e-2), {}));
  // Forgotten: built again, although `a` is still alive here.
  rrnn::viability_forget_tables();
  const auto d = rrnn::viability_table(circle_bounds(5, 1e-2), {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  expect_same_table(*a, *d);
}

TEST(ViabilityCache, StoredOnDiskAndLoadedBack) {
  const std::string dir = fresh_dir("disk");
  EnvVar on("RRNN_CACHE_DIR", dir.c_str());
  rrnn::viability_forget_tables();
  const ViabilityBounds b = circle_bounds(5, 1e-2);
  rrnn::TableSource src;
  const auto built = rrnn::viability_table(b, {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  const std::string file = rrnn::viability_cache_file(built->key());
  EXPECT_TRUE(file_exists(file)) << file;
  rrnn::viability_forget_tables();
  std::vector<double> seen;
  const auto loaded = rrnn::viability_table(
      b, {}, [&](double f) { seen.push_back(f); }, &src);
  EXPECT_EQ(src, rrnn::TableSource::Disk);
  EXPECT_TRUE(seen.empty()) << "progress is reported only while building";
  EXPECT_NE(loaded.get(), built.get());
  expect_same_table(*built, *loaded);
  EXPECT_TRUE(loaded->made_from(b, {}));
  // And a second process finds it on disk too.
  const std::string probe = "test -s '" + file + "'";
  EXPECT_EQ(std::system(probe.c_str()), 0);
  // No temporary file is left next to it.
  const std::string temps = "ls -a '" + dir + "' | grep -q tmp";
  EXPECT_NE(std::system(temps.c_str()), 0);
}

TEST(ViabilityCache, DamagedOrForeignFileIsRebuiltAndReplaced) {
  const std::string dir = fresh_dir("damaged");
  EnvVar on("RRNN_CACHE_DIR", dir.c_str());
  rrnn::viability_forget_tables();
  const ViabilityBounds b = circle_bounds(5, 1e-2);
  rrnn::TableSource src;
  const auto reference = rrnn::viability_table(b, {}, {}, &src);
  ASSERT_EQ(src, rrnn::TableSource::Built);
  const std::string file = rrnn::viability_cache_file(reference->key());
  const std::string good = read_bytes(file);
  ASSERT_GT(good.size(), 1000u);
  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x20;
  // Another table's file under this key's name (what a hash collision or a copied file gives).
  ViabilityBounds other = b;
  other.dt = 2e-2;
  const auto foreign = ViabilityTable::build(other);
  const std::string foreign_path = dir + "/foreign.bin";
  foreign->save(foreign_path);
  const std::vector<std::pair<std::string, std::string>> damages = {
      {"one bit flipped", flipped},
      {"truncated", good.substr(0, good.size() / 3)},
      {"empty", ""},
      {"not a table", "hello"},
      {"another table's file", read_bytes(foreign_path)},
  };
  for (const auto& [what, bytes] : damages) {
    write_bytes(file, bytes);
    rrnn::viability_forget_tables();
    const auto t = rrnn::viability_table(b, {}, {}, &src);
    EXPECT_EQ(src, rrnn::TableSource::Built) << what;
    EXPECT_TRUE(t->made_from(b, {})) << what;
    expect_same_table(*reference, *t);
    // The rebuilt table replaced the bad file.
    EXPECT_EQ(read_bytes(file), good) << what;
    rrnn::viability_forget_tables();
    rrnn::viability_table(b, {}, {}, &src);
    EXPECT_EQ(src, rrnn::TableSource::Disk) << what;
  }
}

TEST(ViabilityCache, UnwritableDirectoryStillGivesTheTable) {
  // A directory below a regular file cannot be created, not even by root.
  const std::string base = fresh_dir("unwritable");
  ASSERT_EQ(std::system(("mkdir -p '" + base + "'").c_str()), 0);
  write_bytes(base + "/file", "x");
  const std::string dir = base + "/file/rrnn";
  EnvVar on("RRNN_CACHE_DIR", dir.c_str());
  rrnn::viability_forget_tables();
  const ViabilityBounds b = circle_bounds(3, 1e-2);
  rrnn::TableSource src;
  std::shared_ptr<const ViabilityTable> t;
  EXPECT_NO_THROW(t = rrnn::viability_table(b, {}, {}, &src));
  ASSERT_TRUE(t);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  expect_same_table(*ViabilityTable::build(b), *t);
  rrnn::viability_forget_tables();
  rrnn::viability_table(b, {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);  // nothing could be stored
}

TEST(ViabilityCache, UnusableDirectoryIsReportedOnceAndNeverThrows) {
  // Two folders the cache cannot use: one below a regular file (ENOTDIR, which even root meets)
  // and one inside a folder without permissions (EACCES; root ignores modes, so that part runs in
  // a child process as the user nobody). Each child is a fresh process: its first problem is its
  // one warning, and later calls, which still get their table, take nothing more.
  const std::string base = fresh_dir("unusable");
  ASSERT_EQ(std::system(("mkdir -p '" + base + "/locked'").c_str()), 0);
  write_bytes(base + "/file", "x");
  ASSERT_EQ(chmod(base.c_str(), 0755), 0);
  ASSERT_EQ(chmod((base + "/locked").c_str(), 0), 0);
  struct Case {
    std::string dir;
    bool as_nobody;
  };
  for (const Case& c : {Case{base + "/file/rrnn", false}, Case{base + "/locked/rrnn", true}}) {
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      int code = 0;
      if (c.as_nobody && geteuid() == 0 && (setgid(65534) != 0 || setuid(65534) != 0)) _exit(90);
      setenv("RRNN_CACHE_DIR", c.dir.c_str(), 1);
      rrnn::viability_forget_tables();
      const ViabilityBounds b = circle_bounds(3, 1e-2);
      try {
        rrnn::TableSource src;
        const auto t = rrnn::viability_table(b, {}, {}, &src);
        if (!t || src != rrnn::TableSource::Built) code |= 1;
        const std::string warning = rrnn::viability_cache_take_warning();
        if (warning.find("viability cache '" + c.dir + "' is not usable") != 0) code |= 2;
        if (warning.find("RRNN_CACHE_DIR") == std::string::npos) code |= 4;
        rrnn::viability_forget_tables();
        const auto again = rrnn::viability_table(b, {}, {}, &src);
        if (!again || src != rrnn::TableSource::Built) code |= 8;
        if (!rrnn::viability_cache_take_warning().empty()) code |= 16;  // at most one
      } catch (...) {
        code |= 32;
      }
      _exit(code);
    }
    int status = 0;
    ASSERT_EQ(waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFEXITED(status)) << c.dir;
    EXPECT_EQ(WEXITSTATUS(status), 0)
        << c.dir << ": 1 no table, 2/4 no warning naming the folder and RRNN_CACHE_DIR, 8 no "
        << "table the second time, 16 a second warning, 32 an exception, 90 setuid failed";
  }
  chmod((base + "/locked").c_str(), 0755);
}

TEST(ViabilityCache, SizeBudgetFromTheEnvironment) {
  {
    EnvVar a("RRNN_CACHE_MAX_MB", nullptr);
    EXPECT_EQ(rrnn::viability_cache_max_bytes(), std::uintmax_t(2048) << 20);
  }
  {
    EnvVar a("RRNN_CACHE_MAX_MB", "0.5");
    EXPECT_EQ(rrnn::viability_cache_max_bytes(), std::uintmax_t(1) << 19);
  }
  {
    EnvVar a("RRNN_CACHE_MAX_MB", "0");
    EXPECT_EQ(rrnn::viability_cache_max_bytes(), 0u);
  }
  for (const char* bad : {"-1", "lots", "12abc", "nan", "inf", ""}) {
    EnvVar a("RRNN_CACHE_MAX_MB", bad);
    EXPECT_EQ(rrnn::viability_cache_max_bytes(), std::uintmax_t(2048) << 20) << bad;
  }
}

TEST(ViabilityCache, LeastRecentlyUsedFilesArePrunedToTheBudget) {
  namespace fs = std::filesystem;
  const std::string dir = fresh_dir("prune");
  EnvVar on("RRNN_CACHE_DIR", dir.c_str());
  EnvVar budget("RRNN_CACHE_MAX_MB", nullptr);  // the default: nothing pruned below
  rrnn::viability_forget_tables();
  rrnn::TableSource src;
  const ViabilityBounds a = circle_bounds(3, 1e-2), b = circle_bounds(3, 2e-2),
                        c = circle_bounds(3, 5e-3);
  const std::string fa = rrnn::viability_cache_file(ViabilityTable::key_for(a)),
                    fb = rrnn::viability_cache_file(ViabilityTable::key_for(b)),
                    fc = rrnn::viability_cache_file(ViabilityTable::key_for(c));
  rrnn::viability_table(a, {}, {}, &src);
  rrnn::viability_table(b, {}, {}, &src);
  ASSERT_TRUE(file_exists(fa) && file_exists(fb));
  // A stale temporary of a killed writer, and one being written now.
  const std::string stale = fa + ".tmp-999999-0", fresh = fb + ".tmp-999999-1";
  write_bytes(stale, "half a table");
  write_bytes(fresh, "half a table");
  const auto now = fs::file_time_type::clock::now();
  fs::last_write_time(stale, now - std::chrono::hours(2));
  // a is older than b on disk, but a disk hit on a makes it the most recently used.
  fs::last_write_time(fa, now - std::chrono::hours(3));
  fs::last_write_time(fb, now - std::chrono::hours(2));
  rrnn::viability_forget_tables();
  rrnn::viability_table(a, {}, {}, &src);
  ASSERT_EQ(src, rrnn::TableSource::Disk);
  EXPECT_GT(fs::last_write_time(fa), fs::last_write_time(fb));
  // Room for a and c exactly: storing c evicts b, the least recently used.
  const std::string probe = dir + "-probe.bin";
  ViabilityTable::build(c)->save(probe);
  char budget_text[64];
  std::snprintf(budget_text, sizeof budget_text, "%.17g",
                static_cast<double>(fs::file_size(fa) + fs::file_size(probe)) / 1048576.0);
  fs::remove(probe);
  EnvVar small("RRNN_CACHE_MAX_MB", budget_text);
  rrnn::viability_table(c, {}, {}, &src);
  ASSERT_EQ(src, rrnn::TableSource::Built);
  EXPECT_TRUE(file_exists(fc)) << "the table just stored is never pruned";
  EXPECT_TRUE(file_exists(fa));
  EXPECT_FALSE(file_exists(fb));
  EXPECT_FALSE(file_exists(stale));
  EXPECT_TRUE(file_exists(fresh)) << "a temporary younger than an hour may be in use";
  // A budget of 0 keeps only the newest file.
  EnvVar none("RRNN_CACHE_MAX_MB", "0");
  rrnn::viability_forget_tables();
  rrnn::viability_table(b, {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  EXPECT_TRUE(file_exists(fb));
  EXPECT_FALSE(file_exists(fa));
  EXPECT_FALSE(file_exists(fc));
}

TEST(ViabilityCache, ProgressExceptionStopsTheBuildAndCachesNothing) {
  const std::string dir = fresh_dir("cancel");
  EnvVar on("RRNN_CACHE_DIR", dir.c_str());
  rrnn::viability_forget_tables();
  const ViabilityBounds b = circle_bounds(5, 1e-2);
  struct Cancelled {};
  int calls = 0;
  EXPECT_THROW(rrnn::viability_table(b, {},
                                     [&](double) {
                                       if (++calls == 3) throw Cancelled{};
                                     }),
               Cancelled);
  EXPECT_EQ(calls, 3);
  EXPECT_FALSE(file_exists(rrnn::viability_cache_file(ViabilityTable::key_for(b))));
  rrnn::TableSource src;
  rrnn::viability_table(b, {}, {}, &src);
  EXPECT_EQ(src, rrnn::TableSource::Built);
  // Invalid bounds are refused as by build().
  ViabilityBounds bad = b;
  bad.rate(2) = -1;
  EXPECT_THROW(rrnn::viability_table(bad), rrnn::Error);
}

}  // namespace
