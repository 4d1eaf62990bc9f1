// The whole-body controller of controller.hpp: configuration, the tick as a sequence of named
// stages (compute), the chain filter and the eq. 12 force estimate. Eigen only; the Pinocchio
// and proxsuite code lives in robot_model.cpp and contact_qp.cpp.
#include "pronghorn/controller.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace pronghorn {

WholeBodyController::WholeBodyController(std::shared_ptr<const RobotModel> model, const ControllerOptions& options)
    : model_(std::move(model)),
      kin_(model_->make_data()),
      opt_(options),
      nv_(model_->nv()),
      nj_(model_->nj()),
      qp_(model_->nj(), model_->num_points()) {
  tau_max_ = model_->effort_limit();
  // The QPs plan within kPlanMargin of the limits: a solution on a torque bound is exact only to
  // the solver's tolerance (eps_abs 1e-7, a capped relaxed solve 1e-5) and to round-off, and
  // step 6 clamped one such tick in a course run, 7.4e-13 N m over 80 N m (seed 4, the turn)
  tau_plan_max_ = (tau_max_.array() - kPlanMargin).cwiseMax(0.0).matrix();
  tasks_.reserve(kMaxTasks);
  J_task_.resize(kMaxTasks);
  drift_task_.resize(kMaxTasks);
  contacts_.reserve(kMaxContacts);
  for (auto& J : J_task_) J.setZero(6, nv_);
  tau_.setZero(nj_);
  tau_m_.setZero(nj_);
  tau_c_.setZero(nj_);
  qdd_.setZero(nv_);
}

bool WholeBodyController::set_contacts(const std::vector<std::string>& names, std::string* error) {
  if (static_cast<int>(names.size()) > std::min(kMaxContacts, model_->num_points())) {
    *error = "too many contacts";
    return false;
  }
  std::vector<int> idx;
  for (const auto& n : names) {
    const int i = model_->point_index(n);
    if (i < 0) {
      *error = "unknown contact point '" + n + "'";
      return false;
    }
    for (int j : idx)
      if (j == i) {
        *error = "duplicate contact point '" + n + "'";
        return false;
      }
    idx.push_back(i);
  }
  if (idx != contacts_) contacts_changed_ = true;
  contacts_ = idx;
  k_ = static_cast<int>(idx.size());
  normals_.resize(k_, 3);
  for (int i = 0; i < k_; ++i) normals_.row(i) = Vec3::UnitZ().transpose();
  opt_.qp.f_max.fill(1e20);
  opt_.qp.contact_mu.fill(1e20);
  for (auto& f : opt_.qp.f_ref) f.setZero();
  return true;
}

bool WholeBodyController::set_contact_mu(int i, double mu, std::string* error) {
  if (i < 0 || i >= k_) {
    *error = "contact index out of range";
    return false;
  }
  if (!(mu > 0.0) || std::isnan(mu)) {  // +inf: the global mu alone
    *error = "a contact's friction coefficient must be > 0 (inf for the global mu)";
    return false;
  }
  opt_.qp.contact_mu[static_cast<std::size_t>(i)] = std::min(mu, 1e20);
  return true;
}

bool WholeBodyController::set_contact_force_reference(int i, const Vec3& f, std::string* error) {
  if (i < 0 || i >= k_) {
    *error = "contact index out of range";
    return false;
  }
  if (!f.allFinite()) {
    *error = "a contact force reference must be finite";
    return false;
  }
  opt_.qp.f_ref[static_cast<std::size_t>(i)] = f;
  return true;
}

bool WholeBodyController::set_max_normal_force(int i, double f_max, std::string* error) {
  if (i < 0 || i >= k_) {
    *error = "contact index out of range";
    return false;
  }
  if (std::isnan(f_max) || f_max < 0.0) {
    *error = "maximum normal force must be >= 0 (inf for none)";
    return false;
  }
  opt_.qp.f_max[static_cast<std::size_t>(i)] = std::min(f_max, 1e20);
  return true;
}

bool WholeBodyController::set_contact_normal(int i, const Vec3& n, std::string* error) {
  if (i < 0 || i >= k_) {
    *error = "contact index out of range";
    return false;
  }
  if (!n.allFinite() || n.norm() < 1e-6) {
    *error = "contact normal must be finite and non-zero";
    return false;
  }
  normals_.row(i) = n.normalized().transpose();
  return true;
}

int WholeBodyController::add_task(const std::string& frame, const std::array<bool, 6>& mask, int priority,
                                  std::string* error) {
  if (static_cast<int>(tasks_.size()) >= kMaxTasks) {
    *error = "too many tasks";
    return -1;
  }
  if (priority < 0 || priority >= kMaxLevels) {
    *error = "priority must be in 0..3 (0 = highest: swing feet; 1 = base; lower levels below)";
    return -1;
  }
  int fid = model_->frame_id(frame);
  if (fid < 0) {
    *error = "unknown frame '" + frame + "'";
    return -1;
  }
  Task t;
  t.frame = fid;
  t.priority = priority;
  tasks_.push_back(t);
  const int i = static_cast<int>(tasks_.size()) - 1;
  if (!set_task_mask(i, mask, error)) {
    tasks_.pop_back();
    return -1;
  }
  return i;
}

