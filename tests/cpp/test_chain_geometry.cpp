// ChainGeometry's documented convention, evaluated literally here, against KDL's own forward
// kinematics of the same chain: the iiwa and the fixture arms (fixed joints, rpy origins, oblique
// and prismatic axes).
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>
#include <random>
#include <string>

#include "rrnn/chain_geometry.hpp"
#include "rrnn/error.hpp"
#include "rrnn/robot_model.hpp"

namespace {

struct Arm {
  const char* file;
  const char* tip;
};

const Arm kArms[] = {{RRNN_URDF_DIR "/iiwa14.urdf", ""},
                     {RRNN_FIXTURE_DIR "/arm6.urdf", "tool0"},
                     {RRNN_FIXTURE_DIR "/planar2.urdf", ""},
                     {RRNN_FIXTURE_DIR "/prismatic4.urdf", ""}};

Eigen::VectorXd random_q(const rrnn::RobotModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.n_joints());
  for (int j = 0; j < m.n_joints(); ++j) {
    const double lo = std::isfinite(m.position_lower()[j]) ? m.position_lower()[j] : -M_PI;
    const double hi = std::isfinite(m.position_upper()[j]) ? m.position_upper()[j] : M_PI;
    q[j] = std::uniform_real_distribution<double>(lo, hi)(rng);
  }
  return q;
}

Eigen::Isometry3d rigid(const Eigen::Matrix3d& R, const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = p;
  return T;
}

// F_j = F_{j-1} [R_j, p_j] M_j(q_j), exactly as chain_geometry.hpp states it.
std::vector<Eigen::Isometry3d> joint_frames(const rrnn::ChainGeometry& g,
                                            const Eigen::VectorXd& q) {
  std::vector<Eigen::Isometry3d> F;
  Eigen::Isometry3d prev = Eigen::Isometry3d::Identity();
  for (int j = 0; j < g.n_joints(); ++j) {
    const auto& jt = g.joints[j];
    Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
    if (jt.prismatic) {
      M.translation() = q[j] * jt.axis;
    } else {
      M.linear() = Eigen::AngleAxisd(q[j], jt.axis).toRotationMatrix();
    }
    prev = prev * rigid(jt.rotation, jt.translation) * M;
    F.push_back(prev);
  }
  return F;
}

Eigen::Isometry3d to_eigen(const KDL::Frame& f) {
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) R(r, c) = f.M(r, c);
  }
  return rigid(R, Eigen::Vector3d(f.p.x(), f.p.y(), f.p.z()));
}

double pose_error(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return std::max((a.linear() - b.linear()).cwiseAbs().maxCoeff(),
                  (a.translation() - b.translation()).cwiseAbs().maxCoeff());
}

TEST(ChainGeometry, ForwardKinematicsMatchesKdl) {
  for (const Arm& arm : kArms) {
    const auto model = rrnn::RobotModel::from_urdf_file(arm.file, "", arm.tip);
    const auto g = rrnn::ChainGeometry::from_model(model);
    ASSERT_EQ(g.n_joints(), model.n_joints()) << arm.file;
    ASSERT_EQ(g.links.size(), model.link_names().size()) << arm.file;
    KDL::ChainFkSolverPos_recursive fk(model.chain());
    KDL::JntArray qk(model.n_joints());
    KDL::Frame f;
    std::mt19937_64 rng(20261216);
    double worst_tip = 0, worst_link = 0;
    for (int trial = 0; trial < 1000; ++trial) {
      const Eigen::VectorXd q = random_q(model, rng);
      qk.data = q;
      const auto F = joint_frames(g, q);
      const Eigen::Isometry3d last = g.n_joints() > 0 ? F.back() : Eigen::Isometry3d::Identity();
      ASSERT_GE(fk.JntToCart(qk, f), 0);
      worst_tip = std::max(
          worst_tip, pose_error(last * rigid(g.tip_rotation, g.tip_translation), to_eigen(f)));
      // Every link frame, segment by segment (KDL numbers its segments from 1 here).
      for (std::size_t l = 1; l < g.links.size(); ++l) {
        const auto& link = g.links[l];
        const Eigen::Isometry3d base =
            link.joint < 0 ? Eigen::Isometry3d::Identity() : F[link.joint];
        ASSERT_GE(fk.JntToCart(qk, f, static_cast<int>(l)), 0);
        worst_link = std::max(
            worst_link, pose_error(base * rigid(link.rotation, link.translation), to_eigen(f)));
      }
    }
    EXPECT_LT(worst_tip, 1e-12) << arm.file << ": worst tip pose error (m, or rotation entry)";
    EXPECT_LT(worst_link, 1e-12) << arm.file << ": worst link pose error";
  }
}

