#pragma once
#include <Eigen/Core>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "rrnn/kinematics.hpp"

namespace rrnn {

/// Smallest eigenvalue of a symmetric 3×3 matrix A (only the lower triangle is read) without
/// iteration, so its cost is fixed: the trigonometric solution of the characteristic cubic (O. K.
/// Smith, CACM 4(4), 1961) where the smallest eigenvalue is well separated, and where it may be
/// close to the middle one (where acos loses half the digits) the largest eigenvalue's vector is
/// deflated away and the remaining 2×2 block solved directly. Absolute error ≈ a few ε·‖A‖, like
/// an iterative solver's, repeated eigenvalues included.
inline double symmetric3_min_eigenvalue(const Eigen::Matrix3d& A) {
  const double m = (A(0, 0) + A(1, 1) + A(2, 2)) / 3.0;
  // S = A − m I has the eigenvalues of A minus m, and trace 0: better scaled for the cubic.
  Eigen::Matrix3d S = A.selfadjointView<Eigen::Lower>();
  S.diagonal().array() -= m;
  const double p2 = S.squaredNorm() / 6.0;
  if (p2 == 0.0) return A.diagonal().minCoeff();  // A = m I
  const double p = std::sqrt(p2);
  // Eigenvalues of S are 2p cos(φ + 2πk/3) with cos(3φ) = det(S) / (2 p³), φ ∈ [0, π/3].
  const double r = std::max(-1.0, std::min(1.0, S.determinant() / (2.0 * p2 * p)));
  const double phi = std::acos(r) / 3.0;
  const double kTwoThirdsPi = 2.0943951023931954923;
  // Where cos(3φ) ≤ 0.99 (3φ ≥ 0.14 rad) acos amplifies round-off in r at most ≈ 2.4-fold, so the
  // formula is accurate to ≈ 20 ε p; for φ ≥ π/6 the smallest eigenvalue is also the isolated one.
  if (r <= 0.99) return m + 2.0 * p * std::cos(phi + kTwoThirdsPi);
  // 3φ < 0.14: the largest eigenvalue is isolated (at least 2.9 p above the others), the two
  // smaller ones may coincide and acos has lost up to half the digits. Its eigenvector is the
  // largest cross product of two rows of S − λ_max I (the columns of its adjugate); the other two
  // eigenvalues are those of S restricted to the plane orthogonal to it.
  Eigen::Matrix3d M = S;
  M.diagonal().array() -= 2.0 * p * std::cos(phi);
  const Eigen::Vector3d c[3] = {M.row(0).cross(M.row(1)).transpose(),
                                M.row(0).cross(M.row(2)).transpose(),
                                M.row(1).cross(M.row(2)).transpose()};
  int best = 0;
  for (int k = 1; k < 3; ++k) {
    if (c[k].squaredNorm() > c[best].squaredNorm()) best = k;
  }
  if (!(c[best].squaredNorm() > 0.0)) return m + 2.0 * p * std::cos(phi + kTwoThirdsPi);
  const Eigen::Vector3d v = c[best].normalized();
  int k;
  v.cwiseAbs().minCoeff(&k);
  const Eigen::Vector3d u1 = Eigen::Vector3d::Unit(k).cross(v).normalized();
  const Eigen::Vector3d u2 = v.cross(u1);
  const Eigen::Vector3d Su1 = S * u1;
  const double b00 = u1.dot(Su1), b01 = u2.dot(Su1), b11 = u2.dot(S * u2);
  const double h = 0.5 * (b00 - b11);
  return m + 0.5 * (b00 + b11) - std::sqrt(h * h + b01 * b01);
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

  /// y = (J Jᵀ + μ² I)⁻¹ v, so that the damped J⁺ v of update_pseudoinverse(sigma0,
  /// max_damping) is Jᵀ y (the same μ²), without forming J⁺: for a feed-forward that needs J⁺
  /// times one vector. λ_min(J Jᵀ) ≥ det / e₂ (e₂ the sum of the principal 2×2 minors, ≥ the
  /// product of the two larger eigenvalues), and that bound decides: det ≥ σ0² e₂ proves
  /// σ_min ≥ σ0 (no damping) from the cofactors the solve needs anyway, so the eigenvalue is
  /// computed only where the bound cannot exclude σ_min < σ0 — near a singularity. μ² is
  /// continuous at σ_min = σ0 (it is 0 there), so rounding in the test cannot make a jump.
  /// `damped` (optional) reports whether μ² > 0. Fixed cost, no allocation.
  Eigen::Vector3d damped_gram_solve(double sigma0, double max_damping, const Eigen::Vector3d& v,
                                    bool* damped = nullptr) const {
    const int n = static_cast<int>(J_.cols());
    const double* c = J_.data();
    double a00 = 0, a01 = 0, a02 = 0, a11 = 0, a12 = 0, a22 = 0;
    for (int j = 0; j < n; ++j, c += 3) {
      a00 += c[0] * c[0];
      a01 += c[0] * c[1];
      a02 += c[0] * c[2];
      a11 += c[1] * c[1];
      a12 += c[1] * c[2];
      a22 += c[2] * c[2];
    }
    double c00 = a11 * a22 - a12 * a12, c01 = a02 * a12 - a01 * a22, c02 = a01 * a12 - a02 * a11;
    double c11 = a00 * a22 - a02 * a02, c12 = a01 * a02 - a00 * a12, c22 = a00 * a11 - a01 * a01;
    double det = a00 * c00 + a01 * c01 + a02 * c02;
    bool is_damped = false;
    // Written so that a NaN (det or e₂) takes the exact branch and propagates; det > 0 also
    // sends a rank-1 J Jᵀ (det = e₂ = 0, e.g. the iiwa stretched straight up) there.
    if (!(det > 0.0 && det >= sigma0 * sigma0 * (c00 + c11 + c22))) {
      Eigen::Matrix3d A;
      A << a00, a01, a02, a01, a11, a12, a02, a12, a22;
      const double sigma_min = std::sqrt(std::max(symmetric3_min_eigenvalue(A), 0.0));
      if (sigma_min < sigma0) {
        const double r = sigma_min / sigma0;
        const double mu2 = max_damping * max_damping * (1.0 - r * r);
        is_damped = mu2 > 0.0;
        a00 += mu2;
        a11 += mu2;
        a22 += mu2;
        c00 = a11 * a22 - a12 * a12;
        c01 = a02 * a12 - a01 * a22;
        c02 = a01 * a12 - a02 * a11;
        c11 = a00 * a22 - a02 * a02;
        c12 = a01 * a02 - a00 * a12;
        c22 = a00 * a11 - a01 * a01;
        det = a00 * c00 + a01 * c01 + a02 * c02;
      }
    }
    if (damped) *damped = is_damped;
    // The adjugate of a symmetric matrix is symmetric: A⁻¹ = adj(A) / det.
    const double inv = 1.0 / det;
    return Eigen::Vector3d((c00 * v(0) + c01 * v(1) + c02 * v(2)) * inv,
                           (c01 * v(0) + c11 * v(1) + c12 * v(2)) * inv,
                           (c02 * v(0) + c12 * v(1) + c22 * v(2)) * inv);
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