int WholeBodyController::add_joint_task(const std::vector<int>& joints, int priority, std::string* error) {
  if (static_cast<int>(tasks_.size()) >= kMaxTasks) {
    *error = "too many tasks";
    return -1;
  }
  if (priority < 0 || priority >= kMaxLevels) {
    *error = "priority must be in 0..3 (0 = highest: swing feet; 1 = base; lower levels below)";
    return -1;
  }
  if (joints.empty() || joints.size() > 6) {
    *error = "a joint task takes 1 to 6 joints";
    return -1;
  }
  Task t;
  t.joint_space = true;
  t.priority = priority;
  for (std::size_t a = 0; a < 6; ++a) t.mask[a] = a < joints.size();
  for (std::size_t a = 0; a < joints.size(); ++a) {
    if (joints[a] < 0 || joints[a] >= nj_) {
      *error = "joint index out of range";
      return -1;
    }
    t.joints[a] = joints[a];
  }
  t.dim = static_cast<int>(joints.size());
  tasks_.push_back(t);
  return static_cast<int>(tasks_.size()) - 1;
}

bool WholeBodyController::set_joint_task_reference(int i, const Eigen::Ref<const Eigen::VectorXd>& q,
                                                   const Eigen::Ref<const Eigen::VectorXd>& v,
                                                   const Eigen::Ref<const Eigen::VectorXd>& a, std::string* error) {
  if (!check_index(i, error)) return false;
  auto& t = tasks_[static_cast<std::size_t>(i)];
  if (!t.joint_space) {
    *error = "not a joint task (use set_task_reference)";
    return false;
  }
  if (q.size() != t.dim || v.size() != t.dim || a.size() != t.dim) {
    *error = "joint task reference: expected " + std::to_string(t.dim) + " values each";
    return false;
  }
  if (!q.allFinite() || !v.allFinite() || !a.allFinite()) {
    *error = "task reference contains NaN or Inf";
    return false;
  }
  t.q_d.setZero();
  t.v_d.setZero();
  t.a_d.setZero();
  t.q_d.head(t.dim) = q;
  t.v_d.head(t.dim) = v;
  t.a_d.head(t.dim) = a;
  return true;
}

bool WholeBodyController::check_index(int i, std::string* error) const {
  if (i < 0 || i >= static_cast<int>(tasks_.size())) {
    *error = "task index out of range";
    return false;
  }
  return true;
}

bool WholeBodyController::set_task_active(int i, bool active, std::string* error) {
  if (!check_index(i, error)) return false;
  tasks_[static_cast<std::size_t>(i)].active = active;
  tasks_[static_cast<std::size_t>(i)].has_prev = false;
  return true;
}

bool WholeBodyController::set_task_mask(int i, const std::array<bool, 6>& mask, std::string* error) {
  if (!check_index(i, error)) return false;
  int dim = 0;
  for (bool b : mask) dim += b ? 1 : 0;
  if (dim == 0) {
    *error = "task mask selects no axis";
    return false;
  }
  auto& t = tasks_[static_cast<std::size_t>(i)];
  if (t.joint_space) {
    *error = "a joint task's axes are its joints (its mask is fixed)";
    return false;
  }
  t.mask = mask;
  t.dim = dim;
  return true;
}

bool WholeBodyController::set_task_gains(int i, const Vec6& kp, const Vec6& kd, std::string* error) {
  if (!check_index(i, error)) return false;
  if (!kp.allFinite() || !kd.allFinite() || (kp.array() < 0).any() || (kd.array() < 0).any()) {
    *error = "gains must be finite and non-negative";
    return false;
  }
  auto& t = tasks_[static_cast<std::size_t>(i)];
  t.kp = kp;
  t.kd = kd;
  return true;
}

bool WholeBodyController::set_task_reference(int i, const Vec3& p, const Mat3& R, const Vec6& v, const Vec6& a,
                                             std::string* error) {
  if (!check_index(i, error)) return false;
  if (tasks_[static_cast<std::size_t>(i)].joint_space) {
    *error = "a joint task (use set_joint_task_reference)";
    return false;
  }
  if (!p.allFinite() || !R.allFinite() || !v.allFinite() || !a.allFinite()) {
    *error = "task reference contains NaN or Inf";
    return false;
  }
  if ((R.transpose() * R - Mat3::Identity()).norm() > 1e-6 || R.determinant() < 0) {
    *error = "task reference rotation is not a rotation";
    return false;
  }
  auto& t = tasks_[static_cast<std::size_t>(i)];
  t.p_d = p;
  t.R_d = R;
  t.v_d = v;
  t.a_d = a;
  return true;
}

bool WholeBodyController::set_mu(double mu, std::string* error) {
  if (!std::isfinite(mu) || mu <= 0.0 || mu > 10.0) {
    *error = "friction coefficient mu must be in (0, 10]";
    return false;
  }
  opt_.qp.mu = mu;
  return true;
}

