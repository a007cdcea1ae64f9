#include "rrnn/governor.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <kdl/chain.hpp>
#include <limits>
#include <random>
#include <sstream>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/reference.hpp"
#include "rrnn/simulator.hpp"
#include "rrnn/taylor.hpp"
#include "rrnn/viability.hpp"

namespace rrnn {
namespace {

using detail::fmt;
constexpr int kMaxK = kMaxPathOrder;   // highest derivative of s(t) handled
constexpr int kGovernorMaxOrders = 8;  // as the cascade (RrnnConfig::orders)

/// G_p(x) = Σ_S sign_S (x − shift_S)_+^p / p! for p = 0..P into g[0..P]: with ṡ = v/ΠT · G_N,
/// s^(k) = v/ΠT · G_{N+1−k} for the ramp ṡ = v (step ∗ box_T1 ∗ … ∗ box_TN).
void box_sums(const std::vector<double>& shift, const std::vector<double>& sign, double x, int P,
              double* g) {
  for (int p = 0; p <= P; ++p) g[p] = 0;
  for (std::size_t i = 0; i < shift.size(); ++i) {
    const double y = x - shift[i];
    if (!(y > 0)) continue;
    double term = sign[i];
    g[0] += term;
    for (int p = 1; p <= P; ++p) {
      term *= y / p;
      g[p] += term;
    }
  }
}

void subset_sums(const std::vector<double>& widths, std::vector<double>& shift,
                 std::vector<double>& sign) {
  const std::size_t m = widths.size();
  shift.assign(std::size_t{1} << m, 0.0);
  sign.assign(std::size_t{1} << m, 1.0);
  for (std::size_t mask = 0; mask < shift.size(); ++mask) {
    for (std::size_t i = 0; i < m; ++i) {
      if (mask & (std::size_t{1} << i)) {
        shift[mask] += widths[i];
        sign[mask] = -sign[mask];
      }
    }
  }
}

/// The joint reference of the path at its own timing, sampled every dt: row-major
/// [sample][order 0..N][joint], and what one needs to check a re-timing against the bounds.
struct Profile {
  int orders = 0, n = 0;
  double dt = 0;
  long samples = 0;
  std::vector<double> values;
  Eigen::MatrixXd bound;  // N × n: share · min(−lower, upper) of orders 1..N (inf: none)
  // Per joint, the strict filter's viable sets (empty: not checked).
  std::vector<std::shared_ptr<const ViabilityTable>> tables;

  std::size_t stride() const { return static_cast<std::size_t>(orders + 1) * n; }
  /// Row of order k (0..N) of sample i.
  const double* row(long i, int k) const { return values.data() + i * stride() + k * n; }
  long index(double s, long first, long last) const {
    return std::clamp(std::lround(s / dt), first, last);
  }
};

/// "rad" or "m": the unit of joint j's position (revolute or prismatic) in messages.
const char* position_unit(const RobotModel& model, int j) {
  int moving = 0;
  for (const KDL::Segment& segment : model.chain().segments) {
    const KDL::Joint::JointType type = segment.getJoint().getType();
    if (type == KDL::Joint::None) continue;
    if (moving++ == j) {
      return (type == KDL::Joint::TransAxis || type == KDL::Joint::TransX ||
              type == KDL::Joint::TransY || type == KDL::Joint::TransZ)
                 ? "m"
                 : "rad";
    }
  }
  return "rad";
}

/// "tool at (x, y, z) m": where the path puts the tool at path time t (s), for messages.
std::string tool_at(const Path& path, double t) {
  Eigen::Vector3d r, v;
  path.sample(t, r, v);
  return "tool at (" + fmt(r.x()) + ", " + fmt(r.y()) + ", " + fmt(r.z()) + ") m";
}

/// Bytes the profile of a path (every step, orders 0..N, every joint) may hold.
constexpr double kMaxProfileBytes = 4e9;

/// Margin of the viability check: the reference's derivatives, scaled up by this, must still
/// lie in a viable set, so that the tracking state (within ~1e-9 of it) leaves the filter idle.
constexpr double kViableMargin = 1.02;

/// θ_d^(k) of joint j at a sample: Σ_l θ_p^(l)(s) B_{k,l} (Faà di Bruno), k ≥ 1.
double composed(const Profile& prof, long i, int j, int k, double bell[kMaxK + 2][kMaxK + 2]) {
  double v = 0;
  for (int l = 1; l <= k; ++l) v += prof.row(i, l)[j] * bell[k][l];
  return v;
}

/// Largest |θ_d^(k)| / (share b_k) over the given s-samples of a ramp, k = 1..N, into ratio.
/// sd[i*(N+1) + k] = s^(k) at sample i. With `viable`, a sample whose reference state (scaled
/// by kViableMargin) is outside every viable set of some joint counts as infinitely bad.
double check_samples(const Profile& prof, const std::vector<double>& sd, int count, long first,
                     long last, double* ratio, bool viable) {
  const int N = prof.orders;
  double bell[kMaxK + 2][kMaxK + 2];
  double worst = 0;
  double x[kMaxK + 1];
  for (int i = 0; i < count; ++i) {
    const double* sk = &sd[static_cast<std::size_t>(i) * (N + 1)];  // sk[k] = s^(k)
    taylor::partial_bell(sk, N, bell);
    const long at = prof.index(sk[0], first, last);
    for (int j = 0; j < prof.n; ++j) {
      for (int k = 1; k <= N; ++k) {
        const double v = composed(prof, at, j, k, bell);
        if (k < N) x[k] = kViableMargin * v;
        const double r = std::abs(v) / prof.bound(k - 1, j);
        if (ratio && r > ratio[k - 1]) ratio[k - 1] = r;
        if (r > worst) worst = r;
      }
      if (!ratio && worst > 1.0) return worst;  // a search only needs to know it fails
      if (viable && !prof.tables.empty()) {
        x[0] = prof.row(at, 0)[j];
        if (!prof.tables[j]->contains(x)) return std::numeric_limits<double>::infinity();
      }
    }
  }
  return worst;
}

}  // namespace

std::string GovernorConfig::to_string() const {
  std::ostringstream out;
  out << "GovernorConfig(share=" << fmt(share) << ", min_box=" << fmt(min_box)
      << " s, check_samples=" << check_samples << ", ik_gain=" << fmt(ik_gain)
      << " 1/s, null_gain=" << fmt(null_gain) << " 1/s, viable=" << (viable ? "true" : "false")
      << ", max_speed=" << fmt(max_speed) << ", min_singular_value=" << fmt(min_singular_value)
      << " m, max_ik_error=" << fmt(max_ik_error) << " m, max_plan_ratio=" << fmt(max_plan_ratio)
      << ", max_plan_extra=" << fmt(max_plan_extra) << " s)";
  return out.str();
}

double GovernorPiece::up_duration() const {
  double d = 0;
  for (double w : up) d += w;
  return d;
}
double GovernorPiece::down_duration() const {
  double d = 0;
  for (double w : down) d += w;
  return d;
}

namespace {

/// Plans one ramp of a piece: box widths whose composed joint reference stays within the
/// profile's bounds, searched for the shortest total.
class RampDesigner {
 public:
  RampDesigner(const Profile& prof, const GovernorConfig& config, long first, long last)
      : prof_(prof), config_(config), first_(first), last_(last) {}

