#include "rrnn/chain_geometry.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <kdl/chain.hpp>
#include <string>

#include "rrnn/error.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn {
namespace {

Eigen::Matrix3d to_eigen(const KDL::Rotation& r) {
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) m(i, k) = r(i, k);
  }
  return m;
}

Eigen::Vector3d to_eigen(const KDL::Vector& v) { return Eigen::Vector3d(v.x(), v.y(), v.z()); }

struct Rigid {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Rigid operator*(const Rigid& o) const { return {R * o.R, R * o.p + p}; }
};

Rigid to_rigid(const KDL::Frame& f) { return {to_eigen(f.M), to_eigen(f.p)}; }

Rigid motion(const Eigen::Vector3d& axis, bool prismatic, double q) {
  Rigid m;
  if (prismatic) {
    m.p = q * axis;
  } else {
    m.R = Eigen::AngleAxisd(q, axis).toRotationMatrix();
  }
  return m;
}

bool is_prismatic(KDL::Joint::JointType t) {
  return t == KDL::Joint::TransAxis || t == KDL::Joint::TransX || t == KDL::Joint::TransY ||
         t == KDL::Joint::TransZ;
}

}  // namespace

ChainGeometry ChainGeometry::from_model(const RobotModel& model) {
  return from_chain(model.chain());
}

ChainGeometry ChainGeometry::from_chain(const KDL::Chain& chain) {
  ChainGeometry g;
  g.links.push_back({-1, Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero()});
  // Pose of the frame reached so far relative to the last moving joint's frame (or the base).
  Rigid acc;
  for (unsigned s = 0; s < chain.getNrOfSegments(); ++s) {
    // A copy: KDL::Joint::pose caches its last angle in mutable members, so calling it on the
    // model's shared chain would race with another thread compiling the same model.
    KDL::Segment seg = chain.getSegment(s);
    const KDL::Joint& kj = seg.getJoint();
    const Rigid f0 = to_rigid(seg.pose(0.0));  // parent link → child link at q = 0
    const int last = g.n_joints() - 1;
    if (kj.getType() == KDL::Joint::Fixed) {
      acc = acc * f0;
      g.links.push_back({last, acc.R, acc.p});
      continue;
    }
    Joint j;
    j.prismatic = is_prismatic(kj.getType());
    const Eigen::Vector3d axis_parent = to_eigen(kj.JointAxis());
    if (!(axis_parent.norm() > 0)) {
      throw Error("chain geometry: joint '" + kj.getName() + "' has a zero axis");
    }
    // The axis line, which KDL states in the parent link's frame, seen from the child frame.
    j.axis = f0.R.transpose() * axis_parent.normalized();
    Rigid after;  // joint frame → child link frame
    Rigid joint_at_zero = f0;
    if (!j.prismatic) {
      // Put the joint frame's origin on the axis so that its motion is a pure rotation.
      const Eigen::Vector3d origin = to_eigen(kj.JointOrigin());
      joint_at_zero.p = origin;
      after.p = f0.R.transpose() * (f0.p - origin);
    }
    // KDL joints may carry a scale (q ↦ scale·q + offset) that the convention cannot express;
    // compare with KDL itself rather than trusting the joint's type.
    const double probe = 0.7;
    const Rigid mine = joint_at_zero * motion(j.axis, j.prismatic, probe) * after;
    const Rigid kdl = to_rigid(seg.pose(probe));
    const double err = std::max((mine.R - kdl.R).cwiseAbs().maxCoeff(),
                                (mine.p - kdl.p).cwiseAbs().maxCoeff() / (1.0 + kdl.p.norm()));
    if (!(err < 1e-12)) {
      throw Error(
          "chain geometry: joint '" + kj.getName() + "' (KDL type " + kj.getTypeName() +
          ") is not a unit-rate rotation about or translation along its axis: its pose at " +
          "q = 0.7 differs from the compiled one by " + std::to_string(err) +
          ", above the bound 1e-12");
    }
    const Rigid rel = acc * joint_at_zero;
    j.rotation = rel.R;
    j.translation = rel.p;
    g.joints.push_back(j);
    acc = after;
    g.links.push_back({g.n_joints() - 1, acc.R, acc.p});
  }
  g.tip_rotation = acc.R;
  g.tip_translation = acc.p;
  return g;
}

Eigen::Matrix3d axis_to_z_frame(const Eigen::Vector3d& a) {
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

}  // namespace rrnn