Status WholeBodyController::check_inputs(const Eigen::Ref<const Eigen::VectorXd>& q,
                                         const Eigen::Ref<const Eigen::VectorXd>& v) const {
  if (q.size() != model_->nq() || v.size() != nv_) return Status::kBadSize;
  if (!q.allFinite() || !v.allFinite()) return Status::kNonFinite;
  if (std::abs(q.segment<4>(3).norm() - 1.0) > 1e-3) return Status::kBadQuaternion;
  if (tasks_.empty()) return Status::kNotReady;
  return Status::kOk;
}

// The tick (controller.hpp's steps 1–7): each stage below states its equation; the stages pass
// their results through the preallocated members.
Status WholeBodyController::compute(const Eigen::Ref<const Eigen::VectorXd>& q,
                                    const Eigen::Ref<const Eigen::VectorXd>& v) {
  status_ = check_inputs(q, v);
  if (status_ != Status::kOk) {
    tau_.setZero(nj_);
    return status_;
  }
  contact_kinematics(q, v);  // 1. M, h, J_c, J̇_c v
  constrained_dynamics();    // 2.–3. W, A = M_c⁻¹ P = Yᵀ Y, q̈₀
  actuated_subspace();       // 3b. G = Wᵀ B, passive directions, Yh
  evaluate_tasks(q, v);      // 4a. ẍ_des = ẍ_d − K_d ė − K_p e
  if (!stack_tasks()) {      // 4b. J, ẍ_des − J q̈₀ − J̇ v level by level
    status_ = Status::kTaskOverflow;
    tau_.setZero(nj_);
    return status_;
  }
  task_hierarchy();          // 4c. F_k = Λ_k (...), y = A Jᵀ c
  motor_torque();            // 4d. τ_m = (P B)⁺ P Γ   (eq. 9)
  solve_contact_qp();        // 5. q̈, λ*, τ_c*   (eqs. 6–7)
  saturate_torque();         // 6. τ = τ_m + τ_c*   (eq. 8)
  update_force_estimates();  // 7. F̂   (eq. 12)
  return status_;
}

// 1. Dynamics and contact kinematics at (q, v): M, h (RobotModel, Pinocchio) and the stacked
// contact Jacobian J_c (3k × nv) with its drift J̇_c v. A rolling sphere's material point touching
// the ground is c = o − r n, so v_c = v_o + r n × ω and, with n constant, a_c = a_o + r n × ω̇:
//   J_c,i = J_o,lin + r [n]× J_o,ang,   (J̇_c v)_i = (J̇ v)_o,lin + r [n]× (J̇ v)_o,ang   (r = 0: a point).
void WholeBodyController::contact_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q,
                                             const Eigen::Ref<const Eigen::VectorXd>& v) {
  model_->compute(q, v, *kin_);
  M_ = model_->mass_matrix(*kin_);
  h_ = model_->nonlinear_effects(*kin_);
  const int k3 = 3 * k_;
  Jc_.resize(k3, nv_);
  dJc_v_.resize(k3);
  for (int c = 0; c < k_; ++c) {
    const int point = contacts_[static_cast<std::size_t>(c)];
    const int fid = model_->point_frame(point);
    const double r = model_->point_radius(point);
    model_->frame_jacobian(fid, *kin_, J_task_[0]);  // scratch
    const Vec6 drift = model_->frame_drift(fid, *kin_);
    Mat3 rn = Mat3::Zero();
    const Vec3 n = normals_.row(c).transpose();
    rn << 0, -n.z(), n.y(), n.z(), 0, -n.x(), -n.y(), n.x(), 0;
    rn *= r;
    Jc_.middleRows(3 * c, 3) = J_task_[0].topRows(3);
    Jc_.middleRows(3 * c, 3).noalias() += rn * J_task_[0].bottomRows(3);
    dJc_v_.segment(3 * c, 3) = drift.head<3>() + rn * drift.tail<3>();
  }
}

// 2.–3. Projection and constrained dynamics (eqs. 3–5). W: basis of null(J_c), P = W (WᵀW)⁻¹ Wᵀ,
// and a particular solution s of J_c s = −J̇_c v. The paper's Ṗ v = −J_c⁺ J̇_c v is one; any
// other gives the same q̈₀ (they differ by a W c, which s − A M s removes), so the structured
// path uses the leg blocks instead. With L Lᵀ = Wᵀ M W and Y = L⁻¹ Wᵀ (m × nv, m = nv − rank J_c):
//   A = M_c⁻¹ P = W (Wᵀ M W)⁻¹ Wᵀ = Yᵀ Y,   q̈₀ = s − A (h + M s)   (the acceleration at τ = 0).
// A is never formed on the real-time path: only products with Y are needed.
void WholeBodyController::constrained_dynamics() {
  proj_.compute(Jc_, nv_, opt_.rank_tol);
  proj_.particular_solve(dJc_v_, Pdot_v_);
  Pdot_v_ = -Pdot_v_;
  const auto& W = proj_.W();
  proj_.congruence(M_, Y_, WtMW_);  // Y = M W (nv × m), Wᵀ M W
  wtmw_llt_.compute(WtMW_);
  Y_ = W.transpose();
  wtmw_llt_.matrixL().solveInPlace(Y_);
  tmp_ = h_;
  tmp_.noalias() += M_ * Pdot_v_;
  ym_.noalias() = Y_ * tmp_;
  qdd0_ = Pdot_v_;
  qdd0_.noalias() -= Y_.transpose() * ym_;
}

