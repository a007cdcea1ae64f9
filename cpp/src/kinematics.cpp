#include "rrnn/kinematics.hpp"

#include <math.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <string>

#include "rrnn/error.hpp"

namespace rrnn {
namespace detail {

/// Forward kinematics and Jacobian of a ChainGeometry in one pass, re-expressed so that every
/// joint moves about (or along) the local z axis: with Q_j a rotation taking e_z to a_j, the frame
/// G_j = F_j Q_j obeys G_j = G_{j−1} [A_j, b_j] Mz(q_j), A_j = Q_{j−1}ᵀ R_j Q_j,
/// b_j = Q_{j−1}ᵀ p_j (Q_{−1} = I), and T_tip = G_{n−1} [Q_{n−1}ᵀ R_tip, Q_{n−1}ᵀ p_tip]. Applying
/// Rz(q) then touches two columns (12 flops) instead of a 3×3 product, and the world axis of
/// joint j is simply the third column of G_j.
class ChainKernel {
 public:
  virtual ~ChainKernel() = default;
  virtual int joints() const = 0;
  virtual void position(const double* q, Eigen::Vector3d& p) = 0;
  virtual void pose(const double* q, Eigen::Matrix3d& R, Eigen::Vector3d& p) = 0;
  /// J points at a column-major 3×n (rows == 3) or 6×n (rows == 6) matrix.
  virtual void jacobian(const double* q, Eigen::Matrix3d* R, Eigen::Vector3d& p, double* J,
                        int rows) = 0;
};

namespace {

struct ZJoint {
  Eigen::Matrix3d A;  // G_{j-1} → joint frame at q = 0, rotation part
  Eigen::Vector3d b;  // (m)
  bool prismatic;
};

}  // namespace

// Below |x| = 1e5 rad: Cody–Waite reduction by π/2 in two parts (fdlibm's __rem_pio2 medium
// case: fn·pio2_1 is exact for |fn| < 2^20, so r has an absolute error of ~1e-16 whatever x) and
// fdlibm's degree-13/14 kernels on |r| ≤ π/4 (their Remez error is below 2^-58). The loop
// has no call and no branch, so the angles' evaluations overlap and vectorise, where one libm
// call per joint cost a third of a control step. Anything else (huge, inf, NaN) goes to libm.
void sin_cos(const double* x, int n, double* s, double* c) noexcept {
  constexpr double kToInt = 6755399441055744.0;  // 1.5 · 2^52: adding it rounds to an integer
  constexpr double kInvPio2 = 6.36619772367581382433e-01;  // 2/π
  constexpr double kPio2Hi = 1.57079632673412561417e+00;   // first 33 bits of π/2
  constexpr double kPio2Lo = 6.07710050650619224932e-11;   // π/2 − kPio2Hi
  constexpr double S1 = -1.66666666666666324348e-01, S2 = 8.33333333332248946124e-03,
                   S3 = -1.98412698298579493134e-04, S4 = 2.75573137070700676789e-06,
                   S5 = -2.50507602534068634195e-08, S6 = 1.58969099521155010221e-10;
  constexpr double C1 = 4.16666666666666019037e-02, C2 = -1.38888888888741095749e-03,
                   C3 = 2.48015872894767294178e-05, C4 = -2.75573143513906633035e-07,
                   C5 = 2.08757232129817482790e-09, C6 = -1.13596475577881948265e-11;
  bool wide = false;
  for (int j = 0; j < n; ++j) wide |= !(std::abs(x[j]) < 1e5);
  if (wide) {
    for (int j = 0; j < n; ++j) {
#if defined(__GLIBC__)
      ::sincos(x[j], &s[j], &c[j]);
#else
      s[j] = std::sin(x[j]);
      c[j] = std::cos(x[j]);
#endif
    }
    return;
  }
  for (int j = 0; j < n; ++j) {
    const double t = x[j] * kInvPio2 + kToInt;
    const double fn = t - kToInt;
    // t's low mantissa bits are the integer fn in two's complement: its quadrant bits.
    std::uint64_t k;
    std::memcpy(&k, &t, sizeof k);
    const double r = (x[j] - fn * kPio2Hi) - fn * kPio2Lo;
    const double z = r * r, w = z * z;
    const double ps = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    const double sr = r + z * r * (S1 + z * ps);
    const double pc = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    const double hz = 0.5 * z, one_minus = 1.0 - hz;
    const double cr = one_minus + (((1.0 - one_minus) - hz) + z * pc);
    // Quadrant k mod 4: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s), by bit masks and sign
    // flips: the quadrants of successive joints are unpredictable, and a branch on each
    // mispredicted often enough to cost more than the polynomials.
    std::uint64_t bs, bc;
    std::memcpy(&bs, &sr, sizeof bs);
    std::memcpy(&bc, &cr, sizeof bc);
    const std::uint64_t swap = 0 - (k & 1);
    std::uint64_t out_s = (bc & swap) | (bs & ~swap);
    std::uint64_t out_c = (bs & swap) | (bc & ~swap);
    out_s ^= (k & 2) << 62;
    out_c ^= ((k + 1) & 2) << 62;
    std::memcpy(&s[j], &out_s, sizeof out_s);
    std::memcpy(&c[j], &out_c, sizeof out_c);
  }
}

namespace {

template <int N>
class FixedChainKernel final : public ChainKernel {
 public:
  explicit FixedChainKernel(const ChainGeometry& g) : n_(g.n_joints()), joints_(g.n_joints()) {
    z_.resize(3, n_);
    o_.resize(3, n_);
    cos_.resize(n_);
    sin_.resize(n_);
    Eigen::Matrix3d Q_prev = Eigen::Matrix3d::Identity();
    for (int j = 0; j < n_; ++j) {
      const auto& gj = g.joints[j];
      const Eigen::Matrix3d Q = axis_to_z_frame(gj.axis);
      joints_[j] = {Q_prev.transpose() * gj.rotation * Q, Q_prev.transpose() * gj.translation,
                    gj.prismatic};
      Q_prev = Q;
    }
    tip_A_ = Q_prev.transpose() * g.tip_rotation;
    tip_b_ = Q_prev.transpose() * g.tip_translation;
  }

