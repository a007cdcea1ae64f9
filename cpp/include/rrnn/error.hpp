#pragma once
#include <stdexcept>
#include <string>

namespace rrnn {

/// The one exception type of the throwing API. Messages start with "rrnn: " and name the
/// quantity (file, link, joint, order), the offending value and the bound it broke.
struct Error : std::runtime_error {
  explicit Error(const std::string& message) : std::runtime_error("rrnn: " + message) {}
};

}  // namespace rrnn
