#include "pronghorn/torque_guard.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace pronghorn {

TorqueGuard::TorqueGuard(const Eigen::VectorXd& effort, const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                         const Eigen::VectorXd& velocity, double damping)
    : effort_(effort), lower_(lower), upper_(upper), velocity_(velocity), damping_(damping) {
  const auto n = effort.size();
  if (lower.size() != n || upper.size() != n || velocity.size() != n) {
    throw std::invalid_argument("TorqueGuard: the effort, position and velocity limits must have one value per joint");
  }
  if (!(effort.array() > 0.0).all() || !(velocity.array() > 0.0).all() || !(lower.array() <= upper.array()).all()) {
    throw std::invalid_argument("TorqueGuard: limits must be effort > 0, velocity > 0 and lower <= upper");
  }
  if (!(damping > 0.0) || !std::isfinite(damping)) {
    throw std::invalid_argument("TorqueGuard: damping must be finite and > 0");
  }
}

GuardFlags TorqueGuard::apply(const Eigen::Ref<const Eigen::VectorXd>& tau, const Eigen::Ref<const Eigen::VectorXd>& q,
                              const Eigen::Ref<const Eigen::VectorXd>& v, bool fallen, bool guard_joints,
                              Eigen::Ref<Eigen::VectorXd> out) const {
  GuardFlags flags;
  const bool damp_all = fallen || !tau.allFinite();
  for (Eigen::Index i = 0; i < tau.size(); ++i) {
    const double damp = -damping_ * v[i];
    double u = tau[i];
    if (damp_all) {
      u = damp;
    } else {
      const bool guard =
          std::abs(v[i]) > velocity_[i] || (q[i] < lower_[i] && v[i] < 0.0) || (q[i] > upper_[i] && v[i] > 0.0);
      if (guard) {
        flags.guarded = true;
        if (guard_joints) u = damp;
      }
    }
    // NaN-propagating clamp, as NumPy's minimum(maximum(u, -e), e)
    const double limited = std::isnan(u) ? u : std::min(std::max(u, -effort_[i]), effort_[i]);
    if (!(limited == u)) flags.saturated = true;
    out[i] = limited;
  }
  return flags;
}

}  // namespace pronghorn
