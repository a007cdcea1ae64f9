// Track the paper's circle with a 5-order RRNN at 1 kHz, driving the real-time API step by step
// as a robot controller would (the Python twin is 01_track_circle.py).
#include <iostream>
#include <rrnn/cascade.hpp>
#include <rrnn/kinematics.hpp>
#include <rrnn/paper.hpp>
#include <rrnn/path.hpp>
#include <rrnn/simulator.hpp>

int main(int argc, char** argv) {
  const std::string urdf = argc > 1 ? argv[1] : RRNN_URDF_DIR "/iiwa14.urdf";
  const rrnn::RobotModel model = rrnn::RobotModel::from_urdf_file(urdf);
  const Eigen::VectorXd q0 = model.home();  // rad, shipped with the URDF

  rrnn::Kinematics kin(model);
  Eigen::Vector3d r0;  // m: the tool point at the start
  kin.tip_position(q0, r0);

  rrnn::RrnnConfig config;  // gains designed and proven stable at construction
  config.orders = 5;
  config.dt = 1e-3;  // s
  config.limits = rrnn::Limits::symmetric(model.n_joints(), rrnn::paper::circle_bounds());
  const auto controller = rrnn::make_rrnn(model, config);
  const rrnn::Path path = rrnn::Path::circle(r0, 0.15, 30.0, rrnn::Timing::Smooth);

  rrnn::JointState state = controller->initial_state(q0);  // preallocated
  rrnn::StepOutput out = controller->make_output();
  rrnn::TaskReference ref;
  double max_error = 0.0;  // m
  for (int i = 0; i < 30000; ++i) {
    // r_d and its derivatives at t and t + dt: the cascade runs its joint reference a step ahead.
    rrnn::sample_reference(path, i * config.dt, config.dt, controller->reference_order(), ref);
    if (rrnn::is_error(controller->step(ref, state, out))) return 1;
    max_error = std::max(max_error, out.task_error.norm());
  }
  std::cout << controller->to_string() << "\nmax tool-point error: " << max_error * 1e3 << " mm\n";
  return max_error < 1e-5 ? 0 : 1;
}