  /// A ramp's speeds and where it sits: Start: ṡ from v_from to v_to starting at s = anchor;
  /// End: the same, ending at s = anchor; Land: from v_from to rest, landing exactly on anchor
  /// (evaluated from the landing backwards, as Governor::progress does).
  struct Spec {
    enum Mode { kStart, kEnd, kLand };
    double v_from = 0, v_to = 0, anchor = 0;
    Mode mode = kStart;
  };
  static Spec up_spec(double v, double s_anchor, bool up) {
    return up ? Spec{0.0, v, s_anchor, Spec::kStart} : Spec{v, 0.0, s_anchor, Spec::kLand};
  }

  /// Checks a ramp 0 → v (up = true: starting at s_anchor; else landing at s_anchor).
  /// `samples`: points checked (0: config.check_samples).
  double check(const std::vector<double>& widths, double v, double s_anchor, bool up, double* ratio,
               bool viable = false, int samples = 0) {
    return check(widths, up_spec(v, s_anchor, up), ratio, viable, samples);
  }

  double check(const std::vector<double>& widths, const Spec& spec, double* ratio,
               bool viable = false, int samples = 0) {
    const int N = prof_.orders;
    subset_sums(widths, shift_, sign_);
    double product = 1, duration = 0;
    for (double w : widths) {
      product *= w;
      duration += w;
    }
    const bool land = spec.mode == Spec::kLand;
    const double scale = (land ? spec.v_from : spec.v_to - spec.v_from) / product;
    const double s0 = spec.mode == Spec::kEnd
                          ? spec.anchor - 0.5 * (spec.v_from + spec.v_to) * duration
                          : spec.anchor;
    const int count = std::max(16, samples > 0 ? samples : config_.check_samples);
    sd_.resize(static_cast<std::size_t>(count) * (N + 1));
    double g[kMaxK + 2];
    for (int i = 0; i < count; ++i) {
      const double tau = duration * (i + 0.5) / count;
      box_sums(shift_, sign_, tau, N + 1, g);
      double* x = &sd_[static_cast<std::size_t>(i) * (N + 1)];
      if (!land) {
        x[0] = s0 + spec.v_from * tau + scale * g[N + 1];
        x[1] = spec.v_from + scale * g[N];
        for (int k = 2; k <= N; ++k) x[k] = scale * g[N + 1 - k];
      } else {
        x[0] = s0 - scale * g[N + 1];
        for (int k = 1; k <= N; ++k) x[k] = ((k % 2) ? 1.0 : -1.0) * scale * g[N + 1 - k];
      }
    }
    return check_samples(prof_, sd_, count, first_, last_, ratio, viable);
  }

  /// Short widths for a ramp to speed v: a search over box shapes, each scaled by bisection to
  /// the shortest that passes a coarse check, then refined box by box; the winner is verified
  /// at full resolution and against the viable sets, and stretched until it passes both.
  /// `quick` (used while searching the speed of a short piece) tries only geometric shapes.
  std::vector<double> design(double v, double s_anchor, bool up, bool quick = false) {
    return design(up_spec(v, s_anchor, up), quick);
  }

