// Construction of the viability tables: brakes (discrete LQR in bound-scaled coordinates), their
// maximal output-admissible sets made finite by a Lyapunov tail bound, the row tree, and the
// binary cache file.
#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <functional>
#include <new>
#include <sstream>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/viability.hpp"

namespace rrnn {

namespace detail {

// 2 MiB: the x86-64 and arm64 (4 KiB granule) transparent huge page.
constexpr std::size_t kHugePage = std::size_t{1} << 21;

void* huge_page_allocate(std::size_t bytes) {
  if (bytes < kHugePage) return ::operator new(bytes);
  const std::size_t rounded = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(kHugePage, rounded);
  if (!p) throw std::bad_alloc();
#ifdef MADV_HUGEPAGE
  (void)madvise(p, rounded, MADV_HUGEPAGE);  // advice only: a refusal leaves 4 KiB pages
#endif
  return p;
}

void huge_page_free(void* p, std::size_t bytes) noexcept {
  if (bytes < kHugePage) {
    ::operator delete(p);
    return;
  }
  std::free(p);
}

}  // namespace detail

using detail::fmt;
using Eigen::MatrixXd;
using Eigen::RowVectorXd;
using Eigen::VectorXd;

namespace {

constexpr std::uint32_t kFormatVersion = 2;
constexpr char kMagic[8] = {'R', 'R', 'N', 'N', 'V', 'I', 'A', 'B'};

std::string order_label(int k) {
  return "order " + std::to_string(k) + " (" + order_name(k) + ", " + order_unit(k) + ")";
}

// ---- hashing (FNV-1a 64 over bit patterns) --------------------------------------------------
struct Hash {
  std::uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= c[i];
      h *= 1099511628211ull;
    }
  }
  template <class T>
  void add(const T& v) {
    bytes(&v, sizeof v);
  }
};

// ---- the scaled model -----------------------------------------------------------------------
// ŷ_0 = (θ − offset)/s_0, ŷ_k = x_k/s_k, û = u/b_N:  ŷ⁺ = A ŷ + B û.
struct Model {
  int n = 1;   // N
  MatrixXd A;  // N × N
  VectorXd B;  // N
  VectorXd s;  // N scales
  double offset = 0;
  double angle_lo = -INFINITY, angle_hi = INFINITY;  // scaled, tightened
  bool angle = false;                                // any finite angle bound
  std::vector<bool> bounded;                         // k = 1..N−1 has a finite bound
  VectorXd c;      // N−1 scaled bounds of z (1 − t, less the inter-sample excess)
  double c_input;  // scaled bound of the brake's u
};

// Scales for orders without a bound: geometric interpolation (in log) between the nearest bounded
// neighbours, so every coordinate of the LQR is O(1) and the time ratios stay those of the bounds.
VectorXd choose_scales(const ViabilityBounds& b, double& offset, bool& trivial) {
  const int n = b.orders;
  // anchors[k] for k = 0..N (k = 0: half the angle range when both sides are finite)
  std::vector<double> a(n + 1, INFINITY);
  const bool both = std::isfinite(b.angle_lower) && std::isfinite(b.angle_upper);
  if (both) a[0] = 0.5 * (b.angle_upper - b.angle_lower);
  for (int k = 1; k <= n; ++k) a[k] = b.rate(k - 1);
  bool any_state_bound = std::isfinite(b.angle_lower) || std::isfinite(b.angle_upper);
  for (int k = 1; k < n; ++k) any_state_bound = any_state_bound || std::isfinite(a[k]);
  trivial = n == 1 || !any_state_bound;
  VectorXd s(n);
  auto anchor_above = [&](int k) {
    for (int m = k + 1; m <= n; ++m)
      if (std::isfinite(a[m])) return m;
    return -1;
  };
  for (int k = 0; k < n; ++k) {
    if (std::isfinite(a[k])) {
      s(k) = a[k];
      continue;
    }
    int lo = -1;
    for (int m = k - 1; m >= 0; --m)
      if (std::isfinite(a[m])) {
        lo = m;
        break;
      }
    const int hi = anchor_above(k);  // always found: b_N is finite
    if (lo >= 0) {
      const double f = double(k - lo) / (hi - lo);
      s(k) = std::exp((1 - f) * std::log(a[lo]) + f * std::log(a[hi]));
    } else {
      const int hi2 = anchor_above(hi);
      // a time constant per order: from the two nearest bounds above, or 1 s when only b_N exists
      const double tau = hi2 > 0 ? std::pow(a[hi] / a[hi2], 1.0 / (hi2 - hi)) : 1.0;
      s(k) = a[hi] * std::pow(tau, hi - k);
    }
  }
  offset = both                           ? 0.5 * (b.angle_upper + b.angle_lower)
           : std::isfinite(b.angle_upper) ? b.angle_upper
           : std::isfinite(b.angle_lower) ? b.angle_lower
                                          : 0.0;
  if (!both && !std::isfinite(s(0))) s(0) = 1.0;
  return s;
}

