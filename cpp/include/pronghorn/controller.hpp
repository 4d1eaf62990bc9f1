// WholeBodyController: the paper's QP-based semi-analytical whole-body
// controller (eqs. 1–12) for one robot model.
//
// Tick (all workspace preallocated, no heap allocation after warm-up):
//   1. M, h, J_c, J̇_c v, task Jacobians and drifts (RobotModel, Pinocchio).
//   2. null(J_c) basis W (structured for feet, else QR of J_cᵀ), P = W (WᵀW)⁻¹ Wᵀ;
//      Ṗ v = −J_c⁺ J̇_c v.
//   3. M_c⁻¹ P = W (Wᵀ M W)⁻¹ Wᵀ =: A  (block-triangular inverse of M_c = P M + I − P).
//      Bias acceleration with τ = 0: q̈₀ = −M_c⁻¹(P h − Ṗ v) = Ṗ v − A (h + M Ṗ v).
//   4. Levels in strict priority (level 0 = swing feet, 1 = base, 2.. lower; the paper
//      has two), run on Ā_k = A N_k: Φ_k = J_k Ā_k J_kᵀ, Λ_k = Φ_k⁻¹ (damped),
//      F_k = Λ_k (ẍ_des,k − J_k (q̈₀ + y) − J̇_k v) with y the acceleration of the levels
//      above ("prioritized"; for level 0 this is eq. 10 with h_c = −Λ(J q̈₀ + J̇ v)), or
//      with the task's own Λ and no y ("paper" mode, eq. 10 as printed for the base);
//      y += Ā_k J_kᵀ F_k; Ā_{k+1} = Ā_k − Ā_k J_kᵀ Λ_k J_k Ā_k. With two levels this is
//      Γ = J_sᵀ F_s + N_s J_bᵀ F_b, N_s = I − J_sᵀ Λ_s J_s A, and in prioritized mode
//      Λ_b|s = (J_b A N_s J_bᵀ)⁻¹ (exact lower-priority base task).
//      τ_m = (P B)⁺ P Γ = (Wᵀ B)⁺ Wᵀ Γ with Wᵀ Γ = Wᵀ M y   (eq. 9).
//   5. q̈ = A B τ_m + q̈₀; constrained-space QP for λ, τ_c (eqs. 6–7, ContactQp).
//   6. τ = τ_m + τ_c* (eq. 8), saturated at the effort limits; λ*.
//   7. Eq. 12 force estimate at the swing level: F̂ = Λ_s (ẍ_s − ẍ_des,s), ẍ_s
//      from the measured task velocity, low-pass filtered.
#pragma once

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "pronghorn/contact_qp.hpp"
#include "pronghorn/impedance.hpp"
#include "pronghorn/projection.hpp"
#include "pronghorn/robot_model.hpp"

