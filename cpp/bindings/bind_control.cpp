// The real-time types (limits, reference, state, output, controller), paths, gains and the
// simulator. The simulation loop runs in C++ with the GIL released.
#include <pybind11/eigen.h>
#include <pybind11/stl.h>

#include <atomic>

#include "common.hpp"
#include "controller_binding.hpp"
#include "rrnn/error.hpp"
#include "rrnn/gains.hpp"
#include "rrnn/governor.hpp"
#include "rrnn/limits.hpp"
#include "rrnn/paper.hpp"
#include "rrnn/path.hpp"
#include "rrnn/simulator.hpp"
#include "rrnn/task_lambda.hpp"
#include "structs.hpp"

namespace rrnn::py_bind {

std::string py_literal(const py::handle& value) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "True" : "False";
  if (py::isinstance<py::float_>(value)) {
    const double x = value.cast<double>();
    if (std::isnan(x)) return "float('nan')";
    if (std::isinf(x)) return x > 0 ? "float('inf')" : "-float('inf')";
    return py::repr(value);
  }
  if (py::hasattr(value, "tolist") && !py::isinstance<py::str>(value)) {
    return py_literal(value.attr("tolist")());
  }
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    std::string s = "[";
    bool first = true;
    for (const auto& item : value) {
      s += (first ? "" : ", ") + py_literal(item);
      first = false;
    }
    return s + "]";
  }
  return py::repr(value);
}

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

py::dict report_dict(const GainReport& r) {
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
}

namespace {

/// Steps done by a running simulate(), readable from another Python thread.
struct PyProgress {
  std::atomic<long> steps{0};
};

/// Set from a signal handler (or any thread) to stop a running simulate() within 256 steps.
struct PyCancel {
  std::atomic<bool> requested{false};
};

Eigen::MatrixXd stack(const std::vector<Eigen::VectorXd>& rows, int n) {
  Eigen::MatrixXd m(rows.size(), n);
  for (size_t k = 0; k < rows.size(); ++k) m.row(k) = rows[k].transpose();
  return m;
}

Eigen::Vector3d vec3(const Eigen::VectorXd& v, const char* name) {
  if (v.size() != 3) {
    throw Error(std::string(name) + " must have 3 entries (x, y, z in m), got " +
                std::to_string(v.size()));
  }
  return v;
}

/// Why a Python step failed, in words: which quantity, what shape or value.
std::string step_failure(const PyController& p, const TaskReference& ref, const JointState& s,
                         Result r) {
  const int N = p.controller->orders(), n = p.controller->model().n_joints();
  if (s.derivatives.rows() != N + 1 || s.derivatives.cols() != n || s.compensation.size() != n) {
    return "step: the state has derivatives of shape (" + std::to_string(s.derivatives.rows()) +
           ", " + std::to_string(s.derivatives.cols()) + ") and compensation of " +
           std::to_string(s.compensation.size()) + "; this controller needs (" +
           std::to_string(N + 1) + ", " + std::to_string(n) + ") and " + std::to_string(n) +
           " (make it with initial_state)";
  }
  if (!ref.position.allFinite()) return "step: the reference position (m) is not finite";
  if (!ref.velocity.allFinite()) return "step: the reference velocity (m/s) is not finite";
  return std::string("step: ") + to_string(r) +
         ": the new state would not be finite (unstable "
         "gains or an unreachable reference?); the state is unchanged";
}

py::dict stats_dict(const OrderStats& s) {
  py::dict d;
  d["available"] = s.available;
  if (s.available) {
    d["max_abs"] = s.max_abs;
    d["ratio"] = s.ratio;
    d["violations"] = s.violations;
    d["violation_time"] = s.violation_time;
    d["resolution"] = s.resolution;
  }
  return d;
}

}  // namespace