  std::vector<double> design(const Spec& spec, bool quick = false) {
    const int N = prof_.orders;
    const int free = N - 1;  // the last box only shapes θ_d^(N+1), which no bound limits
    const int coarse = std::max(64, config_.check_samples / 2);
    std::vector<double> best;
    double best_sum = std::numeric_limits<double>::infinity();
    auto widths_for = [&](const std::vector<double>& shape, double a) {
      std::vector<double> w(N);
      for (int i = 0; i < free; ++i) w[i] = std::max(config_.min_box, a * shape[i]);
      w[N - 1] = config_.min_box;
      return w;
    };
    auto fits = [&](const std::vector<double>& w) {
      return check(w, spec, nullptr, false, coarse) <= 1.0;
    };
    auto stretched = [&](const std::vector<double>& w) {
      // Full resolution, then the viable sets (they cost most): the free boxes are stretched by
      // the smallest factor (found by doubling, then bisection to 1 %) at which both pass.
      auto scaled = [&](double f) {
        std::vector<double> x = w;
        for (int i = 0; i < free; ++i) x[i] *= f;
        return x;
      };
      auto passes = [&](const std::vector<double>& x) {
        return check(x, spec, nullptr, false) <= 1.0 && check(x, spec, nullptr, true) <= 1.0;
      };
      if (passes(w)) return w;
      double lo = 1.0, hi = 1.05;
      while (!passes(scaled(hi))) {
        lo = hi;
        hi *= 2;
        if (hi > 1e4) return std::vector<double>{};
      }
      while (hi / lo > 1.01) {
        const double mid = std::sqrt(lo * hi);
        (passes(scaled(mid)) ? hi : lo) = mid;
      }
      return scaled(hi);
    };
    if (free == 0) return stretched(widths_for({}, 0));
    // Shapes: geometric ratios and a seeded random set (deterministic plans).
    std::vector<std::vector<double>> shapes;
    const std::vector<double> ratios =
        quick ? std::vector<double>{0.5, 1.0, 2.0}
              : std::vector<double>{0.35, 0.5, 0.7, 1.0, 1.4, 2.0, 2.8};
    for (double r : ratios) {
      std::vector<double> shape(free);
      for (int i = 0; i < free; ++i) shape[i] = std::pow(r, i);
      shapes.push_back(shape);
    }
    std::mt19937_64 rng(12345);
    std::normal_distribution<double> normal(0.0, 0.7);
    const int random_shapes = quick ? 0 : (N <= 5 ? 48 : 8);
    for (int t = 0; t < random_shapes; ++t) {
      std::vector<double> shape(free);
      for (double& x : shape) x = std::exp(normal(rng));
      shapes.push_back(shape);
    }
    for (const auto& shape : shapes) {
      // Bisection on the scale a: larger a, smaller derivatives of s.
      double hi = 1.0;
      int grow = 0;
      while (!fits(widths_for(shape, hi)) && grow < 40) {
        hi *= 2;
        ++grow;
      }
      if (grow == 40) continue;
      double lo = hi / 2;
      if (grow == 0) {
        lo = hi;
        while (lo > 1e-4 && fits(widths_for(shape, lo / 2))) lo /= 2;
        hi = lo;
        lo = hi / 2;
      }
      for (int it = 0; it < (quick ? 7 : 12); ++it) {
        const double mid = std::sqrt(lo * hi);
        (fits(widths_for(shape, mid)) ? hi : lo) = mid;
      }
      const std::vector<double> w = widths_for(shape, hi);
      double sum = 0;
      for (double x : w) sum += x;
      if (sum < best_sum) {
        best_sum = sum;
        best = w;
      }
    }
    if (best.empty()) return best;
    if (!quick) {
      // Refinement: shrink one box at a time while the ramp still fits.
      for (double f : {0.8, 0.9, 0.95}) {
        for (int i = 0; i < free; ++i) {
          for (int tries = 0; tries < 8; ++tries) {
            std::vector<double> w = best;
            w[i] = std::max(config_.min_box, w[i] * f);
            if (w[i] == best[i] || !fits(w)) break;
            best = w;
          }
        }
      }
    }
    return stretched(best);
  }

