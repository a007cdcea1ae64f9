// Cost of the kinematics a control step needs, against KDL's solvers in the same binary and run.
// Every benchmark walks the same 1024 seeded random configurations inside the joint limits (a
// fixed q would let the branch predictor and libm's sin/cos fast paths flatter everyone).
//
// BM_Kdl_FkJacobian (KDL's ChainFkSolverPos_recursive + ChainJntToJacSolver) is the baseline:
// after the run, a table prints each benchmark's time divided by the baseline's for the same arm
// (arg 0: iiwa 14, 7 joints; arg 1: tests/fixtures/arm6.urdf, 6 joints). Read those ratios; the
// machine is shared and absolute times are noisy. Target: FK + position Jacobian ≤ 0.2× KDL.
#include <benchmark/benchmark.h>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainjnttojacsolver.hpp>
#include <kdl/jacobian.hpp>
#include <kdl/jntarray.hpp>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "rrnn/kinematics.hpp"
#include "rrnn/task_space.hpp"

namespace {

const rrnn::RobotModel& model(int arm) {
  static const rrnn::RobotModel iiwa =
      rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/iiwa14.urdf");
  static const rrnn::RobotModel arm6 =
      rrnn::RobotModel::from_urdf_file(RRNN_URDF_DIR "/../tests/fixtures/arm6.urdf", "", "tool0");
  return arm == 0 ? iiwa : arm6;
}

constexpr int kConfigurations = 1024;  // a power of two: the index wraps with a mask

const std::vector<Eigen::VectorXd>& configurations(int arm) {
  static std::map<int, std::vector<Eigen::VectorXd>> cache;
  auto& qs = cache[arm];
  if (qs.empty()) {
    const auto& m = model(arm);
    std::mt19937_64 rng(1234);
    for (int i = 0; i < kConfigurations; ++i) {
      Eigen::VectorXd q(m.n_joints());
      for (int j = 0; j < m.n_joints(); ++j) {
        q[j] = std::uniform_real_distribution<double>(m.position_lower()[j],
                                                      m.position_upper()[j])(rng);
      }
      qs.push_back(q);
    }
  }
  return qs;
}

void BM_Kdl_FkJacobian(benchmark::State& state) {
  const auto& m = model(static_cast<int>(state.range(0)));
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  KDL::ChainFkSolverPos_recursive fk(m.chain());
  KDL::ChainJntToJacSolver jac(m.chain());
  KDL::JntArray q(m.n_joints());
  KDL::Jacobian J(m.n_joints());
  KDL::Frame f;
  int i = 0;
  for (auto _ : state) {
    q.data = qs[i++ & (kConfigurations - 1)];
    fk.JntToCart(q, f);
    jac.JntToJac(q, J);
    benchmark::DoNotOptimize(f.p.data);
    benchmark::DoNotOptimize(J.data.data());
  }
}
BENCHMARK(BM_Kdl_FkJacobian)->Arg(0)->Arg(1);

void BM_Kdl_Fk(benchmark::State& state) {
  const auto& m = model(static_cast<int>(state.range(0)));
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  KDL::ChainFkSolverPos_recursive fk(m.chain());
  KDL::JntArray q(m.n_joints());
  KDL::Frame f;
  int i = 0;
  for (auto _ : state) {
    q.data = qs[i++ & (kConfigurations - 1)];
    fk.JntToCart(q, f);
    benchmark::DoNotOptimize(f.p.data);
  }
}
BENCHMARK(BM_Kdl_Fk)->Arg(0)->Arg(1);

/// Tip position and 3×n position Jacobian in one pass: what TaskSpace::update runs.
template <rrnn::KinematicsKernel K>
void BM_Rrnn_PositionJacobian(benchmark::State& state) {
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  rrnn::Kinematics kin(model(static_cast<int>(state.range(0))), K);
  Eigen::Vector3d p;
  rrnn::Matrix3Xd J(3, kin.n_joints());
  int i = 0;
  for (auto _ : state) {
    kin.position_jacobian(qs[i++ & (kConfigurations - 1)], p, J);
    benchmark::DoNotOptimize(p.data());
    benchmark::DoNotOptimize(J.data());
  }
  state.counters["kernel_joints"] = kin.kernel_joints();
}
BENCHMARK_TEMPLATE(BM_Rrnn_PositionJacobian, rrnn::KinematicsKernel::kAuto)->Arg(0)->Arg(1);
BENCHMARK_TEMPLATE(BM_Rrnn_PositionJacobian, rrnn::KinematicsKernel::kDynamic)->Arg(0)->Arg(1);

/// Full pose and 6×n Jacobian in one pass: the like-for-like counterpart of the KDL baseline.
void BM_Rrnn_PoseJacobian(benchmark::State& state) {
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  rrnn::Kinematics kin(model(static_cast<int>(state.range(0))));
  Eigen::Isometry3d pose;
  rrnn::Matrix6Xd J(6, kin.n_joints());
  int i = 0;
  for (auto _ : state) {
    kin.pose_jacobian(qs[i++ & (kConfigurations - 1)], pose, J);
    benchmark::DoNotOptimize(pose.data());
    benchmark::DoNotOptimize(J.data());
  }
}
BENCHMARK(BM_Rrnn_PoseJacobian)->Arg(0)->Arg(1);

void BM_Rrnn_TipPosition(benchmark::State& state) {
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  rrnn::Kinematics kin(model(static_cast<int>(state.range(0))));
  Eigen::Vector3d p;
  int i = 0;
  for (auto _ : state) {
    kin.tip_position(qs[i++ & (kConfigurations - 1)], p);
    benchmark::DoNotOptimize(p.data());
  }
}
BENCHMARK(BM_Rrnn_TipPosition)->Arg(0)->Arg(1);

/// TaskSpace::update and the damped pseudoinverse: the kinematic part of a feed-forward step.
void BM_Rrnn_TaskSpaceWithPinv(benchmark::State& state) {
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  rrnn::TaskSpace task(model(static_cast<int>(state.range(0))));
  int i = 0;
  for (auto _ : state) {
    task.update(qs[i++ & (kConfigurations - 1)]);
    benchmark::DoNotOptimize(task.update_pseudoinverse(0.05, 0.05));
    benchmark::DoNotOptimize(task.pseudoinverse().data());
  }
}
BENCHMARK(BM_Rrnn_TaskSpaceWithPinv)->Arg(0)->Arg(1);

void BM_Rrnn_LinkPoses(benchmark::State& state) {
  const auto& qs = configurations(static_cast<int>(state.range(0)));
  rrnn::Kinematics kin(model(static_cast<int>(state.range(0))));
  std::vector<Eigen::Isometry3d> poses;
  kin.resize_link_poses(poses);
  int i = 0;
  for (auto _ : state) {
    kin.link_poses(qs[i++ & (kConfigurations - 1)], poses);
    benchmark::DoNotOptimize(poses.data());
  }
}
BENCHMARK(BM_Rrnn_LinkPoses)->Arg(0)->Arg(1);

/// The console output, then every benchmark's CPU time over BM_Kdl_FkJacobian's for the same arm
/// (CPU, not wall time: on a shared machine the wall time includes waiting for a core).
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs) {
      if (r.run_type != Run::RT_Iteration || r.error_occurred) continue;
      const std::string name = r.benchmark_name();
      const std::string arg = name.substr(name.rfind('/') + 1);
      times_.emplace_back(name, r.GetAdjustedCPUTime());
      if (name.rfind("BM_Kdl_FkJacobian/", 0) == 0) baseline_[arg] = r.GetAdjustedCPUTime();
    }
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    std::cout << "\nratio to BM_Kdl_FkJacobian (same arm, same run):\n";
    for (const auto& [name, t] : times_) {
      const auto it = baseline_.find(name.substr(name.rfind('/') + 1));
      if (it == baseline_.end()) continue;
      std::cout << "  " << std::left << std::setw(62) << name << std::fixed << std::setprecision(3)
                << t / it->second << "\n";
    }
  }

 private:
  std::vector<std::pair<std::string, double>> times_;
  std::map<std::string, double> baseline_;
};

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  RatioReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
