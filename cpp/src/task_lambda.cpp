#include "rrnn/task_lambda.hpp"

#include <Eigen/Eigenvalues>

#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"

namespace rrnn {

double task_lambda_max(const RobotModel& model, const Eigen::VectorXd& q) {
  if (!q.allFinite()) throw Error("task lambda: the configuration q is not finite");
  Kinematics kin(model);
  Matrix6Xd J(6, model.n_joints());
  kin.jacobian(q, J);
  const Eigen::Matrix3d JJt = J.topRows<3>() * J.topRows<3>().transpose();
  return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(JJt, Eigen::EigenvaluesOnly)
      .eigenvalues()(2);
}

}  // namespace rrnn
