// rrnn.Rrnn: the cascade's config; everything else about the cascade is in C++.
#include "controller_binding.hpp"
#include "rrnn/cascade.hpp"

namespace rrnn::py_bind {

void bind_cascade(py::module_& m) {
  controller_config<RrnnConfig>(
      m, "Rrnn", "rrnn",
      "The recursive RNN cascade (paper eq. 5-8): N orders, every default from C++.",
      [](const RobotModel& model, const RrnnConfig& c, py::dict& info) {
        const ResolvedGains r = resolve_gains(model, c);
        info["gains"] = std::vector<double>(r.gains.data(), r.gains.data() + r.gains.size());
        info["gains_designed"] = r.designed;
        info["lambda_max"] = r.lambda_max;
        info["gain_check"] = report_dict(r.report);
        return make_rrnn(model, c);
      })
      .field("orders", &RrnnConfig::orders, "N, the number of orders (1..8)")
      .field("gains", &RrnnConfig::gains, "k1..kN (1/s); empty: designed")
      .field("limits", &RrnnConfig::limits, "bounds of orders 0..N (rad/s^k)")
      .field("dt", &RrnnConfig::dt, "control step (s)")
      .field("kappa", &RrnnConfig::kappa, "angle box to velocity box gain (1/s)")
      .field("feedforward", &RrnnConfig::feedforward, "add J+ dr_d/dt inside the first target")
      .field("damping", &RrnnConfig::damping, "singular-value threshold of the damped J+ (m)")
      .field("design_ratio", &RrnnConfig::design_ratio, "ratio of consecutive designed gains")
      .field("design_min_dt", &RrnnConfig::design_min_dt, "designed gains use max(dt, this) (s)")
      .field("lambda_max", &RrnnConfig::lambda_max,
             "lambda_max(J J^T) for design and check; 0: at the model's home")
      .field("lambda_margin", &RrnnConfig::lambda_margin, "the check covers this much more lambda")
      .field("allow_unstable", &RrnnConfig::allow_unstable,
             "build even if check_gains proves the gains unstable")
      .finish();
}

}  // namespace rrnn::py_bind
