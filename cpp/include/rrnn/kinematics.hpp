#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>
#include <vector>

#include "rrnn/chain_geometry.hpp"
#include "rrnn/robot_model.hpp"

namespace rrnn {

using Matrix3Xd = Eigen::Matrix<double, 3, Eigen::Dynamic>;
using Matrix6Xd = Eigen::Matrix<double, 6, Eigen::Dynamic>;

namespace detail {
class ChainKernel;
/// sin x[j] and cos x[j] (j < n) into s[j], c[j], without a libm call per angle for |x| < 1e5
/// rad: absolute error within a few 1e-16 of the exact values (libm beyond that, and for inf or
/// NaN). What the kinematics kernels evaluate the joint angles with; exposed for its test.
void sin_cos(const double* x, int n, double* s, double* c) noexcept;
}  // namespace detail

/// Which forward-kinematics kernel a `Kinematics` workspace runs. kAuto picks a kernel compiled
/// for the model's joint count (6 or 7 joints: fixed-size, unrolled) and falls back to the
/// dynamic-size kernel otherwise; kDynamic always takes the fallback (for tests and comparisons).
enum class KinematicsKernel { kAuto, kDynamic };

/// Preallocated workspace for the kinematics of one `RobotModel` (pinocchio's model/data split).
/// The chain is compiled once into a `ChainGeometry` and evaluated in one pass per call (pose,
/// position Jacobian and angular Jacobian together); KDL is not called after construction.
/// Every buffer is sized in the constructor, so the calls below never touch the heap; one
/// workspace per thread. The model must outlive the workspace.
class Kinematics {
 public:
  explicit Kinematics(const RobotModel& model, KinematicsKernel kernel = KinematicsKernel::kAuto);
  ~Kinematics();
  Kinematics(const Kinematics&) = delete;
  Kinematics& operator=(const Kinematics&) = delete;

  const RobotModel& model() const { return *model_; }
  const ChainGeometry& geometry() const { return geometry_; }
  int n_joints() const { return model_->n_joints(); }
  /// The joint count the running kernel was compiled for, 0 for the dynamic-size kernel.
  int kernel_joints() const;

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

  /// Tip position (m) and the 3×n position Jacobian (m/s per joint unit) from one forward pass:
  /// what a position-task control step needs. `jacobian` is resized only if it is not 3×n.
  void position_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Vector3d& position,
                         Matrix3Xd& jacobian);
  /// Tip pose and the 6×n Jacobian of `jacobian()` from one forward pass.
  void pose_jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, Eigen::Isometry3d& pose,
                     Matrix6Xd& jacobian);

 private:
  const double* check(const Eigen::Ref<const Eigen::VectorXd>& q) const;
  const RobotModel* model_;
  ChainGeometry geometry_;
  std::unique_ptr<detail::ChainKernel> kernel_;
  // link_poses workspace: world pose of every moving joint's frame F_j (rotation, origin in m).
  std::vector<Eigen::Matrix3d> frame_rotation_;
  std::vector<Eigen::Vector3d> frame_origin_;
};

}  // namespace rrnn