// 3b. Underactuated constrained space. Joint torques act on the constrained coordinates z
// (q̈ = s + W z̈, H z̈ = G τ + b, H = Wᵀ M W, G = Wᵀ B) only in range(G); along u ⊥ range(G)
// (a trot's diagonal pair: a rigid rotation about the line through the two feet) the motion
// is passive, uᵀ H z̈ = uᵀ b, which q̈₀ already holds. The reachable accelerations are then
// q̈₀ + W z with uᵀ H z = 0, whose inverse inertia is A − (W u)(uᵀ H u)⁻¹(W u)ᵀ = Yᵀ(I − ê êᵀ)Y,
// ê = Lᵀu/‖Lᵀu‖: the hierarchy runs on Yh = (I − Ê Êᵀ) Y, so each level gets exactly the
// acceleration it is given (measured before: the least-squares τ_m dropped that component of
// every level's force, and a 0.5 m/s trot rolled the base ±0.65 rad).
// Sets G_, full_rank_ (G Gᵀ invertible, factored in ggt_llt_), passive_dim_ and reduced_ (Yh_).
void WholeBodyController::actuated_subspace() {
  const int m = nv_ - proj_.rank();
  G_ = proj_.W().bottomRows(nj_).transpose();  // m × nj
  GGt_.noalias() = G_ * G_.transpose();
  full_rank_ = false;
  if (m <= nj_) {  // more directions than joints (flight: 18 > 12) is never full rank
    // Full rank only when clearly so. A rank-deficient G Gᵀ has a zero Cholesky pivot in exact
    // arithmetic and a rounding-level one in floating point: a trot's diagonal pair (the rotation
    // about the line through its two feet is passive) gave L_min / L_max ≈ 5e-7 … 2e-6, which the
    // former 1e-6 passed as full rank on 9 % of the two-foot ticks; (G Gᵀ)⁻¹ then turned rounding
    // into τ_m of up to 8448 N m (trot seed 1: a failed QP, τ = sat(τ_m), the LF foot kicked off
    // and slid 26.5 mm). At 1e-4 (L_min² / L_max² = 1e-8) those go to the eigen test below, which
    // finds the passive direction (tests/core/test_diagonal_pair_rank.py).
    ggt_llt_.compute(GGt_);
    const auto dl = ggt_llt_.matrixLLT().diagonal();
    full_rank_ = ggt_llt_.info() == Eigen::Success && dl.minCoeff() > 1e-4 * dl.maxCoeff();
  }
  passive_dim_ = 0;
  reduced_ = false;  // the hierarchy's Y is Yh_, not Y_
  if (full_rank_ || m == 0) return;
  ggt_eig_.compute(GGt_);
  const auto& ev = ggt_eig_.eigenvalues();  // ascending
  const double tol = 1e-10 * std::max(ev(m - 1), 1e-300);
  int p = std::max(0, m - nj_);
  while (p < m && ev(p) <= tol) ++p;
  passive_dim_ = p;
  if (p > 0 && opt_.actuated_hierarchy) {
    // Ê: orthonormal basis of Lᵀ U (U: the first p eigenvectors)
    E_passive_ = wtmw_llt_.matrixU() * ggt_eig_.eigenvectors().leftCols(p);
    passive_qr_.compute(E_passive_);
    E_passive_ = passive_qr_.householderQ() * BMat<kMaxNv, kMaxNv>::Identity(m, p);
    Yh_ = Y_;
    Yh_.noalias() -= E_passive_ * (E_passive_.transpose() * Y_);
    reduced_ = true;
  }
}

// 4a. Task-space impedance at the acceleration level (impedance.hpp, eq. 10): each active task's
// J (6 × nv LOCAL_WORLD_ALIGNED) and J̇ v, its error e = [p − p_d; log(R R_dᵀ)] and
// ė = ẋ − ẋ_d (world axes), and
//   ẍ_des = ẍ_d − K_d ė − K_p e;
// a joint task's rows select joints (J = e_(6+j)ᵀ, no drift) and e = q_j − q_d.
void WholeBodyController::evaluate_tasks(const Eigen::Ref<const Eigen::VectorXd>& q,
                                         const Eigen::Ref<const Eigen::VectorXd>& v) {
  for (std::size_t i = 0; i < tasks_.size(); ++i) {
    auto& t = tasks_[i];
    if (!t.active) continue;
    if (t.joint_space) {  // rows select joints: J = e_(6+j)ᵀ, no drift
      J_task_[i].setZero(6, nv_);
      drift_task_[i].setZero();
      t.error.setZero();
      t.velocity.setZero();
      for (int a = 0; a < t.dim; ++a) {
        const int j = t.joints[static_cast<std::size_t>(a)];
        J_task_[i](a, 6 + j) = 1.0;
        t.error(a) = q(7 + j) - t.q_d(a);
        t.velocity(a) = v(6 + j);
      }
      t.acc_des = t.a_d - t.kd.cwiseProduct(t.velocity - t.v_d) - t.kp.cwiseProduct(t.error);
      continue;
    }
    model_->frame_jacobian(t.frame, *kin_, J_task_[i]);
    drift_task_[i] = model_->frame_drift(t.frame, *kin_);
    Vec3 p;
    Mat3 R;
    model_->frame_pose(t.frame, *kin_, p, R);
    t.velocity = model_->frame_velocity(t.frame, *kin_);
    t.error.head<3>() = p - t.p_d;
    t.error.tail<3>() = log3(R * t.R_d.transpose());
    const Vec6 verr = t.velocity - t.v_d;
    t.acc_des = t.a_d - t.kd.cwiseProduct(verr) - t.kp.cwiseProduct(t.error);
  }
}

