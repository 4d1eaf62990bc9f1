// ContactProjection: the null-space basis W of J_c and the pseudo-inverse solves of
// projection.hpp (paper eqs. 3–5). Eigen only.
#include "pronghorn/projection.hpp"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <cmath>

namespace pronghorn {

void ContactProjection::compute(const BMat<kMaxContactDim, kMaxNv>& Jc, int nv, double rank_tol) {
  nv_ = nv;
  k3_ = static_cast<int>(Jc.rows());
  rank_tol_ = rank_tol;
  workspace_.resize(nv);
  structured_ = qr_done_ = false;
  if (k3_ == 0) {
    rank_ = 0;
    W_.setIdentity(nv, nv);
    return;
  }
  JcT_ = Jc.transpose();
  if (structured_basis(Jc)) {
    structured_ = true;
    rank_ = k3_;
    return;
  }
  qr_basis(rank_tol);
}

bool ContactProjection::structured_basis(const BMat<kMaxContactDim, kMaxNv>& Jc) {
  const int k = k3_ / 3, nj = nv_ - 6;
  auto& leg_cols = leg_cols_;
  bool used[kMaxNv] = {false};
  for (int c = 0; c < k; ++c) {
    int n = 0;
    for (int j = 0; j < nj; ++j) {
      if (Jc.block<3, 1>(3 * c, 6 + j).isZero(0.0)) continue;
      if (n == 3 || used[j]) return false;  // more than 3 joints, or shared with another contact
      leg_cols[c][n++] = j;
      used[j] = true;
    }
    if (n != 3) return false;  // e.g. a prong: no joint of its own
  }
  const int m = nv_ - k3_;
  W_.setZero(nv_, m);
  W_.topLeftCorner<6, 6>().setIdentity();
  for (int c = 0; c < k; ++c) {
    Mat3 Jcc;
    for (int a = 0; a < 3; ++a) Jcc.col(a) = Jc.block<3, 1>(3 * c, 6 + leg_cols[c][a]);
    const double scale = Jcc.cwiseAbs().maxCoeff();
    if (!(std::abs(Jcc.determinant()) > 1e-6 * scale * scale * scale)) return false;  // near-singular leg
    inv3_[c] = Jcc.inverse();
    const Eigen::Matrix<double, 3, 6> rows = -inv3_[c] * Jc.block<3, 6>(3 * c, 0);
    for (int a = 0; a < 3; ++a) W_.block<1, 6>(6 + leg_cols[c][a], 0) = rows.row(a);
  }
  int col = 6;
  n_free_ = 0;
  for (int j = 0; j < nj; ++j)
    if (!used[j]) {
      W_(6 + j, col++) = 1.0;
      free_cols_[n_free_++] = j;
    }
  return true;
}

void ContactProjection::congruence(const MatNv& M, MatNv& MW, BMat<kMaxNv, kMaxNv>& WtMW) const {
  if (!structured_) {
    MW.noalias() = M * W_;
    WtMW.noalias() = W_.transpose() * MW;
    return;
  }
  // W = [I₆ 0; B_c (leg rows) 0; 0 E_free]: base columns M₀ + Σ M_c B_c, free columns copied.
  const int m = nv_ - rank_, k = k3_ / 3;
  MW.resize(nv_, m);
  MW.leftCols<6>() = M.leftCols<6>();
  for (int c = 0; c < k; ++c)
    for (int a = 0; a < 3; ++a) {
      const int j = 6 + leg_cols_[c][a];
      MW.leftCols<6>().noalias() += M.col(j) * W_.block<1, 6>(j, 0);
    }
  for (int f = 0; f < n_free_; ++f) MW.col(6 + f) = M.col(6 + free_cols_[f]);
  WtMW.resize(m, m);
  WtMW.topRows<6>() = MW.topRows<6>();
  for (int c = 0; c < k; ++c)
    for (int a = 0; a < 3; ++a) {
      const int j = 6 + leg_cols_[c][a];
      WtMW.topRows<6>().noalias() += W_.block<1, 6>(j, 0).transpose() * MW.row(j);
    }
  for (int f = 0; f < n_free_; ++f) WtMW.row(6 + f) = MW.row(6 + free_cols_[f]);
}

void ContactProjection::qr_basis(double rank_tol) {
  qr_done_ = true;
  structured_ = false;
  hqr_.compute(JcT_);
  const auto d = hqr_.matrixQR().diagonal().cwiseAbs();
  pivoted_ = d.minCoeff() <= std::sqrt(rank_tol) * d.maxCoeff();
  if (pivoted_) {  // possibly rank-deficient (e.g. two prongs + two feet): rank-revealing QR
    cpqr_.setThreshold(rank_tol);
    cpqr_.compute(JcT_);
    rank_ = static_cast<int>(cpqr_.rank());
    Rr_ = cpqr_.matrixR().topRows(rank_).template triangularView<Eigen::Upper>();
    RRt_.noalias() = Rr_ * Rr_.transpose();
  } else {
    rank_ = k3_;
  }
  // W = Q [0; I_m]: only the last m columns of Q are formed
  const int m = nv_ - rank_;
  W_.setZero(nv_, m);
  W_.bottomRows(m).setIdentity();
  apply_Q(W_);
}

void ContactProjection::orthonormalize() {
  if (structured_) qr_basis(rank_tol_);
}

template <typename Dst>
void ContactProjection::apply_Q(Dst& dst) {
  if (pivoted_)
    cpqr_.householderQ().applyThisOnTheLeft(dst, workspace_);
  else
    hqr_.householderQ().applyThisOnTheLeft(dst, workspace_);
}

void ContactProjection::U(BMat<kMaxNv, kMaxContactDim>& out) {
  if (k3_ > 0 && !qr_done_) qr_basis(rank_tol_);
  out.setZero(nv_, rank_);
  out.topRows(rank_).setIdentity();
  if (k3_ > 0) apply_Q(out);
}

void ContactProjection::particular_solve(const BVec<kMaxContactDim>& b, VecNv& out) {
  if (!structured_) {
    pinv_solve(b, out);
    return;
  }
  out.setZero(nv_);  // base still, each contact leg: J_cc x_c = b_c
  for (int c = 0; c < k3_ / 3; ++c) {
    const Vec3 x = inv3_[c] * b.segment<3>(3 * c);
    for (int a = 0; a < 3; ++a) out(6 + leg_cols_[c][a]) = x(a);
  }
}

void ContactProjection::pinv_solve(const BVec<kMaxContactDim>& b, VecNv& out) {
  out.setZero(nv_);
  if (k3_ == 0 || rank_ == 0) return;
  if (structured_) {  // full row rank: J_c⁺ b = J_cᵀ (J_c J_cᵀ)⁻¹ b
    JJt_.noalias() = JcT_.transpose() * JcT_;
    y_ = JJt_.llt().solve(b);
    out.noalias() = JcT_ * y_;
    return;
  }
  vec_.setZero(nv_);
  if (pivoted_) {  // J_c⁺ = U (R_r R_rᵀ)⁻¹ R_r Πᵀ
    z_ = cpqr_.colsPermutation().transpose() * b;
    y_.noalias() = Rr_ * z_;
    RRt_.llt().solveInPlace(y_);
  } else {  // full row rank: J_c⁺ = Q₁ R⁻ᵀ
    y_ = b;
    hqr_.matrixQR().topRows(k3_).template triangularView<Eigen::Upper>().transpose().solveInPlace(y_);
  }
  vec_.head(rank_) = y_;
  apply_Q(vec_);
  out = vec_;
}

MatNv ContactProjection::projector() const {
  MatNv P;
  if (structured_) {  // P = N (Nᵀ N)⁻¹ Nᵀ
    const MatNv NtN = W_.transpose() * W_;
    P.noalias() = W_ * NtN.llt().solve(W_.transpose());
  } else {
    P.noalias() = W_ * W_.transpose();
  }
  return P;
}

}  // namespace pronghorn