namespace pronghorn {

/// Number of strict priority levels.
constexpr int kMaxLevels = 4;

struct ControllerOptions {
  double control_period = 1.0 / 400.0;  ///< [s], for the eq. 12 acceleration estimate
  double rank_tol = 1e-8;               ///< relative tolerance of the contact-rank QR
  double damping = 1e-3;                ///< relative damping of near-singular Λ inverses
  /// Singular value [m/rad] of a swing point's own joint chain at which the swing level keeps
  /// half its authority along that direction (see WholeBodyController::chain_filter); 0: off.
  double chain_sigma = 0.005;
  bool prioritized_base = true;  ///< false: eq. 10 as printed ("paper" mode)
  /// Where the constrained space is underactuated (a trot's two feet: a rigid rotation about the
  /// line through them moves no joint), the hierarchy runs on the accelerations the joints can
  /// produce, and that direction keeps its passive acceleration; false: every task asks for it
  /// too and the torque is a least-squares fit that realizes no level exactly.
  bool actuated_hierarchy = true;
  /// The relaxed QP leaves the joints no contact moves (a swing leg's) to their task: their τ_c
  /// is fixed at the saturation τ_m needs (0 within the limits). false (locomotion): the relaxed
  /// QP may bend a swing leg to throw reaction forces at the base. A manipulating limb sets it:
  /// free, a teleoperated fore foot on three legs on ice swung its hip from 0.33 rad to its
  /// −0.72 rad limit in 0.4 s, and when put down the folded leg threw the base 5 cm up. Kept off
  /// in walking: on, a trot's stop (safety watchdog test, seed 4) settled in 1.02 s, over 1.0 s.
  bool relaxed_keeps_swing = false;
  double force_filter_hz = 30.0;  ///< eq. 12 estimate low-pass cut-off
  ContactQp::Settings qp;
};

/// One operational-space task on a frame with a selection of its 6 axes
/// [x y z roll pitch yaw] (world axes).
struct Task {
  int frame = -1;
  int priority = 1;  ///< 0: swing level (highest), 1: base level, 2..3: lower levels
  std::array<bool, 6> mask{true, true, true, true, true, true};
  bool active = true;
  int dim = 6;
  Vec3 p_d = Vec3::Zero();
  Mat3 R_d = Mat3::Identity();
  Vec6 v_d = Vec6::Zero(), a_d = Vec6::Zero();
  Vec6 kp = Vec6::Constant(100.0), kd = Vec6::Constant(20.0);
  // outputs of the last tick (full 6D, world axes)
  Vec6 error = Vec6::Zero(), velocity = Vec6::Zero(), prev_velocity = Vec6::Zero();
  Vec6 acc_des = Vec6::Zero(), force_estimate = Vec6::Zero();
  bool has_prev = false;
  /// A joint-space (posture) task: its axes are `joints` (the first `dim`), its reference
  /// q_d with v_d and a_d in the first `dim` entries; `frame` is unused.
  bool joint_space = false;
  std::array<int, 6> joints{-1, -1, -1, -1, -1, -1};
  Vec6 q_d = Vec6::Zero();
};

class WholeBodyController {
 public:
  WholeBodyController(std::shared_ptr<const RobotModel> model, const ControllerOptions& options);
  WholeBodyController(const WholeBodyController&) = delete;
  WholeBodyController& operator=(const WholeBodyController&) = delete;

  const RobotModel& model() const { return *model_; }
  ControllerOptions& options() { return opt_; }

  // ---- configuration (not real-time; returns false with a reason) ----
  /// Active contact set by point names (any subset of feet and prongs, no duplicates).
  bool set_contacts(const std::vector<std::string>& names, std::string* error);
  /// Contact normal (world, unit) of the i-th active contact.
  bool set_contact_normal(int i, const Vec3& n, std::string* error);
  /// Contact normal (world, unit) of the i-th active contact (0 ≤ i < number of contacts).
  Vec3 contact_normal(int i) const { return normals_.row(i).transpose(); }
  /// Upper bound of the normal force of the i-th active contact [N] (≥ 0; +inf lifts it).
  /// ``set_contacts`` resets every bound to +inf (and every normal to +z).
  bool set_max_normal_force(int i, double f_max, std::string* error);
  /// Friction coefficient of the i-th active contact (> 0; the QP uses min(mu, this); +inf: mu).
  /// ``set_contacts`` resets every one to +inf.
  bool set_contact_mu(int i, double mu, std::string* error);
  /// Tangential force reference of the i-th active contact (world axes) [N], pursued with the
  /// tangential weight (a friction probe). ``set_contacts`` resets every one to 0.
  bool set_contact_force_reference(int i, const Vec3& f, std::string* error);
  /// Adds a task on a frame or contact point; returns its index or -1.
  int add_task(const std::string& frame, const std::array<bool, 6>& mask, int priority, std::string* error);
  bool set_task_active(int i, bool active, std::string* error);
  bool set_task_mask(int i, const std::array<bool, 6>& mask, std::string* error);
  bool set_task_gains(int i, const Vec6& kp, const Vec6& kd, std::string* error);
  /// Reference: position, rotation, twist and acceleration (world axes).
  bool set_task_reference(int i, const Vec3& p, const Mat3& R, const Vec6& v, const Vec6& a, std::string* error);
  /// A joint-space (posture) task on 1-6 actuated joints (indices 0..nj-1); returns its index or -1.
  int add_joint_task(const std::vector<int>& joints, int priority, std::string* error);
  /// Reference of a joint-space task: its joints' positions, velocities and accelerations.
  bool set_joint_task_reference(int i, const Eigen::Ref<const Eigen::VectorXd>& q,
                                const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a,
                                std::string* error);
  bool set_mu(double mu, std::string* error);

