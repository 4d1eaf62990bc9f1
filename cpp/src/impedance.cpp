// Cartesian impedance pieces of impedance.hpp: the SO(3) logarithm of the orientation error
// and the damped inverse Λ = Φ⁻¹ of the operational-space matrices (paper eqs. 10–12). Eigen only.
#include "pronghorn/impedance.hpp"

#include <Eigen/Geometry>
#include <algorithm>

namespace pronghorn {

Vec3 log3(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

bool DampedInverse::compute(const MatTask& Phi, double damping, double scale, MatTask& Lambda) {
  const int d = static_cast<int>(Phi.rows());
  Lambda.resize(d, d);
  if (d == 0) return false;
  llt_.compute(Phi);
  if (llt_.info() == Eigen::Success) {
    const auto diag = llt_.matrixLLT().diagonal();
    const double lo = diag.minCoeff(), hi = diag.maxCoeff();
    if (lo * lo > damping * hi * hi && lo * lo > damping * scale) {
      Lambda.setIdentity(d, d);
      llt_.solveInPlace(Lambda);
      return false;
    }
  }
  if (d == 3) {  // closed-form eigen decomposition (the common 3D point/orientation task)
    eig3_.computeDirect(Phi.topLeftCorner<3, 3>());
    const Eigen::Vector3d& ev3 = eig3_.eigenvalues();
    const double rho = damping * std::max({ev3.maxCoeff(), scale, 1e-12});
    Eigen::Matrix3d V = eig3_.eigenvectors();
    for (int i = 0; i < 3; ++i) {
      const double s = std::max(ev3(i), 0.0);
      V.col(i) *= s / (s * s + rho * rho);
    }
    Lambda = V * eig3_.eigenvectors().transpose();
    return true;
  }
  eig_.compute(Phi);
  const auto& ev = eig_.eigenvalues();
  // ρ is relative to the task's own (unprojected) mobility, so a level whose directions are all
  // taken by higher levels (Φ ≈ 0 up to round-off) gets no force instead of 1/round-off.
  const double rho = damping * std::max({ev.maxCoeff(), scale, 1e-12});
  work_ = eig_.eigenvectors();
  for (int i = 0; i < d; ++i) {
    const double s = std::max(ev(i), 0.0);
    work_.col(i) *= s / (s * s + rho * rho);
  }
  Lambda.noalias() = work_ * eig_.eigenvectors().transpose();
  return true;
}

}  // namespace pronghorn
