#pragma once
// Fixtures shared by the C++ test files: the iiwa 14, the paper's start pose and bounds.
#include <Eigen/Eigenvalues>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/kinematics.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/robot_model.hpp"
#include "rrnn/task_lambda.hpp"

namespace rrnn_test {

inline const rrnn::RobotModel& iiwa() {
  static const rrnn::RobotModel model =
      rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  return model;
}

/// The default start θ0 (rad): flange at ≈ (0.69, 0, 0.51) m.
/// A configuration drawn uniformly inside the model's joint limits (rad or m).
inline Eigen::VectorXd random_q(const rrnn::RobotModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.n_joints());
  for (int j = 0; j < m.n_joints(); ++j) {
    std::uniform_real_distribution<double> u(m.position_lower()[j], m.position_upper()[j]);
    q[j] = u(rng);
  }
  return q;
}

inline Eigen::VectorXd theta0() {
  Eigen::VectorXd q(7);
  q << 0, 0.6, 0, -1.2, 0, 0.8, 0;
  return q;
}

inline Eigen::Vector3d tip_at(const Eigen::VectorXd& q) {
  rrnn::Kinematics kin(iiwa());
  Eigen::Vector3d r;
  kin.tip_position(q, r);
  return r;
}

/// Largest eigenvalue of J Jᵀ (position rows) at q, m²/rad².
inline double lambda_max_at(const Eigen::VectorXd& q) { return rrnn::task_lambda_max(iiwa(), q); }

/// A step output for tests that do not look at it; resized only when the joint count changes.
inline rrnn::StepOutput& scratch_output(const rrnn::Controller& c) {
  static thread_local rrnn::StepOutput out;
  if (out.increment.size() != c.model().n_joints()) out = c.make_output();
  return out;
}

inline double lambda_max() { return lambda_max_at(theta0()); }

/// The paper's circle bounds ±(2, 0.2, 0.1, 0.1, 0.2, 0.2) for orders 0..5, then `extra`.
inline rrnn::Limits box_limits(int orders, double extra = std::numeric_limits<double>::infinity()) {
  const double b[9] = {2, 0.2, 0.1, 0.1, 0.2, 0.2, extra, extra, extra};
  return rrnn::Limits::symmetric(7, std::vector<double>(b, b + orders + 1));
}

/// The message of the rrnn::Error that `f` throws ("no exception" if none), for substring checks.
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const rrnn::Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("a non-rrnn exception: ") + e.what();
  }
  return "no exception";
}

}  // namespace rrnn_test
