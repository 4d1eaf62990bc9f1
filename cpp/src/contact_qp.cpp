// Constrained-space QP with proxsuite (dense). See contact_qp.hpp for the maths.
#include "pronghorn/contact_qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <proxsuite/proxqp/dense/dense.hpp>

namespace pronghorn {
namespace {
constexpr double kNearPrimal = 1e-5;  // [N, N m]: a capped relaxed solve this feasible ...
constexpr double kNearDual = 1e-3;    // ... and this near optimal is taken
// The relaxed QP is feasible by construction, so proxsuite's infeasibility verdict on it is
// always false: its certificate tolerance (default 1e-4) is set this small. Measured on 167
// relaxed QPs dumped from an operator-driven course: 4 false verdicts cold at 1e-4, none at
// 1e-8, each solved in at most 35 iterations.
constexpr double kRelaxedPrimalInf = 1e-10;
}  // namespace

namespace pq = proxsuite::proxqp;

struct QpProblemBuffers {
  QpProblemBuffers(int n, int n_eq, int n_in)
      : prev_f_max(ContactQp::Settings::filled(1e20)),
        qp(n, n_eq, n_in),
        H(Eigen::MatrixXd::Zero(n, n)),
        g(Eigen::VectorXd::Zero(n)),
        A(Eigen::MatrixXd::Zero(n_eq, n)),
        b(Eigen::VectorXd::Zero(n_eq)),
        C(Eigen::MatrixXd::Zero(n_in, n)),
        l(Eigen::VectorXd::Zero(n_in)),
        u(Eigen::VectorXd::Zero(n_in)),
        llt_H(n),
        ldlt_S(n_eq),
        HiAt(n, n_eq),
        S(n_eq, n_eq),
        x(n),
        nu(n_eq),
        Cx(n_in),
        rhs(n_eq) {
    qp.settings.eps_abs = 1e-7;
    qp.settings.eps_rel = 0.0;
    qp.settings.verbose = false;
    qp.settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
  }
  std::array<double, kMaxContacts> prev_f_max;  // normal-force bounds of the last solve
  std::array<bool, kMaxNv> prev_fixed{};        // relaxed QP: the joints whose τ_c it fixed
  pq::dense::QP<double> qp;
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  Eigen::MatrixXd A;
  Eigen::VectorXd b;
  Eigen::MatrixXd C;
  Eigen::VectorXd l, u;
  bool initialized = false;
  // equality-constrained minimiser (the QP's optimum whenever no inequality is active)
  Eigen::LLT<Eigen::MatrixXd> llt_H;
  Eigen::LDLT<Eigen::MatrixXd> ldlt_S;
  Eigen::MatrixXd HiAt, S;
  Eigen::VectorXd x, nu, Cx, rhs;

  /// x = argmin ½xᵀHx + gᵀx s.t. A x = b; true when it also satisfies l ≤ C x ≤ u (then it
  /// is the QP's solution: the inequalities are inactive). Skips proxsuite in the common case.
  bool try_equality_only() {
    llt_H.compute(H);
    if (llt_H.info() != Eigen::Success) return false;
    HiAt = llt_H.solve(A.transpose());  // H⁻¹ Aᵀ
    S.noalias() = A * HiAt;
    ldlt_S.compute(S);
    if (ldlt_S.info() != Eigen::Success) return false;
    x = llt_H.solve(g);  // H⁻¹ g
    rhs = b;
    rhs.noalias() += A * x;
    nu = ldlt_S.solve(rhs);
    x = -x;
    x.noalias() += HiAt * nu;  // x = H⁻¹ (Aᵀν − g)
    rhs = b;
    rhs.noalias() -= A * x;
    if (!x.allFinite() || rhs.cwiseAbs().maxCoeff() > 1e-8 * (1.0 + b.cwiseAbs().maxCoeff())) return false;
    Cx.noalias() = C * x;
    for (Eigen::Index i = 0; i < Cx.size(); ++i)
      if (Cx(i) < l(i) - 1e-9 || Cx(i) > u(i) + 1e-9) return false;
    return true;
  }

