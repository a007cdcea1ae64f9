#pragma once
#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "rrnn/kinematics.hpp"

namespace rrnn {

/// Smallest eigenvalue of a symmetric 3×3 matrix A (only the lower triangle is read), in closed
/// form (the trigonometric solution of the characteristic cubic, O. K. Smith, CACM 4(4) 1961):
/// no iteration, so its cost is fixed. Absolute error ≈ a few ε·‖A‖, like an iterative solver's.
inline double symmetric3_min_eigenvalue(const Eigen::Matrix3d& A) {
  const double a00 = A(0, 0), a11 = A(1, 1), a22 = A(2, 2);
  const double a10 = A(1, 0), a20 = A(2, 0), a21 = A(2, 1);
  const double off = a10 * a10 + a20 * a20 + a21 * a21;
  const double m = (a00 + a11 + a22) / 3.0;
  const double d0 = a00 - m, d1 = a11 - m, d2 = a22 - m;
  const double p2 = (d0 * d0 + d1 * d1 + d2 * d2 + 2.0 * off) / 6.0;
  if (!(p2 > 0.0)) return std::min(a00, std::min(a11, a22));  // A = m I (or NaN in A)
  const double p = std::sqrt(p2);
  // det(A − m I) / (2 p³) = cos(3φ), clamped against round-off.
  const double det =
      d0 * (d1 * d2 - a21 * a21) - a10 * (a10 * d2 - a21 * a20) + a20 * (a10 * a21 - d1 * a20);
  const double r = std::max(-1.0, std::min(1.0, det / (2.0 * p2 * p)));
  const double phi = std::acos(r) / 3.0;
  // Eigenvalues m + 2p cos(φ + 2πk/3); k = 1 is the smallest for φ ∈ [0, π/3].
  return m + 2.0 * p * std::cos(phi + 2.0943951023931954923);
}

/// The tool-point task (m = 3) at one configuration: position, 3×n position Jacobian and, on
/// request, its damped pseudoinverse. Preallocated; no heap use after construction.
class TaskSpace {
 public:
  explicit TaskSpace(const RobotModel& model)
      : kin_(model), J_(3, model.n_joints()), pinv_(model.n_joints(), 3) {}

  const RobotModel& model() const { return kin_.model(); }
  const Kinematics& kinematics() const { return kin_; }

  /// Tip position (m) and 3×n position Jacobian at q, from one forward pass.
  void update(const Eigen::Ref<const Eigen::VectorXd>& q) { kin_.position_jacobian(q, r_, J_); }
  /// Tip position only (jacobian() and pseudoinverse() keep their previous values).
  void update_position_only(const Eigen::Ref<const Eigen::VectorXd>& q) {
    kin_.tip_position(q, r_);
  }

  /// J⁺ = Jᵀ (J Jᵀ + μ² I)⁻¹ with μ² = μ_max² (1 − (σ_min/σ_0)²) for σ_min < σ_0, else 0: exact
  /// pseudoinverse away from singularities, bounded gain near them. σ_min² is the smallest
  /// eigenvalue of J Jᵀ in closed form and the 3×3 inverse is the cofactor formula, so the cost
  /// is fixed. Returns σ_min (m).
  double update_pseudoinverse(double sigma0, double max_damping) {
    Eigen::Matrix3d A;
    A.noalias() = J_ * J_.transpose();
    const double sigma_min = std::sqrt(std::max(symmetric3_min_eigenvalue(A), 0.0));
    double mu2 = 0.0;
    if (sigma_min < sigma0) {
      const double r = sigma_min / sigma0;
      mu2 = max_damping * max_damping * (1.0 - r * r);
    }
    A.diagonal().array() += mu2;
    const Eigen::Matrix3d inv = A.inverse();
    pinv_.noalias() = J_.transpose() * inv;
    return sigma_min;
  }

  const Eigen::Vector3d& position() const { return r_; }
  const Matrix3Xd& jacobian() const { return J_; }
  const Eigen::Matrix<double, Eigen::Dynamic, 3>& pseudoinverse() const { return pinv_; }

 private:
  Kinematics kin_;
  Matrix3Xd J_;
  Eigen::Matrix<double, Eigen::Dynamic, 3> pinv_;
  Eigen::Vector3d r_ = Eigen::Vector3d::Zero();
};

}  // namespace rrnn
