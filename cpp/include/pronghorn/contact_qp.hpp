// Constrained-space QP (paper eqs. 6–7), solved with proxsuite (dense).
//
// Given q̈ from the constraint-free law (fixed: P B τ_c = 0 means τ_c cannot
// change it), the full dynamics M q̈ + h = B (τ_m + τ_c) + J_cᵀ λ split into
// their 6 base rows, which constrain λ, and their joint rows, which give τ_c:
//
//   r₀ = M q̈ + h − B τ_m,   τ_c(λ) = r₀,j − J_c,jᵀ λ,
//   min_λ ½‖τ_c(λ)‖² + ½ε‖λ‖²
//   s.t. J_c,bᵀ λ = r₀,b                                   (eq. 6, base rows)
//        τ_min ≤ τ_m + τ_c(λ) ≤ τ_max                      (torque limits)
//        nᵢᵀλᵢ ≥ f_min, |t_{1,2}ᵀλᵢ| ≤ μ/√2 · nᵢᵀλᵢ          (4-edge pyramid)
//
// This is the paper's QP with the equality (eq. 6 with P B τ_c = 0)
// eliminated exactly: r₀ lies in range(J_cᵀ) because P r₀ = 0, so the base rows
// are always consistent and every solution closes the full dynamics.
//
// When it fails (infeasible or iteration cap), a relaxed problem is solved:
// variables [τ_c; λ], q̈ = q̈_m + M_c⁻¹ P B τ_c, the constrained-space rows
// Uᵀ(M q̈ + h − B τ − J_cᵀλ) = 0 kept, P B τ_c = 0 moved into the cost with a
// large weight, torque limits kept hard, and the pyramids (f_min = 0) softened by one slack
// per contact under an exact (L1) penalty: tracking yields to physics first, and the
// problem is always feasible, so a relaxed solution exists on every tick (the status
// says QP_RELAXED and the safety layer decides).
#pragma once

#include <algorithm>
#include <array>
#include <memory>
#include <vector>

#include "pronghorn/types.hpp"

namespace pronghorn {

struct QpProblemBuffers;  // proxsuite objects and their inputs for one contact count

/// Outcome of one solve.
enum class QpOutcome { kSolved, kFailed };

class ContactQp {
 public:
  /// Preallocates problems for 1..max_contacts contacts and nj joints.
  ContactQp(int nj, int max_contacts);
  ~ContactQp();
  ContactQp(const ContactQp&) = delete;
  ContactQp& operator=(const ContactQp&) = delete;

  /// Forget warm starts (call when the contact set changes).
  void reset();

  struct Settings {
    static std::array<double, kMaxContacts> filled(double value) {
      std::array<double, kMaxContacts> a{};
      a.fill(value);
      return a;
    }
    static std::array<Vec3, kMaxContacts> zeros3() {
      std::array<Vec3, kMaxContacts> a{};
      for (auto& v : a) v.setZero();
      return a;
    }
    double mu = 0.6;
    /// The friction coefficient of contact c: min(mu, contact_mu[c]).
    double mu_of(int c) const { return std::min(mu, contact_mu[static_cast<std::size_t>(c)]); }
    double f_min = 0.0;
    double eps_lambda = 1e-6;
    /// Weight of ½ w Σ‖(I − n nᵀ) λ_c‖², the tangential part of each contact force, in the cost
    /// [N·m²/N²]. ½‖τ_c‖² alone puts internal forces on the pyramid's edges, where a foot creeps
    /// on soft ground (measured in MuJoCo: 0.64 of μ 0.8 slid at 0.16 m/s); this keeps them
    /// nearer the normal at little cost in torque.
    double tangential_weight = 0.0;
    /// Each active contact's own friction coefficient; the pyramid uses min(mu, contact_mu[c])
    /// (``mu`` is the bound over all contacts: the operator's, an estimator lowers it per foot).
    std::array<double, kMaxContacts> contact_mu = filled(1e20);
    /// Each active contact's tangential force reference (world axes) [N]: the tangential cost is
    /// ½ w Σ‖(I − n nᵀ)(λ_c − f_ref,c)‖² (0 by default; a friction probe asks for a sideways load).
    std::array<Vec3, kMaxContacts> f_ref = zeros3();
    double relax_weight = 1e4;
    /// Relaxed QP: the friction slacks' cost slack_penalty Σσ + ½ slack_weight Σσ² [N⁻¹, N⁻²].
    /// An exact (L1) penalty: above the friction rows' multipliers it keeps σ = 0 wherever the
    /// pyramids can hold, and elsewhere violates them as little as the dynamics allow before
    /// any tracking cost is weighed. It replaced a quadratic weight of 1e6 alone (cond(H)
    /// ~1e12), on which proxsuite stalled at 0.1-3 N primal residuals: 57 of 106 relaxed QPs
    /// from an operator-driven course failed cold at 200 iterations, and a 4000-iteration
    /// retry took up to 37 s; with these weights 105 of those 106 solve in ≤ 50 iterations
    /// (≤ 1.6 ms), 77 within 0.1 % of the least total slack (a linear program's, scipy HiGHS).
    double slack_penalty = 1e7;
    double slack_weight = 1e2;
    /// Upper bound of each active contact's normal force [N] (hard QP only; the relaxed QP
    /// ignores it). The locomotion planner ramps it to load a foot gradually after touchdown
    /// and to unload it before lift-off, so the forces do not jump when the contact set changes.
    std::array<double, kMaxContacts> f_max = filled(1e20);
    double eps_abs = 1e-7;
    int max_iter = 200;
  };

