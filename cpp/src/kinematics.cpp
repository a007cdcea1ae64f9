#include "rrnn/kinematics.hpp"

#include <math.h>

#include <cmath>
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

// A rotation whose third column is the unit vector a; exactly I for a = e_z, so the common URDF
// case adds no round-off.
Eigen::Matrix3d z_to(const Eigen::Vector3d& a) {
  if (a == Eigen::Vector3d::UnitZ()) return Eigen::Matrix3d::Identity();
  if (a == -Eigen::Vector3d::UnitZ()) return Eigen::Vector3d(1, -1, -1).asDiagonal();
  if (a == Eigen::Vector3d::UnitX()) {
    Eigen::Matrix3d Q;
    Q << 0, 0, 1, 1, 0, 0, 0, 1, 0;
    return Q;
  }
  if (a == Eigen::Vector3d::UnitY()) {
    Eigen::Matrix3d Q;
    Q << 0, 1, 0, 0, 0, 1, 1, 0, 0;
    return Q;
  }
  // Any x ⟂ a; start from the basis vector least aligned with a for a well-conditioned cross.
  int k;
  a.cwiseAbs().minCoeff(&k);
  const Eigen::Vector3d x = Eigen::Vector3d::Unit(k).cross(a).normalized();
  Eigen::Matrix3d Q;
  Q.col(0) = x;
  Q.col(1) = a.cross(x);
  Q.col(2) = a;
  return Q;
}

// One libm call for both: GCC fuses sin and cos of one argument by itself, but not once the loop
// that stores them is unrolled.
inline void sin_cos(double x, double& s, double& c) {
#if defined(__GLIBC__)
  ::sincos(x, &s, &c);
#else
  s = std::sin(x);
  c = std::cos(x);
#endif
}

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
      const Eigen::Matrix3d Q = z_to(gj.axis);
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
    // All sines and cosines first: the libm calls clobber every vector register, so making them
    // inside the chain product would spill R and o around each one.
    for (int j = 0; j < n; ++j) sin_cos(q[j], sin_[j], cos_[j]);
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d o = Eigen::Vector3d::Zero();
    for (int j = 0; j < n; ++j) {
      const ZJoint& jt = joints_[j];
      o.noalias() += R * jt.b;
      const Eigen::Matrix3d Rj = R * jt.A;
      R = Rj;
      if (jt.prismatic) {
        o.noalias() += q[j] * R.col(2);
      } else {
        const double c = cos_[j], s = sin_[j];
        R.col(0) = c * Rj.col(0) + s * Rj.col(1);
        R.col(1) = c * Rj.col(1) - s * Rj.col(0);
      }
      if (kStore) {
        z_.col(j) = R.col(2);
        o_.col(j) = o;
      }
    }
    p = o + R * tip_b_;
    if (R_out) R_out->noalias() = R * tip_A_;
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
                " entries, the model '" + model_->name() + "' has " + std::to_string(n_joints()) +
                " joints");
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
                " poses (call resize_link_poses), got " + std::to_string(poses.size()));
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