// 4b. Stacks the active tasks level by level: J (D × nv) and the task-space acceleration still
// to be produced, ẍ_des − J q̈₀ − J̇ v; level_off_/level_dim_ give each level's rows. False
// (kTaskOverflow) when a level has more than kMaxTaskDim rows.
bool WholeBodyController::stack_tasks() {
  n_levels_ = 0;
  int row = 0;
  for (int level = 0; level < kMaxLevels; ++level) {
    int dim = 0;
    for (const auto& t : tasks_)
      if (t.active && t.priority == level) dim += t.dim;
    if (dim == 0) continue;
    if (dim > kMaxTaskDim) return false;
    level_off_[n_levels_] = row;
    level_dim_[n_levels_] = dim;
    level_id_[n_levels_] = level;
    ++n_levels_;
    row += dim;
  }
  Jall_.resize(row, nv_);
  xdd_all_.resize(row);
  row = 0;
  for (int l = 0; l < n_levels_; ++l)
    for (std::size_t i = 0; i < tasks_.size(); ++i) {
      const auto& t = tasks_[i];
      if (!t.active || t.priority != level_id_[l]) continue;
      for (int a = 0; a < 6; ++a) {
        if (!t.mask[static_cast<std::size_t>(a)]) continue;
        Jall_.row(row) = J_task_[i].row(a);
        xdd_all_(row) = t.acc_des(a) - J_task_[i].row(a).dot(qdd0_) - drift_task_[i](a);
        ++row;
      }
    }
  return true;
}

// 4c. The strict hierarchy with dynamically consistent null spaces (level 0 = swing feet >
// level 1 = base > ...). The recursion runs on Ā_k = M_c⁻¹ P N_k (symmetric): level k sees
// Φ_k = J_k Ā_k J_kᵀ, its force F_k acts through N_k J_kᵀ and adds the acceleration
// y += Ā_k J_kᵀ F_k, and Ā_{k+1} = Ā_k − (Ā_k J_kᵀ) Λ_k (Ā_k J_kᵀ)ᵀ. Γ = Σ N_k J_kᵀ F_k is never
// formed: the constraint-free law only needs Wᵀ Γ = Wᵀ M y (because Wᵀ M A = Wᵀ).
// Everything happens in task space. With G = J A Jᵀ (D × D) = (Y Jᵀ)ᵀ (Y Jᵀ), level k's
// Ā_k J_kᵀ = A Jᵀ C_k with C_k = E_k − Σ_{i<k} C_i Λ_i (C_iᵀ G E_k) (E_k selects its rows), so
// Φ_k = E_kᵀ G C_k and the acceleration of all forces is y = A Jᵀ c, c = Σ C_k F_k: one product
// with Y for the Gram matrix and two matrix-vector products for y, instead of nv × nv work per
// level. A is Yhᵀ Yh here (actuated_subspace).
void WholeBodyController::task_hierarchy() {
  const MatNv& Yh = reduced_ ? Yh_ : Y_;
  const int D = static_cast<int>(Jall_.rows());
  YJt_.noalias() = Yh * Jall_.transpose();  // m × D
  Gram_.noalias() = YJt_.transpose() * YJt_;
  c_.setZero(D);
  ds_ = 0;
  for (int l = 0; l < n_levels_; ++l) {
    if (l == 0)
      top_level();
    else
      lower_level(l);
  }
  ym_.noalias() = YJt_ * c_;
  y_.noalias() = Yh.transpose() * ym_;  // y = A Jᵀ c
}

