// Prints the iiwa 14 tip pose at q = 0 using only the installed rrnn package.
#include <iostream>
#include <rrnn/kinematics.hpp>
#include <rrnn/robot_model.hpp>

int main(int argc, char** argv) {
  const std::string urdf = argc > 1 ? argv[1] : RRNN_URDF_DIR "/iiwa14.urdf";
  const rrnn::RobotModel model = rrnn::RobotModel::from_urdf_file(urdf);
  rrnn::Kinematics kinematics(model);
  Eigen::Isometry3d tip;
  kinematics.forward(Eigen::VectorXd::Zero(model.n_joints()), tip);
  std::cout << model.to_string() << "\ntip position at q = 0 (m): " << tip.translation().transpose()
            << "\n";
  return tip.translation().z() > 1.3 ? 0 : 1;
}