Model make_model(const ViabilityBounds& b, const VectorXd& s, double offset, double t,
                 bool between) {
  Model m;
  const int n = b.orders;
  m.n = n;
  m.s = s;
  m.offset = offset;
  std::vector<double> p(n + 1);
  p[0] = 1;
  for (int i = 1; i <= n; ++i) p[i] = p[i - 1] * b.dt / i;
  const double bn = b.rate(n - 1);
  m.A = MatrixXd::Zero(n, n);
  m.B = VectorXd::Zero(n);
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j) m.A(i, j) = p[j - i] * s(j) / s(i);
    m.B(i) = p[n - i] * bn / s(i);
  }
  m.angle = std::isfinite(b.angle_lower) || std::isfinite(b.angle_upper);
  m.bounded.assign(n, false);
  for (int k = 1; k < n; ++k) m.bounded[k] = std::isfinite(b.rate(k - 1));
  // Between samples x_k is a polynomial with x_k'' = x_(k+2); off its chord it moves by at most
  // h²/8·max|x_(k+2)|, and x_(k+2) is itself held within its bound B_(k+2) (the bound, or the
  // virtual one) at all times, orders N−1 (linear) and N (constant) exactly. Tightening order k
  // by e_k = h²/8·B_(k+2) therefore keeps every order within its bound in continuous time.
  std::vector<double> e(n, 0.0);
  if (between)
    for (int k = 0; k + 2 <= n; ++k) {
      const double B = k + 2 == n ? bn : std::isfinite(b.rate(k + 1)) ? b.rate(k + 1) : s(k + 2);
      e[k] = b.dt * b.dt / 8 * B;
    }
  m.c.resize(n - 1);
  for (int k = 1; k < n; ++k) {
    m.c(k - 1) = 1 - t - e[k] / s(k);
    if (!(m.c(k - 1) > 0.5))
      throw Error("viability: " + order_label(k) + " bound " + fmt(s(k)) +
                  " cannot be held between samples: h^2/8 times the bound of order " +
                  std::to_string(k + 2) + " is " + fmt(e[k]) +
                  ", more than half of it; use a smaller dt or between_samples = false");
  }
  m.c_input = 1 - t;
  // Tightened by t of the angle scale (half the range when both sides are finite).
  const double t0 = t + e[0] / s(0);
  m.angle_lo = std::isfinite(b.angle_lower) ? (b.angle_lower - offset) / s(0) + t0 : -INFINITY;
  m.angle_hi = std::isfinite(b.angle_upper) ? (b.angle_upper - offset) / s(0) - t0 : INFINITY;
  if (!(m.angle_lo < m.angle_hi))
    throw Error("viability: " + order_label(0) + " bounds [" + fmt(b.angle_lower) + ", " +
                fmt(b.angle_upper) + "] are narrower than their tightening");
  return m;
}

// Discrete LQR by the structure-preserving doubling algorithm (quadratic convergence, which
// matters when the closed-loop poles sit at 1 − 1e-4 and plain Riccati iteration would crawl).
RowVectorXd lqr(const MatrixXd& A, const VectorXd& B, double rho) {
  const int m = static_cast<int>(A.rows());
  const MatrixXd I = MatrixXd::Identity(m, m);
  MatrixXd Ak = A, G = B * B.transpose() / rho, H = I;
  for (int it = 0; it < 200; ++it) {
    const Eigen::PartialPivLU<MatrixXd> lu(I + G * H);
    const MatrixXd V1 = lu.solve(Ak);
    const MatrixXd V2 = lu.solve(G);
    MatrixXd Hn = H + Ak.transpose() * H * V1;
    MatrixXd Gn = G + Ak * V2 * Ak.transpose();
    Ak = Ak * V1;
    Hn = 0.5 * (Hn + Hn.transpose()).eval();
    Gn = 0.5 * (Gn + Gn.transpose()).eval();
    const double change = (Hn - H).norm();
    H = Hn;
    G = Gn;
    if (change <= 1e-14 * H.norm()) break;
  }
  const double denom = rho + B.dot(H * B);
  return (B.transpose() * H * A) / denom;
}

// P = Σ (Aᵏ)ᵀAᵏ by Smith doubling: AᵀPA − P = −I, so ‖z‖_P never grows under z⁺ = A z. The
// tail bound needs exactly this property of the closed loop actually used.
MatrixXd lyapunov(const MatrixXd& A, bool& ok) {
  const int m = static_cast<int>(A.rows());
  MatrixXd P = MatrixXd::Identity(m, m), Ak = A;
  ok = false;
  for (int it = 0; it < 80; ++it) {
    const MatrixXd add = Ak.transpose() * P * Ak;
    P += add;
    Ak = (Ak * Ak).eval();
    if (add.norm() <= 1e-17 * P.norm() && Ak.norm() < 1e-12) {
      ok = true;
      break;
    }
    if (!P.allFinite()) return P;
  }
  P = 0.5 * (P + P.transpose()).eval();
  return P;
}

// max over the box |v_k| <= r_k of ‖v‖_P: a convex function peaks at a vertex (2^(N−1) <= 128).
double box_radius(const MatrixXd& P, const VectorXd& r) {
  const int m = static_cast<int>(P.rows());
  double best = 0;
  VectorXd v(m);
  for (long mask = 0; mask < (1l << m); ++mask) {
    for (int k = 0; k < m; ++k) v(k) = (mask >> k) & 1 ? r(k) : -r(k);
    best = std::max(best, v.dot(P * v));
  }
  return std::sqrt(best);
}

struct Scan {
  double objective = -1;  // smallest reachable fraction over the bounded orders; −1: failed
  long horizon = 0;
};

struct RowSink {
  std::vector<double> w, lo, hi;
  std::vector<std::int32_t> step;
  std::vector<std::uint8_t> order;
};

