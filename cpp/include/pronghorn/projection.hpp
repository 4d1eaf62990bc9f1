// Projection onto the constraint-free space (paper eqs. 3–5).
//
//   P = I − J_c⁺ J_c = W Wᵀ,   I − P = U Uᵀ,
//
// with [U W] = Q the orthogonal factor of a column-pivoted QR of J_cᵀ
// (nv × 3k): U spans range(J_cᵀ) (r = rank J_c columns), W its orthogonal
// complement. The rank is revealed by the QR, so rank-deficient contact sets
// (two prongs + two feet: rank 11 of 12, §IV-B) need no special case. The same
// factorisation gives the pseudo-inverse: with J_cᵀ Π = Q R and R_r the first r
// rows of R, J_c⁺ = U (R_r R_rᵀ)⁻¹ R_r Πᵀ.
#pragma once

#include <Eigen/QR>

#include "pronghorn/types.hpp"

namespace pronghorn {

class ContactProjection {
 public:
  /// Factor J_c (3k × nv, LOCAL_WORLD_ALIGNED). k = 0 is valid: P = I.
  void compute(const BMat<kMaxContactDim, kMaxNv>& Jc, int nv, double rank_tol);

  int rank() const { return rank_; }
  int nv() const { return nv_; }
  /// Q = [U W] (nv × nv).
  const MatNv& Q() const { return Q_; }
  auto U() const { return Q_.leftCols(rank_); }
  auto W() const { return Q_.rightCols(nv_ - rank_); }
  /// out = J_c⁺ b (minimum-norm least squares), b of size 3k.
  void pinv_solve(const BVec<kMaxContactDim>& b, VecNv& out);
  /// Dense P (nv × nv), for tests and diagnostics.
  MatNv projector() const;

 private:
  int nv_ = 0, k3_ = 0, rank_ = 0;
  BMat<kMaxNv, kMaxContactDim> JcT_;
  Eigen::ColPivHouseholderQR<BMat<kMaxNv, kMaxContactDim>> qr_;
  MatNv Q_;
  BVec<kMaxNv> workspace_;
  BVec<kMaxContactDim> z_, y_;
  BMat<kMaxContactDim, kMaxContactDim> RRt_;
};

}  // namespace pronghorn
