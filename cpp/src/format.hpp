#pragma once
// Number formatting shared by the error messages and to_string() of every module (private).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>

namespace rrnn::detail {

/// Shortest decimal that parses back to the same double, so messages and to_string() can be
/// pasted back without drift (default stream precision would print 1 + 1e-8 as "1").
inline std::string fmt(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  // %g switches to an exponent once the integer digits exceed the precision ("3e+01" for 30);
  // in the range people type by hand, keep raising the precision until the plain form appears.
  const bool plain_range = x == 0.0 || (std::abs(x) >= 1e-4 && std::abs(x) < 1e15);
  char buffer[40];
  for (int precision = 1; precision <= 17; ++precision) {
    std::snprintf(buffer, sizeof buffer, "%.*g", precision, x);
    const bool exponent = std::strchr(buffer, 'e') != nullptr;
    if (std::strtod(buffer, nullptr) == x && !(plain_range && exponent)) break;
  }
  return buffer;
}

}  // namespace rrnn::detail
