// Forward kinematics and Jacobian of the iiwa 14 against an independent modified-DH model, finite
// differences, and hand-computed small arms; both kernels against KDL's own solvers on the iiwa
// and the fixture arms; the damped pseudoinverse against an SVD.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <cmath>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <random>

#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/robot_model.hpp"
#include "rrnn/task_space.hpp"
#include "support.hpp"

namespace {

const double kPi = 3.14159265358979323846;

rrnn::RobotModel iiwa() { return rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf"); }

// Craig's convention, written independently of the URDF: T_i = RotX(alpha) TransX(a) RotZ(theta)
// TransZ(d).
Eigen::Matrix4d mdh_forward(const Eigen::VectorXd& q) {
  const double alpha[7] = {0, -kPi / 2, kPi / 2, kPi / 2, -kPi / 2, -kPi / 2, kPi / 2};
  const double d[7] = {0.36, 0, 0.42, 0, 0.40, 0, 0.126};
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 7; ++i) {
    const double ca = std::cos(alpha[i]), sa = std::sin(alpha[i]);
    const double ct = std::cos(q[i]), st = std::sin(q[i]);
    Eigen::Matrix4d A;
    A << ct, -st, 0, 0,                     //
        st * ca, ct * ca, -sa, -sa * d[i],  //
        st * sa, ct * sa, ca, ca * d[i],    //
        0, 0, 0, 1;
    T = T * A;
  }
  return T;
}

TEST(Kinematics, TipAtZeroIsStraightUp) {
  auto model = iiwa();
  rrnn::Kinematics kin(model);
  Eigen::Isometry3d pose;
  kin.forward(Eigen::VectorXd::Zero(7), pose);
  EXPECT_NEAR(pose.translation().x(), 0.0, 1e-15);
  EXPECT_NEAR(pose.translation().y(), 0.0, 1e-15);
  EXPECT_NEAR(pose.translation().z(), 1.306, 1e-15);
  EXPECT_LT((pose.linear() - Eigen::Matrix3d::Identity()).norm(), 1e-15);
}

TEST(Kinematics, MatchesIndependentModifiedDh) {
  auto model = iiwa();
  rrnn::Kinematics kin(model);
  std::mt19937_64 rng(20221);
  Eigen::Isometry3d pose;
  double worst_p = 0, worst_r = 0;
  for (int i = 0; i < 1000; ++i) {
    const Eigen::VectorXd q = rrnn_test::random_q(model, rng);
    kin.forward(q, pose);
    const Eigen::Matrix4d ref = mdh_forward(q);
    worst_p = std::max(worst_p, (pose.translation() - ref.block<3, 1>(0, 3)).cwiseAbs().maxCoeff());
    // Rotation error as an angle: |log(R_ref^T R)|.
    const Eigen::AngleAxisd err(ref.block<3, 3>(0, 0).transpose() * pose.linear());
    worst_r = std::max(worst_r, std::abs(err.angle()));
  }
  EXPECT_LT(worst_p, 1e-12) << "worst position error (m)";
  EXPECT_LT(worst_r, 1e-12) << "worst orientation error (rad)";
}

TEST(Kinematics, JacobianMatchesCentralDifferences) {
  auto model = iiwa();
  rrnn::Kinematics kin(model);
  std::mt19937_64 rng(7);
  rrnn::Matrix6Xd J;
  Eigen::Isometry3d plus, minus, at;
  const double h = 1e-6;
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = rrnn_test::random_q(model, rng);
    kin.jacobian(q, J);
    kin.forward(q, at);
    ASSERT_EQ(J.cols(), 7);
    for (int j = 0; j < 7; ++j) {
      Eigen::VectorXd qp = q, qm = q;
      qp[j] += h;
      qm[j] -= h;
      kin.forward(qp, plus);
      kin.forward(qm, minus);
      const Eigen::Vector3d dp = (plus.translation() - minus.translation()) / (2 * h);
      // Angular velocity from the rotation derivative: [w]x = dR/dq R^T.
      const Eigen::Matrix3d dR = (plus.linear() - minus.linear()) / (2 * h);
      const Eigen::Matrix3d W = dR * at.linear().transpose();
      const Eigen::Vector3d w(W(2, 1), W(0, 2), W(1, 0));
      EXPECT_LT((J.col(j).head<3>() - dp).cwiseAbs().maxCoeff(), 1e-7) << "joint " << j;
      EXPECT_LT((J.col(j).tail<3>() - w).cwiseAbs().maxCoeff(), 1e-7) << "joint " << j;
    }
  }
}

