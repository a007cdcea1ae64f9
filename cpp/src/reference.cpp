#include "rrnn/reference.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "format.hpp"
#include "rrnn/error.hpp"
#include "rrnn/path.hpp"
#include "rrnn/taylor.hpp"

namespace rrnn {
namespace {

constexpr int kMaxOrders = 8;

using detail::fmt;

void require_non_negative(double v, const std::string& what, const std::string& unit) {
  if (!(std::isfinite(v) && v >= 0))
    throw Error("IkReference: " + what + " is " + fmt(v) + " " + unit +
                ", must be finite and >= 0");
}

/// Compensated (Kahan) sum + value; `compensation` carries the rounding of earlier additions.
double kahan_add(double sum, double value, double& compensation) {
  const double y = value - compensation;
  const double t = sum + y;
  compensation = (t - sum) - y;
  return t;
}

std::string fmt(const Eigen::VectorXd& v) {
  std::string s = "[";
  for (Eigen::Index i = 0; i < v.size(); ++i) s += (i ? ", " : "") + fmt(v(i));
  return s + "]";
}

}  // namespace

std::string IkReferenceConfig::to_string() const {
  std::ostringstream out;
  out << "IkReferenceConfig(orders=" << orders << ", dt=" << fmt(dt)
      << " s, task_gain=" << fmt(task_gain) << " 1/s, damping=" << fmt(damping)
      << " m, null_gain=" << fmt(null_gain) << " 1/s";
  if (null_target.size()) out << ", null_target=" << fmt(null_target);
  out << ")";
  return out.str();
}

IkReference::IkReference(const RobotModel& model, const IkReferenceConfig& config)
    : config_(config), geometry_(ChainGeometry::from_model(model)), n_(model.n_joints()) {
  if (config.orders < 1 || config.orders > kMaxOrders)
    throw Error("IkReference: orders " + std::to_string(config.orders) +
                " is outside the supported range 1.." + std::to_string(kMaxOrders));
  if (!(std::isfinite(config.dt) && config.dt > 0))
    throw Error("IkReference: dt is " + fmt(config.dt) + " s, must be finite and > 0");
  require_non_negative(config.task_gain, "task_gain K_r", "1/s");
  require_non_negative(config.damping, "damping mu", "m");
  require_non_negative(config.null_gain, "null_gain k_null", "1/s");
  if (n_ < 1) throw Error("IkReference: the model " + model.name() + " has no moving joint");
  // Fewer than 3 joints give J J^T rank < 3 at every configuration, so without damping every
  // advance() would fail at t = 0 with nothing to say why.
  if (n_ < 3 && config.damping == 0)
    throw Error("IkReference: the model " + model.name() + " has " + std::to_string(n_) +
                " moving joint(s); the exact reference (damping 0) solves J J^T y = r for the "
                "3-D tool position, which needs at least 3 joints (a position Jacobian of rank 3)");
  const std::vector<std::string>& names = model.joint_names();
  if (config.null_target.size() != 0) {
    if (config.null_target.size() != n_)
      throw Error("IkReference: null_target has " + std::to_string(config.null_target.size()) +
                  " entries, the model has " + std::to_string(n_) + " joints");
    for (int j = 0; j < n_; ++j)
      if (!std::isfinite(config.null_target(j)))
        throw Error("IkReference: null_target of joint " + std::to_string(j + 1) + " (" +
                    names[static_cast<std::size_t>(j)] + ") is " + fmt(config.null_target(j)) +
                    ", must be finite");
    null_target_ = config.null_target;
  } else {
    null_target_ = Eigen::VectorXd::Zero(n_);
    for (int j = 0; j < n_; ++j) {
      const double lo = model.position_lower()(j), hi = model.position_upper()(j);
      if (std::isfinite(lo) && std::isfinite(hi)) null_target_(j) = 0.5 * (lo + hi);
    }
  }
  orders_ = config.orders;
  degree_ = orders_ + 1;
  null_space_ = config.null_gain > 0;
  const int s = degree_ + 1;
  inverse_factorial_.resize(s);
  inverse_factorial_(0) = 1;
  for (int m = 1; m < s; ++m) inverse_factorial_(m) = inverse_factorial_(m - 1) / m;

  // The chain re-expressed so that every joint moves about (or along) its local z axis, as in the
  // kinematics kernel: with Q_j e_z = a_j, G_j = F_j Q_j = G_(j-1) A_j Rz(q_j),
  // A_j = Q_(j-1)^T R_j Q_j, b_j = Q_(j-1)^T p_j (Q_(-1) = I), world axis z_j = G_j e_z. The
  // series of G_j then needs one 3x3 product per degree (G_(j-1) A_j) and the Rz factor touches
  // two columns, instead of a 3x3 product per pair of degrees. Storage: rot_[j] = A_j,
  // offset_[j] = b_j, offset_[n] = Q_(n-1)^T p_tip (the tip in G_(n-1)).
  Eigen::Matrix3d q_prev = Eigen::Matrix3d::Identity();
  for (const ChainGeometry::Joint& joint : geometry_.joints) {
    const Eigen::Matrix3d q_j = axis_to_z_frame(joint.axis);
    rot_.push_back(q_prev.transpose() * joint.rotation * q_j);
    offset_.push_back(q_prev.transpose() * joint.translation);
    prismatic_.push_back(joint.prismatic ? 1 : 0);
    q_prev = q_j;
  }
  offset_.push_back(q_prev.transpose() * geometry_.tip_translation);
  const std::size_t cells = static_cast<std::size_t>(n_) * static_cast<std::size_t>(s);
  q_.assign(cells, 0.0);
  sin_.assign(cells, 0.0);
  cos_.assign(cells, 0.0);
  frame_rot_.assign(cells, Eigen::Matrix3d::Zero());
  motion_.assign(cells, Eigen::Matrix3d::Zero());
  origin_.assign(cells, Eigen::Vector3d::Zero());
  axis_.assign(cells, Eigen::Vector3d::Zero());
  lever_.assign(cells, Eigen::Vector3d::Zero());
  tip_series_.assign(static_cast<std::size_t>(s), Eigen::Vector3d::Zero());
  motion_tip_.assign(static_cast<std::size_t>(s), Eigen::Vector3d::Zero());
  ref_series_.assign(static_cast<std::size_t>(s), Eigen::Vector3d::Zero());
  y_.assign(static_cast<std::size_t>(s), Eigen::Vector3d::Zero());
  gram_.assign(static_cast<std::size_t>(s), Eigen::Matrix3d::Zero());
  jac_.assign(static_cast<std::size_t>(s), Eigen::Matrix3Xd::Zero(3, n_));
  null_series_.assign(static_cast<std::size_t>(s), Eigen::VectorXd::Zero(n_));
  for (Eigen::MatrixXd& series : series_) series = Eigen::MatrixXd::Zero(s, n_);
  for (int slot = 0; slot < 2; ++slot) {
    slot_tip_[slot].setZero();
    slot_error_[slot].setZero();
  }
  r_now_ = Eigen::Matrix3Xd::Zero(3, degree_ + 1);
  r_next_ = Eigen::Matrix3Xd::Zero(3, degree_ + 1);
  cached_r_ = Eigen::Matrix3Xd::Zero(3, degree_ + 1);
  derivatives_ = Eigen::MatrixXd::Zero(orders_ + 1, n_);
  lookahead_ = Eigen::MatrixXd::Zero(orders_ + 1, n_);
  step_mean_ = Eigen::VectorXd::Zero(n_);
  reset(Eigen::VectorXd::Zero(n_));
}

void IkReference::reset(const Eigen::VectorXd& theta0) {
  if (theta0.size() != n_)
    throw Error("IkReference: theta0 has " + std::to_string(theta0.size()) +
                " entries, the model has " + std::to_string(n_) + " joints");
  for (int j = 0; j < n_; ++j)
    if (!std::isfinite(theta0(j)))
      throw Error("IkReference: theta0 of joint " + std::to_string(j + 1) + " is " +
                  fmt(theta0(j)) + ", must be finite");
  theta_ = theta0;
  compensation_ = Eigen::VectorXd::Zero(n_);
  next_theta_ = theta0;
  next_compensation_ = compensation_;
  derivatives_.setZero();
  derivatives_.row(0) = theta0.transpose();
  lookahead_ = derivatives_;
  step_mean_.setZero();
  tip_.setZero();
  task_error_.setZero();
  primed_ = false;
  next_t_valid_ = false;
}

bool IkReference::expand(const Eigen::VectorXd& theta, const Eigen::Ref<const Eigen::Matrix3Xd>& r,
                         int slot) noexcept {
  const int big_m = degree_;
  const int s = big_m + 1;
  const double k_r = config_.task_gain;
  const double k_null = config_.null_gain;
  Eigen::MatrixXd& a = series_[slot];
  a.row(0) = theta.transpose();
  for (int m = 0; m <= big_m; ++m) ref_series_[m] = r.col(m) * inverse_factorial_(m);

  for (int m = 0; m < big_m; ++m) {
    // Degree m of every quantity needs only a_0..a_m, which are known: the chain first.
    for (int j = 0; j < n_; ++j) {
      const int base = j * s;
      const int idx = base + m;
      q_[idx] = a(m, j);
      // B_j = G_(j-1) A_j (motion_ holds its series), G_j = B_j Rz(q_j) (frame_rot_).
      Eigen::Matrix3d& b = motion_[idx];
      if (j == 0) {  // G_(-1) = I
        if (m == 0)
          b = rot_[0];
        else
          b.setZero();
      } else {
        b.noalias() = frame_rot_[base - s + m] * rot_[j];
      }
      Eigen::Matrix3d& g = frame_rot_[idx];
      if (prismatic_[j]) {
        g = b;
      } else {
        taylor::sincos(&q_[base], &sin_[base], &cos_[base], m);
        // (B Rz)(:,0) = c B(:,0) + s B(:,1), (B Rz)(:,1) = c B(:,1) - s B(:,0), (:,2) = B(:,2),
        // each a series product over the degrees.
        Eigen::Vector3d c0 = Eigen::Vector3d::Zero(), c1 = Eigen::Vector3d::Zero();
        for (int i = 0; i <= m; ++i) {
          const Eigen::Matrix3d& bi = motion_[base + i];
          const double c = cos_[base + m - i], sn = sin_[base + m - i];
          c0.noalias() += c * bi.col(0) + sn * bi.col(1);
          c1.noalias() += c * bi.col(1) - sn * bi.col(0);
        }
        g.col(0) = c0;
        g.col(1) = c1;
        g.col(2) = b.col(2);
      }
      axis_[idx] = g.col(2);
      if (j == 0) {
        origin_[idx] = m == 0 ? offset_[0] : Eigen::Vector3d::Zero();
      } else {
        origin_[idx].noalias() = origin_[base - s + m] + frame_rot_[base - s + m] * offset_[j];
      }
      if (prismatic_[j]) {
        // The joint slides its frame along the world axis: origin += z_j q_j (series product).
        for (int i = 0; i <= m; ++i) origin_[idx] += axis_[base + i] * q_[base + m - i];
      }
    }
    const int last = (n_ - 1) * s;
    tip_series_[m].noalias() = origin_[last + m] + frame_rot_[last + m] * offset_[n_];

    // Jacobian column j: z_j x (p - o_j) (revolute) or z_j (prismatic).
    Eigen::Matrix3Xd& jac = jac_[m];
    for (int j = 0; j < n_; ++j) {
      const int base = j * s;
      // Scalar cross products on a lever kept in registers: Eigen's vectorised cross reads the
      // lever just stored with a 16-byte load straddling two stores, which cannot be forwarded
      // and stalled every column.
      const double* t = tip_series_[m].data();
      const double* o = origin_[base + m].data();
      const double l0 = t[0] - o[0], l1 = t[1] - o[1], l2 = t[2] - o[2];
      lever_[base + m] = Eigen::Vector3d(l0, l1, l2);
      if (prismatic_[j]) {
        jac.col(j) = axis_[base + m];
      } else {
        const double* z = axis_[base].data();
        double c0 = z[1] * l2 - z[2] * l1, c1 = z[2] * l0 - z[0] * l2, c2 = z[0] * l1 - z[1] * l0;
        for (int i = 1; i <= m; ++i) {
          const double* zi = axis_[base + i].data();
          const double* li = lever_[base + m - i].data();
          c0 += zi[1] * li[2] - zi[2] * li[1];
          c1 += zi[2] * li[0] - zi[0] * li[2];
          c2 += zi[0] * li[1] - zi[1] * li[0];
        }
        double* col = jac.col(j).data();
        col[0] = c0;
        col[1] = c1;
        col[2] = c2;
      }
    }

    // G = J J^T (+ mu^2 I); its constant term is factored once, at m = 0.
    // Terms i and m - i are transposes of each other: half the products, as 3-vector outer
    // products (fixed size) rather than a dynamic-depth matrix product.
    Eigen::Matrix3d& gram = gram_[m];
    gram.setZero();
    for (int i = 0; 2 * i < m; ++i) {
      Eigen::Matrix3d x = Eigen::Matrix3d::Zero();
      for (int j = 0; j < n_; ++j) x.noalias() += jac_[i].col(j) * jac_[m - i].col(j).transpose();
      gram += x + x.transpose();
    }
    if (m % 2 == 0) {
      const Eigen::Matrix3Xd& half = jac_[m / 2];
      for (int j = 0; j < n_; ++j) gram.noalias() += half.col(j) * half.col(j).transpose();
    }
    if (m == 0) {
      gram.diagonal().array() += config_.damping * config_.damping;
      gram0_.compute(gram);
      if (gram0_.info() != Eigen::Success) return false;
      gram0_inverse_ = gram0_.solve(Eigen::Matrix3d::Identity());
    }

    // rhs = r_d' + K_r (r_d - f) - J z, with z the null-space pull; G y = rhs, theta' = J^T y + z.
    Eigen::Vector3d rhs = (m + 1) * ref_series_[m + 1] + k_r * (ref_series_[m] - tip_series_[m]);
    if (null_space_) {
      Eigen::VectorXd& z = null_series_[m];
      z = -k_null * a.row(m).transpose();
      if (m == 0) z += k_null * null_target_;
      for (int i = 0; i <= m; ++i) rhs.noalias() -= jac_[i].lazyProduct(null_series_[m - i]);
    }
    for (int i = 1; i <= m; ++i) rhs.noalias() -= gram_[i] * y_[m - i];
    y_[m].noalias() = gram0_inverse_ * rhs;
    const double inv = 1.0 / (m + 1);
    for (int j = 0; j < n_; ++j) {
      double v = null_space_ ? null_series_[m](j) : 0.0;
      for (int i = 0; i <= m; ++i) v += jac_[i].col(j).dot(y_[m - i]);
      a(m + 1, j) = v * inv;
    }
  }
  slot_tip_[slot] = tip_series_[0];
  slot_error_[slot] = ref_series_[0] - tip_series_[0];
  return a.allFinite() && slot_tip_[slot].allFinite();
}

Result IkReference::step(bool reuse, const Eigen::Ref<const Eigen::Matrix3Xd>& r_now,
                         const Eigen::Ref<const Eigen::Matrix3Xd>& r_next) noexcept {
  if (!reuse && !expand(theta_, r_now, current_)) {
    primed_ = false;
    return Result::ErrorNonFinite;
  }
  const Eigen::MatrixXd& a = series_[current_];
  const double h = config_.dt;
  // Taylor step of order M; the increment is formed without theta so it keeps its own precision,
  // and added with compensation (increments can be far below one ulp of theta).
  next_compensation_ = compensation_;
  for (int j = 0; j < n_; ++j) {
    double increment = 0.0;
    for (int m = degree_; m >= 1; --m) increment = (increment + a(m, j)) * h;
    next_theta_(j) = kahan_add(theta_(j), increment, next_compensation_(j));
  }
  const int next = 1 - current_;
  if (!expand(next_theta_, r_next, next)) {
    primed_ = false;
    return Result::ErrorNonFinite;
  }
  double factorial = 1.0;
  for (int k = 0; k <= orders_; ++k) {
    if (k > 0) factorial *= k;
    derivatives_.row(k) = factorial * a.row(k);
    lookahead_.row(k) = factorial * series_[next].row(k);
  }
  step_mean_ =
      (lookahead_.row(orders_ - 1) - derivatives_.row(orders_ - 1)).transpose() * (1.0 / h);
  tip_ = slot_tip_[current_];
  task_error_ = slot_error_[current_];
  theta_ = next_theta_;
  compensation_ = next_compensation_;
  current_ = next;
  cached_r_ = r_next.leftCols(degree_ + 1);
  primed_ = true;
  return Result::Working;
}

Result IkReference::advance(const Eigen::Ref<const Eigen::Matrix3Xd>& r_now,
                            const Eigen::Ref<const Eigen::Matrix3Xd>& r_next) noexcept {
  const int cols = degree_ + 1;
  if (r_now.cols() < cols || r_next.cols() < cols) return Result::ErrorInvalidInput;
  if (!r_now.leftCols(cols).allFinite() || !r_next.leftCols(cols).allFinite())
    return Result::ErrorInvalidInput;
  next_t_valid_ = false;
  const bool reuse = primed_ && (r_now.leftCols(cols).array() == cached_r_.array()).all();
  return step(reuse, r_now, r_next);
}

Result IkReference::advance(const Path& path, double t) noexcept {
  if (!std::isfinite(t)) return Result::ErrorInvalidInput;
  const double h = config_.dt;
  const bool reuse = primed_ && next_t_valid_ && std::abs(t - next_t_) <= 1e-9 * h;
  if (!reuse) path.sample_derivatives(t, degree_, r_now_);
  path.sample_derivatives(t + h, degree_, r_next_);
  if ((!reuse && !r_now_.allFinite()) || !r_next_.allFinite()) return Result::ErrorInvalidInput;
  const Result result = step(reuse, r_now_, r_next_);
  next_t_valid_ = result == Result::Working;
  next_t_ = t + h;
  return result;
}

ReferenceProfile profile_reference(const RobotModel& model, const Path& path,
                                   const Eigen::VectorXd& theta0, const Limits& limits,
                                   const IkReferenceConfig& config, double tail_s) {
  IkReference ref(model, config);
  ref.reset(theta0);
  const int n = model.n_joints(), orders = config.orders;
  if (!(std::isfinite(tail_s) && tail_s >= 0))
    throw Error("profile_reference: tail_s is " + fmt(tail_s) + " s, must be finite and >= 0");
  if (limits.orders() < orders)
    throw Error("profile_reference: limits have orders 0.." + std::to_string(limits.orders()) +
                ", the reference has orders 1.." + std::to_string(orders));
  for (int k = 1; k <= orders; ++k) {
    const std::size_t u = static_cast<std::size_t>(k);
    if (limits.lower[u].size() != n || limits.upper[u].size() != n)
      throw Error("profile_reference: limits of order " + std::to_string(k) + " have " +
                  std::to_string(limits.lower[u].size()) + " lower and " +
                  std::to_string(limits.upper[u].size()) + " upper entries for " +
                  std::to_string(n) + " joints");
  }
  ReferenceProfile profile;
  profile.orders = orders;
  profile.peak = Eigen::MatrixXd::Zero(orders + 1, n);
  const double end = path.duration() + tail_s;
  // Every t = i dt <= end, with end / dt = 31000.000000000004 still counted as 31000.
  const long steps = static_cast<long>(std::floor(end / config.dt * (1 + 1e-12))) + 1;
  for (long i = 0; i < steps; ++i) {
    const double t = static_cast<double>(i) * config.dt;
    const Result result = ref.advance(path, t);
    if (result != Result::Working)
      throw Error("profile_reference: step " + std::to_string(i) + " at t = " + fmt(t) +
                  " s failed (" + rrnn::to_string(result) + ")");
    profile.peak = profile.peak.cwiseMax(ref.derivatives().cwiseAbs());
    profile.max_task_error = std::max(profile.max_task_error, ref.task_error().norm());
  }
  profile.steps = static_cast<int>(steps);
  profile.shares = Eigen::VectorXd::Zero(orders);
  for (int k = 1; k <= orders; ++k) {
    const std::size_t u = static_cast<std::size_t>(k);
    for (int j = 0; j < n; ++j) {
      const double b = std::min(-limits.lower[u](j), limits.upper[u](j));
      if (std::isinf(b)) continue;  // no bound at this order
      const double share =
          b > 0 ? profile.peak(k, j) / b
                : (profile.peak(k, j) > 0 ? std::numeric_limits<double>::infinity() : 0.0);
      profile.shares(k - 1) = std::max(profile.shares(k - 1), share);
    }
  }
  return profile;
}

}  // namespace rrnn