// The first level present (Ā_0 = A): C_0 = E_0, Φ_0 = G_00, Λ_0 = Φ_0⁻¹ (damped) and
//   F_0 = Λ_0 (ẍ_des,0 − J_0 q̈₀ − J̇_0 v),   c = E_0 F_0   (eq. 10 with h_c = −Λ (J q̈₀ + J̇ v)).
// With the chain filter S (swing level only) the level applies Λ_f = S Λ_h S instead of Λ_h.
// It keeps what eq. 12 needs: J_s, the force's Λ_s, the unfiltered Λ_h, and Λ_u from the full
// constrained inverse inertia J A Jᵀ = (Y Jᵀ)ᵀ (Y Jᵀ) where the hierarchy's is reduced (an
// external force moves the passive direction too).
void WholeBodyController::top_level() {
  const int o = level_off_[0], d = level_dim_[0], D = static_cast<int>(Jall_.rows());
  const double scale = Gram_.block(o, o, d, d).trace() / d;  // the task's own mobility
  xdd_b_ = xdd_all_.segment(o, d);
  Phi_ = Gram_.block(o, o, d, d);
  inv_b_.compute(Phi_, opt_.damping, scale, Lambda_b_);
  Lambda_u_ = Lambda_h_ = Lambda_b_;
  if (reduced_) {
    YJs_.noalias() = Y_ * Jall_.middleRows(o, d).transpose();
    Phi_.noalias() = YJs_.transpose() * YJs_;
    const double s_u = Phi_.trace() / d;
    inv_u_.compute(Phi_, opt_.damping, s_u, Lambda_u_);
  }
  xdd_s_ = xdd_b_;
  if (chain_filter(S_)) Lambda_b_ = (S_ * Lambda_h_ * S_).eval();  // the hierarchy's Λ, filtered
  Fb_.noalias() = Lambda_b_ * xdd_b_;
  c_.segment(o, d) = Fb_;
  if (n_levels_ > 1) {
    auto& C = Cs_[0];
    C.setZero(D, d);
    C.middleRows(o, d).setIdentity();
    CLs_[0].setZero(D, d);
    CLs_[0].middleRows(o, d) = Lambda_b_;
  }
  Js_ = Jall_.middleRows(o, d);
  Lambda_s_ = Lambda_b_;  // the force the level applies (filtered); estimates use Λ_u
  ds_ = d;
  swing_level_ = level_id_[0];
}

// Level k > 0: C_k = E_k − Σ_{i<k} (C_i Λ_i)(C_iᵀ G E_k), then ("prioritized")
//   Φ_k = E_kᵀ G C_k = J_k Ā_k J_kᵀ,   F_k = Λ_k (ẍ_des,k − J_k q̈₀ − J̇_k v − J_k y),   J_k y = E_kᵀ G c,
// the exact lower-priority task (with two levels Λ_b|s = (J_b A N_s J_bᵀ)⁻¹), or ("paper",
// eq. 10 as printed) Φ_k = G_kk, the task's own Λ, and no J_k y. Then c += C_k F_k.
void WholeBodyController::lower_level(int l) {
  const auto ul = static_cast<std::size_t>(l);
  const int o = level_off_[l], d = level_dim_[l], D = static_cast<int>(Jall_.rows());
  auto& C = Cs_[ul];
  const double scale = Gram_.block(o, o, d, d).trace() / d;  // the task's own mobility
  xdd_b_ = xdd_all_.segment(o, d);
  C.setZero(D, d);
  C.middleRows(o, d).setIdentity();
  for (int i = 0; i < l; ++i) {
    CtG_.noalias() = Cs_[static_cast<std::size_t>(i)].transpose() * Gram_.middleCols(o, d);
    C.noalias() -= CLs_[static_cast<std::size_t>(i)] * CtG_;
  }
  if (opt_.prioritized_base) {
    Phi_.noalias() = Gram_.middleRows(o, d) * C;  // J_k Ā_k J_kᵀ
    Phi_ = 0.5 * (Phi_ + Phi_.transpose()).eval();
    xdd_b_.noalias() -= Gram_.middleRows(o, d) * c_;  // J_k y of the levels above
  } else {
    Phi_ = Gram_.block(o, o, d, d);  // eq. 10 as printed: the task's own Λ
  }
  inv_b_.compute(Phi_, opt_.damping, scale, Lambda_b_);
  Fb_.noalias() = Lambda_b_ * xdd_b_;
  c_.noalias() += C * Fb_;
  if (l + 1 < n_levels_) CLs_[ul].noalias() = C * Lambda_b_;
}

// 4d. The constraint-free law (eq. 9): τ_m = (P B)⁺ P Γ = (Wᵀ B)⁺ Wᵀ Γ with Wᵀ Γ = Wᵀ M y, the
// minimum-norm solution of G τ_m = Wᵀ Γ (G = Wᵀ B): Gᵀ (G Gᵀ)⁻¹ Wᵀ Γ where the constrained space
// is fully actuated, else least squares (complete orthogonal decomposition). With the actuated
// hierarchy Wᵀ Γ ∈ range(G), so it is exact.
void WholeBodyController::motor_torque() {
  tmp_.noalias() = M_ * y_;
  wt_gamma_.noalias() = proj_.W().transpose() * tmp_;  // Wᵀ Γ = Wᵀ M y
  if (full_rank_) {
    tmp_ = ggt_llt_.solve(wt_gamma_);
    tau_m_.noalias() = G_.transpose() * tmp_;
    return;
  }
  g_cod_.setThreshold(1e-10);  // underactuated or rank-deficient
  g_cod_.compute(G_);
  tau_m_ = g_cod_.solve(wt_gamma_);
}

