#include "rrnn/result.hpp"

namespace rrnn {

const char* to_string(Result r) {
  switch (r) {
    case Result::Working:
      return "Working";
    case Result::Finished:
      return "Finished";
    case Result::Cancelled:
      return "Cancelled";
    case Result::ErrorInvalidInput:
      return "ErrorInvalidInput";
    case Result::ErrorNonFinite:
      return "ErrorNonFinite";
  }
  return "Unknown";
}

}  // namespace rrnn