const char* kOneJoint = R"(<robot name="one">
  <link name="base"/><link name="arm"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" velocity="2" effort="1"/></joint>
  <link name="tip"/>
  <joint name="tool" type="fixed"><parent link="arm"/><child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/></joint>
</robot>)";

const char* kTwoJoint = R"(<robot name="two">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="tip"/>
  <joint name="shoulder" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="elbow" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" velocity="1" effort="1"/></joint>
  <joint name="slide" type="prismatic"><parent link="l2"/><child link="tip"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.2" velocity="0.1" effort="1"/></joint>
</robot>)";

TEST(Kinematics, OneJointArmByHand) {
  auto m = rrnn::RobotModel::from_urdf_string(kOneJoint);
  ASSERT_EQ(m.n_joints(), 1);
  EXPECT_EQ(m.tip_link(), "tip");
  rrnn::Kinematics kin(m);
  Eigen::Isometry3d pose;
  const double q = 0.7;
  kin.forward(Eigen::VectorXd::Constant(1, q), pose);
  EXPECT_NEAR(pose.translation().x(), 0.3 * std::cos(q), 1e-15);
  EXPECT_NEAR(pose.translation().y(), 0.3 * std::sin(q), 1e-15);
  EXPECT_NEAR(pose.translation().z(), 0.5, 1e-15);
  rrnn::Matrix6Xd J;
  kin.jacobian(Eigen::VectorXd::Constant(1, q), J);
  Eigen::Matrix<double, 6, 1> expected;
  expected << -0.3 * std::sin(q), 0.3 * std::cos(q), 0, 0, 0, 1;
  EXPECT_LT((J.col(0) - expected).norm(), 1e-15);
}

TEST(Kinematics, TwoJointPlanarArmWithSliderByHand) {
  auto m = rrnn::RobotModel::from_urdf_string(kTwoJoint);
  ASSERT_EQ(m.n_joints(), 3);
  EXPECT_TRUE(std::isinf(m.position_lower()[0]));
  EXPECT_TRUE(std::isinf(m.velocity_limit()[0]));
  EXPECT_DOUBLE_EQ(m.velocity_limit()[2], 0.1);
  rrnn::Kinematics kin(m);
  Eigen::Vector3d q(0.4, -0.9, 0.15);
  Eigen::Isometry3d pose;
  kin.forward(q, pose);
  const double reach = 0.5 + q[2];
  EXPECT_NEAR(pose.translation().x(), std::cos(q[0]) + reach * std::cos(q[0] + q[1]), 1e-15);
  EXPECT_NEAR(pose.translation().y(), std::sin(q[0]) + reach * std::sin(q[0] + q[1]), 1e-15);
  EXPECT_NEAR(Eigen::AngleAxisd(pose.linear()).angle(), std::abs(q[0] + q[1]), 1e-15);
  std::vector<Eigen::Isometry3d> links;
  kin.resize_link_poses(links);
  kin.link_poses(q, links);
  ASSERT_EQ(links.size(), 4u);
  EXPECT_NEAR(links[2].translation().x(), std::cos(q[0]), 1e-15);
  EXPECT_LT((links.back().matrix() - pose.matrix()).norm(), 1e-15);
}

TEST(Kinematics, LinkPosesEndAtTheTip) {
  auto model = iiwa();
  rrnn::Kinematics kin(model);
  std::vector<Eigen::Isometry3d> links;
  kin.resize_link_poses(links);
  ASSERT_EQ(links.size(), 9u);  // iiwa_link_0 .. iiwa_link_7, iiwa_link_ee
  Eigen::VectorXd q(7);
  q << 0.1, 0.6, -0.2, -1.2, 0.3, 0.8, 0.5;
  kin.link_poses(q, links);
  Eigen::Isometry3d tip;
  kin.forward(q, tip);
  EXPECT_LT((links.back().matrix() - tip.matrix()).norm(), 1e-14);
  EXPECT_NEAR(links[1].translation().z(), 0.36, 1e-15);
}

