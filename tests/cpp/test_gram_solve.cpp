// TaskSpace::damped_gram_solve, the feed-forward solve of the paper step: the same damped J⁺ v as
// the explicit pseudoinverse (update_pseudoinverse), with the damping decided by a det/e₂ lower
// bound on λ_min(J Jᵀ) instead of the eigenvalue; the bound never hides a σ_min below σ0.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <random>

#include "rrnn/robot_model.hpp"
#include "rrnn/task_space.hpp"
#include "support.hpp"

namespace {

rrnn::RobotModel iiwa() { return rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf"); }

double sigma_min(const rrnn::Matrix3Xd& J) {
  const Eigen::Matrix3d A = J * J.transpose();
  return std::sqrt(
      std::max(Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A).eigenvalues()(0), 0.0));
}

// Random configurations, and the same with joint 4 (the elbow) pulled towards the stretched-out
// singularity, so that σ_min sweeps from ~0.3 m down to ~1e-7 m across the damping thresholds.
TEST(GramSolve, MatchesTheExplicitDampedPseudoinverse) {
  const auto model = iiwa();
  rrnn::TaskSpace task(model);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  int damped = 0, undamped = 0;
  double worst = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    Eigen::VectorXd q = rrnn_test::random_q(model, rng);
    if (trial % 2) q(3) = std::pow(10.0, -6.0 * (unit(rng) + 1.0) / 2.0) * (unit(rng) > 0 ? 1 : -1);
    task.update(q);
    const Eigen::Vector3d v(unit(rng), unit(rng), unit(rng));
    for (double sigma0 : {1e-3, 1e-2, 5e-2}) {
      const double max_damping = sigma0;
      task.update_pseudoinverse(sigma0, max_damping);
      const Eigen::VectorXd expected = task.pseudoinverse() * v;
      bool is_damped = true;
      const Eigen::VectorXd got =
          task.jacobian().transpose() * task.damped_gram_solve(sigma0, max_damping, v, &is_damped);
      const double s = sigma_min(task.jacobian());
      // The damping reported is the one σ_min calls for (the exact σ_min within round-off at
      // the threshold itself, where μ² is 0 either way).
      if (std::abs(s - sigma0) > 1e-9 * sigma0) {
        EXPECT_EQ(is_damped, s < sigma0) << "q = " << q.transpose() << ", sigma0 = " << sigma0
                                         << " m, sigma_min = " << s << " m";
      }
      (is_damped ? damped : undamped) += 1;
      // Both solve the same 3×3 system; its conditioning (σ_max² / (σ_min² + μ²)) bounds how far
      // two correct solutions can differ.
      const Eigen::Matrix3d A = task.jacobian() * task.jacobian().transpose();
      const Eigen::Vector3d lambda =
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A).eigenvalues();
      double mu2 = 0;
      if (s < sigma0) mu2 = max_damping * max_damping * (1 - (s / sigma0) * (s / sigma0));
      const double cond = (lambda(2) + mu2) / std::max(lambda(0) + mu2, 1e-300);
      const double err = (got - expected).norm() / expected.norm();
      worst = std::max(worst, err / cond);
      EXPECT_LT(err, 1e-13 * cond) << "q = " << q.transpose() << ", sigma0 = " << sigma0 << " m";
    }
  }
  EXPECT_GT(damped, 500);
  EXPECT_GT(undamped, 500);
  RecordProperty("worst_error_over_condition", std::to_string(worst));
}

TEST(GramSolve, StaysFiniteAndBoundedAtTheSingularity) {
  const auto model = iiwa();
  rrnn::TaskSpace task(model);
  task.update(Eigen::VectorXd::Zero(7));  // stretched straight up: σ_min = 0
  bool is_damped = false;
  const Eigen::Vector3d v(0, 0, 1);  // the direction the tip cannot move in
  const Eigen::VectorXd qd =
      task.jacobian().transpose() * task.damped_gram_solve(0.05, 0.1, v, &is_damped);
  EXPECT_TRUE(is_damped);
  EXPECT_TRUE(qd.allFinite());
  // With μ → μ_max the gain of J⁺ is at most 1/(2 μ_max).
  EXPECT_LE(qd.norm(), 1.0 / (2 * 0.1) * (1 + 1e-12));
}

TEST(GramSolve, NonFiniteJacobianPropagates) {
  const auto model = iiwa();
  rrnn::TaskSpace task(model);
  Eigen::VectorXd q = Eigen::VectorXd::Constant(7, 0.3);
  q(2) = std::nan("");
  task.update(q);
  EXPECT_FALSE(task.damped_gram_solve(1e-3, 1e-3, Eigen::Vector3d(0.1, 0, 0)).allFinite());
}

}  // namespace
