#include "common.hpp"

namespace rrnn::py_bind {

void bind_control(py::module_&) {}

}  // namespace rrnn::py_bind