  // ---- real-time ----
  /// One tick at (q, v). Never throws, never allocates after warm-up.
  Status compute(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);

  // ---- outputs of the last tick ----
  const BVec<kMaxNv>& tau() const { return tau_; }                ///< nj, saturated
  const BVec<kMaxNv>& tau_m() const { return tau_m_; }            ///< nj
  const BVec<kMaxNv>& tau_c() const { return tau_c_; }            ///< nj
  const BVec<kMaxContactDim>& lambda() const { return lambda_; }  ///< 3k, world axes
  const VecNv& qdd() const { return qdd_; }                       ///< nv, commanded acceleration
  int contact_rank() const { return proj_.rank(); }
  /// Directions of the constrained space no joint drives at the last tick (a trot's two feet: 1).
  int passive_dim() const { return passive_dim_; }
  int num_contacts() const { return k_; }
  const std::vector<int>& contacts() const { return contacts_; }
  const Task& task(int i) const { return tasks_[static_cast<std::size_t>(i)]; }
  int num_tasks() const { return static_cast<int>(tasks_.size()); }
  Status last_status() const { return status_; }
  int qp_iterations() const { return qp_.last_iterations(); }
  bool saturated() const { return saturated_; }
  /// Dense projector of the last tick (tests).
  MatNv projector() const { return proj_.projector(); }
  /// J_s M_c⁻¹ P N_s of the last tick (hierarchy test; zero when the swing task is well conditioned).
  BMat<kMaxTaskDim, kMaxNv> hierarchy_residual() const;
  /// M_c⁻¹ P = W (Wᵀ M W)⁻¹ Wᵀ of the last tick (formed on demand; tests and tools).
  MatNv constrained_inverse_inertia() const;

 private:
  bool check_index(int i, std::string* error) const;
  Status check_inputs(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v) const;
  // The stages of compute(), in order (each one's equation is at its definition in controller.cpp).
  /// 1. M, h, J_c and J̇_c v (rolling spheres: J_c = J_lin + r [n]× J_ang).
  void contact_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);
  /// 2.–3. W, Y = L⁻¹ Wᵀ (A = M_c⁻¹ P = Yᵀ Y) and q̈₀ = s − A (h + M s), J_c s = −J̇_c v.
  void constrained_dynamics();
  /// 3b. G = Wᵀ B, whether G Gᵀ is invertible, the passive directions and Yh = (I − Ê Êᵀ) Y.
  void actuated_subspace();
  /// 4a. Task errors and ẍ_des = ẍ_d − K_d ė − K_p e.
  void evaluate_tasks(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);
  /// 4b. J and ẍ_des − J q̈₀ − J̇ v, level by level; false when a level overflows.
  bool stack_tasks();
  /// 4c. The strict hierarchy in task space: F_k, c = Σ C_k F_k and y = A Jᵀ c.
  void task_hierarchy();
  void top_level();         ///< F_0 = Λ_0 (ẍ_des,0 − J_0 q̈₀ − J̇_0 v), Λ_0 = (J_0 A J_0ᵀ)⁻¹
  void lower_level(int l);  ///< prioritized: F_k = Λ_k (ẍ_des,k − J_k (q̈₀ + y) − J̇_k v), Λ_k = (J_k Ā_k J_kᵀ)⁻¹
  /// 4d. τ_m = (P B)⁺ P Γ = (Wᵀ B)⁺ Wᵀ M y   (eq. 9).
  void motor_torque();
  /// 5. q̈ = q̈₀ + A B τ_m and the contact QP for λ*, τ_c* (eqs. 6–7); the relaxed QP where it fails.
  void solve_contact_qp();
  void solve_relaxed_qp();
  /// 6. τ = τ_m + τ_c* (eq. 8), saturated at the effort limits.
  void saturate_torque();
  /// 7. F̂ = Λ_s (ẍ_s − ẍ_des,s) at the swing level (eq. 12), low-pass filtered.
  void update_force_estimates();
  bool chain_filter(MatTask& S) const;