// 5. q̈ = q̈₀ + A B τ_m (A B τ_m = Yᵀ (Y B τ_m)), then the constrained-space QP (eqs. 6–7, ContactQp)
// for λ and τ_c on the residual of the full dynamics r₀ = M q̈ + h − B τ_m:
//   min ½‖τ_c(λ)‖² + ½ε‖λ‖²,  τ_c(λ) = r₀,j − J_c,jᵀ λ,  s.t. J_c,bᵀ λ = r₀,b, torque limits, pyramids;
// where it fails, the relaxed QP. Without contacts λ = 0 and τ_c = 0.
void WholeBodyController::solve_contact_qp() {
  qdd_ = qdd0_;
  ym_.noalias() = Y_.rightCols(nj_) * tau_m_;  // A B τ_m = Yᵀ (Y B τ_m)
  qdd_.noalias() += Y_.transpose() * ym_;
  tau_c_.setZero(nj_);
  lambda_.setZero(3 * k_);
  status_ = Status::kOk;
  if (k_ == 0) return;
  if (contacts_changed_) {
    qp_.reset();
    contacts_changed_ = false;
  }
  r0_ = h_;
  r0_.noalias() += M_ * qdd_;
  r0_.tail(nj_) -= tau_m_;
  if (qp_.solve_hard(k_, Jc_, normals_, r0_, tau_m_, tau_plan_max_, opt_.qp, lambda_, tau_c_, proj_.leg_columns()) !=
      QpOutcome::kSolved)
    solve_relaxed_qp();
}

// The relaxed QP: P B τ_c = 0 moves into the cost as ‖Wᵀ B τ_c‖ = ‖P B τ_c‖ (orthonormal W), the
// range(J_cᵀ) rows of the dynamics stay, Uᵀ(M A B − B) τ_c − Uᵀ J_cᵀ λ = −Uᵀ r₀, and then
// q̈ += A B τ_c (status kQpRelaxed); if that fails too, τ_c = 0 and λ = 0 (kQpFailed).
void WholeBodyController::solve_relaxed_qp() {
  const int r = proj_.rank();
  proj_.orthonormalize();
  G_ = proj_.W().bottomRows(nj_).transpose();
  proj_.U(U_);
  const auto& U = U_;
  A_.noalias() = Y_.transpose() * Y_;  // formed only on this rare path
  BMat<kMaxNv, kMaxNv> MAB = M_ * A_.rightCols(nj_);
  MAB.bottomRows(nj_).diagonal().array() -= 1.0;
  E_tau_.noalias() = U.transpose() * MAB;
  E_lambda_.noalias() = -(U.transpose() * Jc_.transpose());
  e_.noalias() = -(U.transpose() * r0_);
  std::array<bool, kMaxNv> free_joint{};  // joints no contact's Jacobian moves (a swing leg's)
  for (int j = 0; j < nj_; ++j) free_joint[static_cast<std::size_t>(j)] = Jc_.col(6 + j).head(3 * k_).isZero(0.0);
  if (qp_.solve_relaxed(k_, r, E_tau_, E_lambda_, e_, G_, normals_, tau_m_, tau_plan_max_, opt_.qp, lambda_, tau_c_,
                        opt_.relaxed_keeps_swing ? free_joint.data() : nullptr) == QpOutcome::kSolved) {
    status_ = Status::kQpRelaxed;
    qdd_.noalias() += A_.rightCols(nj_) * tau_c_;
  } else {
    status_ = Status::kQpFailed;
    tau_c_.setZero(nj_);
    lambda_.setZero(3 * k_);
  }
}

// 6. τ = τ_m + τ_c* (eq. 8), saturated: |τ_j| ≤ τ_max,j, a non-finite entry set to 0.
void WholeBodyController::saturate_torque() {
  tau_ = tau_m_ + tau_c_;
  saturated_ = false;
  for (int j = 0; j < nj_; ++j) {
    if (!std::isfinite(tau_(j))) {
      tau_(j) = 0.0;
      saturated_ = true;
    } else if (std::abs(tau_(j)) > tau_max_(j)) {
      tau_(j) = std::copysign(tau_max_(j), tau_(j));
      saturated_ = true;
    }
  }
}