// The brake u = −K̂ ẑ and its output-admissible set. Families of rows at step n on ŷ:
// order k (k = 1..N−1): |e_k Aⁿ ẑ| <= c_k; input: |K̂ Aⁿ ẑ| <= 1 − t; angle: (1, Ĝ_n)·ŷ in the
// tightened angle box. A box/input row w with Σ|w_k| c_k <= its bound is implied by the n = 0 box
// and dropped; from the first n at which ‖w_n‖_{P⁻¹}·R_P <= bound for every family, every later
// row is implied (‖Aᵐẑ‖_P <= ‖ẑ‖_P <= R_P on the box). Angle rows: x̂_0 + Ĝ_n ẑ = (x̂_0 + Ĝ_∞ ẑ)
// − Ĝ_∞Aⁿẑ, so one row x̂_0 + Ĝ_∞ ẑ within the angle box shrunk by the margin m implies every
// angle row with Σ|(Ĝ_∞Aⁿ)_k| c_k <= m, and all rows from the n at which ‖Ĝ_∞Aⁿ‖_{P⁻¹}·R_P <= m.
// Ĝ_∞ ẑ is invariant under the brake (it is where θ comes to rest).
Scan scan(const Model& md, double rho, double margin, long cap, RowSink* sink,
          RowVectorXd* gain_out) {
  Scan out;
  const int n = md.n, m = n - 1;
  const MatrixXd Az = md.A.bottomRightCorner(m, m);
  const VectorXd Bz = md.B.tail(m);
  const RowVectorXd K = lqr(Az, Bz, rho);
  if (!K.allFinite()) return out;
  const MatrixXd Acl = Az - Bz * K;
  bool ok = false;
  const MatrixXd P = lyapunov(Acl, ok);
  if (!ok || !P.allFinite()) return out;
  const Eigen::LLT<MatrixXd> llt(P);
  if (llt.info() != Eigen::Success) return out;
  const MatrixXd Pinv = llt.solve(MatrixXd::Identity(m, m));
  const VectorXd& c = md.c;  // the box |ẑ_k| <= c_k (the n = 0 rows)
  const double RP = box_radius(P, c);
  auto pnorm_inv = [&](const RowVectorXd& w) {
    return std::sqrt(std::max(0.0, (w * Pinv).dot(w)));
  };

  // Families: 0..m−1 = orders 1..N−1, m = input.
  std::vector<RowVectorXd> fam(m + 1, RowVectorXd::Zero(m));
  for (int k = 0; k < m; ++k) fam[k](k) = 1;
  fam[m] = -K;
  std::vector<double> reach(m, 1.0);                        // axis fraction per order
  const RowVectorXd g = md.A.row(0).tail(m) - md.B(0) * K;  // angle increment per step
  RowVectorXd Ginf;
  const bool angle = md.angle;
  if (angle) {
    const MatrixXd IA = MatrixXd::Identity(m, m) - Acl;
    Ginf = IA.transpose().partialPivLu().solve(g.transpose()).transpose();
  }
  RowVectorXd Gn = RowVectorXd::Zero(m), gp = g;     // Ĝ_n and ĝAⁿ
  RowVectorXd Gtail = angle ? Ginf : RowVectorXd();  // Ĝ_∞Aⁿ
  bool box_done = false, angle_done = !angle;
  long pos_steps = 0;
  auto emit = [&](double w0, const RowVectorXd& w, double lo, double hi, long step, int order) {
    if (!sink) return;
    sink->w.push_back(w0);
    for (int k = 0; k < m; ++k) sink->w.push_back(w(k));
    sink->lo.push_back(lo);
    sink->hi.push_back(hi);
    sink->step.push_back(static_cast<std::int32_t>(std::min<long>(step, INT32_MAX)));
    sink->order.push_back(static_cast<std::uint8_t>(order));
  };
  long step = 0;
  RowVectorXd tmp(m);
  for (; step < cap && !(box_done && angle_done); ++step) {
    if (!box_done) {
      bool implied = true;
      for (int f = 0; f <= m; ++f) {
        const RowVectorXd& w = fam[f];
        const double cf = f < m ? c(f) : md.c_input;
        implied = implied && pnorm_inv(w) * RP <= cf;
        if (step == 0 || w.cwiseAbs().dot(c.transpose()) > cf) {
          for (int k = 0; k < m; ++k)
            if (md.bounded[k + 1] && w(k) != 0)
              reach[k] = std::min(reach[k], cf / (c(k) * std::abs(w(k))));
          emit(0, w, -cf, cf, step, f < m ? f + 1 : n);
        }
      }
      if (implied) {
        box_done = true;
        out.horizon = step;
      }
    }
    if (!angle_done) {
      const double tail = pnorm_inv(Gtail) * RP;
      if (Gtail.cwiseAbs().dot(c.transpose()) > margin)
        emit(1, Gn, md.angle_lo, md.angle_hi, step, 0);
      if (tail <= margin) {
        angle_done = true;
        pos_steps = step;
      }
      Gn += gp;  // Ĝ_{n+1} = Ĝ_n + ĝAⁿ
      tmp.noalias() = gp * Acl;
      gp = tmp;
    }
    for (int f = 0; f <= m; ++f) {
      tmp.noalias() = fam[f] * Acl;
      fam[f] = tmp;
    }
    if (angle) {
      tmp.noalias() = Gtail * Acl;
      Gtail = tmp;
    }
    if (!RowVectorXd(fam[m]).allFinite()) return out;
  }
  if (!(box_done && angle_done)) return out;
  if (angle) emit(1, Ginf, md.angle_lo + margin, md.angle_hi - margin, -1, 0);
  double obj = 1;
  for (int k = 0; k < m; ++k)
    if (md.bounded[k + 1]) obj = std::min(obj, reach[k]);
  out.objective = obj;
  out.horizon = std::max(out.horizon, pos_steps);
  if (gain_out) *gain_out = K;
  return out;
}

}  // namespace

// ---- bounds -----------------------------------------------------------------------------------