  // `near_enough`: a solve stopped by the iteration cap is taken when its residuals are within
  // kNearPrimal and kNearDual (the relaxed QP: see solve_relaxed)
  bool solve(const ContactQp::Settings& s, int& iterations, bool near_enough = false) {
    qp.settings.eps_abs = s.eps_abs;
    qp.settings.max_iter = s.max_iter;
    qp.settings.eps_primal_inf = near_enough ? kRelaxedPrimalInf : 1e-4;  // 1e-4: proxsuite's default
    if (!initialized) {
      qp.settings.initial_guess = pq::InitialGuessStatus::EQUALITY_CONSTRAINED_INITIAL_GUESS;
      qp.init(H, g, A, b, C, l, u);
      initialized = true;
    } else {
      qp.settings.initial_guess = pq::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
      qp.update(H, g, A, b, C, l, u, false);
    }
    qp.solve();
    iterations = static_cast<int>(qp.results.info.iter);
    const auto& info = qp.results.info;
    const bool near = near_enough && info.status == pq::QPSolverOutput::PROXQP_MAX_ITER_REACHED &&
                      info.pri_res <= kNearPrimal && info.dua_res <= kNearDual;
    const bool ok = (info.status == pq::QPSolverOutput::PROXQP_SOLVED || near) && qp.results.x.allFinite();
    if (!ok) initialized = false;  // never warm-start from a failed solve
    return ok;
  }
};

namespace {
constexpr double kInf = 1e20;

// Friction rows of contact c (5 rows from row0, columns from col0), l ≤ C x ≤ u.
void friction_rows(QpProblemBuffers& p, int c, int row0, int col0, const Vec3& n, double mu, double f_min,
                   double f_max = kInf) {
  Vec3 t1, t2;
  contact_tangents(n, t1, t2);
  const double mu_s = mu / std::sqrt(2.0);
  p.C.block<1, 3>(row0, col0) = n.transpose();
  p.l(row0) = f_min;
  p.u(row0) = std::max(f_max, f_min);
  const Vec3 faces[4] = {t1 - mu_s * n, -t1 - mu_s * n, t2 - mu_s * n, -t2 - mu_s * n};
  for (int f = 0; f < 4; ++f) {
    p.C.block<1, 3>(row0 + 1 + f, col0) = faces[f].transpose();
    p.l(row0 + 1 + f) = -kInf;
    p.u(row0 + 1 + f) = 0.0;
  }
  (void)c;
}

// w (I − n nᵀ): the Hessian block of ½ w ‖(I − n nᵀ) λ_c‖², one contact's tangential force cost.
Mat3 tangential_block(const Vec3& n, double w) { return w * (Mat3::Identity() - n * n.transpose()); }

// H[off + 3c .. , off + 3c ..] += w (I − n_c n_cᵀ) for every contact c.
void add_tangential_weight(Eigen::MatrixXd& H, int off, int k, const BMat<kMaxContacts, 3>& normals, double w) {
  if (w <= 0.0) return;
  for (int c = 0; c < k; ++c)
    H.block<3, 3>(off + 3 * c, off + 3 * c) += tangential_block(normals.row(c).transpose(), w);
}

// g[off + 3c ..] −= w (I − n_c n_cᵀ) f_ref,c: the linear term of ½ w ‖(I − n nᵀ)(λ_c − f_ref,c)‖².
void add_tangential_reference(Eigen::VectorXd& g, int off, int k, const BMat<kMaxContacts, 3>& normals,
                              const ContactQp::Settings& s) {
  if (s.tangential_weight <= 0.0) return;
  for (int c = 0; c < k; ++c) {
    const Vec3& f = s.f_ref[static_cast<std::size_t>(c)];
    if (f.isZero(0.0)) continue;
    g.segment<3>(off + 3 * c).noalias() -= tangential_block(normals.row(c).transpose(), s.tangential_weight) * f;
  }
}
}  // namespace

void contact_tangents(const Vec3& n, Vec3& t1, Vec3& t2) {
  // On a slope (the normal more than ~3° from vertical) the faces sit at 45° to its gradient: the
  // inscribed pyramid reaches the full μ along the diagonals, and the gradient is where a foot
  // needs it (a stance on a θ ramp pushes at tan θ down it: 0.58 at 30°, past 0.6/√2 = 0.42).
  const Vec3 up = Vec3::UnitZ() - n.z() * n;  // uphill, in the tangent plane
  if (up.norm() > 0.05) {
    const Vec3 d = up.normalized();
    t1 = (d + n.cross(d)).normalized();
    t2 = n.cross(t1);
    return;
  }
  const Vec3 ref = std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  t1 = (ref - n.dot(ref) * n).normalized();
  t2 = n.cross(t1);
}

ContactQp::ContactQp(int nj, int max_contacts) : nj_(nj) {
  for (int k = 1; k <= max_contacts; ++k) {
    hard_.push_back(std::make_unique<QpProblemBuffers>(3 * k, 6, 5 * k + nj));
    // relaxed: [τ_c; λ; σ] with one friction slack σ_c ≥ 0 per contact, so it is always feasible
    relaxed_.push_back(std::make_unique<QpProblemBuffers>(nj + 4 * k, 3 * k, 6 * k + nj));
  }
}

ContactQp::~ContactQp() = default;

void ContactQp::reset() {
  for (auto& p : hard_) p->initialized = false;
  for (auto& p : relaxed_) p->initialized = false;
}

bool ContactQp::structured_equality(int k, const BMat<kMaxContactDim, kMaxNv>& Jc, const BMat<kMaxContacts, 3>& normals,
                                    const VecNv& r0, const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max,
                                    const Settings& s, const int (*leg_cols)[3], BVec<kMaxContactDim>& lambda,
                                    BVec<kMaxNv>& tau_c) {
  using Mat36 = Eigen::Matrix<double, 3, 6>;
  Mat3 Hinv[kMaxContacts];
  Mat3 Jcc[kMaxContacts];
  Mat36 HiAt[kMaxContacts];  // H_c⁻¹ (J_c,b)  — the c-th block of H⁻¹ Aᵀ
  Vec3 Hig[kMaxContacts];    // H_c⁻¹ g_c
  Eigen::Matrix<double, 6, 6> S = Eigen::Matrix<double, 6, 6>::Zero();
  Vec6 rhs = r0.head<6>();
  for (int c = 0; c < k; ++c) {
    Vec3 r0c;
    for (int a = 0; a < 3; ++a) {
      Jcc[c].col(a) = Jc.block<3, 1>(3 * c, 6 + leg_cols[c][a]);
      r0c(a) = r0(6 + leg_cols[c][a]);
    }
    Mat3 H = Jcc[c] * Jcc[c].transpose();
    H.diagonal().array() += s.eps_lambda;
    if (s.tangential_weight > 0.0) H += tangential_block(normals.row(c).transpose(), s.tangential_weight);
    Hinv[c] = H.inverse();
    const Mat36 Jb = Jc.block<3, 6>(3 * c, 0);
    HiAt[c] = Hinv[c] * Jb;
    S.noalias() += Jb.transpose() * HiAt[c];
    Vec3 g = -(Jcc[c] * r0c);  // g_c = −J_cc r0_c − w (I − n nᵀ) f_ref,c
    if (s.tangential_weight > 0.0)
      g.noalias() -=
          tangential_block(normals.row(c).transpose(), s.tangential_weight) * s.f_ref[static_cast<std::size_t>(c)];
    Hig[c] = Hinv[c] * g;
    rhs.noalias() += Jb.transpose() * Hig[c];
  }
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(S);
  if (ldlt.info() != Eigen::Success) return false;
  const Vec6 nu = ldlt.solve(rhs);
  Vec6 residual = r0.head<6>();
  lambda.resize(3 * k);
  tau_c = r0.tail(nj_);
  for (int c = 0; c < k; ++c) {
    const Vec3 f = HiAt[c] * nu - Hig[c];  // x_c = H_c⁻¹ (A_cᵀ ν − g_c)
    lambda.segment<3>(3 * c) = f;
    residual.noalias() -= Jc.block<3, 6>(3 * c, 0).transpose() * f;
    const Vec3 tc = Jcc[c].transpose() * f;
    for (int a = 0; a < 3; ++a) tau_c(leg_cols[c][a]) -= tc(a);
    Vec3 t1, t2;
    const Vec3 n = normals.row(c).transpose();
    contact_tangents(n, t1, t2);
    const double fn = n.dot(f);
    const double mu_s = s.mu_of(c) / std::sqrt(2.0);
    if (!(fn >= s.f_min && fn <= s.f_max[static_cast<std::size_t>(c)] && std::abs(t1.dot(f)) <= mu_s * fn &&
          std::abs(t2.dot(f)) <= mu_s * fn))
      return false;
  }
  if (!(residual.cwiseAbs().maxCoeff() <= 1e-8 * (1.0 + r0.head<6>().cwiseAbs().maxCoeff()))) return false;
  return ((tau_m + tau_c).cwiseAbs() - tau_max).maxCoeff() <= 0.0;
}

QpOutcome ContactQp::solve_hard(int k, const BMat<kMaxContactDim, kMaxNv>& Jc, const BMat<kMaxContacts, 3>& normals,
                                const VecNv& r0, const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max,
                                const Settings& s, BVec<kMaxContactDim>& lambda, BVec<kMaxNv>& tau_c,
                                const int (*leg_cols)[3]) {
  if (leg_cols != nullptr && structured_equality(k, Jc, normals, r0, tau_m, tau_max, s, leg_cols, lambda, tau_c)) {
    last_iter_ = 0;
    return QpOutcome::kSolved;
  }
  auto& p = *hard_[static_cast<std::size_t>(k - 1)];
  const int n = 3 * k;
  const auto Jcj = Jc.rightCols(nj_);  // 3k × nj
  const auto r0j = r0.tail(nj_);
  // cost ½‖r0_j − J_c,jᵀ λ‖² + ½ε‖λ‖²
  p.H.noalias() = Jcj * Jcj.transpose();
  p.H.diagonal().array() += s.eps_lambda;
  add_tangential_weight(p.H, 0, k, normals, s.tangential_weight);
  p.g.noalias() = -(Jcj * r0j);
  add_tangential_reference(p.g, 0, k, normals, s);
  // base rows: J_c,bᵀ λ = r0_b
  p.A = Jc.leftCols(6).transpose();
  p.b = r0.head(6);
  for (int c = 0; c < k; ++c) {
    const auto cc = static_cast<std::size_t>(c);
    friction_rows(p, c, 5 * c, 3 * c, normals.row(c).transpose(), s.mu_of(c), s.f_min, s.f_max[cc]);
    // A warm start from a solve where this bound was lower can stop at once on the old λ: its
    // multiplier still balances the dual residual, and proxsuite does not check complementarity
    // (measured: a bound raised from 0 to 60 N kept λ_n = 0 after 0 iterations). Loosened
    // bounds (the planner's loading ramps) therefore start cold.
    if (s.f_max[cc] > p.prev_f_max[cc]) p.initialized = false;
    p.prev_f_max[cc] = s.f_max[cc];
  }
  // torque limits: −τmax − τ_m − r0_j ≤ −J_c,jᵀ λ ≤ τmax − τ_m − r0_j
  const int t0 = 5 * k;
  p.C.block(t0, 0, nj_, n) = -Jcj.transpose();
  p.l.segment(t0, nj_) = -tau_max - tau_m - r0j;
  p.u.segment(t0, nj_) = tau_max - tau_m - r0j;
  if (p.try_equality_only()) {
    last_iter_ = 0;
    lambda = p.x;
  } else {
    if (!p.solve(s, last_iter_)) return QpOutcome::kFailed;
    lambda = p.qp.results.x;
  }
  tau_c = r0j;
  tau_c.noalias() -= Jcj.transpose() * lambda;
  return QpOutcome::kSolved;
}

QpOutcome ContactQp::solve_relaxed(int k, int r, const BMat<kMaxNv, kMaxNv>& E_tau,
                                   const BMat<kMaxNv, kMaxContactDim>& E_lambda, const VecNv& e,
                                   const BMat<kMaxNv, kMaxNv>& G, const BMat<kMaxContacts, 3>& normals,
                                   const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max, const Settings& s,
                                   BVec<kMaxContactDim>& lambda, BVec<kMaxNv>& tau_c, const bool* free_joint) {
  auto& p = *relaxed_[static_cast<std::size_t>(k - 1)];
  const int n3 = 3 * k, s0 = nj_ + n3;  // slack columns s0 .. s0 + k
  // cost ½‖τ_c‖² + ½w‖Wᵀ B τ_c‖² + ½ε‖λ‖² + p_σ Σσ + ½w_σ‖σ‖² (σ ≥ 0: an exact penalty)
  p.H.setZero();
  p.H.topLeftCorner(nj_, nj_).setIdentity();
  p.H.topLeftCorner(nj_, nj_).noalias() += s.relax_weight * (G.transpose() * G);
  p.H.block(nj_, nj_, n3, n3).diagonal().setConstant(s.eps_lambda);
  add_tangential_weight(p.H, nj_, k, normals, s.tangential_weight);
  p.H.bottomRightCorner(k, k).diagonal().setConstant(s.slack_weight);
  p.g.setZero();
  add_tangential_reference(p.g, nj_, k, normals, s);
  p.g.segment(s0, k).setConstant(s.slack_penalty);
  // constrained-space rows (padded with 0 = 0 up to 3k rows)
  p.A.setZero();
  p.b.setZero();
  p.A.block(0, 0, r, nj_) = E_tau;
  p.A.block(0, nj_, r, n3) = E_lambda;
  p.b.head(r) = e;
  p.C.setZero();
  for (int c = 0; c < k; ++c) {
    friction_rows(p, c, 5 * c, nj_ + 3 * c, normals.row(c).transpose(), s.mu_of(c), 0.0);
    p.C(5 * c, s0 + c) = 1.0;                                   // nᵀλ + σ ≥ 0
    for (int f = 1; f < 5; ++f) p.C(5 * c + f, s0 + c) = -1.0;  // (±t − μ' n)ᵀλ − σ ≤ 0
  }
  const int t0 = 5 * k;
  p.C.block(t0, 0, nj_, nj_).setIdentity();
  p.l.segment(t0, nj_) = -tau_max - tau_m;
  p.u.segment(t0, nj_) = tau_max - tau_m;
  // A joint no contact moves (a swing leg's) changes no contact force; its τ_c only bends its
  // own task, the top of the hierarchy, to throw reaction forces at the base. Left free, the
  // relaxed QP did so: a fore foot teleoperated on three legs on ice swung its hip from 0.33 to
  // its −0.72 rad limit in 0.4 s, and the leg folded when it was put down. Its τ_c is fixed at
  // the saturation τ_m needs (0 within the limits) where the caller asks (a manipulating limb:
  // ControllerOptions::relaxed_keeps_swing).
  // Bounds loosened from a fixed τ_c start cold (a warm start stayed on the old solution, as
  // with a raised f_max in solve_hard).
  for (int j = 0; j < nj_; ++j) {
    const auto jj = static_cast<std::size_t>(j);
    const bool fixed = free_joint != nullptr && free_joint[j];
    if (p.prev_fixed[jj] && !fixed) p.initialized = false;
    p.prev_fixed[jj] = fixed;
    if (!fixed) continue;
    // τ_c,j = value, eliminated rather than bounded (l = u rows slowed proxsuite: 971-1308
    // deadline misses in an operator-driven course, against 9-28): its column leaves the
    // equalities (into b) and the cost's coupling, and ½τ² − value·τ puts its optimum there
    const double value = std::clamp(0.0, p.l(t0 + j), p.u(t0 + j));
    p.b.head(r) -= E_tau.col(j) * value;
    p.A.col(j).setZero();
    p.H.row(j).setZero();
    p.H.col(j).setZero();
    p.H(j, j) = 1.0;
    p.g(j) = -value;
    p.l(t0 + j) = -kInf;
    p.u(t0 + j) = kInf;
  }
  const int s_rows = t0 + nj_;
  for (int c = 0; c < k; ++c) {  // σ ≥ 0
    p.C(s_rows + c, s0 + c) = 1.0;
    p.l(s_rows + c) = 0.0;
    p.u(s_rows + c) = kInf;
  }
  // A warm start from a quite different problem occasionally ends in a false infeasibility
  // verdict after a few iterations (measured: 0-4 per 10 000 ticks of a static walk); the
  // problem is always feasible, so retry once from a cold start, at the same iteration cap
  // (the tick's time is bounded: a 20x cap once stalled a tick for 5.4 s and lost the operator
  // link), before reporting a failure. A solve the cap stops within kNearPrimal / kNearDual of
  // optimal is taken.
  if (!p.solve(s, last_iter_, true) && !p.solve(s, last_iter_, true)) return QpOutcome::kFailed;
  tau_c = p.qp.results.x.head(nj_);
  lambda = p.qp.results.x.segment(nj_, n3);
  return QpOutcome::kSolved;
}

}  // namespace pronghorn