void bind_control(py::module_& m) {
  py::enum_<Result>(m, "Result")
      .value("Working", Result::Working)
      .value("Finished", Result::Finished)
      .value("Cancelled", Result::Cancelled)
      .value("ErrorInvalidInput", Result::ErrorInvalidInput)
      .value("ErrorNonFinite", Result::ErrorNonFinite);

  py::class_<Limits>(m, "Limits",
                     "Bounds of orders k = 0..N: lower[k], upper[k] per joint (rad/s^k); "
                     "+-inf = none.")
      .def(py::init([](const Eigen::MatrixXd& lower, const Eigen::MatrixXd& upper) {
             return limits_from(lower, upper);
           }),
           py::arg("lower"), py::arg("upper"))
      .def(py::init<>())
      .def_static("symmetric", &Limits::symmetric, py::arg("n_joints"), py::arg("bounds"),
                  "+-bounds[k] for every joint at order k.")

      .def_property_readonly(
          "lower", [](const Limits& L) { return stack(L.lower, L.n_joints()); },
          "(N + 1, n) lower bounds")
      .def_property_readonly(
          "upper", [](const Limits& L) { return stack(L.upper, L.n_joints()); },
          "(N + 1, n) upper bounds")
      .def_property_readonly("orders", &Limits::orders)
      .def_property_readonly("n_joints", &Limits::n_joints)
      .def("validate", &Limits::validate, py::arg("n_joints"), py::arg("orders"),
           py::arg("joint_names") = std::vector<std::string>{})
      .def("__eq__", [](const Limits& a,
                        const Limits& b) { return a.lower == b.lower && a.upper == b.upper; })
      .def("__repr__", [](const Limits& L) {
        const py::object lower = py::cast(stack(L.lower, L.n_joints()));
        const py::object upper = py::cast(stack(L.upper, L.n_joints()));
        return "rrnn.Limits(lower=" + py_literal(lower) + ", upper=" + py_literal(upper) + ")";
      });

  StructBinder<TaskReference>(m, "TaskReference",
                              "Tool-point reference: position (m) and velocity (m/s).")
      .field("position", &TaskReference::position, "(3,) m")
      .field("velocity", &TaskReference::velocity, "(3,) m/s")
      .field("now", &TaskReference::now, "(3, 10): r_d^(k) at t, column k (m/s^k)")
      .field("next", &TaskReference::next, "(3, 10): r_d^(k) at t + dt")
      .field("order", &TaskReference::order, "highest filled column of now and next")
      .finish();
  StructBinder<JointState>(m, "JointState",
                           "What a controller integrates: row k of derivatives = theta^(k).")
      .field("derivatives", &JointState::derivatives, "(N + 1, n) rad/s^k")
      .field("compensation", &JointState::compensation, "(n,) rad, Kahan residual of theta")
      .field("measured", &JointState::measured,
             "(n,) measured theta (rad) fed back instead of row 0; empty: row 0")
      .finish();
  StructBinder<StepOutput>(m, "StepOutput", "What one step reported.")
      .field("increment", &StepOutput::increment, "(n,) theta(t + dt) - theta(t), rad")
      .field("tip_position", &StepOutput::tip_position, "(3,) m, at the step's start")
      .field("task_error", &StepOutput::task_error, "(3,) r - r_d, m")
      .field("bound_active", &StepOutput::bound_active, "some clamp acted")
      .field("filter_active", &StepOutput::filter_active, "the strict filter changed some u")
      .field("filter_infeasible", &StepOutput::filter_infeasible,
             "some joint had no admissible u (outside every viable set): brake, no guarantee")
      .finish();

  m.attr("CONTROLLERS") = py::dict();
  py::class_<PyController>(m, "Controller", "A controller built by <Config>.make(robot).")
      .def_property_readonly("orders", [](const PyController& p) { return p.controller->orders(); })
      .def_property_readonly(
          "name", [](const PyController& p) { return std::string(p.controller->name()); })
      .def_property_readonly("dt", [](const PyController& p) { return p.controller->dt(); })
      .def_property_readonly("info", [](const PyController& p) { return p.info; })
      .def(
          "initial_state",
          [](const PyController& p, const Eigen::VectorXd& q0) {
            return p.controller->initial_state(q0);
          },
          py::arg("q0"), "At rest at q0 (rad).")
      .def(
          "step",
          [](PyController& p, const TaskReference& ref, JointState& s) -> const StepOutput& {
            const Result r = p.controller->step(ref, s, p.output);
            if (is_error(r)) throw Error(step_failure(p, ref, s, r));
            return p.output;
          },
          py::arg("reference"), py::arg("state"), py::return_value_policy::copy,
          "One control period: advances `state` in place, returns what the step reported; "
          "raises RrnnError for a wrong shape, a non-finite reference or a non-finite result.")

      .def("__repr__", [](const PyController& p) { return p.controller->to_string(); });

  m.def("order_name", &order_name, py::arg("k"));
  m.def("order_unit", &order_unit, py::arg("k"));
  m.def("design_gains", &design_gains, py::arg("orders"), py::arg("dt"), py::arg("ratio") = 2.0,
        py::arg("lambda_max") = 1.0);
  m.def(
      "check_gains",
      [](const Eigen::VectorXd& gains, double dt, double lambda_max, int grid) {
        return report_dict(check_gains(gains, dt, lambda_max, grid));
      },
      py::arg("gains"), py::arg("dt"), py::arg("lambda_max"), py::arg("grid") = 64);
  m.def("characteristic_polynomial", &characteristic_polynomial, py::arg("gains"),
        py::arg("lambda_"));
  m.def(
      "task_lambda_max",
      [](const py::object& robot, const Eigen::VectorXd& q) {
        return task_lambda_max(*shared_model_of(robot), q);
      },
      py::arg("robot"), py::arg("q"), "lambda_max(J J^T) of the position Jacobian at q.");
  m.def(
      "timing_derivative",
      [](const std::string& timing, double tau, int k) {
        return timing_derivative(timing_from_string(timing), tau, k);
      },
      py::arg("timing"), py::arg("tau"), py::arg("k"));

  py::module_ paper = m.def_submodule("paper", "The numbers of the paper's section 5.1.");
  paper.attr("circle_bounds") = paper::circle_bounds();
  paper.attr("square_bounds") = paper::square_bounds();
  paper.attr("circle_gains") = paper::circle_gains();
  paper.attr("square_gains") = paper::square_gains();
  paper.attr("circle_radius_m") = paper::circle_radius_m;
  paper.attr("circle_duration_s") = paper::circle_duration_s;
  paper.attr("square_side_m") = paper::square_side_m;
  paper.attr("square_duration_s") = paper::square_duration_s;

  py::class_<Path>(m, "Path",
                   "Desired tool-point path with analytic position (m) and velocity (m/s).")
      .def_static(
          "circle",
          [](const Eigen::VectorXd& start, double radius, double duration,
             const std::string& timing, const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
            return Path::circle(vec3(start, "start"), radius, duration, timing_from_string(timing),
                                vec3(u, "u"), vec3(v, "v"));
          },
          py::arg("start"), py::arg("radius"), py::arg("duration"), py::arg("timing") = "smooth",
          py::arg("u") = Eigen::Vector3d::UnitY(), py::arg("v") = Eigen::Vector3d::UnitZ())
      .def_static(
          "square",
          [](const Eigen::VectorXd& start, double side, double duration, const std::string& timing,
             const Eigen::VectorXd& u, const Eigen::VectorXd& v) {
            return Path::square(vec3(start, "start"), side, duration, timing_from_string(timing),
                                vec3(u, "u"), vec3(v, "v"));
          },
          py::arg("start"), py::arg("side"), py::arg("duration"), py::arg("timing") = "smooth",
          py::arg("u") = Eigen::Vector3d::UnitY(), py::arg("v") = Eigen::Vector3d::UnitZ())
      .def_static(
          "line",
          [](const Eigen::VectorXd& start, const Eigen::VectorXd& end, double duration,
             const std::string& timing) {
            return Path::line(vec3(start, "start"), vec3(end, "end"), duration,
                              timing_from_string(timing));
          },
          py::arg("start"), py::arg("end"), py::arg("duration"), py::arg("timing") = "smooth")
      .def_static(
          "waypoints",
          [](const Eigen::MatrixXd& points, double duration, const std::string& timing,
             double blend) {
            if (points.cols() != 3) {
              throw Error("waypoints must have shape (m, 3) (m), got (" +
                          std::to_string(points.rows()) + ", " + std::to_string(points.cols()) +
                          ")");
            }
            std::vector<Eigen::Vector3d> p;
            for (int i = 0; i < points.rows(); ++i) p.push_back(points.row(i).transpose());
            return Path::waypoints(p, duration, timing_from_string(timing), blend);
          },
          py::arg("points"), py::arg("duration"), py::arg("timing") = "smooth",
          py::arg("blend") = 0.0)
      .def(
          "sample",
          [](const Path& p, double t) {
            Eigen::Vector3d r, v;
            p.sample(t, r, v);
            return py::make_tuple(r, v);
          },
          py::arg("t"))
      .def(
          "positions",
          [](const Path& p, const Eigen::Ref<const Eigen::VectorXd>& times) {
            // One call for a whole grid of times: a Python loop of sample() and a norm per
            // time cost ~2 us per time (Scenario's 512-sample reach check: 1.1 ms per run),
            // the sampling itself ~35 ns.
            Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> out(times.size(), 3);
            Eigen::Vector3d r, v;
            for (Eigen::Index i = 0; i < times.size(); ++i) {
              p.sample(times[i], r, v);
              out.row(i) = r.transpose();
            }
            return out;
          },
          py::arg("times"),
          "r_d (m) at each of `times` (s): shape (len(times), 3), row i bit for bit "
          "sample(times[i])[0].")
      .def(
          "reference",
          [](const Path& p, double t, double dt, int order) {
            TaskReference ref;
            sample_reference(p, t, dt, order, ref);
            return ref;
          },
          py::arg("t"), py::arg("dt") = 0.0, py::arg("order") = kMaxReferenceOrder,
          "The TaskReference at t (s): r_d^(0..order) at t and at t + dt (s).")
      .def_property_readonly("duration", &Path::duration)
      .def_property_readonly_static(
          "default_blend", [](const py::object&) { return Path::kDefaultBlend; },
          "m: the corner tolerance of a waypoints path where none is chosen")
      .def_property_readonly("blend", &Path::blend,
                             "m: the corner tolerance (0: exact stops at every waypoint)")
      .def_property_readonly("blended_corners", &Path::blended_corners,
                             "waypoints rounded instead of stopped at")
      .def_property_readonly("blend_deviation", &Path::blend_deviation,
                             "m: largest distance of the rounded path from the polyline, "
                             "measured when built (<= blend)")
      .def_property_readonly("rest_times", &Path::rest_times,
                             "s: times at rest (0, corners or waypoints, the end)")
      .def(
          "distance_to",
          [](const Path& p, const Eigen::VectorXd& point) {
            return p.distance_to(vec3(point, "point"));
          },
          py::arg("point"), "Distance (m) from a point (3,) m to the geometric path")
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

  StructBinder<SimulationOptions>(m, "SimulationOptions", "How simulate() runs and measures.")
      .field("duration", &SimulationOptions::duration, "s; 0: the path's duration")
      .field("record_every", &SimulationOptions::record_every,
             "keep every k-th control step in the trace")
      .field("fd_spacing", &SimulationOptions::fd_spacing,
             "H (s) of the finite-difference metrics, a multiple of dt")
      .field("tolerance", &SimulationOptions::tolerance,
             "relative: |x| > bound (1 + tol) counts as a violation")
      .field("limits", &SimulationOptions::limits, "bounds the metrics compare against")
      .field("q0", &SimulationOptions::q0, "(n,) start at rest (rad)")
      .field("start_offset", &SimulationOptions::start_offset,
             "(n,) rad: the arm starts at q0 + this, the reference at q0; empty: none")
      .field("noise_sigma", &SimulationOptions::noise_sigma,
             "rad: white noise on the measured theta the controller feeds back")
      .field("noise_seed", &SimulationOptions::noise_seed, "seed of that noise")
      .field("reference_step_time", &SimulationOptions::reference_step_time,
             "s: from then on r_d moves by reference_step; < 0: never")
      .field("reference_step", &SimulationOptions::reference_step, "(3,) m")
      .field("settle_error", &SimulationOptions::settle_error,
             "m: error below which the run counts as settled")
      .finish();

  m.def("fd_steps", &fd_steps, py::arg("fd_spacing"), py::arg("dt"),
        "H / dt for a finite-difference spacing H (s) that is a whole multiple of dt (s).");

  py::class_<PyProgress>(m, "Progress", "Control steps done by a running simulate().")
      .def(py::init<>())
      .def_property_readonly(
          "steps", [](const PyProgress& p) { return p.steps.load(std::memory_order_relaxed); });
  py::class_<PyCancel>(m, "Cancel", "Set to stop a running simulate() (within 256 steps).")
      .def(py::init<>())
      .def("set", [](PyCancel& c) { c.requested.store(true); })
      .def_property_readonly("is_set", [](const PyCancel& c) { return c.requested.load(); });

  py::class_<Trace>(m, "RawTrace", "What rrnn::simulate returned, as arrays.")
      .def_readonly("result", &Trace::result)
      .def_readonly("message", &Trace::message)
      .def_readonly("dt", &Trace::dt)
      .def_readonly("steps", &Trace::steps)
      .def_readonly("t", &Trace::t)
      .def_readonly("q", &Trace::q)
      .def_readonly("derivatives", &Trace::derivatives)
      .def_readonly("ee", &Trace::ee)
      .def_readonly("ee_desired", &Trace::ee_desired)
      .def_readonly("error", &Trace::error)
      .def_readonly("bound_active_steps", &Trace::bound_active_steps)
      .def_readonly("filter_active_steps", &Trace::filter_active_steps)
      .def_readonly("filter_infeasible_steps", &Trace::filter_infeasible_steps)
      .def_property_readonly("metrics", [](const Trace& tr) {
        py::dict metrics;
        metrics["max_error"] = tr.metrics.max_error;
        metrics["rms_error"] = tr.metrics.rms_error;
        metrics["fd_spacing"] = tr.metrics.fd_spacing;
        metrics["final_error"] = tr.metrics.final_error;
        metrics["settle_time"] = tr.metrics.settle_time;
        metrics["relay_fraction"] = tr.metrics.relay_fraction;
        metrics["contour_error"] = tr.metrics.contour_error;
        metrics["end_lag"] = tr.metrics.end_lag;
        py::list states, fds;
        for (const auto& s : tr.metrics.states) states.append(stats_dict(s));
        for (const auto& s : tr.metrics.finite_differences) fds.append(stats_dict(s));
        metrics["states"] = states;
        metrics["finite_differences"] = fds;
        return metrics;
      });

  m.def(
      "simulate",
      [](PyController& p, const Path& path, const SimulationOptions& options, PyProgress* progress,
         PyCancel* cancel, const Governor* governor) {
        SimulationOptions o = options;
        if (progress != nullptr) {
          progress->steps.store(0);
          o.progress = &progress->steps;
        }
        if (cancel != nullptr) o.cancel = &cancel->requested;
        py::gil_scoped_release release;
        // The governor re-times its own copy of the path; `path` is then only the geometry.
        return governor ? simulate(*p.controller, *governor, o) : simulate(*p.controller, path, o);
      },
      py::arg("controller"), py::arg("path"), py::arg("options"), py::arg("progress") = nullptr,
      py::arg("cancel") = nullptr, py::arg("governor") = nullptr);

  // Wrong argument types raise RrnnError too (after the overloads above are all defined).
  py::object limits = m.attr("Limits"), controller = m.attr("Controller"), path = m.attr("Path");
  guard_arguments(limits, "__init__",
                  "lower and upper bounds of shape (orders + 1, n_joints), "
                  "rad/s^k",
                  Callable::Method);
  guard_arguments(limits, "symmetric", "n_joints and one bound per order (rad/s^k)",
                  Callable::Static);
  guard_arguments(controller, "initial_state", "q0, one angle per joint (rad)", Callable::Method);
  guard_arguments(controller, "step", "a TaskReference and the JointState of initial_state",
                  Callable::Method);
  guard_arguments(path, "circle", "start (3,) m, radius (m), duration (s), timing name",
                  Callable::Static);
  guard_arguments(path, "square", "start (3,) m, side (m), duration (s), timing name",
                  Callable::Static);
  guard_arguments(path, "line", "start and end (3,) m, duration (s), timing name",
                  Callable::Static);
  guard_arguments(path, "waypoints", "points (m, 3) in m, duration (s), timing name, blend (m)",
                  Callable::Static);
  guard_arguments(m, "simulate", "a Controller, a Path and SimulationOptions", Callable::Function);
}

}  // namespace rrnn::py_bind
