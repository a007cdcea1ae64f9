#pragma once
#include <stdexcept>
#include <string>
#include <utility>

namespace rrnn {

/// The one exception type of the throwing API. Messages start with "rrnn: " and name the
/// quantity (file, link, joint, order), the offending value and the bound it broke.
///
/// `field()` names the config field or argument at fault ("dt", "limits", "gains", "q0", …;
/// empty when no single one is), so a front end can name its own option for it without
/// parsing the message. Python sees it as `RrnnError.field` (None when empty).
struct Error : std::runtime_error {
  explicit Error(const std::string& message) : std::runtime_error("rrnn: " + message) {}
  Error(const std::string& message, std::string field)
      : std::runtime_error("rrnn: " + message), field_(std::move(field)) {}

  const std::string& field() const noexcept { return field_; }

 private:
  std::string field_;
};

}  // namespace rrnn
