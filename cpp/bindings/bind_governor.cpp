// rrnn.Governor: the re-timed reference (cpp/include/rrnn/governor.hpp).
#include <pybind11/eigen.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "common.hpp"
#include "rrnn/governor.hpp"
#include "rrnn/simulator.hpp"

namespace rrnn::py_bind {

void bind_governor(py::module_& m) {
  py::class_<Governor>(m, "Governor",
                       "A path re-timed so that its joint reference needs at most share * b_k "
                       "of every bound, stopping exactly at each rest point (docs/method.md §12).")
      .def(
          py::init([](const py::object& robot, const Path& path, const Eigen::VectorXd& q0,
                      const Limits& limits, int orders, double dt, double share, double min_box,
                      int check_samples, double ik_gain, bool viable, double max_speed,
                      double min_singular_value, double max_ik_error, double max_plan_ratio,
                      double max_plan_extra, double null_gain, const Eigen::VectorXd& null_target) {
            GovernorConfig c;
            c.share = share;
            c.min_box = min_box;
            c.check_samples = check_samples;
            c.ik_gain = ik_gain;
            c.viable = viable;
            c.max_speed = max_speed;
            c.min_singular_value = min_singular_value;
            c.max_ik_error = max_ik_error;
            c.max_plan_ratio = max_plan_ratio;
            c.max_plan_extra = max_plan_extra;
            c.null_gain = null_gain;
            c.null_target = null_target;
            // rrnn.Robot wraps the compiled robot as `_core`; either will do.
            const auto model =
                shared_model_of(py::hasattr(robot, "_core") ? robot.attr("_core") : robot);
            py::gil_scoped_release release;  // planning profiles the whole path
            return new Governor(*model, path, q0, limits, orders, dt, c);
          }),
          py::arg("robot"), py::arg("path"), py::arg("q0"), py::arg("limits"), py::arg("orders"),
          py::arg("dt"), py::arg("share") = GovernorConfig{}.share,
          py::arg("min_box") = GovernorConfig{}.min_box,
          py::arg("check_samples") = GovernorConfig{}.check_samples,
          py::arg("ik_gain") = GovernorConfig{}.ik_gain,
          py::arg("viable") = GovernorConfig{}.viable,
          py::arg("max_speed") = GovernorConfig{}.max_speed,
          py::arg("min_singular_value") = GovernorConfig{}.min_singular_value,
          py::arg("max_ik_error") = GovernorConfig{}.max_ik_error,
          py::arg("max_plan_ratio") = GovernorConfig{}.max_plan_ratio,
          py::arg("max_plan_extra") = GovernorConfig{}.max_plan_extra,
          py::arg("null_gain") = GovernorConfig{}.null_gain,
          py::arg("null_target") = Eigen::VectorXd())
      .def_property_readonly("identity", &Governor::identity)
      .def_property_readonly("end_time", &Governor::end_time)
      .def_property_readonly("end_lag", &Governor::end_lag)
      .def_property_readonly("path", &Governor::path)
      .def_property_readonly("planned_shares", &Governor::planned_shares)
      .def_property_readonly("pieces",
                             [](const Governor& g) {
                               py::list out;
                               for (const GovernorPiece& p : g.pieces()) {
                                 py::dict d;
                                 d["s_begin"] = p.s_begin;
                                 d["s_end"] = p.s_end;
                                 d["t_begin"] = p.t_begin;
                                 d["t_end"] = p.t_end;
                                 d["speed"] = p.speed;
                                 d["up"] = p.up;
                                 d["down"] = p.down;
                                 py::list slow;
                                 for (const GovernorSlowdown& z : p.slowdowns) {
                                   py::dict e;
                                   e["s_begin"] = z.s_begin;
                                   e["s_end"] = z.s_end;
                                   e["t_begin"] = z.t_begin;
                                   e["t_end"] = z.t_end;
                                   e["speed"] = z.speed;
                                   e["down"] = z.down;
                                   e["up"] = z.up;
                                   slow.append(e);
                                 }
                                 d["slowdowns"] = slow;
                                 out.append(d);
                               }
                               return out;
                             })
      .def(
          "progress",
          [](const Governor& g, double t, int order) {
            if (order < 0 || order > kMaxPathOrder) {
              throw Error("Governor.progress: order must be in 0.." +
                          std::to_string(kMaxPathOrder) + ", got " + std::to_string(order));
            }
            Eigen::VectorXd out(order + 1);
            g.progress(t, order, out.data());
            return out;
          },
          py::arg("t"), py::arg("order") = 1, "s(t) and s^(k)(t), k = 1..order (s/s^k)")
      .def(
          "reference",
          [](const Governor& g, double t, double dt, int order) {
            TaskReference ref;
            g.sample(t, dt, order, ref);
            return ref;
          },
          py::arg("t"), py::arg("dt") = 0.0, py::arg("order") = kMaxReferenceOrder,
          "The TaskReference at t (s): r_d^(0..order) of the re-timed path at t and t + dt.")
      .def("__repr__", &Governor::to_string);
}

}  // namespace rrnn::py_bind