  int joints() const override { return N == Eigen::Dynamic ? 0 : N; }

  void position(const double* q, Eigen::Vector3d& p) override { run<false>(q, nullptr, p); }
  void pose(const double* q, Eigen::Matrix3d& R, Eigen::Vector3d& p) override {
    run<false>(q, &R, p);
  }
  void jacobian(const double* q, Eigen::Matrix3d* R, Eigen::Vector3d& p, double* J,
                int rows) override {
    run<true>(q, R, p);
    const int n = N == Eigen::Dynamic ? n_ : N;
    for (int j = 0; j < n; ++j) {
      Eigen::Map<Eigen::Vector3d> linear(J + rows * j);
      const Eigen::Vector3d z = z_.col(j);
      linear = joints_[j].prismatic ? z : z.cross(p - o_.col(j));
      if (rows == 6) {
        Eigen::Map<Eigen::Vector3d> angular(J + rows * j + 3);
        if (joints_[j].prismatic) {
          angular.setZero();
        } else {
          angular = z;
        }
      }
    }
  }

 private:
  template <bool kStore>
  void run(const double* q, Eigen::Matrix3d* R_out, Eigen::Vector3d& p) {
    const int n = N == Eigen::Dynamic ? n_ : N;
    // All sines and cosines first, in one batch (sin_cos): independent of the chain product, so
    // they overlap, and a libm fallback would not spill R and o.
    sin_cos(q, n, sin_.data(), cos_.data());
    // R (column-major) and o in plain scalars: Eigen's fixed 3×3 product mixes 8- and 16-byte
    // stores and loads of its temporary, and the failed store-to-load forwarding stalled every
    // joint for longer than its arithmetic takes.
    double R[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    double o[3] = {0, 0, 0};
    for (int j = 0; j < n; ++j) {
      const ZJoint& jt = joints_[j];
      const double* A = jt.A.data();
      for (int r = 0; r < 3; ++r) o[r] += R[r] * jt.b(0) + R[3 + r] * jt.b(1) + R[6 + r] * jt.b(2);
      double T[9];  // R A
      for (int col = 0; col < 3; ++col) {
        for (int r = 0; r < 3; ++r) {
          T[3 * col + r] =
              R[r] * A[3 * col] + R[3 + r] * A[3 * col + 1] + R[6 + r] * A[3 * col + 2];
        }
      }
      if (jt.prismatic) {
        for (int i = 0; i < 9; ++i) R[i] = T[i];
        for (int r = 0; r < 3; ++r) o[r] += q[j] * R[6 + r];
      } else {
        const double c = cos_[j], s = sin_[j];
        for (int r = 0; r < 3; ++r) {
          R[r] = c * T[r] + s * T[3 + r];
          R[3 + r] = c * T[3 + r] - s * T[r];
          R[6 + r] = T[6 + r];
        }
      }
      if (kStore) {
        for (int r = 0; r < 3; ++r) {
          z_(r, j) = R[6 + r];
          o_(r, j) = o[r];
        }
      }
    }
    const Eigen::Map<const Eigen::Matrix3d> Rm(R);
    const Eigen::Map<const Eigen::Vector3d> om(o);
    p = om + Rm * tip_b_;
    if (R_out) R_out->noalias() = Rm * tip_A_;
  }

  int n_;
  std::vector<ZJoint> joints_;
  Eigen::Matrix3d tip_A_;
  Eigen::Vector3d tip_b_;
  // World axis z_j and origin o_j (m) of every joint from the last forward pass.
  Eigen::Matrix<double, 3, N> z_, o_;
  Eigen::Matrix<double, N, 1> cos_, sin_;  // of q_j; unused for prismatic joints
};

}  // namespace
}  // namespace detail

Kinematics::Kinematics(const RobotModel& model, KinematicsKernel kernel)
    : model_(&model), geometry_(ChainGeometry::from_model(model)) {
  const int n = geometry_.n_joints();
  if (kernel == KinematicsKernel::kAuto && n == 7) {
    kernel_ = std::make_unique<detail::FixedChainKernel<7>>(geometry_);
  } else if (kernel == KinematicsKernel::kAuto && n == 6) {
    kernel_ = std::make_unique<detail::FixedChainKernel<6>>(geometry_);
  } else {
    kernel_ = std::make_unique<detail::FixedChainKernel<Eigen::Dynamic>>(geometry_);
  }
  frame_rotation_.resize(n);
  frame_origin_.resize(n);
}

Kinematics::~Kinematics() = default;

int Kinematics::kernel_joints() const { return kernel_->joints(); }

const double* Kinematics::check(const Eigen::Ref<const Eigen::VectorXd>& q) const {
  if (q.size() != n_joints()) {
    throw Error("kinematics: joint vector q has " + std::to_string(q.size()) +
                    " entries, the model '" + model_->name() + "' has " +
                    std::to_string(n_joints()) + " joints",
                "q");
  }
  return q.data();
}

void Kinematics::forward(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Isometry3d& pose) {
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  kernel_->pose(check(q), R, p);
  pose.linear() = R;
  pose.translation() = p;
  pose.makeAffine();
}

void Kinematics::tip_position(const Eigen::Ref<const Eigen::VectorXd>& q,
                              Eigen::Vector3d& position) {
  kernel_->position(check(q), position);
}

void Kinematics::resize_link_poses(std::vector<Eigen::Isometry3d>& poses) const {
  poses.resize(model_->link_names().size());
}

void Kinematics::link_poses(const Eigen::Ref<const Eigen::VectorXd>& q,
                            std::vector<Eigen::Isometry3d>& poses) {
  const double* qd = check(q);
  if (poses.size() != geometry_.links.size()) {
    throw Error("kinematics: link_poses needs " + std::to_string(geometry_.links.size()) +
                    " poses (call resize_link_poses), got " + std::to_string(poses.size()),
                "q");
  }
  // The convention of chain_geometry.hpp, literally: not the hot path, so clarity over speed.
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d o = Eigen::Vector3d::Zero();
  for (int j = 0; j < geometry_.n_joints(); ++j) {
    const auto& jt = geometry_.joints[j];
    o += R * jt.translation;
    R = R * jt.rotation;
    if (jt.prismatic) {
      o += qd[j] * (R * jt.axis);
    } else {
      R = R * Eigen::AngleAxisd(qd[j], jt.axis).toRotationMatrix();
    }
    frame_rotation_[j] = R;
    frame_origin_[j] = o;
  }
  for (std::size_t l = 0; l < poses.size(); ++l) {
    const auto& link = geometry_.links[l];
    Eigen::Isometry3d& T = poses[l];
    T.setIdentity();
    if (link.joint < 0) {
      T.linear() = link.rotation;
      T.translation() = link.translation;
    } else {
      T.linear() = frame_rotation_[link.joint] * link.rotation;
      T.translation() = frame_origin_[link.joint] + frame_rotation_[link.joint] * link.translation;
    }
  }
}

void Kinematics::jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Matrix6Xd& jacobian) {
  const double* qd = check(q);
  if (jacobian.cols() != n_joints()) jacobian.resize(6, n_joints());
  Eigen::Vector3d p;
  kernel_->jacobian(qd, nullptr, p, jacobian.data(), 6);
}

void Kinematics::position_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q,
                                   Eigen::Vector3d& position, Matrix3Xd& jacobian) {
  const double* qd = check(q);
  if (jacobian.cols() != n_joints()) jacobian.resize(3, n_joints());
  kernel_->jacobian(qd, nullptr, position, jacobian.data(), 3);
}

void Kinematics::pose_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Isometry3d& pose,
                               Matrix6Xd& jacobian) {
  const double* qd = check(q);
  if (jacobian.cols() != n_joints()) jacobian.resize(6, n_joints());
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  kernel_->jacobian(qd, &R, p, jacobian.data(), 6);
  pose.linear() = R;
  pose.translation() = p;
  pose.makeAffine();
}

}  // namespace rrnn
