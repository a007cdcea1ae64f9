#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <memory>
#include <vector>

#include "rrnn/robot_model.hpp"

namespace rrnn {

using Matrix6Xd = Eigen::Matrix<double, 6, Eigen::Dynamic>;

/// Preallocated workspace for the kinematics of one `RobotModel` (pinocchio's model/data split).
/// Every buffer is sized in the constructor, so the calls below never touch the heap; one
/// workspace per thread. The model must outlive the workspace.
class Kinematics {
 public:
  explicit Kinematics(const RobotModel& model);
  Kinematics(const Kinematics&) = delete;
  Kinematics& operator=(const Kinematics&) = delete;

  const RobotModel& model() const { return *model_; }
  int n_joints() const { return model_->n_joints(); }

  /// Pose of the tip link in the base frame (position in m) at joint positions q (rad or m).
  /// Throws rrnn::Error if q has the wrong size; allocates only to build that message.
  void forward(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Isometry3d& pose);
  /// Position of the tip (m); the cheap call a control step makes.
  void tip_position(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Vector3d& position);
  /// Pose of every link in `model().link_names()` order, base first (identity).
  /// `poses` must already hold link_names().size() entries (call resize_link_poses once).
  void link_poses(const Eigen::Ref<const Eigen::VectorXd>& q,
                  std::vector<Eigen::Isometry3d>& poses);
  void resize_link_poses(std::vector<Eigen::Isometry3d>& poses) const;
  /// Geometric Jacobian of the tip in the base frame, 6×n, linear-velocity rows first (m/s per
  /// joint unit), then angular (rad/s per joint unit), referred to the tip origin.
  void jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Matrix6Xd& jacobian);

 private:
  void load(const Eigen::Ref<const Eigen::VectorXd>& q);
  const RobotModel* model_;
  KDL::ChainFkSolverPos_recursive fk_;
  KDL::ChainJntToJacSolver jac_solver_;
  KDL::JntArray q_;
  KDL::Jacobian jac_;
  KDL::Frame frame_;
};

}  // namespace rrnn
