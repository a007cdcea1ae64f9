#include "rrnn/kinematics.hpp"

#include <string>

#include "rrnn/error.hpp"

namespace rrnn {
namespace {

void to_eigen(const KDL::Frame& f, Eigen::Isometry3d& out) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) m(r, c) = f.M(r, c);
    m(r, 3) = f.p(r);
  }
  out.matrix() = m;
}

}  // namespace

Kinematics::Kinematics(const RobotModel& model)
    : model_(&model),
      fk_(model.chain()),
      jac_solver_(model.chain()),
      q_(model.chain().getNrOfJoints()),
      jac_(model.chain().getNrOfJoints()) {}

void Kinematics::load(const Eigen::Ref<const Eigen::VectorXd>& q) {
  if (q.size() != n_joints()) {
    throw Error("kinematics: joint vector q has " + std::to_string(q.size()) +
                " entries, the model '" + model_->name() + "' has " +
                std::to_string(n_joints()) + " joints");
  }
  q_.data = q;
}

void Kinematics::forward(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Isometry3d& pose) {
  load(q);
  fk_.JntToCart(q_, frame_);
  to_eigen(frame_, pose);
}

void Kinematics::tip_position(const Eigen::Ref<const Eigen::VectorXd>& q,
                              Eigen::Vector3d& position) {
  load(q);
  fk_.JntToCart(q_, frame_);
  position << frame_.p.x(), frame_.p.y(), frame_.p.z();
}

void Kinematics::resize_link_poses(std::vector<Eigen::Isometry3d>& poses) const {
  poses.resize(model_->link_names().size());
}

void Kinematics::link_poses(const Eigen::Ref<const Eigen::VectorXd>& q,
                            std::vector<Eigen::Isometry3d>& poses) {
  load(q);
  const KDL::Chain& chain = model_->chain();
  if (poses.size() != chain.getNrOfSegments() + 1) {
    throw Error("kinematics: link_poses needs " + std::to_string(chain.getNrOfSegments() + 1) +
                " poses (call resize_link_poses), got " + std::to_string(poses.size()));
  }
  // One pass down the chain instead of one FK call per link (which would be O(n^2)).
  frame_ = KDL::Frame::Identity();
  to_eigen(frame_, poses[0]);
  unsigned j = 0;
  for (unsigned s = 0; s < chain.getNrOfSegments(); ++s) {
    const KDL::Segment& seg = chain.getSegment(s);
    const bool moving = seg.getJoint().getType() != KDL::Joint::Fixed;
    frame_ = frame_ * seg.pose(moving ? q_(j++) : 0.0);
    to_eigen(frame_, poses[s + 1]);
  }
}

void Kinematics::jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Matrix6Xd& jacobian) {
  load(q);
  jac_solver_.JntToJac(q_, jac_);
  jacobian = jac_.data;  // same size after the first call: Eigen reuses the storage
}

}  // namespace rrnn
