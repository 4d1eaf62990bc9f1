// The safety layer's per-tick torque guard (pronghorn.safety.SafetyLayer.filter): the last
// arithmetic before the drives, on 12-vectors, so it is here rather than in NumPy (one call
// instead of ~15 array operations of 1-3 us each).
#pragma once

#include <Eigen/Core>

namespace pronghorn {

/// What the guard did on a tick.
struct GuardFlags {
  bool guarded = false;    ///< a joint was past its velocity limit, or past a position limit moving out
  bool saturated = false;  ///< the output differs from its input after the effort-limit clamp
};

/// Joint limits and the damping of the guard.
class TorqueGuard {
 public:
  /// Limits of n joints (effort and velocity > 0, lower <= upper); throws std::invalid_argument.
  TorqueGuard(const Eigen::VectorXd& effort, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
              const Eigen::VectorXd& velocity, double damping);

  /// The torque to apply. `fallen`, or a non-finite torque: damping -d v on every joint.
  /// Otherwise the torque, with damping on each guarded joint when `guard_joints`. Then the
  /// effort-limit clamp. Sizes are checked by the caller (the binding).
  GuardFlags apply(const Eigen::Ref<const Eigen::VectorXd>& tau, const Eigen::Ref<const Eigen::VectorXd>& q,
                   const Eigen::Ref<const Eigen::VectorXd>& v, bool fallen, bool guard_joints,
                   Eigen::Ref<Eigen::VectorXd> out) const;

  int size() const { return static_cast<int>(effort_.size()); }

 private:
  Eigen::VectorXd effort_, lower_, upper_, velocity_;
  double damping_;
};

}  // namespace pronghorn
