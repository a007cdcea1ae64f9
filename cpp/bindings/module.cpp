#include <pybind11/pybind11.h>

#include "rrnn/error.hpp"

namespace py = pybind11;

namespace rrnn::py_bind {
void bind_robot(py::module_& m);
void bind_control(py::module_& m);
void bind_cascade(py::module_& m);
void bind_baselines(py::module_& m);
void bind_governor(py::module_& m);
void bind_viability(py::module_& m);
}  // namespace rrnn::py_bind

PYBIND11_MODULE(_core, m) {
  m.doc() = "rrnn compiled core: kinematics, cascade controllers and the simulator";
  m.attr("__version__") = RRNN_VERSION;
  // A bad URDF or limit is a bad value, so the one exception type is also a ValueError.
  py::register_exception<rrnn::Error>(m, "RrnnError", PyExc_ValueError);
  rrnn::py_bind::bind_robot(m);
  rrnn::py_bind::bind_control(m);
  rrnn::py_bind::bind_cascade(m);
  rrnn::py_bind::bind_baselines(m);
  rrnn::py_bind::bind_governor(m);
  rrnn::py_bind::bind_viability(m);
}
