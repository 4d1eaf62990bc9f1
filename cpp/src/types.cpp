// Status codes of the real-time path (types.hpp).
#include "pronghorn/types.hpp"

namespace pronghorn {

const char* status_message(Status s) {
  switch (s) {
    case Status::kOk:
      return "ok";
    case Status::kQpRelaxed:
      return "hard contact QP failed; relaxed QP used (tracking yields to physics)";
    case Status::kQpFailed:
      return "contact QP failed (hard and relaxed); output is saturated tau_m with lambda = 0";
    case Status::kBadSize:
      return "input has the wrong size";
    case Status::kNonFinite:
      return "input contains NaN or Inf";
    case Status::kBadQuaternion:
      return "base quaternion is not unit norm (|norm - 1| > 1e-3)";
    case Status::kNotReady:
      return "controller has no task";
    case Status::kTaskOverflow:
      return "more than 24 task rows in one priority level";
  }
  return "unknown status";
}

}  // namespace pronghorn
