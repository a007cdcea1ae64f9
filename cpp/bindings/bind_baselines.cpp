// rrnn.Pseudoinverse and rrnn.ProjectionRnn: the baselines' configs.
#include "controller_binding.hpp"
#include "rrnn/baselines.hpp"

namespace rrnn::py_bind {

void bind_baselines(py::module_& m) {
  controller_config<PseudoinverseConfig>(
      m, "Pseudoinverse", "pinv", "Baseline: damped Jacobian pseudoinverse, no joint limits.",
      [](const RobotModel& model, const PseudoinverseConfig& c, py::dict&) {
        return make_pseudoinverse(model, c);
      })
      .field("gain", &PseudoinverseConfig::gain, "K (1/s)")
      .field("dt", &PseudoinverseConfig::dt, "control step (s)")
      .field("sigma0", &PseudoinverseConfig::sigma0, "singular value where damping starts (m)")
      .field("max_damping", &PseudoinverseConfig::max_damping, "largest damping (m)")
      .finish();
  controller_config<ProjectionRnnConfig>(
      m, "ProjectionRnn", "rnn",
      "Baseline: the conventional projection RNN (paper eq. 2-3), angle and velocity bounds.",
      [](const RobotModel& model, const ProjectionRnnConfig& c, py::dict&) {
        return make_projection_rnn(model, c);
      })
      .field("gain", &ProjectionRnnConfig::gain, "k (1/s)")
      .field("epsilon", &ProjectionRnnConfig::epsilon, "time constant epsilon (s)")
      .field("kappa", &ProjectionRnnConfig::kappa, "angle box to velocity box gain (1/s)")
      .field("dt", &ProjectionRnnConfig::dt, "control step (s)")
      .field("limits", &ProjectionRnnConfig::limits, "bounds; orders 0 and 1 are used")
      .field("feedforward", &ProjectionRnnConfig::feedforward, "add J+ dr_d/dt in the projection")
      .field("feedforward_damping", &ProjectionRnnConfig::feedforward_damping,
             "singular-value threshold of that J+ (m)")
      .finish();
}

}  // namespace rrnn::py_bind
