// Track the paper's circle with a 5-order RRNN at 1 kHz, driving the real-time API step by step
// as a robot controller would (the Python twin is 01_track_circle.py).
#include <rrnn/controller.hpp>
#include <rrnn/gains.hpp>
#include <rrnn/kinematics.hpp>
#include <rrnn/path.hpp>

#include <Eigen/Eigenvalues>
#include <iostream>

int main(int argc, char** argv) {
  const std::string urdf = argc > 1 ? argv[1] : RRNN_URDF_DIR "/iiwa14.urdf";
  const rrnn::RobotModel model = rrnn::RobotModel::from_urdf_file(urdf);
  Eigen::VectorXd q0(7);
  q0 << 0, 0.6, 0, -1.2, 0, 0.8, 0;  // rad

  // Where the tool starts, and how fast the task loop may be: λmax(J Jᵀ) at the start.
  rrnn::Kinematics kin(model);
  Eigen::Vector3d r0;
  kin.tip_position(q0, r0);
  rrnn::Matrix6Xd J;
  kin.jacobian(q0, J);
  const Eigen::Matrix3d JJt = J.topRows<3>() * J.topRows<3>().transpose();
  const double lambda_max = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(JJt).eigenvalues()(2);

  const double dt = 1e-3;  // s
  rrnn::RrnnConfig config;
  config.orders = 5;
  config.dt = dt;
  config.gains = rrnn::design_gains(config.orders, dt, 2.0, lambda_max);
  // ±(2 rad, 0.2 rad/s, 0.1 rad/s², 0.1 rad/s³, 0.2 rad/s⁴, 0.2 rad/s⁵): the paper's §5.1 bounds.
  config.limits = rrnn::Limits::symmetric(7, {2.0, 0.2, 0.1, 0.1, 0.2, 0.2});
  const rrnn::GainReport report = rrnn::check_gains(config.gains, dt, 1.25 * lambda_max);
  if (!report.stable()) {
    std::cerr << report.to_string() << "\n";
    return 1;
  }
  auto controller = rrnn::make_rrnn(model, config);
  const rrnn::Path path = rrnn::Path::circle(r0, 0.15, 30.0, rrnn::Timing::Smooth);

  rrnn::JointState state = controller->initial_state(q0);
  rrnn::TaskReference ref;
  double max_error = 0.0;
  for (int i = 0; i < 30000; ++i) {
    path.sample(i * dt, ref.position, ref.velocity);
    if (rrnn::is_error(controller->step(ref, state))) return 1;
    max_error = std::max(max_error, state.task_error.norm());
  }
  std::cout << controller->to_string() << "\nmax tool-point error: " << max_error * 1e3
            << " mm\n";
  return max_error < 0.01 ? 0 : 1;
}