ViabilityBounds ViabilityBounds::from_limits(const Limits& limits, int joint, double dt,
                                             int orders) {
  const int have = limits.orders();
  if (have < 1)
    throw Error("viability: limits need orders 0..N with N >= 1, got N = " + std::to_string(have));
  if (orders > have)
    throw Error("viability: orders " + std::to_string(orders) +
                " requested, the limits bound only " + "orders 0.." + std::to_string(have));
  if (orders == 0) throw Error("viability: orders must be 1..8, got 0");
  const int n = orders < 0 ? have : orders;
  if (joint < 0 || joint >= limits.n_joints())
    throw Error("viability: joint " + std::to_string(joint + 1) + " is not in the limits (" +
                std::to_string(limits.n_joints()) + " joints)");
  ViabilityBounds b;
  b.orders = n;
  b.dt = dt;
  b.angle_lower = limits.lower[0](joint);
  b.angle_upper = limits.upper[0](joint);
  b.rate.resize(n);
  for (int k = 1; k <= n; ++k) {
    const double lo = limits.lower[k](joint), hi = limits.upper[k](joint);
    if (!(lo < 0 && hi > 0))
      throw Error("viability: joint " + std::to_string(joint + 1) + " " + order_label(k) +
                  ": the box [" + fmt(lo) + ", " + fmt(hi) + "] must contain 0 strictly");
    b.rate(k - 1) = std::min(-lo, hi);  // the conservative symmetric box
  }
  b.validate();
  return b;
}

void ViabilityBounds::validate() const {
  if (orders < 1 || orders > 8)
    throw Error("viability: orders must be 1..8, got " + std::to_string(orders));
  if (!(std::isfinite(dt) && dt > 0))
    throw Error("viability: dt must be finite and > 0 s, got " + fmt(dt));
  if (rate.size() != orders)
    throw Error("viability: rate needs b_1..b_N, " + std::to_string(orders) + " entries, got " +
                std::to_string(rate.size()));
  for (int k = 1; k <= orders; ++k) {
    const double b = rate(k - 1);
    if (!(b > 0)) throw Error("viability: " + order_label(k) + " bound " + fmt(b) + " must be > 0");
    if (k == orders && !std::isfinite(b))
      throw Error("viability: " + order_label(k) +
                  " bound must be finite (it bounds the filtered "
                  "input u), got " +
                  fmt(b));
  }
  if (std::isnan(angle_lower) || std::isnan(angle_upper) || !(angle_lower < angle_upper) ||
      angle_lower == INFINITY || angle_upper == -INFINITY)
    throw Error("viability: " + order_label(0) + " bounds [" + fmt(angle_lower) + ", " +
                fmt(angle_upper) + "] must satisfy lower < upper");
}

std::string ViabilityBounds::to_string() const {
  std::ostringstream o;
  o << "ViabilityBounds{orders=" << orders << ", dt=" << fmt(dt) << " s, angle=["
    << fmt(angle_lower) << ", " << fmt(angle_upper) << "] rad, rate=[";
  for (int i = 0; i < rate.size(); ++i) o << (i ? ", " : "") << fmt(rate(i));
  o << "] rad/s^k}";
  return o.str();
}

const char* to_string(FilterOutcome outcome) {
  switch (outcome) {
    case FilterOutcome::Passed:
      return "passed";
    case FilterOutcome::Clamped:
      return "clamped";
    case FilterOutcome::Brake:
      return "brake";
    case FilterOutcome::Infeasible:
      return "infeasible";
  }
  return "?";
}

// ---- the table --------------------------------------------------------------------------------

std::uint64_t ViabilityTable::key_for(const ViabilityBounds& b, const ViabilityOptions& o) {
  Hash h;
  h.add(kFormatVersion);
  h.add(b.orders);
  h.add(b.dt);
  h.add(b.angle_lower);
  h.add(b.angle_upper);
  for (int i = 0; i < b.rate.size(); ++i) h.add(b.rate(i));
  h.add(o.tightening);
  h.add(o.position_margin);
  h.add(static_cast<std::uint64_t>(o.rho_factors.size()));
  for (double f : o.rho_factors) h.add(f);
  h.add(o.block_rows);
  h.add(o.max_horizon);
  h.add(static_cast<std::uint8_t>(o.between_samples));
  return h.h;
}

