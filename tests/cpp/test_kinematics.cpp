// Forward kinematics and Jacobian of the iiwa 14 against an independent modified-DH model, finite
// differences, and hand-computed small arms.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/robot_model.hpp"

namespace {

const double kPi = 3.14159265358979323846;

rrnn::RobotModel iiwa() { return rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf"); }

// Craig's convention, written independently of the URDF: T_i = RotX(alpha) TransX(a) RotZ(theta) TransZ(d).
Eigen::Matrix4d mdh_forward(const Eigen::VectorXd& q) {
  const double alpha[7] = {0, -kPi / 2, kPi / 2, kPi / 2, -kPi / 2, -kPi / 2, kPi / 2};
  const double d[7] = {0.36, 0, 0.42, 0, 0.40, 0, 0.126};
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  for (int i = 0; i < 7; ++i) {
    const double ca = std::cos(alpha[i]), sa = std::sin(alpha[i]);
    const double ct = std::cos(q[i]), st = std::sin(q[i]);
    Eigen::Matrix4d A;
    A << ct, -st, 0, 0,            //
        st * ca, ct * ca, -sa, -sa * d[i],  //
        st * sa, ct * sa, ca, ca * d[i],    //
        0, 0, 0, 1;
    T = T * A;
  }
  return T;
}

Eigen::VectorXd random_q(const rrnn::RobotModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.n_joints());
  for (int j = 0; j < m.n_joints(); ++j) {
    std::uniform_real_distribution<double> u(m.position_lower()[j], m.position_upper()[j]);
    q[j] = u(rng);
  }
  return q;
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
    const Eigen::VectorXd q = random_q(model, rng);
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
    const Eigen::VectorXd q = random_q(model, rng);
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

}  // namespace