  std::shared_ptr<const RobotModel> model_;
  std::shared_ptr<KinematicsData> kin_;
  ControllerOptions opt_;
  int nv_, nj_;
  /// How far inside the effort limits the contact QPs plan [N m] (see the constructor).
  static constexpr double kPlanMargin = 1e-4;
  BVec<kMaxNv> tau_max_;
  BVec<kMaxNv> tau_plan_max_;  // what the QPs plan within: tau_max_ − kPlanMargin

  std::vector<int> contacts_;  // point indices
  int k_ = 0;
  BMat<kMaxContacts, 3> normals_;
  std::vector<Task> tasks_;

  // workspace
  BMat<kMaxContactDim, kMaxNv> Jc_;
  BVec<kMaxContactDim> dJc_v_;
  ContactProjection proj_;
  MatNv M_, A_, Y_, Yh_;  // Y = L⁻¹ Wᵀ; Yh: its rows the joints can drive (the hierarchy's)
  int passive_dim_ = 0;   // directions of the constrained space no joint drives
  VecNv h_, Pdot_v_, qdd0_, qdd_, r0_, tmp_;
  BMat<kMaxNv, kMaxNv> WtMW_;
  Eigen::LLT<BMat<kMaxNv, kMaxNv>> wtmw_llt_;
  std::vector<BMat<6, kMaxNv>> J_task_;
  std::vector<Vec6> drift_task_;
  BMat<kMaxTaskDim, kMaxNv> Js_;
  BMat<kMaxStackDim, kMaxNv> Jall_;
  BVec<kMaxStackDim> xdd_all_, c_;
  BMat<kMaxNv, kMaxStackDim> YJt_;
  BMat<kMaxStackDim, kMaxStackDim> Gram_;
  std::array<BMat<kMaxStackDim, kMaxTaskDim>, kMaxLevels> Cs_, CLs_;
  BMat<kMaxTaskDim, kMaxTaskDim> CtG_;
  int n_levels_ = 0;
  std::array<int, kMaxLevels> level_off_{}, level_dim_{}, level_id_{};
  VecNv y_, ym_;
  BVec<kMaxTaskDim> xdd_b_, Fb_;
  MatTask Phi_, Lambda_s_, Lambda_b_;
  DampedInverse inv_b_, inv_u_;
  MatTask S_, Lambda_u_;     // chain filter of the swing level, its unfiltered Λ (physical)
  MatTask Lambda_h_;         // ... its unfiltered Λ in the hierarchy (Λ_u unless underactuated)
  BVec<kMaxTaskDim> xdd_s_;  // the swing level's ẍ still to produce (for eq. 12)
  int ds_ = 0, swing_level_ = 0;
  BMat<kMaxNv, kMaxNv> G_;  // Wᵀ B (m × nj)
  Eigen::CompleteOrthogonalDecomposition<BMat<kMaxNv, kMaxNv>> g_cod_;
  BMat<kMaxNv, kMaxNv> GGt_;
  Eigen::LLT<BMat<kMaxNv, kMaxNv>> ggt_llt_;
  Eigen::SelfAdjointEigenSolver<BMat<kMaxNv, kMaxNv>> ggt_eig_;
  BMat<kMaxNv, kMaxNv> E_passive_;  // Ê (m × p)
  Eigen::HouseholderQR<BMat<kMaxNv, kMaxNv>> passive_qr_;
  BMat<kMaxNv, kMaxTaskDim> YJs_;
  VecNv wt_gamma_;
  BVec<kMaxNv> tau_m_, tau_c_, tau_;
  BVec<kMaxContactDim> lambda_;
  BMat<kMaxNv, kMaxNv> E_tau_;
  BMat<kMaxNv, kMaxContactDim> E_lambda_, U_;
  VecNv e_;
  ContactQp qp_;
  Status status_ = Status::kNotReady;
  bool saturated_ = false;
  bool contacts_changed_ = true;
  bool full_rank_ = false;  // actuated_subspace(): G Gᵀ invertible (ggt_llt_ holds its factor)
  bool reduced_ = false;    // actuated_subspace(): the hierarchy runs on Yh_, not Y_
};

}  // namespace pronghorn