namespace {

// Set::walk and Set::walk_rows from the tree (in preorder, next[] linked) and the rows. False
// when an offset would not fit 32 bits.
bool pack_walk(ViabilityTable::Set& S) {
  const std::size_t count = S.nodes.size(), rows = S.lo.size();
  const int n = static_cast<int>(S.w.size() / std::max<std::size_t>(rows, 1));
  const std::size_t node_size = detail::walk_node_size(n), row_size = detail::walk_row_size(n);
  if (count * node_size > INT32_MAX || rows * row_size > INT32_MAX) return false;
  S.walk.assign(count * node_size, 0.0);
  S.walk_rows.assign(rows * row_size, 0.0);
  // Rows below each node: a contiguous range [first, end) when the leaves below it hold
  // consecutive rows (as build_tree makes them), else end = −1 (the box bound is kept).
  std::vector<std::int64_t> first(count), end(count);
  for (std::size_t id = count; id-- > 0;) {
    const ViabilityTable::Node& nd = S.nodes[id];
    if (nd.leaf) {
      first[id] = nd.a, end[id] = nd.a + nd.b;
      continue;
    }
    first[id] = first[nd.a], end[id] = end[nd.a];
    if (nd.b >= 0) end[id] = end[id] >= 0 && first[nd.b] == end[id] ? end[nd.b] : -1;
  }
  const std::size_t stride = 2 * n + 2;
  std::vector<double> chord(n), r(n);
  for (std::size_t id = 0; id < count; ++id) {
    double* out = &S.walk[id * node_size];
    const ViabilityTable::Node& nd = S.nodes[id];
    // A leaf's subtree is itself, so its next is id + 1 and the first word can name its rows.
    const std::int32_t meta[2] = {nd.leaf ? nd.a : S.next[id], nd.leaf ? nd.b : 0};
    std::memcpy(out, meta, sizeof meta);
    const double* box = &S.box[id * stride];
    double* c = out + 5;
    double* d = c + n;
    double* rad = d + n;
    out[1] = box[0], out[2] = box[1];
    std::copy_n(box + 2, n, c);
    std::copy_n(box + 2 + n, n, rad);  // the box bound: d = 0, t = 0
    if (end[id] < 0 || end[id] - first[id] < 2) continue;
    const double* w0 = &S.w[first[id] * n];
    const double* w1 = &S.w[(end[id] - 1) * n];
    double dd = 0;
    for (int k = 0; k < n; ++k) chord[k] = w1[k] - w0[k], dd += chord[k] * chord[k];
    if (!(dd > 0) || !std::isfinite(dd)) continue;
    double tmin = INFINITY, tmax = -INFINITY;
    std::fill(r.begin(), r.end(), 0.0);
    for (std::int64_t i = first[id]; i < end[id]; ++i) {
      const double* w = &S.w[i * n];
      double t = 0;
      for (int k = 0; k < n; ++k) t += (w[k] - c[k]) * chord[k];
      t /= dd;
      tmin = std::min(tmin, t), tmax = std::max(tmax, t);
      for (int k = 0; k < n; ++k) {
        // The residual's own round-off (a few ulps of the largest term) is added, so the bound
        // stays a bound.
        const double res = std::abs(w[k] - c[k] - t * chord[k]) +
                           4e-16 * (std::abs(w[k]) + std::abs(c[k]) + std::abs(t * chord[k]));
        r[k] = std::max(r[k], res);
      }
    }
    // The segment bound's width is 2 Σ r_k|ŷ_k| + (t_max − t_min)|d·ŷ|, the box's 2 Σ r_k|ŷ_k|
    // with the larger r: the segment wins where d·ŷ is small, which is where the row values
    // are flat in n, at their peak, near the boundary; kept where its residual is small.
    double line = 0, plain = 0;
    for (int k = 0; k < n; ++k) line += r[k], plain += box[2 + n + k];
    if (!(line < 0.5 * plain)) continue;
    out[3] = tmin, out[4] = tmax;
    for (int k = 0; k < n; ++k) {
      d[k] = chord[k];
      rad[k] = r[k] * (1 + 1e-14) + 1e-300;  // rounded up, as the box radius is
    }
  }
  for (std::size_t i = 0; i < rows; ++i) {
    double* out = &S.walk_rows[i * row_size];
    std::copy_n(&S.w[i * n], n, out);
    out[n] = S.lo[i];
    out[n + 1] = S.hi[i];
  }
  return true;
}

// next[] of a preorder tree (see Set::next). False unless the nodes form one: every inner node's
// first child follows it, its second child starts where the first subtree ends, every leaf's
// rows are in range. A stackless search then always moves forwards and ends.
bool link_tree(ViabilityTable::Set& S) {
  const std::size_t count = S.nodes.size(), rows = S.lo.size();
  if (count == 0 || count > INT32_MAX) return false;
  S.next.assign(count, -1);
  S.next[0] = static_cast<std::int32_t>(count);
  for (std::size_t id = 0; id < count; ++id) {
    const ViabilityTable::Node& nd = S.nodes[id];
    const std::int32_t after = S.next[id];
    if (after <= static_cast<std::int64_t>(id)) return false;  // unassigned or backwards
    if (nd.leaf) {
      if (nd.a < 0 || nd.b < 0 || std::size_t(nd.a) + std::size_t(nd.b) > rows) return false;
      if (after != static_cast<std::int64_t>(id) + 1) return false;
      continue;
    }
    if (std::size_t(nd.a) != id + 1 || nd.a >= after) return false;
    if (S.next[nd.a] != -1) return false;
    if (nd.b >= 0) {
      if (nd.b <= nd.a || nd.b >= after || S.next[nd.b] != -1) return false;
      S.next[nd.a] = nd.b;
      S.next[nd.b] = after;
    } else {
      S.next[nd.a] = after;
    }
  }
  return pack_walk(S);
}

// Leaves of block_rows consecutive rows of one family (consecutive n, so nearly parallel rows and
// a small box bound), then pairs of neighbours up to one root.
void build_tree(ViabilityTable::Set& S, int n, int block) {
  // Rows come out of the scan interleaved by step; group them by family, then by step (the G_∞
  // row last), so that a leaf holds nearly parallel rows.
  {
    const std::size_t rows = S.lo.size();
    std::vector<std::size_t> idx(rows);
    for (std::size_t i = 0; i < rows; ++i) idx[i] = i;
    std::stable_sort(idx.begin(), idx.end(), [&](std::size_t a, std::size_t b) {
      if (S.order[a] != S.order[b]) return S.order[a] < S.order[b];
      const long sa = S.step[a] < 0 ? LONG_MAX : S.step[a],
                 sb = S.step[b] < 0 ? LONG_MAX : S.step[b];
      return sa < sb;
    });
    ViabilityTable::Set T;
    T.w.resize(S.w.size());
    T.lo.resize(rows), T.hi.resize(rows), T.step.resize(rows), T.order.resize(rows);
    for (std::size_t i = 0; i < rows; ++i) {
      const std::size_t j = idx[i];
      std::copy(&S.w[j * n], &S.w[j * n] + n, &T.w[i * n]);
      T.lo[i] = S.lo[j], T.hi[i] = S.hi[j], T.step[i] = S.step[j], T.order[i] = S.order[j];
    }
    S.w.swap(T.w), S.lo.swap(T.lo), S.hi.swap(T.hi), S.step.swap(T.step), S.order.swap(T.order);
  }
  struct Tmp {
    int first, count;
    bool leaf;
    std::vector<double> mn, mx;
    double lo, hi;
  };
  const int rows = static_cast<int>(S.lo.size());
  std::vector<std::vector<Tmp>> levels(1);
  for (int r = 0; r < rows;) {
    int e = r + 1;
    while (e < rows && e - r < block && S.order[e] == S.order[r] &&
           (S.step[e] >= 0) == (S.step[r] >= 0))
      ++e;
    Tmp t{r,
          e - r,
          true,
          std::vector<double>(n, INFINITY),
          std::vector<double>(n, -INFINITY),
          -INFINITY,
          INFINITY};
    for (int i = r; i < e; ++i) {
      for (int k = 0; k < n; ++k) {
        t.mn[k] = std::min(t.mn[k], S.w[i * n + k]);
        t.mx[k] = std::max(t.mx[k], S.w[i * n + k]);
      }
      t.lo = std::max(t.lo, S.lo[i]);
      t.hi = std::min(t.hi, S.hi[i]);
    }
    levels[0].push_back(std::move(t));
    r = e;
  }
  while (levels.back().size() > 1) {
    const auto& below = levels.back();
    std::vector<Tmp> up;
    for (std::size_t i = 0; i < below.size(); i += 2) {
      const int c = i + 1 < below.size() ? 2 : 1;
      Tmp t{static_cast<int>(i), c, false, below[i].mn, below[i].mx, below[i].lo, below[i].hi};
      if (c == 2) {
        for (int k = 0; k < n; ++k) {
          t.mn[k] = std::min(t.mn[k], below[i + 1].mn[k]);
          t.mx[k] = std::max(t.mx[k], below[i + 1].mx[k]);
        }
        t.lo = std::max(t.lo, below[i + 1].lo);
        t.hi = std::min(t.hi, below[i + 1].hi);
      }
      up.push_back(std::move(t));
    }
    levels.push_back(std::move(up));
  }
  // Preorder layout: a node, its first subtree, then its second.
  const int L = static_cast<int>(levels.size());
  const std::size_t stride = 2 * n + 2;
  S.nodes.clear();
  S.box.clear();
  std::function<int(int, int)> place = [&](int l, int i) {
    const Tmp& t = levels[l][i];
    const int id = static_cast<int>(S.nodes.size());
    S.nodes.push_back({t.first, t.count, t.leaf ? 1 : 0});
    S.box.resize(S.box.size() + stride);
    double* b = &S.box[id * stride];
    b[0] = t.lo;
    b[1] = t.hi;
    for (int k = 0; k < n; ++k) {
      b[2 + k] = 0.5 * (t.mn[k] + t.mx[k]);
      // Rounded up so the bound stays a bound.
      b[2 + n + k] = (0.5 * (t.mx[k] - t.mn[k])) * (1 + 1e-14) + 1e-300;
    }
    if (!t.leaf) {
      const int a = place(l - 1, t.first);
      const int c = t.count == 2 ? place(l - 1, t.first + 1) : -1;
      S.nodes[id].a = a;
      S.nodes[id].b = c;
    }
    return id;
  };
  place(L - 1, 0);
  S.depth = L;
  if (!link_tree(S)) throw Error("viability: internal error, the row tree is not in preorder");
}

}  // namespace