TEST(Kinematics, WrongSizeIsAnError) {
  auto model = iiwa();
  rrnn::Kinematics kin(model);
  Eigen::Isometry3d pose;
  try {
    kin.forward(Eigen::VectorXd::Zero(6), pose);
    FAIL() << "no error";
  } catch (const rrnn::Error& e) {
    EXPECT_NE(std::string(e.what()).find("6 entries"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("7 joints"), std::string::npos) << e.what();
  }
}

// ---------------------------------------------------------------------------------------------
// Against KDL, the loader's own solvers, on every shipped arm.

struct Arm {
  const char* file;
  const char* tip;
  int kernel_joints;  // what kAuto must pick
};

const Arm kArms[] = {{RRNN_URDF_DIR "/iiwa14.urdf", "", 7},
                     {RRNN_FIXTURE_DIR "/arm6.urdf", "tool0", 6},
                     {RRNN_FIXTURE_DIR "/planar2.urdf", "", 0},
                     {RRNN_FIXTURE_DIR "/prismatic4.urdf", "", 0}};

Eigen::VectorXd random_q_in_box(const rrnn::RobotModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.n_joints());
  for (int j = 0; j < m.n_joints(); ++j) {
    const double lo = std::isfinite(m.position_lower()[j]) ? m.position_lower()[j] : -kPi;
    const double hi = std::isfinite(m.position_upper()[j]) ? m.position_upper()[j] : kPi;
    q[j] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

Eigen::Isometry3d to_eigen(const KDL::Frame& f) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) T.linear()(r, c) = f.M(r, c);
    T.translation()(r) = f.p(r);
  }
  return T;
}

class AgainstKdl : public ::testing::TestWithParam<rrnn::KinematicsKernel> {};

TEST_P(AgainstKdl, PoseAndJacobianAt1000RandomConfigurations) {
  for (const Arm& arm : kArms) {
    const auto model = rrnn::RobotModel::from_urdf_file(arm.file, "", arm.tip);
    rrnn::Kinematics kin(model, GetParam());
    EXPECT_EQ(kin.kernel_joints(),
              GetParam() == rrnn::KinematicsKernel::kAuto ? arm.kernel_joints : 0)
        << arm.file;
    const int n = model.n_joints();
    KDL::ChainFkSolverPos_recursive fk(model.chain());
    KDL::ChainJntToJacSolver jac(model.chain());
    KDL::JntArray qk(n);
    KDL::Jacobian Jk(n);
    KDL::Frame f;
    Eigen::Isometry3d pose, pose1;
    Eigen::Vector3d p, p1;
    rrnn::Matrix6Xd J6, J6b;
    rrnn::Matrix3Xd J3;
    std::vector<Eigen::Isometry3d> links;
    kin.resize_link_poses(links);
    std::mt19937_64 rng(20261216);
    double worst[6] = {0, 0, 0, 0, 0, 0};
    for (int trial = 0; trial < 1000; ++trial) {
      const Eigen::VectorXd q = random_q_in_box(model, rng);
      qk.data = q;
      ASSERT_GE(fk.JntToCart(qk, f), 0);
      ASSERT_GE(jac.JntToJac(qk, Jk), 0);
      const Eigen::Isometry3d ref = to_eigen(f);
      kin.forward(q, pose);
      kin.tip_position(q, p);
      kin.jacobian(q, J6);
      kin.position_jacobian(q, p1, J3);
      kin.pose_jacobian(q, pose1, J6b);
      worst[0] = std::max(worst[0], (pose.matrix() - ref.matrix()).cwiseAbs().maxCoeff());
      worst[1] = std::max(worst[1], (p - ref.translation()).cwiseAbs().maxCoeff());
      worst[2] = std::max(worst[2], (J6 - Jk.data).cwiseAbs().maxCoeff());
      // The one-pass calls give what the separate calls give.
      worst[3] = std::max(worst[3], (J3 - Jk.data.topRows<3>()).cwiseAbs().maxCoeff() +
                                        (p1 - ref.translation()).cwiseAbs().maxCoeff());
      worst[4] = std::max(worst[4], (J6b - Jk.data).cwiseAbs().maxCoeff() +
                                        (pose1.matrix() - ref.matrix()).cwiseAbs().maxCoeff());
      kin.link_poses(q, links);
      for (std::size_t l = 1; l < links.size(); ++l) {
        ASSERT_GE(fk.JntToCart(qk, f, static_cast<int>(l)), 0);
        worst[5] =
            std::max(worst[5], (links[l].matrix() - to_eigen(f).matrix()).cwiseAbs().maxCoeff());
      }
    }
    EXPECT_LT(worst[0], 1e-12) << arm.file << ": forward";
    EXPECT_LT(worst[1], 1e-12) << arm.file << ": tip_position";
    EXPECT_LT(worst[2], 1e-12) << arm.file << ": jacobian";
    EXPECT_LT(worst[3], 1e-12) << arm.file << ": position_jacobian";
    EXPECT_LT(worst[4], 1e-12) << arm.file << ": pose_jacobian";
    EXPECT_LT(worst[5], 1e-12) << arm.file << ": link_poses";
  }
}

