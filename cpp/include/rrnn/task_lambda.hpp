#pragma once
#include <Eigen/Core>

#include "rrnn/robot_model.hpp"

namespace rrnn {

/// λmax(J Jᵀ) of the tool-point position Jacobian at q (m²/rad² for revolute joints): how fast the
/// task loop of the paper's cascade (k1 Jᵀ e) and of the RNN baseline can be. The one place it is
/// computed; gain design, the cascade's stability gate and the baselines' step-size checks use it.
/// Throws rrnn::Error if q has the wrong size or is not finite.
double task_lambda_max(const RobotModel& model, const Eigen::VectorXd& q);

}  // namespace rrnn
