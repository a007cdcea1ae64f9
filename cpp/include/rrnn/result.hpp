#pragma once

namespace rrnn {

/// Outcome of a real-time call (no exceptions, no allocation on that path).
enum class Result : int {
  Working = 0,             ///< step done, every commanded quantity finite
  Finished = 1,            ///< the reference has ended and the arm is at rest
  Cancelled = 2,           ///< the caller asked the run to stop (not an error of the controller)
  ErrorInvalidInput = -1,  ///< wrong vector size or non-finite reference
  ErrorNonFinite = -2,     ///< the controller produced a NaN or infinity (unstable gains)
};

inline bool is_error(Result r) { return static_cast<int>(r) < 0; }
const char* to_string(Result r);

}  // namespace rrnn