INSTANTIATE_TEST_SUITE_P(Kernels, AgainstKdl,
                         ::testing::Values(rrnn::KinematicsKernel::kAuto,
                                           rrnn::KinematicsKernel::kDynamic),
                         [](const auto& info) {
                           return info.param == rrnn::KinematicsKernel::kAuto ? "Auto" : "Dynamic";
                         });

TEST(Kinematics, JacobianOfAnyShapeIsResizedOnce) {
  const auto model = rrnn::RobotModel::from_urdf_file(RRNN_FIXTURE_DIR "/arm6.urdf", "", "tool0");
  rrnn::Kinematics kin(model);
  rrnn::Matrix6Xd J6;  // empty
  rrnn::Matrix3Xd J3(3, 2);
  Eigen::Vector3d p;
  kin.jacobian(Eigen::VectorXd::Zero(6), J6);
  kin.position_jacobian(Eigen::VectorXd::Zero(6), p, J3);
  EXPECT_EQ(J6.cols(), 6);
  EXPECT_EQ(J3.cols(), 6);
  EXPECT_NE(rrnn_test::error_of([&] {
              kin.position_jacobian(Eigen::VectorXd::Zero(7), p, J3);
            }).find("7 entries"),
            std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// The damped pseudoinverse.

TEST(SymmetricEigenvalue, ClosedFormMatchesIterativeSolver) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  double worst = 0;
  for (int trial = 0; trial < 2000; ++trial) {
    Eigen::Matrix<double, 3, 7> B;
    for (int i = 0; i < B.size(); ++i) B.data()[i] = g(rng);
    // Gram matrices like J Jᵀ, including rank-deficient ones (a zero row) and repeated eigenvalues.
    if (trial % 7 == 0) B.row(trial % 3).setZero();
    Eigen::Matrix3d A = B * B.transpose();
    if (trial % 11 == 0) A = Eigen::Vector3d(2.0, 2.0, 0.5 + trial % 3).asDiagonal();
    if (trial % 5 == 0) {
      // Two nearly equal eigenvalues (relative gap 0, 1e-12 … 1e-3) at either end of the
      // spectrum, in a random orientation: where the plain trigonometric formula loses digits.
      const Eigen::Matrix3d Q = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
      const double gap = trial % 10 == 0 ? 0.0 : std::pow(10.0, -3.0 - (trial / 5) % 10);
      const double l = 0.1 + std::abs(g(rng)), far = trial % 3 == 0 ? 0.01 : 5.0;
      A = Q * Eigen::Vector3d(l, l * (1 + gap), far).asDiagonal() * Q.transpose();
    }
    const double ref =
        Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(A, Eigen::EigenvaluesOnly).eigenvalues()(0);
    worst = std::max(worst, std::abs(rrnn::symmetric3_min_eigenvalue(A) - ref) / A.norm());
  }
  EXPECT_LT(worst, 1e-14) << "worst |error| / |A|";
  EXPECT_EQ(rrnn::symmetric3_min_eigenvalue(Eigen::Matrix3d::Identity() * 3.0), 3.0);
}

// J⁺ from the singular value decomposition J = U S Vᵀ: V diag(s / (s² + μ²)) Uᵀ.
Eigen::MatrixXd svd_damped_pinv(const Eigen::MatrixXd& J, double sigma0, double max_damping,
                                double& sigma_min) {
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd s = svd.singularValues();
  sigma_min = s(s.size() - 1);
  double mu2 = 0;
  if (sigma_min < sigma0) mu2 = max_damping * max_damping * (1 - std::pow(sigma_min / sigma0, 2));
  const Eigen::VectorXd d = s.array() / (s.array().square() + mu2);
  return svd.matrixV() * d.asDiagonal() * svd.matrixU().transpose();
}

TEST(TaskSpace, DampedPseudoinverseMatchesSvd) {
  for (const Arm& arm : kArms) {
    const auto model = rrnn::RobotModel::from_urdf_file(arm.file, "", arm.tip);
    if (model.n_joints() < 3) continue;  // a 3-D task needs three joints to be non-singular
    rrnn::TaskSpace task(model);
    rrnn::Kinematics kin(model);
    std::mt19937_64 rng(5);
    double worst_pinv = 0, worst_sigma = 0, worst_damped = 0;
    int undamped = 0, damped = 0;
    for (int trial = 0; trial < 1000; ++trial) {
      const Eigen::VectorXd q = random_q_in_box(model, rng);
      task.update(q);
      rrnn::Matrix6Xd J6;
      kin.jacobian(q, J6);
      ASSERT_EQ(task.jacobian(), J6.topRows<3>());
      double s_ref;
      // Away from singularities (σ_min ≥ 0.02 m, condition number ≤ 30; J Jᵀ squares it, so the
      // normal-equation pinv carries ≈ ε κ² of round-off): no damping below σ0 = 0.01.
      const Eigen::MatrixXd ref = svd_damped_pinv(task.jacobian(), 0.01, 0.05, s_ref);
      const double s = task.update_pseudoinverse(0.01, 0.05);
      const Eigen::JacobiSVD<Eigen::MatrixXd> svd(task.jacobian());
      const double cond = svd.singularValues()(0) / s_ref;
      if (s_ref < 0.02 || cond > 30) continue;
      ++undamped;
      worst_sigma = std::max(worst_sigma, std::abs(s - s_ref) / s_ref);
      worst_pinv = std::max(worst_pinv, (task.pseudoinverse() - ref).norm() / ref.norm());
      // Damped: σ0 above σ_min, so μ > 0 and the σ_min estimate enters the result.
      const double sigma0 = 2.0 * s_ref, max_damping = 0.5 * s_ref;
      const Eigen::MatrixXd ref_d = svd_damped_pinv(task.jacobian(), sigma0, max_damping, s_ref);
      task.update_pseudoinverse(sigma0, max_damping);
      worst_damped = std::max(worst_damped, (task.pseudoinverse() - ref_d).norm() / ref_d.norm());
      ++damped;
    }
    EXPECT_GT(undamped, 100) << arm.file;
    EXPECT_LT(worst_sigma, 1e-12) << arm.file << ": relative error of sigma_min";
    EXPECT_LT(worst_pinv, 1e-12) << arm.file << ": relative error of the pseudoinverse";
    EXPECT_LT(worst_damped, 1e-12) << arm.file << ": relative error, damped";
  }
}

TEST(TaskSpace, DampingBoundsTheGainAtASingularity) {
  // The iiwa stretched straight up: the tip cannot move vertically, σ_min = 0.
  const auto model = iiwa();
  rrnn::TaskSpace task(model);
  task.update(Eigen::VectorXd::Zero(7));
  const double s = task.update_pseudoinverse(0.05, 0.1);
  EXPECT_LT(s, 1e-7);
  // Undamped the gain would be infinite; with μ → μ_max it is at most 1/(2 μ_max).
  const double gain = Eigen::JacobiSVD<Eigen::MatrixXd>(task.pseudoinverse()).singularValues()(0);
  EXPECT_LE(gain, 1.0 / (2 * 0.1) * (1 + 1e-12));
  EXPECT_TRUE(task.pseudoinverse().allFinite());
}

TEST(TaskSpace, PositionOnlyUpdateMatchesFullUpdate) {
  const auto model = iiwa();
  rrnn::TaskSpace a(model), b(model);
  Eigen::VectorXd q(7);
  q << 0.1, 0.6, -0.2, -1.2, 0.3, 0.8, 0.5;
  a.update(q);
  b.update_position_only(q);
  EXPECT_EQ(a.position(), b.position());
}

}  // namespace
