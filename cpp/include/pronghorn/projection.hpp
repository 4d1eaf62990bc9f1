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
//
// Fast path (legged structure): when every contact moves with exactly three joints of its
// own (a foot on its leg) and each 3 × 3 leg block J_cc is well conditioned, a null-space
// basis is written down directly: for the base directions, joint rows −J_cc⁻¹ J_c,base; for
// every joint outside the contact legs, a unit column. It is not orthonormal, which
// M_c⁻¹P = N (Nᵀ M N)⁻¹ Nᵀ and (PB)⁺P = (NᵀB)⁺Nᵀ do not need; `orthonormalize()` switches
// to the QR basis where orthonormality matters (the relaxed QP, P itself).
#pragma once

#include <Eigen/QR>

#include "pronghorn/types.hpp"

namespace pronghorn {

class ContactProjection {
 public:
  /// Factor J_c (3k × nv, LOCAL_WORLD_ALIGNED). k = 0 is valid: P = I. A plain Householder
  /// QR is used while J_c has full row rank; column pivoting (rank-revealing) otherwise.
  void compute(const BMat<kMaxContactDim, kMaxNv>& Jc, int nv, double rank_tol);

  int rank() const { return rank_; }
  int nv() const { return nv_; }
  /// W (nv × (nv − r)): basis of null(J_c) (orthonormal unless the fast path was taken).
  const MatNv& W() const { return W_; }
  bool orthonormal() const { return !structured_; }
  /// MW = M W (nv × m) and WᵀMW (m × m), using the sparsity of a structured W.
  void congruence(const MatNv& M, MatNv& MW, BMat<kMaxNv, kMaxNv>& WtMW) const;
  /// Structured path only: the three joint indices (0-based, joints only) of contact c's leg.
  const int (*leg_columns() const)[3] { return structured_ ? leg_cols_ : nullptr; }
  /// Replace a structured basis by the orthonormal one of the QR (P = W Wᵀ afterwards).
  void orthonormalize();
  /// U (nv × r): orthonormal basis of range(J_cᵀ); I − P = U Uᵀ (formed on demand).
  void U(BMat<kMaxNv, kMaxContactDim>& out);
  /// out = J_c⁺ b (minimum-norm least squares), b of size 3k.
  void pinv_solve(const BVec<kMaxContactDim>& b, VecNv& out);
  /// Some x with J_c x = b: J_c⁺ b, or on the structured path the leg-block solution
  /// (base still, each contact leg x_c = J_cc⁻¹ b_c), which is cheaper.
  void particular_solve(const BVec<kMaxContactDim>& b, VecNv& out);
  /// Dense P (nv × nv), for tests and diagnostics.
  MatNv projector() const;

 private:
  template <typename Dst>
  void apply_Q(Dst& dst);
  bool structured_basis(const BMat<kMaxContactDim, kMaxNv>& Jc);
  void qr_basis(double rank_tol);

  int nv_ = 0, k3_ = 0, rank_ = 0;
  bool pivoted_ = false, structured_ = false, qr_done_ = false;
  double rank_tol_ = 1e-8;
  BMat<kMaxContactDim, kMaxContactDim> JJt_;
  int leg_cols_[kMaxContacts][3] = {};
  int free_cols_[kMaxNv] = {};  // joints outside the contact legs (structured path)
  int n_free_ = 0;
  Mat3 inv3_[kMaxContacts];
  BMat<kMaxNv, kMaxContactDim> JcT_;
  Eigen::HouseholderQR<BMat<kMaxNv, kMaxContactDim>> hqr_;
  Eigen::ColPivHouseholderQR<BMat<kMaxNv, kMaxContactDim>> cpqr_;
  MatNv W_;
  BVec<kMaxNv> workspace_, vec_;
  BVec<kMaxContactDim> z_, y_;
  BMat<kMaxContactDim, kMaxContactDim> Rr_, RRt_;
};

}  // namespace pronghorn
