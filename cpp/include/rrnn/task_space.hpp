#pragma once
#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "rrnn/kinematics.hpp"

namespace rrnn {

/// The tool-point task (m = 3) at one configuration: position, 3×n position Jacobian and, on
/// request, its damped pseudoinverse. Preallocated; no heap use after construction.
class TaskSpace {
 public:
  explicit TaskSpace(const RobotModel& model)
      : kin_(model), J6_(6, model.n_joints()), J_(3, model.n_joints()),
        pinv_(model.n_joints(), 3) {}

  const RobotModel& model() const { return kin_.model(); }

  void update(const Eigen::Ref<const Eigen::VectorXd>& q) {
    kin_.jacobian(q, J6_);
    kin_.tip_position(q, r_);
    J_ = J6_.topRows<3>();
  }

  /// J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹ with μ² = μ_max² (1 − (σ_min/σ_0)²) for σ_min < σ_0, else 0: exact
  /// pseudoinverse away from singularities, bounded gain near them. Returns σ_min (m).
  double update_pseudoinverse(double sigma0, double max_damping) {
    const Eigen::Matrix3d A = J_ * J_.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(A, Eigen::EigenvaluesOnly);
    const double sigma_min = std::sqrt(std::max(eig.eigenvalues()(0), 0.0));
    double mu2 = 0.0;
    if (sigma_min < sigma0) {
      const double r = sigma_min / sigma0;
      mu2 = max_damping * max_damping * (1.0 - r * r);
    }
    const Eigen::Matrix3d inv = (A + mu2 * Eigen::Matrix3d::Identity()).inverse();
    pinv_.noalias() = J_.transpose() * inv;
    return sigma_min;
  }

  const Eigen::Vector3d& position() const { return r_; }
  const Eigen::Matrix<double, 3, Eigen::Dynamic>& jacobian() const { return J_; }
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& pseudoinverse() const { return pinv_; }

 private:
  Kinematics kin_;
  Matrix6Xd J6_;
  Eigen::Matrix<double, 3, Eigen::Dynamic> J_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> pinv_;
  Eigen::Vector3d r_ = Eigen::Vector3d::Zero();
};

}  // namespace rrnn