  /// Hard QP. Jc: 3k × nv, normals: k × 3 (unit), r0: nv, tau_m: nj.
  /// On success writes lambda (3k) and tau_c (nj).
  /// `leg_cols` (optional): each contact's own three joints (feet on separate legs). Then
  /// J_c,j J_c,jᵀ is block-diagonal and the equality-constrained minimiser is computed with
  /// 3 × 3 blocks; when it satisfies every inequality it is the solution, else the dense path runs.
  QpOutcome solve_hard(int k, const BMat<kMaxContactDim, kMaxNv>& Jc, const BMat<kMaxContacts, 3>& normals,
                       const VecNv& r0, const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max, const Settings& s,
                       BVec<kMaxContactDim>& lambda, BVec<kMaxNv>& tau_c, const int (*leg_cols)[3] = nullptr);

  /// Relaxed QP. E_tau = Uᵀ(M A B − B) (r × nj), E_lambda = −Uᵀ J_cᵀ (r × 3k),
  /// e = −Uᵀ r0 (r), G = Wᵀ B (m × nj). `free_joint` (nj; optional): the joints no contact
  /// moves (a swing leg's): their τ_c is fixed at the saturation τ_m needs (0 inside the limits).
  QpOutcome solve_relaxed(int k, int r, const BMat<kMaxNv, kMaxNv>& E_tau, const BMat<kMaxNv, kMaxContactDim>& E_lambda,
                          const VecNv& e, const BMat<kMaxNv, kMaxNv>& G, const BMat<kMaxContacts, 3>& normals,
                          const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max, const Settings& s,
                          BVec<kMaxContactDim>& lambda, BVec<kMaxNv>& tau_c, const bool* free_joint = nullptr);

  /// The block-diagonal equality-constrained minimiser (feet on separate legs); true when it
  /// satisfies the pyramids and the torque limits, i.e. when it is the hard QP's solution.
  bool structured_equality(int k, const BMat<kMaxContactDim, kMaxNv>& Jc, const BMat<kMaxContacts, 3>& normals,
                           const VecNv& r0, const BVec<kMaxNv>& tau_m, const BVec<kMaxNv>& tau_max, const Settings& s,
                           const int (*leg_cols)[3], BVec<kMaxContactDim>& lambda, BVec<kMaxNv>& tau_c);

  /// Iterations of the last solve.
  int last_iterations() const { return last_iter_; }

 private:
  int nj_;
  std::vector<std::unique_ptr<QpProblemBuffers>> hard_, relaxed_;
  int last_iter_ = 0;
};

/// Two unit tangents orthogonal to n: on a slope (n over ~3° from vertical) at 45° to its gradient,
/// else t1 in the plane of n and world x (world y for a normal near x).
void contact_tangents(const Vec3& n, Vec3& t1, Vec3& t2);

}  // namespace pronghorn
