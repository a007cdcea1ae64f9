// Cost of the kinematics a control step needs. Compare within one run: the tip position alone is
// the baseline, the Jacobian and all link frames are reported relative to it.
#include <benchmark/benchmark.h>

#include "rrnn/kinematics.hpp"

namespace {

const rrnn::RobotModel& model() {
  static const rrnn::RobotModel m = rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  return m;
}

Eigen::VectorXd home() {
  Eigen::VectorXd q(7);
  q << 0, 0.6, 0, -1.2, 0, 0.8, 0;
  return q;
}

void BM_TipPosition(benchmark::State& state) {
  rrnn::Kinematics kin(model());
  Eigen::VectorXd q = home();
  Eigen::Vector3d p;
  for (auto _ : state) {
    kin.tip_position(q, p);
    benchmark::DoNotOptimize(p);
    q[0] += 1e-9;
  }
}
BENCHMARK(BM_TipPosition);

void BM_Jacobian(benchmark::State& state) {
  rrnn::Kinematics kin(model());
  Eigen::VectorXd q = home();
  rrnn::Matrix6Xd J(6, 7);
  for (auto _ : state) {
    kin.jacobian(q, J);
    benchmark::DoNotOptimize(J.data());
    q[0] += 1e-9;
  }
}
BENCHMARK(BM_Jacobian);

void BM_LinkPoses(benchmark::State& state) {
  rrnn::Kinematics kin(model());
  Eigen::VectorXd q = home();
  std::vector<Eigen::Isometry3d> poses;
  kin.resize_link_poses(poses);
  for (auto _ : state) {
    kin.link_poses(q, poses);
    benchmark::DoNotOptimize(poses.data());
    q[0] += 1e-9;
  }
}
BENCHMARK(BM_LinkPoses);

}  // namespace