bool WholeBodyController::chain_filter(MatTask& S) const {
  // For each translational block of the swing level, G = J_j J_jᵀ with J_j the block's joint
  // columns (the point's own chain; the floating base excluded), and S = f(G): along each
  // singular direction of the chain, α(σ) = σ⁴/(σ⁴ + σ₀⁴) — ½ at σ₀, → 0 at a singularity (a
  // stretched knee) — blended (C², within 8·10⁻⁴ of it) to exactly 1 at σ ≥ 12σ₀, so the
  // hierarchy stays strict where the chain moves well. The level's force Λ_f = S Λ S then no
  // longer asks the base for what the leg cannot do, and the levels below get that direction.
  // (Measured in estop: a filter reaching 1 already at 2σ₀ made 15-31 N m torque steps at the
  // crossing and missed crossings; the σ⁴ law's tail is what lets the base levels take the
  // direction over gradually.) Point tasks only: a task that also holds an orientation (a 5D
  // or 6D shank on a 3-DoF leg) relies on the base by design, and its Λ couples the axes so
  // strongly that S Λ S with S = I − 0.002 u uᵀ already moved the circle's eq. 12 estimate 60 N.
  const double s0 = opt_.chain_sigma;
  const int d = level_dim_[0];
  if (!(s0 > 0.0) || n_levels_ == 0 || level_id_[0] != 0) return false;  // the swing level only
  S.setIdentity(d, d);
  bool any = false;
  int row = 0;
  const double full = 12.0 * s0, blend = 6.0 * s0, s04 = s0 * s0 * s0 * s0;
  for (std::size_t i = 0; i < tasks_.size(); ++i) {
    const auto& t = tasks_[i];
    if (!t.active || t.priority != level_id_[0]) continue;
    int rows[3], k = 0;
    for (int a = 0; a < 3; ++a)
      if (t.mask[static_cast<std::size_t>(a)]) rows[k++] = a;
    const bool rotates = t.mask[3] || t.mask[4] || t.mask[5];
    if (!t.joint_space && k > 0 && !rotates) {
      const auto Jj = J_task_[i].block(0, 6, 3, nj_);
      const Mat3 G = Jj * Jj.transpose();
      Eigen::SelfAdjointEigenSolver<Mat3> eig;
      eig.computeDirect(G);
      const Vec3 ev = eig.eigenvalues();
      // no chain of its own (a frame on the base), or well away from a singularity
      if (ev.maxCoeff() > 1e-12 && ev.minCoeff() < full * full) {
        Vec3 alpha;
        for (int j = 0; j < 3; ++j) {
          const double sg = std::sqrt(std::max(ev(j), 0.0)), sg4 = sg * sg * sg * sg;
          const double x = std::clamp((sg - blend) / (full - blend), 0.0, 1.0);
          const double w = 1.0 - x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
          alpha(j) = 1.0 - w * s04 / (sg4 + s04);
        }
        const Mat3 F = eig.eigenvectors() * alpha.asDiagonal() * eig.eigenvectors().transpose();
        for (int a = 0; a < k; ++a)
          for (int b = 0; b < k; ++b) S(row + a, row + b) = F(rows[a], rows[b]);
        any = true;
      }
    }
    row += t.dim;
  }
  return any;
}

// 7. Eq. 12 external-force estimate at the swing level, F̂ = Λ_s (ẍ_s − ẍ_des,s) over the whole
// swing stack, ẍ_s by backward difference of the measured task velocity, low-pass filtered.
void WholeBodyController::update_force_estimates() {
  const double dt = opt_.control_period;
  const double alpha = 1.0 - std::exp(-2.0 * M_PI * opt_.force_filter_hz * dt);
  BVec<kMaxTaskDim> diff(ds_);
  bool ready = ds_ > 0;
  int row = 0;
  for (auto& t : tasks_) {
    if (!t.active || t.priority != swing_level_) continue;
    const Vec6 acc = t.has_prev ? Vec6((t.velocity - t.prev_velocity) / dt) : t.acc_des;
    ready = ready && t.has_prev;
    t.prev_velocity = t.velocity;
    t.has_prev = true;
    for (int a = 0; a < 6; ++a)
      if (t.mask[static_cast<std::size_t>(a)]) diff(row++) = acc(a) - t.acc_des(a);
  }
  if (!ready) return;
  // F̂ = Λ (ẍ − ẍ_des) + (Λ − Λ_f) ẍ_rest: with the chain filter the level applies Λ_f ẍ_rest
  // instead of Λ ẍ_rest, and the acceleration it then leaves out is not an external force
  BVec<kMaxTaskDim> f = Lambda_u_ * diff;
  f.noalias() += (Lambda_h_ - Lambda_s_) * xdd_s_;
  row = 0;
  for (auto& t : tasks_) {
    if (!t.active || t.priority != swing_level_) continue;
    Vec6 full = Vec6::Zero();
    for (int a = 0; a < 6; ++a)
      if (t.mask[static_cast<std::size_t>(a)]) full(a) = f(row++);
    t.force_estimate += alpha * (full - t.force_estimate);
  }
}

BMat<kMaxTaskDim, kMaxNv> WholeBodyController::hierarchy_residual() const {
  // J_s M_c⁻¹ P N_s with N_s = I − J_sᵀ Λ_s J_s M_c⁻¹ P (zero when Λ_s is the exact inverse)
  const MatNv A = constrained_inverse_inertia();
  const BMat<kMaxTaskDim, kMaxNv> JsA = Js_ * A;
  MatNv N = MatNv::Identity(nv_, nv_);
  N.noalias() -= Js_.transpose() * (Lambda_s_ * JsA);
  BMat<kMaxTaskDim, kMaxNv> R = JsA * N;
  return R;
}

MatNv WholeBodyController::constrained_inverse_inertia() const {
  MatNv A;
  A.noalias() = Y_.transpose() * Y_;
  return A;
}

}  // namespace pronghorn
