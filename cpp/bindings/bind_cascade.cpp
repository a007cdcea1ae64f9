// rrnn.Rrnn: the cascade's config; everything else about the cascade is in C++.
#include "controller_binding.hpp"
#include "rrnn/cascade.hpp"
#include "rrnn/path.hpp"
#include "rrnn/reference.hpp"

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
        info["structure"] = c.structure;
        if (r.pole.orders > 0) {
          py::dict pole;
          pole["p"] = r.pole.p;
          pole["p_lin"] = r.pole.p_lin;
          pole["p_max"] = r.pole.p_max;
          pole["p_dt"] = r.pole.p_dt;
          pole["start_error_rad"] = r.pole.e0;
          pole["binding"] = r.pole.binding;
          pole["shares"] = r.pole.shares;
          pole["summary"] = r.pole.to_string();
          info["pole"] = pole;
        }
        return make_rrnn(model, c);
      })
      .field("orders", &RrnnConfig::orders, "N, the number of orders (1..8)")
      .field("structure", &RrnnConfig::structure, "'robust' (default) or 'paper'")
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
      .field("pole", &RrnnConfig::pole, "robust: pole p (1/s) of the designed gains; 0: chosen")
      .field("pole_max", &RrnnConfig::pole_max, "robust: cap of the chosen pole (1/s)")
      .field("start_error", &RrnnConfig::start_error,
             "robust: joint start error (rad) the linear zone absorbs")
      .field("reference_shares", &RrnnConfig::reference_shares,
             "robust: s_k = max|theta_d^(k)|/b_k, k = 1..N (profile_reference); empty: 0")
      .field("ik_gain", &RrnnConfig::ik_gain, "robust: K_r (1/s) of the joint reference's IK")
      .field("null_gain", &RrnnConfig::null_gain, "robust: joint centring gain (1/s); 0: off")
      .field("null_target", &RrnnConfig::null_target,
             "robust: centring target (rad); empty: middle of the joint limits")
      .field("strict", &RrnnConfig::strict,
             "robust: viability filter on the top derivative (every order held at every sample)")
      .finish();
  m.def(
      "profile_reference",
      [](const py::object& robot, const Path& path, const Eigen::VectorXd& q0, const Limits& limits,
         int orders, double dt, double ik_gain) {
        IkReferenceConfig c;
        c.orders = orders;
        c.dt = dt;
        c.task_gain = ik_gain;
        const auto model = shared_model_of(robot);
        ReferenceProfile p;
        {
          py::gil_scoped_release release;  // long paths take seconds; signals stay responsive
          p = profile_reference(*model, path, q0, limits, c);
        }
        py::dict d;
        d["peak"] = p.peak;
        d["shares"] = p.shares;
        d["max_task_error_m"] = p.max_task_error;
        d["steps"] = p.steps;
        return d;
      },
      py::arg("robot"), py::arg("path"), py::arg("q0"), py::arg("limits"), py::arg("orders"),
      py::arg("dt"), py::arg("ik_gain"),
      "Peaks of theta_d^(k) along `path` from q0 and the shares s_k of `limits` they use.");
}

}  // namespace rrnn::py_bind
