#include <pybind11/eval.h>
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
  // A bad URDF or limit is a bad value, so the one exception type is also a ValueError. It is a
  // Python class (not pybind11's register_exception) so that it carries `field`, the config
  // field or argument at fault, and Python code can raise it with one too.
  py::dict scope;
  scope["__builtins__"] = py::module_::import("builtins");
  scope["__name__"] = "rrnn._core";
  py::exec(R"(
class RrnnError(ValueError):
    """The one exception type of rrnn (a ValueError); messages from the C++ library start with
    "rrnn: ". `field` names the config field or argument at fault ("dt", "limits", "gains",
    "q0", ...), or is None when no single one is."""

    field = None

    def __init__(self, *args, field=None):
        super().__init__(*args)
        self.field = field

    def __reduce__(self):
        return (_rebuild_error, (type(self), self.args, self.field))


def _rebuild_error(cls, args, field):
    return cls(*args, field=field)
)",
           scope);
  // Leaked on purpose: the translator may run while the interpreter shuts down.
  static PyObject* error_type = scope["RrnnError"].ptr();
  Py_INCREF(error_type);
  m.attr("RrnnError") = scope["RrnnError"];
  m.attr("_rebuild_error") = scope["_rebuild_error"];
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const rrnn::Error& e) {
      py::object type = py::reinterpret_borrow<py::object>(error_type);
      py::object field = e.field().empty() ? py::none() : py::object(py::str(e.field()));
      py::object error = type(py::str(e.what()), py::arg("field") = field);
      PyErr_SetObject(error_type, error.ptr());
    }
  });
  rrnn::py_bind::bind_robot(m);
  rrnn::py_bind::bind_control(m);
  rrnn::py_bind::bind_cascade(m);
  rrnn::py_bind::bind_baselines(m);
  rrnn::py_bind::bind_governor(m);
  rrnn::py_bind::bind_viability(m);
}
