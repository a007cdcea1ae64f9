// Controllers, paths, gains and the simulator. The simulation loop runs in C++ with the GIL
// released; Python gets plain arrays and a JSON-ready metrics dict.
#include <pybind11/eigen.h>
#include <atomic>
#include <pybind11/stl.h>

#include "common.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/path.hpp"
#include "rrnn/simulator.hpp"

namespace rrnn::py_bind {
namespace {

/// Steps done by a running simulate(), readable from another Python thread (the loop releases
/// the GIL).
struct PyProgress {
  std::atomic<long> steps{0};
};

struct PyController {
  std::shared_ptr<const RobotModel> model;  // outlives the controller
  std::unique_ptr<Controller> controller;
};

Limits limits_from(const Eigen::MatrixXd& lower, const Eigen::MatrixXd& upper) {
  if (lower.rows() != upper.rows() || lower.cols() != upper.cols()) {
    throw Error("limits: lower has shape (" + std::to_string(lower.rows()) + ", " +
                std::to_string(lower.cols()) + "), upper (" + std::to_string(upper.rows()) + ", " +
                std::to_string(upper.cols()) + "); both must be (orders + 1, n_joints)");
  }
  Limits L;
  for (int k = 0; k < lower.rows(); ++k) {
    L.lower.push_back(lower.row(k).transpose());
    L.upper.push_back(upper.row(k).transpose());
  }
  return L;
}

py::dict stats_dict(const OrderStats& s) {
  py::dict d;
  d["available"] = s.available;
  if (s.available) {
    d["max_abs"] = std::vector<double>(s.max_abs.data(), s.max_abs.data() + s.max_abs.size());
    d["ratio"] = std::vector<double>(s.ratio.data(), s.ratio.data() + s.ratio.size());
    d["violations"] =
        std::vector<int>(s.violations.data(), s.violations.data() + s.violations.size());
    d["violation_time"] = std::vector<double>(s.violation_time.data(),
                                              s.violation_time.data() + s.violation_time.size());
    d["resolution"] =
        std::vector<double>(s.resolution.data(), s.resolution.data() + s.resolution.size());
  }
  return d;
}

Eigen::Vector3d vec3(const Eigen::VectorXd& v, const char* name) {
  if (v.size() != 3) {
    throw py::value_error(std::string(name) + " must have shape (3,), got (" +
                          std::to_string(v.size()) + ",)");
  }
  return v;
}

}  // namespace

void bind_control(py::module_& m) {
  py::enum_<Result>(m, "Result")
      .value("Working", Result::Working)
      .value("Finished", Result::Finished)
      .value("ErrorInvalidInput", Result::ErrorInvalidInput)
      .value("ErrorNonFinite", Result::ErrorNonFinite);

  m.def(
      "validate_limits",
      [](const Eigen::MatrixXd& lower, const Eigen::MatrixXd& upper, int n_joints,
         const std::vector<std::string>& names) {
        limits_from(lower, upper).validate(n_joints, static_cast<int>(lower.rows()) - 1, names);
      },
      py::arg("lower"), py::arg("upper"), py::arg("n_joints"), py::arg("joint_names"));
  m.def("order_name", &order_name, py::arg("k"));
  m.def("order_unit", &order_unit, py::arg("k"));

  m.def("design_gains", &design_gains, py::arg("orders"), py::arg("dt"), py::arg("ratio") = 2.0,
        py::arg("lambda_max") = 1.0);
  m.def(
      "check_gains",
      [](const Eigen::VectorXd& gains, double dt, double lambda_max, int grid) {
        const GainReport r = check_gains(gains, dt, lambda_max, grid);
        py::dict d;
        d["orders"] = r.orders;
        d["stable"] = r.stable();
        d["continuous_stable"] = r.continuous_stable;
        d["discrete_stable"] = r.discrete_stable;
        d["max_real_part"] = r.max_real_part;
        d["inner_max_real_part"] = r.inner_max_real_part;
        d["spectral_radius"] = r.spectral_radius;
        d["inner_spectral_radius"] = r.inner_spectral_radius;
        d["worst_lambda"] = r.worst_lambda;
        d["routh_sign_changes"] = r.routh_sign_changes;
        d["dt"] = r.dt_s;
        d["lambda_max"] = r.lambda_max;
        d["summary"] = r.to_string();
        return d;
      },
      py::arg("gains"), py::arg("dt"), py::arg("lambda_max"), py::arg("grid") = 64);
  m.def("characteristic_polynomial", &characteristic_polynomial, py::arg("gains"),
        py::arg("lambda_"));

  m.def("timing_derivative",
        [](const std::string& timing, double tau, int k) {
          return timing_derivative(timing_from_string(timing), tau, k);
        },
        py::arg("timing"), py::arg("tau"), py::arg("k"));

  py::class_<Path>(m, "Path", "Desired tool-point path with analytic position (m) and velocity (m/s).")
      .def_static(
          "circle",
          [](const Eigen::VectorXd& start, double radius, double duration, const std::string& timing,
             const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
            return Path::circle(vec3(start, "start"), radius, duration, timing_from_string(timing),
                                vec3(u, "u"), vec3(v, "v"));
          },
          py::arg("start"), py::arg("radius"), py::arg("duration"), py::arg("timing"),
          py::arg("u"), py::arg("v"))
      .def_static(
          "square",
          [](const Eigen::VectorXd& start, double side, double duration, const std::string& timing,
             const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
            return Path::square(vec3(start, "start"), side, duration, timing_from_string(timing),
                                vec3(u, "u"), vec3(v, "v"));
          },
          py::arg("start"), py::arg("side"), py::arg("duration"), py::arg("timing"),
          py::arg("u"), py::arg("v"))
      .def_static(
          "line",
          [](const Eigen::VectorXd& start, const Eigen::VectorXd& end, double duration,
             const std::string& timing) {
            return Path::line(vec3(start, "start"), vec3(end, "end"), duration,
                              timing_from_string(timing));
          },
          py::arg("start"), py::arg("end"), py::arg("duration"), py::arg("timing"))
      .def_static(
          "waypoints",
          [](const Eigen::MatrixXd& points, double duration, const std::string& timing) {
            if (points.cols() != 3) {
              throw py::value_error("waypoints must have shape (m, 3), got (" +
                                    std::to_string(points.rows()) + ", " +
                                    std::to_string(points.cols()) + ")");
            }
            std::vector<Eigen::Vector3d> p;
            for (int i = 0; i < points.rows(); ++i) p.push_back(points.row(i).transpose());
            return Path::waypoints(p, duration, timing_from_string(timing));
          },
          py::arg("points"), py::arg("duration"), py::arg("timing"))
      .def("sample",
           [](const Path& p, double t) {
             Eigen::Vector3d r, v;
             p.sample(t, r, v);
             return py::make_tuple(r, v);
           },
           py::arg("t"))
      .def_property_readonly("duration", &Path::duration)
      .def_property_readonly("kind", [](const Path& p) { return std::string(to_string(p.kind())); })
      .def_property_readonly("timing",
                             [](const Path& p) { return std::string(to_string(p.timing())); })
      .def_property_readonly("vertices",
                             [](const Path& p) {
                               Eigen::MatrixXd v(p.vertices().size(), 3);
                               for (size_t i = 0; i < p.vertices().size(); ++i)
                                 v.row(i) = p.vertices()[i].transpose();
                               return v;
                             })
      .def("__repr__", &Path::to_string);

  py::class_<JointState>(m, "JointState", "Joint state of every order (row k = θ^(k), rad/s^k).")
      .def_readwrite("derivatives", &JointState::derivatives)
      .def_readwrite("increment", &JointState::increment)
      .def_readwrite("compensation", &JointState::compensation)
      .def_readonly("tip_position", &JointState::tip_position)
      .def_readonly("task_error", &JointState::task_error)
      .def_readwrite("time", &JointState::time);

  py::class_<PyController>(m, "Controller")
      .def_static(
          "rrnn",
          [](const py::object& robot, int orders, const Eigen::VectorXd& gains,
             const Eigen::MatrixXd& lower, const Eigen::MatrixXd& upper, double dt, double kappa,
             bool feedforward) {
            RrnnConfig c;
            c.orders = orders;
            c.gains = gains;
            c.limits = limits_from(lower, upper);
            c.dt = dt;
            c.kappa = kappa;
            c.feedforward = feedforward;
            PyController p{shared_model_of(robot), nullptr};
            p.controller = make_rrnn(*p.model, c);
            return p;
          },
          py::arg("robot"), py::arg("orders"), py::arg("gains"), py::arg("lower"),
          py::arg("upper"), py::arg("dt"), py::arg("kappa") = 1.0, py::arg("feedforward") = false)
      .def_static(
          "pinv",
          [](const py::object& robot, double gain, double dt) {
            PseudoinverseConfig c;
            c.gain = gain;
            c.dt = dt;
            PyController p{shared_model_of(robot), nullptr};
            p.controller = make_pseudoinverse(*p.model, c);
            return p;
          },
          py::arg("robot"), py::arg("gain"), py::arg("dt"))
      .def_static(
          "rnn",
          [](const py::object& robot, double gain, double epsilon, const Eigen::MatrixXd& lower,
             const Eigen::MatrixXd& upper, double dt, double kappa, bool feedforward) {
            ProjectionRnnConfig c;
            c.gain = gain;
            c.epsilon = epsilon;
            c.limits = limits_from(lower, upper);
            c.dt = dt;
            c.kappa = kappa;
            c.feedforward = feedforward;
            PyController p{shared_model_of(robot), nullptr};
            p.controller = make_projection_rnn(*p.model, c);
            return p;
          },
          py::arg("robot"), py::arg("gain"), py::arg("epsilon"), py::arg("lower"),
          py::arg("upper"), py::arg("dt"), py::arg("kappa") = 1.0, py::arg("feedforward") = false)
      .def_property_readonly("orders", [](const PyController& p) { return p.controller->orders(); })
      .def_property_readonly("name",
                             [](const PyController& p) { return std::string(p.controller->name()); })
      .def_property_readonly("dt", [](const PyController& p) { return p.controller->dt(); })
      .def("initial_state",
           [](const PyController& p, const Eigen::VectorXd& q0) {
             return p.controller->initial_state(q0);
           },
           py::arg("q0"))
      .def("step",
           [](PyController& p, JointState& s, const Eigen::VectorXd& position,
              const Eigen::VectorXd& velocity) {
             TaskReference ref;
             ref.position = vec3(position, "position");
             ref.velocity = vec3(velocity, "velocity");
             return p.controller->step(ref, s);
           },
           py::arg("state"), py::arg("position"), py::arg("velocity"))
      .def("__repr__", [](const PyController& p) { return p.controller->to_string(); });

  py::class_<PyProgress>(m, "Progress", "Control steps done by a running simulate().")
      .def(py::init<>())
      .def_property_readonly("steps",
                             [](const PyProgress& p) { return p.steps.load(std::memory_order_relaxed); });

  m.def(
      "simulate",
      [](PyController& p, const Path& path, const Eigen::VectorXd& q0, const Eigen::MatrixXd& lower,
         const Eigen::MatrixXd& upper, double duration, int record_every, double fd_spacing,
         double tolerance, bool allow_unstable, double lambda_margin, PyProgress* progress) {
        SimulationOptions o;
        o.q0 = q0;
        o.limits = limits_from(lower, upper);
        o.duration = duration;
        o.record_every = record_every;
        o.fd_spacing = fd_spacing;
        o.tolerance = tolerance;
        o.allow_unstable = allow_unstable;
        o.lambda_margin = lambda_margin;
        if (progress != nullptr) {
          progress->steps.store(0);
          o.progress = &progress->steps;
        }
        Trace tr;
        {
          py::gil_scoped_release release;
          tr = simulate(*p.controller, path, o);
        }
        py::dict out;
        out["result"] = tr.result;
        out["message"] = tr.message;
        out["dt"] = tr.dt;
        out["steps"] = tr.steps;
        out["t"] = tr.t;
        out["q"] = tr.q;
        out["derivatives"] = tr.derivatives;
        out["ee"] = tr.ee;
        out["ee_desired"] = tr.ee_desired;
        out["error"] = tr.error;
        py::dict metrics;
        metrics["max_error"] = tr.metrics.max_error;
        metrics["rms_error"] = tr.metrics.rms_error;
        metrics["fd_spacing"] = tr.metrics.fd_spacing;
        py::list states, fds;
        for (const auto& s : tr.metrics.states) states.append(stats_dict(s));
        for (const auto& s : tr.metrics.finite_differences) fds.append(stats_dict(s));
        metrics["states"] = states;
        metrics["finite_differences"] = fds;
        out["metrics"] = metrics;
        return out;
      },
      py::arg("controller"), py::arg("path"), py::arg("q0"), py::arg("lower"), py::arg("upper"),
      py::arg("duration") = 0.0, py::arg("record_every") = 1, py::arg("fd_spacing") = 0.01,
      py::arg("tolerance") = 1e-9, py::arg("allow_unstable") = false,
      py::arg("lambda_margin") = 1.25, py::arg("progress") = nullptr);
}

}  // namespace rrnn::py_bind