TEST(ChainGeometry, AxesAreUnitAndJointKindsAreKept) {
  const auto model = rrnn::RobotModel::from_urdf_file(RRNN_FIXTURE_DIR "/prismatic4.urdf");
  const auto g = rrnn::ChainGeometry::from_model(model);
  ASSERT_EQ(g.n_joints(), 4);
  const bool prismatic[4] = {true, false, true, false};
  for (int j = 0; j < 4; ++j) {
    EXPECT_EQ(g.joints[j].prismatic, prismatic[j]) << model.joint_names()[j];
    EXPECT_NEAR(g.joints[j].axis.norm(), 1.0, 1e-15) << model.joint_names()[j];
    EXPECT_NEAR(
        (g.joints[j].rotation.transpose() * g.joints[j].rotation - Eigen::Matrix3d::Identity())
            .norm(),
        0.0, 1e-15);
  }
  // The URDF's oblique axis (0.6, 0, 0.8) is kept in the joint's own (child link) frame.
  EXPECT_LT((g.joints[2].axis - Eigen::Vector3d(0.6, 0, 0.8)).norm(), 1e-15);
}

TEST(ChainGeometry, FixedJointsFoldIntoTheNextJointAndTheTip) {
  // arm6: base_link -fixed(yaw pi)-> base_link_inertia -pan(z 0.1625)-> ...; ... wrist_3 -fixed->
  // flange -fixed-> tool0, so the first joint's transform is RotZ(pi) then a lift of 0.1625 m, and
  // the tip transform is the product of the two fixed tool joints.
  const auto model = rrnn::RobotModel::from_urdf_file(RRNN_FIXTURE_DIR "/arm6.urdf", "", "tool0");
  const auto g = rrnn::ChainGeometry::from_model(model);
  ASSERT_EQ(g.n_joints(), 6);
  const Eigen::Matrix3d yaw_pi = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).matrix();
  EXPECT_LT((g.joints[0].rotation - yaw_pi).norm(), 1e-15);
  EXPECT_LT((g.joints[0].translation - Eigen::Vector3d(0, 0, 0.1625)).norm(), 1e-15);
  const Eigen::Matrix3d flange = (Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitZ()) *
                                  Eigen::AngleAxisd(-M_PI / 2, Eigen::Vector3d::UnitY()))
                                     .matrix();
  const Eigen::Matrix3d tool = (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()) *
                                Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()))
                                   .matrix();
  EXPECT_LT((g.tip_rotation - flange * tool).norm(), 1e-15);
  EXPECT_LT((g.tip_translation - flange * Eigen::Vector3d(0.05, 0.01, 0)).norm(), 1e-15);
  EXPECT_EQ(g.links.back().joint, 5);
}

TEST(ChainGeometry, ScaledKdlJointIsRefused) {
  KDL::Chain chain;
  chain.addSegment(KDL::Segment(
      "l1",
      KDL::Joint("geared", KDL::Vector::Zero(), KDL::Vector(0, 0, 1), KDL::Joint::RotAxis, 2.0),
      KDL::Frame(KDL::Vector(0.3, 0, 0))));
  try {
    rrnn::ChainGeometry::from_chain(chain);
    FAIL() << "no error";
  } catch (const rrnn::Error& e) {
    EXPECT_NE(std::string(e.what()).find("'geared'"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bound 1e-12"), std::string::npos) << e.what();
  }
}

TEST(ChainGeometry, KdlJointOffTheChildOriginIsExact) {
  // A hand-made KDL chain whose rotation axis does not pass through the child frame's origin (URDF
  // chains never do this): the compiled joint frame sits on the axis and the offset moves on.
  KDL::Chain chain;
  chain.addSegment(KDL::Segment(
      "l1",
      KDL::Joint("j1", KDL::Vector(0.1, 0.2, 0), KDL::Vector(0, 0.6, 0.8), KDL::Joint::RotAxis),
      KDL::Frame(KDL::Rotation::RPY(0.1, 0.2, 0.3), KDL::Vector(0.5, -0.1, 0.2))));
  chain.addSegment(KDL::Segment("l2", KDL::Joint("j2", KDL::Joint::RotX),
                                KDL::Frame(KDL::Vector(0.0, 0.3, 0.1))));
  const auto g = rrnn::ChainGeometry::from_chain(chain);
  ASSERT_EQ(g.n_joints(), 2);
  KDL::ChainFkSolverPos_recursive fk(chain);
  KDL::JntArray qk(2);
  qk(0) = 0.9;
  qk(1) = -1.3;
  KDL::Frame f;
  ASSERT_GE(fk.JntToCart(qk, f), 0);
  const auto F = joint_frames(g, qk.data);
  EXPECT_LT(pose_error(F.back() * rigid(g.tip_rotation, g.tip_translation), to_eigen(f)), 1e-12);
}

}  // namespace