std::shared_ptr<const ViabilityTable> ViabilityTable::build(
    const ViabilityBounds& bounds, const ViabilityOptions& options,
    const std::function<void(double)>& progress) {
  const auto start = std::chrono::steady_clock::now();
  bounds.validate();
  if (!(options.tightening >= 0 && options.tightening < 0.5))
    throw Error("viability: tightening must be in [0, 0.5), got " + fmt(options.tightening));
  if (!(options.position_margin > 0 && options.position_margin < 0.5))
    throw Error("viability: position_margin must be in (0, 0.5), got " +
                fmt(options.position_margin));
  if (options.rho_factors.empty() || options.rho_factors.size() > 16)
    throw Error("viability: rho_factors needs 1..16 entries, got " +
                std::to_string(options.rho_factors.size()));
  for (double f : options.rho_factors)
    if (!(f > 0 && std::isfinite(f)))
      throw Error("viability: every rho factor must be finite and > 0, got " + fmt(f));
  if (options.block_rows < 1 || options.block_rows > 4096)
    throw Error("viability: block_rows must be 1..4096, got " + std::to_string(options.block_rows));
  if (options.max_horizon < 1)
    throw Error("viability: max_horizon must be >= 1, got " + std::to_string(options.max_horizon));

  std::shared_ptr<ViabilityTable> table(new ViabilityTable());
  table->bounds_ = bounds;
  table->options_ = options;
  table->key_ = key_for(bounds, options);
  bool trivial = false;
  table->scale_ = choose_scales(bounds, table->offset_, trivial);
  if (trivial) {
    if (progress) progress(1.0);
    table->build_seconds_ =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return table;
  }
  const double t = options.tightening;
  const Model md = make_model(bounds, table->scale_, table->offset_, t, options.between_samples);
  const double margin = options.position_margin;
  const long cap = options.max_horizon;

  // ρ*: search on log10 ρ of the smallest reachable fraction. The search caps the horizon lower,
  // since a lazy brake that needs very many steps is not the optimum anyway.
  const int evals = 29;
  int done = 0;
  auto objective = [&](double lr) {
    const Scan s = scan(md, std::pow(10.0, lr), margin, std::min(cap, 2000000l), nullptr, nullptr);
    ++done;
    if (progress) progress(0.6 * std::min(1.0, double(done) / evals));
    return s.objective;
  };
  // Coarse grid first, then the smallest ρ reaching 0.999 of the best fraction: the objective
  // has a plateau (no bound binds along any axis) and its low end is the fastest brake, so the
  // shortest horizon and the fewest rows.
  double best_lr = 0, best = -2;
  std::vector<double> grid;
  for (double lr = -8; lr <= 8.001; lr += 1.0) {
    const double v = objective(lr);
    grid.push_back(v);
    // The fraction cannot exceed 1 (the box itself); once it is reached, or once it falls past
    // its peak, larger ρ only gives lazier brakes with longer horizons.
    if (v > best) best = v, best_lr = lr;
    if (best >= 0.999 || (best > 0 && v < 0.999 * best)) break;
  }
  if (best > 0) {
    int first = 0;
    while (grid[first] < 0.999 * best) ++first;
    if (first > 0) {
      double a = -8 + (first - 1), c = -8 + first;  // objective(a) low, objective(c) good
      for (int it = 0; it < 12; ++it) {
        const double mid = 0.5 * (a + c);
        (objective(mid) >= 0.999 * best ? c : a) = mid;
      }
      best_lr = c;
    } else {
      best_lr = -8;
    }
  }
  if (!(best > 0))
    throw Error("viability: no stabilising brake found for " + bounds.to_string() +
                " within a horizon of " + std::to_string(cap) + " steps");

  const int n = bounds.orders;
  const int sets = static_cast<int>(options.rho_factors.size());
  for (int i = 0; i < sets; ++i) {
    const double rho = std::pow(10.0, best_lr) * options.rho_factors[i];
    RowSink sink;
    RowVectorXd K;
    const Scan s = scan(md, rho, margin, cap, &sink, &K);
    if (s.objective < 0) {
      if (i == 0)
        throw Error("viability: the brake with R = " + fmt(rho) + " needs more than " +
                    std::to_string(cap) + " steps (max_horizon) for " + bounds.to_string());
      continue;  // a family member that fails is skipped; the union stays control invariant
    }
    Set S;
    S.rho = rho;
    S.horizon = s.horizon;
    S.gain.resize(n - 1);
    // û = −K̂ ẑ  ⇒  u = −Σ K̂_k b_N / s_k · x_k
    for (int k = 1; k < n; ++k) S.gain(k - 1) = K(k - 1) * bounds.rate(n - 1) / table->scale_(k);
    S.w = std::move(sink.w);
    S.lo = std::move(sink.lo);
    S.hi = std::move(sink.hi);
    S.step = std::move(sink.step);
    S.order = std::move(sink.order);
    long ph = 0;
    for (std::size_t r = 0; r < S.step.size(); ++r)
      if (S.order[r] == 0) ph = std::max<long>(ph, S.step[r] + 1);
    S.position_horizon = ph;
    build_tree(S, n, options.block_rows);
    table->sets_.push_back(std::move(S));
    if (progress) progress(0.6 + 0.4 * double(i + 1) / sets);
  }
  table->build_seconds_ =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return table;
}

