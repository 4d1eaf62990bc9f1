// Cartesian impedance pieces (paper eqs. 10–12).
//
// A task i has a Jacobian J_i (d_i × nv) selected from the 6 × nv
// LOCAL_WORLD_ALIGNED frame Jacobian, an error x̃ = [p − p_d; log(R R_dᵀ)]
// (world axes) and the impedance written at the acceleration level:
//
//   ẍ_des = ẍ_d − K_d (ẋ − ẋ_d) − K_p x̃,      F_i = h_c,i + Λ_c,i ẍ_des,
//
// i.e. K = Λ K_p and D = Λ K_d in eq. 10, which keeps light axes (a foot,
// rotations) stable at the control rate. The external-force estimate of
// eq. 12 is then F̂ = Λ (ẍ − ẍ_des) = Λ ẍ̃ + D ẋ̃ + K x̃.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "pronghorn/types.hpp"

namespace pronghorn {

using MatTask = BMat<kMaxTaskDim, kMaxTaskDim>;

/// Rotation vector of R (SO(3) logarithm), |result| ≤ π.
Vec3 log3(const Mat3& R);

/// Inverse of a symmetric PSD operational-space matrix Φ = J M_c⁻¹ P Jᵀ.
/// Uses a Cholesky factor when Φ is well conditioned, else an eigen
/// decomposition with damped inverse eigenvalues σ/(σ² + ρ²), ρ = damping·max(σ_max, scale),
/// so a singular leg or a redundant task never produces unbounded forces. `scale` is the
/// task's own mobility (trace(J M_c⁻¹ P Jᵀ)/d): a task that higher levels leave no room
/// for has Φ ≈ 0 up to round-off and gets (almost) no force.
class DampedInverse {
 public:
  /// Returns true when the damped branch was used (Φ near singular).
  bool compute(const MatTask& Phi, double damping, double scale, MatTask& Lambda);

 private:
  Eigen::LLT<MatTask> llt_;
  Eigen::SelfAdjointEigenSolver<MatTask> eig_;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig3_;
  MatTask work_;
};

}  // namespace pronghorn
