#pragma once
// Shared helpers of the bindings: argument checks that raise ValueError with the expected shape.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <string>

#include "rrnn/error.hpp"

namespace rrnn::py_bind {

namespace py = pybind11;
using Array = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

/// Raises ValueError unless every entry is finite, naming the flat index and the value.
inline void require_finite(const Array& a, const char* name) {
  const double* p = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i) {
    if (!std::isfinite(p[i])) {
      throw rrnn::Error(std::string(name) + " must be finite: entry " + std::to_string(i) + " is " +
                            std::to_string(p[i]),
                        name);
    }
  }
}

}  // namespace rrnn::py_bind

#include <memory>

namespace rrnn {
class RobotModel;
}

namespace rrnn::py_bind {
/// The model inside an `rrnn._core.Robot` (shared, so controllers can keep it alive).
std::shared_ptr<const RobotModel> shared_model_of(const py::object& robot);
}  // namespace rrnn::py_bind