bool ViabilityTable::made_from(const ViabilityBounds& b, const ViabilityOptions& o) const {
  auto same = [](double x, double y) { return std::memcmp(&x, &y, sizeof x) == 0; };
  const ViabilityBounds& m = bounds_;
  if (m.orders != b.orders || !same(m.dt, b.dt) || !same(m.angle_lower, b.angle_lower) ||
      !same(m.angle_upper, b.angle_upper) || m.rate.size() != b.rate.size())
    return false;
  for (int i = 0; i < b.rate.size(); ++i)
    if (!same(m.rate(i), b.rate(i))) return false;
  const ViabilityOptions& p = options_;
  if (!same(p.tightening, o.tightening) || !same(p.position_margin, o.position_margin) ||
      p.rho_factors.size() != o.rho_factors.size() || p.block_rows != o.block_rows ||
      p.max_horizon != o.max_horizon || p.between_samples != o.between_samples)
    return false;
  for (std::size_t i = 0; i < o.rho_factors.size(); ++i)
    if (!same(p.rho_factors[i], o.rho_factors[i])) return false;
  return true;
}

long ViabilityTable::rows() const {
  long r = 0;
  for (const auto& s : sets_) r += s.rows();
  return r;
}

std::size_t ViabilityTable::bytes() const {
  std::size_t b = sizeof(*this);
  for (const auto& s : sets_) {
    b += sizeof(Set) +
         sizeof(double) * (s.w.size() + s.lo.size() + s.hi.size() + s.box.size() + s.walk.size() +
                           s.walk_rows.size() + s.gain.size()) +
         sizeof(std::int32_t) * s.step.size() + s.order.size() + sizeof(Node) * s.nodes.size();
  }
  return b;
}

std::string ViabilityTable::to_string() const {
  std::ostringstream o;
  o << "ViabilityTable{" << bounds_.to_string() << ", key=" << std::hex << key_ << std::dec
    << ", sets=[";
  for (int i = 0; i < sets(); ++i) {
    const Set& s = sets_[i];
    o << (i ? ", " : "") << "{rho=" << fmt(s.rho) << ", rows=" << s.rows()
      << ", horizon=" << s.horizon << ", angle_horizon=" << s.position_horizon
      << ", nodes=" << s.nodes.size() << "}";
  }
  o << "], bytes=" << bytes() << "}";
  return o.str();
}

double ViabilityTable::brake(int i, const double* x) const {
  const Set& s = sets_[i];
  double u = 0;
  for (int k = 1; k < bounds_.orders; ++k) u -= s.gain(k - 1) * x[k];
  return u;
}

// ---- cache file -------------------------------------------------------------------------------

namespace {

struct Writer {
  std::ofstream f;
  Hash sum;
  template <class T>
  void put(const T& v) {
    f.write(reinterpret_cast<const char*>(&v), sizeof v);
    sum.add(v);
  }
  template <class T>
  void vec(const std::vector<T>& v) {
    put(static_cast<std::uint64_t>(v.size()));
    if (!v.empty()) {
      f.write(reinterpret_cast<const char*>(v.data()), sizeof(T) * v.size());
      sum.bytes(v.data(), sizeof(T) * v.size());
    }
  }
};

struct Reader {
  std::ifstream f;
  std::string path;
  Hash sum;
  void fail(const std::string& what) {
    throw Error("viability: cache file '" + path + "' " + what);
  }
  template <class T>
  T get() {
    T v;
    if (!f.read(reinterpret_cast<char*>(&v), sizeof v)) fail("is truncated");
    sum.add(v);
    return v;
  }
  template <class T>
  void vec(std::vector<T>& v, std::uint64_t limit) {
    const auto n = get<std::uint64_t>();
    if (n > limit) fail("is corrupt (an array of " + std::to_string(n) + " entries)");
    v.resize(n);
    if (n && !f.read(reinterpret_cast<char*>(v.data()), sizeof(T) * n)) fail("is truncated");
    if (n) sum.bytes(v.data(), sizeof(T) * n);
  }
};

}  // namespace

