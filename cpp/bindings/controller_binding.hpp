#pragma once
// What each controller's binding file uses to appear in Python: the wrapper that keeps the model
// alive, and the registry the simulator and the CLI read (rrnn._core.CONTROLLERS), so adding a
// controller touches no shared dispatch.
#include <memory>
#include <string>

#include "common.hpp"
#include "rrnn/controller.hpp"
#include "rrnn/gains.hpp"
#include "structs.hpp"

namespace rrnn::py_bind {

struct PyController {
  std::shared_ptr<const RobotModel> model;  // outlives the controller
  std::unique_ptr<Controller> controller;
  StepOutput output;  // the stepping API's preallocated output
  py::dict info;      // controller-specific facts for reports (gains, …)
};

/// check_gains' report as a JSON-ready dict.
py::dict report_dict(const GainReport& r);

/// Binds `Config` as rrnn._core.<python_name> and registers it under `method` (the CLI's
/// --method value). `make(robot_model, config)` builds the controller and fills `info`.
template <class Config, class Make>
StructBinder<Config> controller_config(py::module_& m, const char* python_name, const char* method,
                                       const char* doc, Make make) {
  StructBinder<Config> b(m, python_name, doc);
  b.cls().def(
      "make",
      [make](const Config& c, const py::object& robot) {
        auto p = std::make_unique<PyController>();
        p->model = shared_model_of(robot);
        p->controller = make(*p->model, c, p->info);
        p->output = p->controller->make_output();
        return p;
      },
      py::arg("robot"), "Build the controller for `robot` (an rrnn._core.Robot).");
  b.cls().attr("method") = method;
  py::dict registry = m.attr("CONTROLLERS");
  registry[method] = b.cls();
  return b;
}

}  // namespace rrnn::py_bind