 private:
  const Profile& prof_;
  const GovernorConfig& config_;
  long first_, last_;
  std::vector<double> shift_, sign_, sd_;
};

double total(const std::vector<double>& widths) {
  double d = 0;
  for (double w : widths) d += w;
  return d;
}

/// True when every joint's reference state at profile sample i, at speed ṡ = speed (its
/// derivatives scaled by speed^k and by kViableMargin), lies in that joint's viable sets.
bool viable_at(const Profile& prof, long i, double speed) {
  double x[kMaxK + 1];
  for (int j = 0; j < prof.n; ++j) {
    x[0] = prof.row(i, 0)[j];
    double vk = 1;
    for (int k = 1; k < prof.orders; ++k) {
      vk *= speed;
      x[k] = kViableMargin * prof.row(i, k)[j] * vk;
    }
    if (!prof.tables[j]->contains(x)) return false;
  }
  return true;
}

/// The slowdowns of a piece cruising at v, whose ramps up and down are designed: the stretches
/// (every 10th profile sample) where the reference at v leaves the viable sets, each widened and
/// run at the largest of 0.9 v · 0.95^m that keeps it viable, with ramps into and out of it.
/// False when they do not fit between the piece's ramps; the caller then slows the whole piece.
bool plan_slowdowns(const Profile& prof, RampDesigner& designer, GovernorPiece& piece, double v,
                    const std::vector<double>& up, const std::vector<double>& down, long first,
                    long last) {
  using Spec = RampDesigner::Spec;
  const double dt = prof.dt;
  const double s_up = piece.s_begin + 0.5 * v * total(up);
  const double s_down = piece.s_end - 0.5 * v * total(down);
  // Stretches closer than this (s of path time) share one slowdown: two ramps cost more.
  constexpr double kJoin = 2.0;
  std::vector<std::pair<double, double>> zones;
  for (long i = first; i <= last; i += 10) {
    if (viable_at(prof, i, v)) continue;
    const double at = static_cast<double>(i) * dt;
    if (!zones.empty() && at - zones.back().second <= kJoin) {
      zones.back().second = at;
    } else {
      zones.emplace_back(at, at);
    }
  }
  if (zones.empty()) return false;
  piece.slowdowns.clear();
  double s_free = s_up;  // the cruise at v may start to slow down from here
  const long i_first = std::clamp(static_cast<long>(std::ceil(s_up / dt)), first, last);
  const long i_last = std::clamp(static_cast<long>(std::floor(s_down / dt)), first, last);
  for (const auto& [a, b] : zones) {
    long ia = std::clamp(static_cast<long>(std::floor(a / dt)), i_first, i_last);
    long ib = std::clamp(static_cast<long>(std::ceil(b / dt)), i_first, i_last);
    auto stretch_viable = [&](double speed) {
      for (long i = ia; i <= ib; i += 10)
        if (!viable_at(prof, i, speed)) return false;
      return viable_at(prof, ib, speed);
    };
    // The sets are not star-shaped along the re-timing (x_k scales as speed^k): next to a
    // stretch that is not viable at v, a sample can be viable at v but not at some speed the
    // ramps pass through. The slow stretch grows over such samples until the ramps' speeds
    // (9 points of [slow speed, v]) are viable on both sides of it.
    double slow = 0.9 * v;
    auto bad_between = [&](long i) {
      for (int g = 0; g <= 8; ++g)
        if (!viable_at(prof, i, slow + (v - slow) * g / 8.0)) return true;
      return false;
    };
    for (int round = 0; round < 12; ++round) {
      int tries = 0;
      while (!stretch_viable(slow) && ++tries < 80) slow *= 0.95;
      if (tries >= 80) return false;
      bool grew = false;
      while (ia - 10 >= i_first && bad_between(ia - 10)) ia -= 10, grew = true;
      while (ib + 10 <= i_last && bad_between(ib + 10)) ib += 10, grew = true;
      if (!grew) break;
    }
    if (!stretch_viable(slow)) return false;
    bool done = false;
    for (int attempt = 0; attempt < 4 && !done; ++attempt) {
      const double widen = 0.25 * attempt;  // s of path time on each side
      GovernorSlowdown z;
      z.s_begin = std::max(static_cast<double>(ia) * dt - widen, s_free);
      z.s_end = std::min(static_cast<double>(ib) * dt + widen, s_down);
      z.speed = slow;
      if (!(z.s_end > z.s_begin)) return false;
      z.down = designer.design(Spec{v, z.speed, z.s_begin, Spec::kEnd});
      if (z.down.empty()) continue;
      z.up = designer.design(Spec{z.speed, v, z.s_end, Spec::kStart});
      if (z.up.empty()) continue;
      const double s_in = z.s_begin - 0.5 * (v + z.speed) * total(z.down);
      const double s_out = z.s_end + 0.5 * (v + z.speed) * total(z.up);
      if (s_in < s_free || s_out > s_down) continue;
      piece.slowdowns.push_back(z);
      s_free = s_out;
      done = true;
    }
    if (!done) return false;
  }
  return true;
}

}  // namespace

Governor::Governor(const RobotModel& model, const Path& path, const Eigen::VectorXd& q0,
                   const Limits& limits, int orders, double dt, const GovernorConfig& config)
    : path_(path), config_(config), orders_(orders), dt_(dt) {
  if (orders < 1 || orders > kGovernorMaxOrders) {
    throw Error("governor: orders N must be 1.." + std::to_string(kGovernorMaxOrders) + ", got " +
                std::to_string(orders));
  }
  if (!(std::isfinite(dt) && dt > 0)) throw Error("governor: dt must be > 0 s, got " + fmt(dt));
  if (!(config.share > 0 && config.share <= 1)) {
    throw Error("governor: share must be in (0, 1], got " + fmt(config.share));
  }
  if (!(std::isfinite(config.min_box) && config.min_box > 0)) {
    throw Error("governor: min_box must be > 0 s, got " + fmt(config.min_box));
  }
  if (config.check_samples < 16 || config.check_samples > 1000000) {
    throw Error("governor: check_samples must be in 16..1000000, got " +
                std::to_string(config.check_samples));
  }
  if (!(std::isfinite(config.max_speed) && config.max_speed >= 1)) {
    throw Error("governor: max_speed must be finite and >= 1 (the path's own speed), got " +
                fmt(config.max_speed));
  }
  if (!(std::isfinite(config.ik_gain) && config.ik_gain >= 0)) {
    throw Error("governor: ik_gain must be finite and >= 0 1/s, got " + fmt(config.ik_gain));
  }
  if (!(std::isfinite(config.null_gain) && config.null_gain >= 0)) {
    throw Error("governor: null_gain must be finite and >= 0 1/s, got " + fmt(config.null_gain));
  }
  if (!(std::isfinite(config.min_singular_value) && config.min_singular_value > 0)) {
    throw Error("governor: min_singular_value must be finite and > 0 m, got " +
                fmt(config.min_singular_value));
  }
  if (!(std::isfinite(config.max_ik_error) && config.max_ik_error > 0)) {
    throw Error("governor: max_ik_error must be finite and > 0 m, got " + fmt(config.max_ik_error));
  }
  if (!(std::isfinite(config.max_plan_ratio) && config.max_plan_ratio >= 1)) {
    throw Error("governor: max_plan_ratio must be finite and >= 1, got " +
                fmt(config.max_plan_ratio));
  }
  if (!(std::isfinite(config.max_plan_extra) && config.max_plan_extra >= 0)) {
    throw Error("governor: max_plan_extra must be finite and >= 0 s, got " +
                fmt(config.max_plan_extra));
  }
  limits.validate(model.n_joints(), orders, model.joint_names());
  plan(model, q0, limits);
}

void Governor::plan(const RobotModel& model, const Eigen::VectorXd& q0, const Limits& limits) {
  const int N = orders_;
  const int n = model.n_joints();
  Profile prof;
  prof.orders = N;
  prof.n = n;
  prof.dt = dt_;
  prof.bound.resize(N, n);
  for (int k = 1; k <= N; ++k) {
    for (int j = 0; j < n; ++j) {
      prof.bound(k - 1, j) = config_.share * std::min(-limits.lower[k](j), limits.upper[k](j));
    }
  }
  // The joint reference along the path at its own timing, as the controller's would be.
  IkReferenceConfig ik;
  ik.orders = N;
  ik.dt = dt_;
  ik.task_gain = config_.ik_gain;
  ik.null_gain = config_.null_gain;
  ik.null_target = config_.null_target;
  IkReference reference(model, ik);
  reference.reset(q0);
  const double T = path_.duration();
  // The profile holds (N + 1) n doubles per step of the path: refuse before allocating a table
  // that cannot fit (a path of 1e12 s at 1 ms asked for 4e17 bytes and died in bad_alloc).
  const double samples = std::floor(T / dt_ + 1e-9) + 1;
  const double bytes = samples * static_cast<double>(prof.stride()) * sizeof(double);
  if (!(bytes <= kMaxProfileBytes)) {
    throw Error("governor: profiling the path's " + fmt(T) + " s at dt = " + fmt(dt_) +
                    " s needs " + fmt(samples) + " samples (" + fmt(bytes / 1e9) +
                    " GB), more than the " + fmt(kMaxProfileBytes / 1e9) +
                    " GB the profile may hold: give a shorter duration or a larger dt",
                "duration");
  }
  prof.samples = static_cast<long>(samples);
  prof.values.resize(static_cast<std::size_t>(prof.samples) * prof.stride());
  Eigen::MatrixXd peak = Eigen::MatrixXd::Zero(N, n);
  // One line that says where on the path and why: the run is refused before it starts.
  const auto refuse = [this](double t, const std::string& why) {
    throw Error("governor: the path cannot be followed at path time t = " + fmt(t) + " s (" +
                tool_at(path_, t) + "): " + why);
  };
  Kinematics kinematics(model);
  Eigen::Vector3d tip;
  Matrix3Xd jacobian(3, n);
  const std::vector<std::string>& names = model.joint_names();
  for (long i = 0; i < prof.samples; ++i) {
    const double t = i * dt_;
    const Result r = reference.advance(path_, t);
    if (is_error(r)) {
      refuse(t, "the joint reference is not finite (" + std::string(rrnn::to_string(r)) +
                    "): the path runs through a singular configuration");
    }
    const double ik_error = reference.task_error().norm();
    if (!(ik_error <= config_.max_ik_error)) {
      refuse(t, "the joint reference is " + fmt(ik_error) + " m off the path (at most " +
                    fmt(config_.max_ik_error) +
                    " m): a stretch the arm cannot reach or follow (out of reach, or singular)");
    }
    const Eigen::MatrixXd& d = reference.derivatives();
    for (int j = 0; j < n; ++j) {
      const double angle = d(0, j);
      if (!(angle >= limits.lower[0](j) && angle <= limits.upper[0](j))) {
        const bool low = !(angle >= limits.lower[0](j));
        refuse(t, "joint " + std::to_string(j + 1) + " (" + names[static_cast<std::size_t>(j)] +
                      ")'s reference reaches " + fmt(angle) + " " + position_unit(model, j) +
                      ", beyond its angle bound " +
                      fmt(low ? limits.lower[0](j) : limits.upper[0](j)) + " " +
                      position_unit(model, j));
      }
    }
    if (i % 10 == 0) {
      kinematics.position_jacobian(d.row(0).transpose(), tip, jacobian);
      const Eigen::Matrix3d gram = jacobian * jacobian.transpose();
      const double sigma_min = std::sqrt(
          std::max(0.0, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(gram, Eigen::EigenvaluesOnly)
                            .eigenvalues()(0)));
      if (!(sigma_min >= config_.min_singular_value)) {
        refuse(t, "the position Jacobian's smallest singular value falls to " + fmt(sigma_min) +
                      " m/rad (at least " + fmt(config_.min_singular_value) +
                      " m/rad): too near a singular configuration");
      }
    }
    double* row = prof.values.data() + static_cast<std::size_t>(i) * prof.stride();
    for (int k = 0; k <= N; ++k) {
      for (int j = 0; j < n; ++j) {
        row[k * n + j] = d(k, j);
        if (k > 0) peak(k - 1, j) = std::max(peak(k - 1, j), std::abs(d(k, j)));
      }
    }
  }
  planned_shares_ = Eigen::VectorXd::Zero(N);

  // Identity: the path's own timing is C^5 at its rest points and within share · b_k.
  bool within = true;
  for (int k = 1; k <= N; ++k) {
    for (int j = 0; j < n; ++j) {
      const double r = peak(k - 1, j) / prof.bound(k - 1, j);
      planned_shares_(k - 1) = std::max(planned_shares_(k - 1), r);
      within &= r <= 1.0;
    }
  }
  if (config_.viable) {
    for (int j = 0; j < n; ++j) {
      prof.tables.push_back(viability_table(ViabilityBounds::from_limits(limits, j, dt_, N)));
    }
  }
  // A reference whose angle alone leaves the viable sets (it crosses, or nearly touches, an
  // angle bound) stays outside at any speed: no re-timing keeps the filter idle there, and
  // slowing down would only stretch the run, so the sets are left to the filter.
  if (!prof.tables.empty()) {
    double x[kMaxK + 1] = {0};
    for (long i = 0; i < prof.samples; ++i) {
      for (int j = 0; j < n; ++j) {
        x[0] = prof.row(i, 0)[j];
        if (!prof.tables[j]->contains(x)) {
          refuse(i * dt_, "joint " + std::to_string(j + 1) + " (" +
                              names[static_cast<std::size_t>(j)] + ")'s reference reaches " +
                              fmt(x[0]) + " " + position_unit(model, j) +
                              ", outside the strict filter's viable set even at rest (angle "
                              "bound " +
                              fmt(limits.lower[0](j)) + " .. " + fmt(limits.upper[0](j)) + " " +
                              position_unit(model, j) + ")");
        }
      }
    }
  }
  // A reference outside the filter's viable sets (an approached angle bound: the sets are an
  // inner approximation) makes the filter act while the cascade tracks, so it is re-timed too.
  bool viable = true;
  if (within && !prof.tables.empty()) {
    // Every 10th sample, as for the cruise below: the states change little in 10 steps.
    for (long i = 0; i < prof.samples && viable; i += 10) viable = viable_at(prof, i, 1.0);
  }
  identity_ = within && viable && path_.timing() == Timing::Smooth && N <= 5;
  if (identity_) {
    end_time_ = T;
    for (int k = 0; k < N; ++k) planned_shares_(k) *= config_.share;
    return;
  }
  planned_shares_.setZero();

  const std::vector<double> rests = path_.rest_times();
  double t_wall = 0;
  auto ramp_table = [](const std::vector<double>& widths) {
    RampTable r;
    subset_sums(widths, r.shift, r.sign);
    r.inv_product = 1;
    for (double w : widths) r.inv_product /= w;
    r.duration = total(widths);
    return r;
  };
  for (std::size_t p = 0; p + 1 < rests.size(); ++p) {
    GovernorPiece piece;
    piece.s_begin = rests[p];
    piece.s_end = rests[p + 1];
    const double L = piece.s_end - piece.s_begin;
    // Profile samples of this piece: a sample at a rest point belongs to the piece it starts.
    const long first =
        std::clamp(static_cast<long>(std::ceil(piece.s_begin / dt_ - 1e-9)), 0L, prof.samples - 1);
    const long last = std::clamp(static_cast<long>(std::ceil(piece.s_end / dt_ - 1e-9)) - 1, first,
                                 prof.samples - 1);
    // Cruise: v^k |θ_p^(k)| ≤ share b_k over the piece.
    double v_max = std::numeric_limits<double>::infinity();
    for (long i = first; i <= last; ++i) {
      for (int k = 1; k <= N; ++k) {
        for (int j = 0; j < n; ++j) {
          const double q = std::abs(prof.row(i, k)[j]);
          if (q > 0) v_max = std::min(v_max, std::pow(prof.bound(k - 1, j) / q, 1.0 / k));
        }
      }
    }
    // A little below the cruise limit, so that a ramp ending at v has room for s̈, s⃛, ….
    double v = v_max < 1.0 ? 0.97 * v_max : 1.0;
    const double v_catch_up = std::min(config_.max_speed, 0.97 * v_max);
    // The cruise's reference states must lie in the viable sets too (every 10th sample: the
    // states change little in 10 steps, and the margin covers that).
    auto cruise_viable = [&](double speed) {
      if (prof.tables.empty()) return true;
      for (long i = first; i <= last; i += 10)
        if (!viable_at(prof, i, speed)) return false;
      return true;
    };
    RampDesigner designer(prof, config_, first, last);
    auto fit = [&](double speed, std::vector<double>& up, std::vector<double>& down, bool quick) {
      up = designer.design(speed, piece.s_begin, true, quick);
      down = designer.design(speed, piece.s_end, false, quick);
      if (up.empty() || down.empty()) return false;
      double d = 0;
      for (double w : up) d += w;
      for (double w : down) d += w;
      return speed * d / 2 <= L;
    };
    std::vector<double> up, down;
    bool planned = false;  // up, down and the slowdowns designed at v
    if (!cruise_viable(v)) {
      planned = fit(v, up, down, false) &&
                plan_slowdowns(prof, designer, piece, v, up, down, first, last);
      if (!planned) {
        // One speed for the whole piece, lowered until its reference stays viable.
        piece.slowdowns.clear();
        for (int tries = 0; tries < 60 && !cruise_viable(v); ++tries) v *= 0.95;
      }
    }
    if (!planned && !fit(v, up, down, false)) {
      // A piece too short for both ramps at v: the largest speed at which they fit (geometric
      // bisection with quick designs, then a full design at that speed).
      double lo = 1e-4 * v, hi = v;
      std::vector<double> up_lo, down_lo;
      if (!fit(lo, up_lo, down_lo, true)) up_lo.clear();
      for (int it = 0; it < 10 && !up_lo.empty(); ++it) {
        const double mid = std::sqrt(lo * hi);
        std::vector<double> u, d;
        if (fit(mid, u, d, true)) {
          lo = mid;
          up_lo = u;
          down_lo = d;
        } else {
          hi = mid;
        }
      }
      if (up_lo.empty()) {
        throw Error("governor: no re-timing of the piece s in [" + fmt(piece.s_begin) + ", " +
                    fmt(piece.s_end) + "] s of " + path_.to_string() +
                    " keeps the joint reference within share " + fmt(config_.share) +
                    " of the bounds");
      }
      v = lo;
      up = up_lo;
      down = down_lo;
      std::vector<double> up_full, down_full;
      if (fit(v, up_full, down_full, false)) {
        up = up_full;
        down = down_full;
      }
    }
    // Catch-up (time scaling with recovery, as in Dahl and Nielsen's path-following controllers):
    // where the path's own speed fits, the cruise runs faster, up to max_speed, so that the piece
    // ends when the path's timing says it should instead of as late as its ramps made it. The
    // ramps grow with the speed they reach, hence a few fixed-point rounds.
    const double t_due = piece.s_end - t_wall;  // wall time the schedule leaves for this piece
    for (int round = 0; round < 6 && piece.slowdowns.empty() && v >= 1.0 && v_catch_up > v;
         ++round) {
      double ramps = 0;
      for (double w : up) ramps += w;
      for (double w : down) ramps += w;
      ramps /= 2;
      // Within a control step of the schedule is on time (the rounds approach it from late).
      if (L / v + ramps <= t_due + dt_) break;
      const double room = t_due - ramps;
      const double v_new = std::min(v_catch_up, room > 0 ? L / room : v_catch_up);
      if (v_new <= v * (1 + 1e-9) || !cruise_viable(v_new)) break;
      std::vector<double> u, d;
      if (!fit(v_new, u, d, false)) break;
      v = v_new;
      up = std::move(u);
      down = std::move(d);
    }
    if (v > 1.0 && piece.slowdowns.empty()) {
      // Ramps designed at a higher speed can come out shorter (the shape search is discrete),
      // which would end the piece early: then the speed that ends it on time, if these ramps
      // still pass every check at it. The plan never runs ahead of the path's schedule.
      double ramps = 0;
      for (double w : up) ramps += w;
      for (double w : down) ramps += w;
      ramps /= 2;
      const double room = t_due - ramps;
      const double v_due = room > 0 ? L / room : v;
      if (v_due < v && v_due >= 1.0 && cruise_viable(v_due) &&
          designer.check(up, v_due, piece.s_begin, true, nullptr, false) <= 1.0 &&
          designer.check(up, v_due, piece.s_begin, true, nullptr, true) <= 1.0 &&
          designer.check(down, v_due, piece.s_end, false, nullptr, false) <= 1.0 &&
          designer.check(down, v_due, piece.s_end, false, nullptr, true) <= 1.0) {
        v = v_due;
      }
    }
    piece.speed = v;
    piece.up = up;
    piece.down = down;
    // Record the share the plan uses: ramps as checked, cruise exactly.
    double ratio[kMaxK] = {0};
    designer.check(up, v, piece.s_begin, true, ratio);
    designer.check(down, v, piece.s_end, false, ratio);
    for (const GovernorSlowdown& z : piece.slowdowns) {
      designer.check(z.down, {v, z.speed, z.s_begin, RampDesigner::Spec::kEnd}, ratio);
      designer.check(z.up, {z.speed, v, z.s_end, RampDesigner::Spec::kStart}, ratio);
    }
    for (long i = first; i <= last; ++i) {
      for (int k = 1; k <= N; ++k) {
        for (int j = 0; j < n; ++j) {
          ratio[k - 1] = std::max(
              ratio[k - 1], std::abs(prof.row(i, k)[j]) * std::pow(v, k) / prof.bound(k - 1, j));
        }
      }
    }
    for (int k = 0; k < N; ++k) {
      planned_shares_(k) = std::max(planned_shares_(k), ratio[k] * config_.share);
    }
    piece.t_begin = t_wall;
    std::vector<Segment> middle;
    if (piece.slowdowns.empty()) {
      piece.t_end = t_wall + L / v + 0.5 * (piece.up_duration() + piece.down_duration());
    } else {
      // Cruise at v from the end of the ramp up; per slowdown a ramp down to its speed (ending at
      // its s_begin), its cruise, a ramp back up (starting at its s_end); then the ramp down.
      double t = t_wall + piece.up_duration();
      double s_at = piece.s_begin + 0.5 * v * piece.up_duration();
      middle.push_back({t, s_at, v, v, {}});
      for (GovernorSlowdown& z : piece.slowdowns) {
        const double d_in = total(z.down), d_out = total(z.up);
        const double s_in = z.s_begin - 0.5 * (v + z.speed) * d_in;
        t += (s_in - s_at) / v;
        middle.push_back({t, s_in, v, z.speed, ramp_table(z.down)});
        z.t_begin = t + d_in;
        z.t_end = z.t_begin + (z.s_end - z.s_begin) / z.speed;
        middle.push_back({z.t_end, z.s_end, z.speed, v, ramp_table(z.up)});
        t = z.t_end + d_out;
        s_at = z.s_end + 0.5 * (v + z.speed) * d_out;
      }
      const double s_down = piece.s_end - 0.5 * v * piece.down_duration();
      piece.t_end = t + (s_down - s_at) / v + piece.down_duration();
    }
    middle_.push_back(std::move(middle));
    t_wall = piece.t_end;
    pieces_.push_back(piece);
    RampTable ru, rd;
    subset_sums(up, ru.shift, ru.sign);
    subset_sums(down, rd.shift, rd.sign);
    ru.inv_product = rd.inv_product = 1;
    for (double w : up) ru.inv_product /= w;
    for (double w : down) rd.inv_product /= w;
    ru.duration = piece.up_duration();
    rd.duration = piece.down_duration();
    up_.push_back(std::move(ru));
    down_.push_back(std::move(rd));
  }
  end_time_ = t_wall;
  if (end_time_ > config_.max_plan_ratio * T && end_time_ > T + config_.max_plan_extra) {
    // Name the slowest stretch: that is where the bounds (or the viable sets) bind.
    double slowest = std::numeric_limits<double>::infinity(), from = 0, to = T;
    for (const GovernorPiece& piece : pieces_) {
      if (piece.speed < slowest) {
        slowest = piece.speed;
        from = piece.s_begin;
        to = piece.s_end;
      }
      for (const GovernorSlowdown& z : piece.slowdowns) {
        if (z.speed < slowest) {
          slowest = z.speed;
          from = z.s_begin;
          to = z.s_end;
        }
      }
    }
    throw Error(
        "governor: the plan would take " + fmt(end_time_) + " s, more than " +
        fmt(config_.max_plan_ratio) + " x the path's " + fmt(T) + " s (and " +
        fmt(config_.max_plan_extra) +
        " s beyond it): the path cannot be followed within the bounds at a useful speed; slowest "
        "from path time " +
        fmt(from) + " to " + fmt(to) + " s (" + tool_at(path_, from) + "), at " + fmt(slowest) +
        " x its own speed (give the path more time, or check it for a near-singular or "
        "near-bound stretch)");
  }
}

void Governor::progress(double t, int K, double* out) const noexcept {
  K = std::clamp(K, 0, kMaxK);
  for (int k = 0; k <= K; ++k) out[k] = 0;
  if (identity_) {
    out[0] = std::clamp(t, 0.0, path_.duration());
    if (K >= 1 && t >= 0 && t < path_.duration()) out[1] = 1;
    return;
  }
  if (!(t > 0)) {  // before the start (and NaN: the caller's finiteness check reports it)
    out[0] = std::isnan(t) ? t : 0.0;
    return;
  }
  if (t >= end_time_) {
    out[0] = path_.duration();
    return;
  }
  std::size_t p = 0;
  while (p + 1 < pieces_.size() && t >= pieces_[p].t_end) ++p;
  const GovernorPiece& piece = pieces_[p];
  const int N = orders_;
  const double tau = t - piece.t_begin;
  const double v = piece.speed;
  double g[kMaxK + 2];
  const RampTable& up = up_[p];
  const RampTable& down = down_[p];
  if (tau < up.duration) {
    box_sums(up.shift, up.sign, tau, N + 1, g);
    const double scale = v * up.inv_product;
    out[0] = piece.s_begin + scale * g[N + 1];
    for (int k = 1; k <= std::min(K, N + 1); ++k) out[k] = scale * g[N + 1 - k];
  } else if (t > piece.t_end - down.duration) {
    const double rest = piece.t_end - t;  // time to the landing
    box_sums(down.shift, down.sign, rest, N + 1, g);
    const double scale = v * down.inv_product;
    out[0] = piece.s_end - scale * g[N + 1];
    for (int k = 1; k <= std::min(K, N + 1); ++k) {
      out[k] = ((k % 2) ? 1.0 : -1.0) * scale * g[N + 1 - k];
    }
  } else if (middle_[p].empty()) {
    out[0] = piece.s_begin + v * (0.5 * up.duration + (tau - up.duration));
    if (K >= 1) out[1] = v;
  } else {
    const std::vector<Segment>& segments = middle_[p];
    std::size_t m = 0;
    while (m + 1 < segments.size() && t >= segments[m + 1].t0) ++m;
    const Segment& seg = segments[m];
    const double x = t - seg.t0;
    const double dv = seg.v_to - seg.v_from;
    if (x < seg.ramp.duration) {
      box_sums(seg.ramp.shift, seg.ramp.sign, x, N + 1, g);
      const double scale = dv * seg.ramp.inv_product;
      out[0] = seg.s0 + seg.v_from * x + scale * g[N + 1];
      if (K >= 1) out[1] = seg.v_from + scale * g[N];
      for (int k = 2; k <= std::min(K, N + 1); ++k) out[k] = scale * g[N + 1 - k];
    } else {
      // Past the ramp (or none): the cruise at v_to, which the ramp covered half of ΔV · D.
      out[0] = seg.s0 + seg.v_from * x + dv * (x - 0.5 * seg.ramp.duration);
      if (K >= 1) out[1] = seg.v_to;
    }
  }
  out[0] = std::clamp(out[0], piece.s_begin, piece.s_end);
}

void Governor::sample(double t, double dt, int order, TaskReference& ref) const noexcept {
  if (identity_) {
    sample_reference(path_, t, dt, order, ref);
    return;
  }
  ref.order = std::min(order, kMaxReferenceOrder);
  const int K = std::max(ref.order, 1);
  // r(t + τ) = p(s(t + τ)): Taylor coefficients of p composed with those of s (Faà di Bruno).
  auto compose = [&](double time, ReferenceSeries& series) {
    double s[kMaxK + 1];
    progress(time, K, s);
    Eigen::Matrix<double, 3, kMaxK + 1> p;
    path_.sample_derivatives(s[0], K, p.leftCols(K + 1));
    double delta[kMaxK + 1];  // coefficients of s(t + τ) − s(t)
    delta[0] = 0;
    double f = 1;
    for (int m = 1; m <= K; ++m) {
      f *= m;
      delta[m] = s[m] / f;
    }
    double power[kMaxK + 1][kMaxK + 1];  // power[j][m]: coefficient m of delta^j
    for (int m = 0; m <= K; ++m) power[1][m] = delta[m];
    for (int j = 2; j <= K; ++j) {
      for (int m = 0; m <= K; ++m) {
        double sum = 0;
        for (int a = 1; a < m; ++a) sum += power[j - 1][a] * delta[m - a];
        power[j][m] = sum;
      }
    }
    series.col(0) = p.col(0);
    double m_factorial = 1;
    for (int m = 1; m <= K; ++m) {
      m_factorial *= m;
      Eigen::Vector3d c = Eigen::Vector3d::Zero();
      double j_factorial = 1;
      for (int j = 1; j <= m; ++j) {
        j_factorial *= j;
        if (power[j][m] != 0) c += (power[j][m] / j_factorial) * p.col(j);
      }
      series.col(m) = m_factorial * c;
    }
  };
  compose(t, ref.now);
  ref.position = ref.now.col(0);
  ref.velocity = ref.now.col(1);
  if (ref.order > 1) compose(t + dt, ref.next);
}

std::string Governor::to_string() const {
  std::ostringstream out;
  out << "Governor(" << path_.to_string() << ", N=" << orders_ << ", dt=" << fmt(dt_) << " s, "
      << config_.to_string();
  if (identity_) {
    out << ", identity)";
    return out.str();
  }
  out << ", end_lag=" << fmt(end_lag()) << " s, pieces=[";
  for (std::size_t i = 0; i < pieces_.size(); ++i) {
    const GovernorPiece& p = pieces_[i];
    out << (i ? ", " : "") << "{s=" << fmt(p.s_begin) << ".." << fmt(p.s_end)
        << " s, v=" << fmt(p.speed) << ", ramps " << fmt(p.up_duration()) << " / "
        << fmt(p.down_duration()) << " s";
    for (const GovernorSlowdown& z : p.slowdowns) {
      out << ", v=" << fmt(z.speed) << " over s=" << fmt(z.s_begin) << ".." << fmt(z.s_end) << " s";
    }
    out << "}";
  }
  out << "])";
  return out.str();
}

}  // namespace rrnn