void ViabilityTable::save(const std::string& path) const {
  Writer w;
  w.f.open(path, std::ios::binary | std::ios::trunc);
  if (!w.f) throw Error("viability: cannot write cache file '" + path + "'");
  w.f.write(kMagic, sizeof kMagic);
  w.put(kFormatVersion);
  w.put(key_);
  w.put(bounds_.orders);
  w.put(bounds_.dt);
  w.put(bounds_.angle_lower);
  w.put(bounds_.angle_upper);
  for (int i = 0; i < bounds_.orders; ++i) w.put(bounds_.rate(i));
  w.put(options_.tightening);
  w.put(options_.position_margin);
  w.vec(options_.rho_factors);
  w.put(options_.block_rows);
  w.put(options_.max_horizon);
  w.put(static_cast<std::uint8_t>(options_.between_samples));
  for (int i = 0; i < bounds_.orders; ++i) w.put(scale_(i));
  w.put(offset_);
  w.put(static_cast<std::uint32_t>(sets_.size()));
  for (const Set& s : sets_) {
    for (int k = 0; k < s.gain.size(); ++k) w.put(s.gain(k));
    w.put(s.rho);
    w.put(s.horizon);
    w.put(s.position_horizon);
    w.put(s.depth);
    w.vec(s.w);
    w.vec(s.lo);
    w.vec(s.hi);
    w.vec(s.step);
    w.vec(s.order);
    w.vec(s.nodes);
    w.vec(s.box);
  }
  const std::uint64_t check = w.sum.h;
  w.f.write(reinterpret_cast<const char*>(&check), sizeof check);
  w.f.close();
  if (!w.f) throw Error("viability: writing cache file '" + path + "' failed");
}

std::shared_ptr<const ViabilityTable> ViabilityTable::load(const std::string& path,
                                                           std::uint64_t expected_key) {
  Reader r;
  r.path = path;
  r.f.open(path, std::ios::binary);
  if (!r.f) r.fail("cannot be opened");
  char magic[8];
  if (!r.f.read(magic, sizeof magic) || std::memcmp(magic, kMagic, sizeof magic) != 0)
    r.fail("is not a viability table");
  const auto version = r.get<std::uint32_t>();
  if (version != kFormatVersion)
    r.fail("has format version " + std::to_string(version) + ", this build reads " +
           std::to_string(kFormatVersion));
  const auto key = r.get<std::uint64_t>();
  if (key != expected_key) {
    std::ostringstream o;
    o << "has key " << std::hex << key << ", expected " << expected_key
      << " (other bounds, step or construction parameters)";
    r.fail(o.str());
  }
  std::shared_ptr<ViabilityTable> t(new ViabilityTable());
  ViabilityBounds& b = t->bounds_;
  b.orders = r.get<int>();
  if (b.orders < 1 || b.orders > 8) r.fail("is corrupt (orders " + std::to_string(b.orders) + ")");
  b.dt = r.get<double>();
  b.angle_lower = r.get<double>();
  b.angle_upper = r.get<double>();
  b.rate.resize(b.orders);
  for (int i = 0; i < b.orders; ++i) b.rate(i) = r.get<double>();
  ViabilityOptions& o = t->options_;
  o.tightening = r.get<double>();
  o.position_margin = r.get<double>();
  r.vec(o.rho_factors, 16);
  o.block_rows = r.get<int>();
  o.max_horizon = r.get<long>();
  o.between_samples = r.get<std::uint8_t>() != 0;
  if (key_for(b, o) != key) r.fail("is corrupt (its contents do not match its key)");
  t->key_ = key;
  const int n = b.orders;
  t->scale_.resize(n);
  for (int i = 0; i < n; ++i) t->scale_(i) = r.get<double>();
  t->offset_ = r.get<double>();
  const auto sets = r.get<std::uint32_t>();
  if (sets > 16) r.fail("is corrupt (" + std::to_string(sets) + " sets)");
  const std::uint64_t big = 1ull << 34;
  for (std::uint32_t i = 0; i < sets; ++i) {
    Set s;
    s.gain.resize(n - 1);
    for (int k = 0; k < n - 1; ++k) s.gain(k) = r.get<double>();
    s.rho = r.get<double>();
    s.horizon = r.get<long>();
    s.position_horizon = r.get<long>();
    s.depth = r.get<int>();
    r.vec(s.w, big);
    r.vec(s.lo, big);
    r.vec(s.hi, big);
    r.vec(s.step, big);
    r.vec(s.order, big);
    r.vec(s.nodes, big);
    r.vec(s.box, big);
    const std::size_t rows = s.lo.size(), nodes = s.nodes.size();
    // The tree must be in preorder (children after their parent), so the search cannot loop.
    const bool ok = s.w.size() == rows * n && s.hi.size() == rows && s.step.size() == rows &&
                    s.order.size() == rows && s.box.size() == nodes * (2 * n + 2) && nodes > 0 &&
                    s.depth > 0 && s.depth < 64 && link_tree(s);
    if (!ok) r.fail("is corrupt (set " + std::to_string(i) + " is inconsistent)");
    t->sets_.push_back(std::move(s));
  }
  const std::uint64_t expected = r.sum.h;
  std::uint64_t check = 0;
  if (!r.f.read(reinterpret_cast<char*>(&check), sizeof check)) r.fail("is truncated");
  if (check != expected) r.fail("is corrupt (checksum mismatch)");
  return t;
}

}  // namespace rrnn
