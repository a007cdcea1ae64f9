// The online part of the viability filter: every row of a set is affine in the scalar u, so the
// admissible u of a set is an interval, found by clamping the nominal and moving it onto each row
// that the tree search reports violated; the union over the sets gives the closest admissible u.
#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstring>
#include <limits>
#include <vector>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/viability.hpp"

namespace rrnn {

using detail::fmt;

namespace {

using Set = ViabilityTable::Set;

inline double dot(const double* w, const double* y, int n) {
  double v = 0;
  for (int k = 0; k < n; ++k) v += w[k] * y[k];
  return v;
}

// Rows are tightened by 1e-6 of their bound. A row counts as violated only beyond `rel` times the
// size of its own terms Σ|w_k ŷ_k| (the scale of the round-off in w·ŷ and in the caller's x⁺),
// so that a u placed exactly on a row by the interval formula is not rejected for its last bits.
constexpr double kRowTolerance = 1e-12;
// A state outside its set by less than this (same measure) is there by round-off only.
constexpr double kRoundoffTolerance = 1e-9;

// r: a row record [w (n), lo, hi].
inline bool row_violated(const double* r, const double* y, int n, double rel) {
  double v = 0, size = 1;
  for (int k = 0; k < n; ++k) {
    const double t = r[k] * y[k];
    v += t;
    size += std::abs(t);
  }
  const double tol = rel * size;
  return !(v <= r[n + 1] + tol && v >= r[n] - tol);
}

// Depth-first search for a violated row: a node whose box bound |(w − c)·ŷ| <= Σ r_k|ŷ_k| keeps
// every row below it inside [max lo, min hi] is skipped. Nodes are in preorder, so the search is
// stackless: skip to the node after the subtree, or step to the next node (the first child). The
// violated row; −1: none; −2: budget spent.
struct WalkMeta {
  std::int32_t a, rows;  // Set::walk: inner node: next and 0; leaf: its first row and count
};
inline WalkMeta walk_meta(const double* record) {
  WalkMeta m;
  std::memcpy(&m, record, sizeof m);
  return m;
}

int tree_violated(const Set& S, int n, const double* y, double rel, long& visited, long budget) {
  const double* walk = S.walk.data();
  const int node_size = detail::walk_node_size(n), row_size = detail::walk_row_size(n);
  const int count = static_cast<int>(S.nodes.size());
  for (int id = 0; id < count;) {
    if (++visited > budget) return -2;
    const double* b = walk + static_cast<std::size_t>(id) * node_size;
    const WalkMeta m = walk_meta(b);
    double v = 0, vd = 0, spread = 0;
    for (int k = 0; k < n; ++k) {
      v += b[5 + k] * y[k];
      vd += b[5 + n + k] * y[k];
      spread += b[5 + 2 * n + k] * std::abs(y[k]);
    }
    const double up = std::max(b[3] * vd, b[4] * vd), down = std::min(b[3] * vd, b[4] * vd);
    if (v + up + spread <= b[2] && v + down - spread >= b[1]) {
      id = m.rows ? id + 1 : m.a;
      continue;
    }
    if (m.rows == 0) {
      ++id;
      continue;
    }
    const double* r = S.walk_rows.data() + static_cast<std::size_t>(m.a) * row_size;
    for (int i = 0; i < m.rows; ++i, r += row_size) {
      ++visited;
      if (row_violated(r, y, n, rel)) return m.a + i;
    }
    ++id;
  }
  return -1;
}

void scaled_state(const ViabilityTable& T, const double* x, double* y) {
  const int n = T.orders();
  y[0] = (x[0] - T.offset()) / T.scale()(0);
  for (int k = 1; k < n; ++k) y[k] = x[k] / T.scale()(k);
}

}  // namespace

// ---- membership (throwing API side, may allocate) ---------------------------------------------

int ViabilityTable::set_containing(const double* x) const {
  const int n = bounds_.orders;
  for (int k = 0; k < n; ++k)
    if (!std::isfinite(x[k])) return -1;
  if (sets_.empty()) {
    // Trivial tables: only the angle box (N = 1) or nothing below order N.
    return x[0] >= bounds_.angle_lower && x[0] <= bounds_.angle_upper ? 0 : -1;
  }
  double y[8];
  scaled_state(*this, x, y);
  for (int i = 0; i < sets(); ++i) {
    long visited = 0;
    if (tree_violated(sets_[i], n, y, kRowTolerance, visited, LONG_MAX) == -1) return i;
  }
  return -1;
}

bool ViabilityTable::contains(const double* x) const { return set_containing(x) >= 0; }

bool ViabilityTable::contains(const Eigen::VectorXd& x) const {
  if (x.size() != bounds_.orders)
    throw Error("viability: a state needs " + std::to_string(bounds_.orders) + " entries, got " +
                std::to_string(x.size()));
  return contains(x.data());
}

void ViabilityTable::require_viable(const double* x, int joint) const {
  const int n = bounds_.orders;
  const std::string who = "viability: joint " + std::to_string(joint + 1) + " ";
  auto label = [](int k) { return "order " + std::to_string(k) + " (" + order_name(k) + ")"; };
  for (int k = 0; k < n; ++k)
    if (!std::isfinite(x[k]))
      throw Error(who + label(k) + " value " + fmt(x[k]) + " is not finite");
  if (x[0] < bounds_.angle_lower || x[0] > bounds_.angle_upper)
    throw Error(who + label(0) + " value " + fmt(x[0]) + " rad is outside its bounds [" +
                fmt(bounds_.angle_lower) + ", " + fmt(bounds_.angle_upper) + "] rad");
  for (int k = 1; k < n; ++k) {
    const double b = bounds_.rate(k - 1);
    if (std::abs(x[k]) > b)
      throw Error(who + label(k) + " value " + fmt(x[k]) + " " + order_unit(k) +
                  " exceeds its bound " + fmt(b) + " " + order_unit(k));
    if (!sets_.empty() && !std::isfinite(b) && std::abs(x[k]) > scale_(k))
      throw Error(who + label(k) + " value " + fmt(x[k]) + " " + order_unit(k) +
                  " exceeds the virtual bound " + fmt(scale_(k)) + " " + order_unit(k) +
                  " the filter assumes for an unbounded order");
  }
  if (contains(x)) return;
  // Inside the box but in no set: report the least violated set's worst row.
  double y[8];
  scaled_state(*this, x, y);
  double best = INFINITY;
  int best_set = -1, best_row = -1;
  for (int i = 0; i < sets(); ++i) {
    const Set& S = sets_[i];
    double worst = 0;
    int row = -1;
    for (long r = 0; r < S.rows(); ++r) {
      const double v = dot(&S.w[r * n], y, n);
      const double excess = std::max(v - S.hi[r], S.lo[r] - v);
      if (excess > worst) worst = excess, row = static_cast<int>(r);
    }
    if (row >= 0 && worst < best) best = worst, best_set = i, best_row = row;
  }
  std::string state;
  for (int k = 0; k < n; ++k) state += (k ? ", " : "") + fmt(x[k]);
  std::string what = "a bound";
  if (best_row >= 0) {
    const Set& S = sets_[best_set];
    const int o = S.order[best_row];
    const std::string quantity =
        o == n
            ? "the brake's " + label(n) + " bound " + fmt(bounds_.rate(n - 1)) + " " + order_unit(n)
        : o == 0 ? "the " + label(0) + " bounds [" + fmt(bounds_.angle_lower) + ", " +
                       fmt(bounds_.angle_upper) + "] rad"
                 : "the " + label(o) + " bound " + fmt(bounds_.rate(o - 1)) + " " + order_unit(o);
    what = quantity +
           (S.step[best_row] < 0 ? " where the brake comes to rest"
                                 : " " + std::to_string(S.step[best_row]) + " steps ahead") +
           " (by " + fmt(best) + " of the bound, brake " + std::to_string(best_set + 1) + ")";
  }
  throw Error(who + "state [" + state + "] (orders 0.." + std::to_string(n - 1) +
              ") is inside the bounds but not viable: braking from it would break " + what);
}

// ---- the filter -------------------------------------------------------------------------------

ViabilityFilter::ViabilityFilter(std::shared_ptr<const ViabilityTable> table)
    : table_(std::move(table)) {
  if (!table_) throw Error("viability: the filter needs a table");
  const ViabilityTable& T = *table_;
  n_ = T.orders();
  u_max_ = T.bounds().rate(n_ - 1);
  warm_.assign(std::max(1, T.sets()), -1);
  double p[9];
  p[0] = 1;
  for (int m = 1; m <= n_; ++m) p[m] = p[m - 1] * T.dt() / m;
  for (int i = 0; i < n_; ++i) gamma_[i] = p[n_ - i] * u_max_ / T.scale()(i);
}

bool ViabilityFilter::reset(const double* x) noexcept {
  const ViabilityTable& T = *table_;
  for (int k = 0; k < n_; ++k)
    if (!std::isfinite(x[k])) return current_ = -1, false;
  std::fill(warm_.begin(), warm_.end(), -1);
  if (T.sets_.empty()) {
    current_ = 0;
    return x[0] >= T.bounds().angle_lower && x[0] <= T.bounds().angle_upper;
  }
  double y[8];
  scaled_state(T, x, y);
  for (int i = 0; i < T.sets(); ++i) {
    long visited = 0;
    if (tree_violated(T.sets_[i], n_, y, kRowTolerance, visited, LONG_MAX) == -1) {
      current_ = i;
      return true;
    }
  }
  current_ = -1;
  return false;
}

void ViabilityFilter::scaled_parts(const double* x) noexcept {
  const ViabilityTable& T = *table_;
  const double h = T.dt();
  // ŷ(u) = scaled(Φx) + û γ̂: the part without u, θ first taken relative to the offset so the
  // increments keep their precision.
  double p[9];
  p[0] = 1;
  for (int m = 1; m <= n_; ++m) p[m] = p[m - 1] * h / m;
  for (int i = 0; i < n_; ++i) {
    double v = 0;
    for (int j = n_ - 1; j > i; --j) v += p[j - i] * x[j];
    v += i == 0 ? x[0] - T.offset() : x[i];
    y0_[i] = v / T.scale()(i);
  }
}

// [lo, hi] ∩ the interval of û on which the row w·ŷ ∈ [row_lo, row_hi] holds. False when that is
// empty, or when the row does not depend on û (it is violated whatever û is).
bool ViabilityFilter::narrow(const double* w, double row_lo, double row_hi, double& lo,
                             double& hi) const noexcept {
  const double alpha = dot(w, y0_.data(), n_), beta = dot(w, gamma_.data(), n_);
  if (!(std::abs(beta) > 0)) return false;
  double a = (row_lo - alpha) / beta, b = (row_hi - alpha) / beta;
  if (beta < 0) std::swap(a, b);
  lo = std::max(lo, a);
  hi = std::min(hi, b);
  return lo <= hi;
}

// Moves uc onto the row (uc = clamp(un, [lo, hi] ∩ the row's interval)). 0: moved, 1: the
// interval is empty, 2: no progress, i.e. the row is violated only by the round-off of the
// interval formula, and counts as held.
int ViabilityFilter::tighten(const double* w, double row_lo, double row_hi, double un, double& lo,
                             double& hi, double& uc) noexcept {
  if (!narrow(w, row_lo, row_hi, lo, hi)) return 1;
  const double next = std::clamp(un, lo, hi);
  if (next == uc) return 2;
  uc = next;
  return 0;
}

// The admissible u of one set closest to un within [lo, hi]. Every row's admissible u is an
// interval containing the set's interval I, and uc only moves from the nominal towards I, so a row
// that held at an earlier uc still holds: one pass over the rows, moving uc on each violated row,
// finds the answer, and a second pass without a move proves it (or finds I empty). The set x is
// in (`trusted`) needs no second pass: its I holds the brake, so it is not empty.
namespace {

// The hot loops with N known at compile time (unrolled, fixed-size).
// The same predicate as row_violated(), with the size of the terms formed only for a value
// outside [lo, hi] (the tolerance is >= 0, so a value inside holds whatever it is).
template <int N>
inline bool row_violated_n(const double* w, double lo, double hi, const double* y) {
  double v = 0;
  for (int k = 0; k < N; ++k) v += w[k] * y[k];
  if (v <= hi && v >= lo) return false;
  double size = 1;
  for (int k = 0; k < N; ++k) size += std::abs(w[k] * y[k]);
  const double tol = kRowTolerance * size;
  return !(v <= hi + tol && v >= lo - tol);
}

// The node bound (see Set::walk) in interleaved partial sums (shorter dependency chains). Its
// round-off, ~1e-16 of O(1) terms, is far below the rows' tolerance (1e-12 of their terms), so a
// node that holds in one summation order but not in another has no violated row below it either
// way: the rows found, and so the answer, do not depend on the order; only a visit count could.
// b: the record after its first word [lo, hi, t_min, t_max, c, d, r].
template <int N>
inline bool node_holds_n(const double* b, const double* y, const double* ay) {
  double v0 = 0, v1 = 0, d0 = 0, d1 = 0, s0 = 0, s1 = 0;
  const double* c = b + 4;
  const double* d = c + N;
  const double* r = d + N;
  int k = 0;
  for (; k + 1 < N; k += 2) {
    v0 += c[k] * y[k];
    v1 += c[k + 1] * y[k + 1];
    d0 += d[k] * y[k];
    d1 += d[k + 1] * y[k + 1];
    s0 += r[k] * ay[k];
    s1 += r[k + 1] * ay[k + 1];
  }
  if (k < N) {
    v0 += c[k] * y[k];
    d0 += d[k] * y[k];
    s0 += r[k] * ay[k];
  }
  const double v = v0 + v1, vd = d0 + d1, spread = s0 + s1;
  const double up = std::max(b[2] * vd, b[3] * vd), down = std::min(b[2] * vd, b[3] * vd);
  return v + up + spread <= b[1] && v + down - spread >= b[0];
}

}  // namespace

template <bool Flat>
bool ViabilityFilter::clamp_in_set(int set, double lo, double hi, double un, bool trusted,
                                   double& best, bool& touched) noexcept {
  switch (n_) {
    case 2:
      return clamp_n<Flat, 2>(set, lo, hi, un, trusted, best, touched);
    case 3:
      return clamp_n<Flat, 3>(set, lo, hi, un, trusted, best, touched);
    case 4:
      return clamp_n<Flat, 4>(set, lo, hi, un, trusted, best, touched);
    case 5:
      return clamp_n<Flat, 5>(set, lo, hi, un, trusted, best, touched);
    case 6:
      return clamp_n<Flat, 6>(set, lo, hi, un, trusted, best, touched);
    case 7:
      return clamp_n<Flat, 7>(set, lo, hi, un, trusted, best, touched);
    default:
      return clamp_n<Flat, 8>(set, lo, hi, un, trusted, best, touched);
  }
}

// The admissible u of one set closest to un within [lo, hi]. Every row's admissible u is an
// interval containing the set's interval I, and uc only moves from the nominal towards I, so a row
// that held at an earlier uc still holds: one pass over the rows, moving uc on each violated row,
// finds the answer, and a second pass without a move proves it (or finds I empty). The set x is
// in (`trusted`) needs no second pass: its I holds the brake, so it is not empty. `touched`:
// some row was violated; false with a candidate equal to the nominal means the nominal is in
// the set (the first pass is then exactly the point test).
template <bool Flat, int N>
bool ViabilityFilter::clamp_n(int set, double lo, double hi, double un, bool trusted, double& best,
                              bool& touched) noexcept {
  const Set& S = table_->sets_[set];
  touched = false;
  if (lo > hi) return false;
  double uc = std::clamp(un, lo, hi);
  double ay[N];
  auto place = [&] {
    for (int k = 0; k < N; ++k) {
      y_[k] = y0_[k] + uc * gamma_[k];
      ay[k] = std::abs(y_[k]);
    }
  };
  place();
  const double* walk = S.walk.data();
  const double* walk_rows = S.walk_rows.data();
  constexpr int kNode = detail::walk_node_size(N), kRow = detail::walk_row_size(N);
  if (!Flat && warm_[set] >= 0) {
    ++visited_;
    const double* r = walk_rows + static_cast<std::size_t>(warm_[set]) * kRow;
    if (row_violated_n<N>(r, r[N], r[N + 1], y_.data())) {
      touched = true;
      if (tighten(r, r[N], r[N + 1], un, lo, hi, uc) == 1) return false;
      place();
    }
  }
  const int rows = static_cast<int>(S.lo.size());
  const int count = static_cast<int>(S.nodes.size());
  for (int pass = 0; pass < 16; ++pass) {
    bool moved = false;
    auto on_row = [&](const double* w, double row_lo, double row_hi, int i) {
      ++visited_;
      if (!row_violated_n<N>(w, row_lo, row_hi, y_.data())) return true;
      touched = true;
      const int r = tighten(w, row_lo, row_hi, un, lo, hi, uc);
      if (r == 1) return false;  // the set's interval is empty
      if (r == 0) {
        moved = true;
        place();
        if (!Flat) warm_[set] = i;
      }
      return true;
    };
    if (Flat) {
      for (int i = 0; i < rows; ++i)
        if (!on_row(&S.w[static_cast<std::size_t>(i) * N], S.lo[i], S.hi[i], i)) return false;
    } else {
      // Preorder without a stack: the same visits in the same order as a depth-first search.
      for (int id = 0; id < count;) {
        if (++visited_ > budget_) return over_budget_ = true, false;
        const double* b = walk + static_cast<std::size_t>(id) * kNode;
        const WalkMeta m = walk_meta(b);
        if (node_holds_n<N>(b + 1, y_.data(), ay)) {
          id = m.rows ? id + 1 : m.a;
          continue;
        }
        if (m.rows) {
          // A leaf's rows are one family at consecutive steps n: where one is violated the
          // next ones usually are too, each a little more, and moving onto each in turn made
          // the candidate creep (1 510 moves in one call). So the leaf's violated rows are
          // intersected first and the candidate moved once. Every row's interval contains
          // the set's, so intersecting any of them is sound, and a row violated after a move
          // was violated before it (the move is towards the set's interval), so none is
          // missed: the same interval as moving row by row, up to rows violated within the
          // round-off tolerance.
          int last = -1;
          const double* r = walk_rows + static_cast<std::size_t>(m.a) * kRow;
          for (int i = m.a; i < m.a + m.rows; ++i, r += kRow) {
            ++visited_;
            if (!row_violated_n<N>(r, r[N], r[N + 1], y_.data())) continue;
            touched = true;
            if (!narrow(r, r[N], r[N + 1], lo, hi)) return false;  // the set's interval is empty
            last = i;
          }
          if (last >= 0) {
            const double next = std::clamp(un, lo, hi);
            if (next != uc) {
              uc = next;
              moved = true;
              place();
              warm_[set] = last;
            }
          }
        }
        ++id;
      }
    }
    // When x is in this set its brake is in I, so I is not empty and one pass is exact.
    if (!moved || trusted) {
      best = uc;
      return true;
    }
  }
  return false;
}

template <bool Flat>
FilterOutcome ViabilityFilter::run(const double* x, double u_nominal, double& u) noexcept {
  const ViabilityTable& T = *table_;
  visited_ = 0;
  over_budget_ = false;
  const double bn = u_max_;
  bool finite = true;
  for (int k = 0; k < n_; ++k) finite = finite && std::isfinite(x[k]);
  if (!finite) {
    u = 0;
    return FilterOutcome::Infeasible;
  }
  const double nominal = std::isnan(u_nominal) ? 0.0 : u_nominal;
  if (T.sets_.empty()) {
    double lo = -bn, hi = bn;
    if (n_ == 1) {
      const double h = T.dt(), t = T.options().tightening * T.scale()(0);
      if (std::isfinite(T.bounds().angle_lower))
        lo = std::max(lo, (T.bounds().angle_lower + t - x[0]) / h);
      if (std::isfinite(T.bounds().angle_upper))
        hi = std::min(hi, (T.bounds().angle_upper - t - x[0]) / h);
    }
    if (lo > hi) {
      u = lo > bn ? bn : -bn;  // outside the angle box: back at full speed
      return FilterOutcome::Infeasible;
    }
    u = std::clamp(nominal, lo, hi);
    return u == u_nominal ? FilterOutcome::Passed : FilterOutcome::Clamped;
  }
  if (current_ < 0) reset(x);
  scaled_parts(x);
  const int sets = T.sets();
  const int first = current_ >= 0 ? current_ : 0;
  auto order = [&](int i) { return i == 0 ? first : (i <= first ? i - 1 : i); };
  auto brake = [&](FilterOutcome outcome) {
    u = std::clamp(T.brake(first, x), -bn, bn);
    return outcome;
  };
  const double un = nominal / bn;
  // One search per set serves both questions: is the nominal in the set (no row violated at the
  // nominal, the point test), and else which admissible u of it is closest. The sets are taken
  // in the order of a point test of every set followed by a clamp in every set, and the nominal
  // passes in the first set that contains it, as it would there; the warm rows a clamp moved in
  // the sets before it are put back, so the next step starts from the same rows.
  const bool may_pass = std::abs(un) <= 1;
  std::array<int, 16> warm_before;
  const int saved = std::min(sets, 16);
  if (!Flat) std::copy(warm_.begin(), warm_.begin() + saved, warm_before.begin());
  double best_d = INFINITY, best_u = 0;
  int best_set = -1;
  for (int i = 0; i < sets; ++i) {
    const int s = order(i);
    const double lo = std::max(-1.0, un - best_d), hi = std::min(1.0, un + best_d);
    double cand;
    bool touched = false;
    const bool ok = clamp_in_set<Flat>(s, lo, hi, un, !Flat && s == current_, cand, touched);
    if (over_budget_) return brake(FilterOutcome::Brake);
    if (ok && may_pass && !touched) {
      if (!Flat) std::copy(warm_before.begin(), warm_before.begin() + saved, warm_.begin());
      u = u_nominal;
      current_ = s;
      return FilterOutcome::Passed;
    }
    if (ok && (best_set < 0 || std::abs(cand - un) < best_d)) {
      best_d = std::abs(cand - un), best_u = cand, best_set = s;
    }
  }
  if (best_set >= 0) {
    u = std::clamp(best_u * bn, -bn, bn);
    current_ = best_set;
    return FilterOutcome::Clamped;
  }
  // Nothing admissible. In exact arithmetic x lies in the current set and its brake keeps it
  // there; if x is outside only by round-off, that brake is still the rigorous choice.
  // The walk shares the call's budget, so visited() and the worst case count it too; a walk cut
  // short by the budget also takes the brake (rigorous in exact arithmetic, as above).
  if (current_ >= 0) {
    double y[8];
    scaled_state(T, x, y);
    const int r = tree_violated(T.sets_[current_], n_, y, kRoundoffTolerance, visited_, budget_);
    if (r == -1 || r == -2) return brake(FilterOutcome::Brake);
  }
  return brake(FilterOutcome::Infeasible);
}

FilterOutcome ViabilityFilter::filter(const double* x, double u_nominal, double& u) noexcept {
  const FilterOutcome o = run<false>(x, u_nominal, u);
  switch (o) {
    case FilterOutcome::Passed:
      ++counts_.passed;
      break;
    case FilterOutcome::Clamped:
      ++counts_.clamped;
      break;
    case FilterOutcome::Brake:
      ++counts_.brake;
      break;
    case FilterOutcome::Infeasible:
      ++counts_.infeasible;
      break;
  }
  return o;
}

FilterOutcome ViabilityFilter::filter_flat(const double* x, double u_nominal, double& u) noexcept {
  return run<true>(x, u_nominal, u);
}

}  // namespace rrnn
