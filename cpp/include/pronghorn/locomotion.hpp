// LocomotionCore: the per-tick path of the locomotion planner, the C++ twin of
// pronghorn.planning.locomotion (whose docstrings are the specification; the
// Python GaitScheduler, ContactDetector, swing_profile and _closest_in_triangle
// are the oracles of the pieces here).
//
// A tick is three calls, with the planner's event handling (footholds, terrain,
// contact normals: rare, in Python) between them:
//   begin(q, v, dt)  clock (held while a foot is late or the CoM is not yet inside the
//                    next support triangle), schedule, gait switch, kinematics, CoM
//                    offset; returns the legs the schedule lifts off now;
//   start_swing()    once per lifted leg, with the foothold the planner chose;
//   track(dt)        contact detection and the swing (or reaching-down) reference of
//                    every foot in the air; returns the legs that touched down;
//   finish(dt)       normal-force ramps and the base reference.
// Nothing here allocates after construction.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <memory>

#include "pronghorn/controller.hpp"

namespace pronghorn {

constexpr int kLegs = 4;  // LF, LH, RF, RH

enum class GaitKind : std::int32_t { kStand = 0, kStaticWalk = 1, kTrot = 2 };

struct GaitSpec {
  GaitKind kind = GaitKind::kStand;
  double period = 1.0;
  double duty = 1.0;
  std::array<double, kLegs> offsets{};
  double step_height = 0.0;
  double swing_time() const { return (1.0 - duty) * period; }
};

struct FootPhase {
  bool stance = true;
  double swing_phase = 0.0;      ///< progress of the swing in [0, 1) (0 in stance)
  double time_to_liftoff = 0.0;  ///< [s]; +inf for a stand
};

/// Schedule of every foot at time t of a gait whose cycle started at t0.
std::array<FootPhase, kLegs> gait_phases(const GaitSpec& g, double t0, double t);

struct SwingSample {
  Vec3 pos, vel, acc;
};

/// Min-jerk swing from p0 to p1 with a 64 s³(1 − s)³ apex bump (see the Python swing_profile).
SwingSample swing_profile(const Vec3& p0, const Vec3& p1, double height, double s, double duration,
                          double horizontal_end);

/// Closest point to p inside the triangle shrunk by margin; `inside` says whether p already was.
Eigen::Vector2d closest_in_triangle(const Eigen::Vector2d& p, const std::array<Eigen::Vector2d, 3>& tri, double margin,
                                    bool* inside);

enum class ContactState : std::int32_t { kSwing = 0, kStance = 1, kLate = 2, kLost = 3 };

struct DetectorParams {
  double force_on = 30.0, force_off = 10.0, speed_max = 0.3, early_phase = 0.5;
  int off_ticks = 5;
  double clearance_tol = 0.015;
  int confirm_ticks = 1;
  /// confirm_ticks of evidence in a row confirm a touchdown, or within this many ticks for a foot
  /// held up (blocked) at the expected ground's height (at most 32; below confirm_ticks: in a row).
  int confirm_window = 1;
  double arrive_force = 10.0;
  int max_late_ticks = 200;
};

/// Per-foot touchdown state machine (see pronghorn.planning.contact).
class ContactDetector {
 public:
  explicit ContactDetector(const DetectorParams& p = DetectorParams());
  /// One tick of one foot. Non-finite force or speed count as no contact evidence.
  ContactState update(int foot, bool scheduled_stance, double swing_phase, double force_n, double speed,
                      bool has_clearance, double clearance, bool blocked);
  ContactState state(int foot) const { return state_[static_cast<std::size_t>(foot)]; }
  /// A stance foot's foothold gave way: it is late again (reaching for the ground), and its next
  /// touchdown needs fresh evidence.
  void lose(int foot);
  const DetectorParams& params() const { return p_; }
  int max_late_ticks = 200;

 private:
  DetectorParams p_;
  std::array<ContactState, kLegs> state_;
  std::array<int, kLegs> low_{}, late_{}, run_{};  ///< run_: consecutive ticks of evidence
  std::array<std::uint32_t, kLegs> evidence_{};    ///< the last ticks held at the ground, newest in bit 0
  std::uint32_t window_mask_;                      ///< the confirm window's bits
};

/// The tunable parameters the per-tick path reads (see the Python LocomotionParams).
struct LocomotionCoreParams {
  double base_height = 0.50, shift_omega = 4.0, margin = 0.04, liftoff_margin = 0.03;
  double load_ramp_max = 0.15, reach_speed = 0.15, reach_depth = 0.08, block_depth = 0.015;
  double late_wait_s = 0.5, late_wait_trot_s = 0.2, horizontal_end = 0.85, settle_s = 0.08;
  double drop_depth = 0.015;      ///< a static walk's stance foot this far into its ground lost it [m]
  double reach_speed_trot = 0.5;  ///< a trot's late foot reaches down this fast [m/s]
  double lean_speed = 0.1;        ///< the base moves to its height on steep ground this fast [m/s]
};

/// What the core drives: frames of the feet and their tasks in the controller.
struct LocomotionSetup {
  std::array<int, kLegs> foot_frames{};  ///< Pinocchio frame ids of the foot sphere centres
  std::array<int, kLegs> foot_tasks{};   ///< swing-level 3D tasks, one per foot
  std::array<double, kLegs> radius{};    ///< foot sphere radii [m] (clearance of the centre)
  int base_task = -1, base_rot_task = -1;
  double weight = 0.0;  ///< m g [N], the scale of the load ramps
};

class LocomotionCore {
 public:
  /// `ctrl` must outlive the core; anchors are the initial foot centres (world).
  LocomotionCore(std::shared_ptr<const RobotModel> model, WholeBodyController* ctrl, const LocomotionSetup& setup,
                 const DetectorParams& detector, const std::array<Vec3, kLegs>& anchors, double yaw,
                 const Eigen::Vector2d& base_xy);

  // ---- configuration (between ticks) ----
  LocomotionCoreParams params;
  /// The gait in effect and the time its cycle started (schedule clock).
  void set_gait(const GaitSpec& g, double t0);
  /// A gait change applied at the next all-feet-down instant (replaces an earlier request).
  void request_gait(const GaitSpec& g);
  void clear_request() { has_pending_ = false; }
  void set_command(const Vec3& cmd) { cmd_ = cmd; }
  /// Terrain plane (normal, offset: n·p = offset) and the normal used for the feet and the base.
  /// With set_terrain_glide(true), the base's tilt and height glide to a new estimate (critically
  /// damped at shift_omega) from where they were, their rates and the plane's gradient fed
  /// forward; after construction or reanchor, the first call sets them at once.
  void set_terrain(const Vec3& plane_normal, double plane_offset, const Vec3& normal);
  void set_terrain_glide(bool on) { glide_ = on; }
  /// The base's height over the terrain as a fraction of params.base_height (lower on steep
  /// ground: planning.steep); the reference moves to it at params.lean_speed.
  void set_height_scale(double target) { height_target_ = target; }
  double height_scale() const { return height_scale_; }
  bool terrain_glide() const { return glide_; }
  /// The controller's contact set was replaced (its normal-force bounds were lifted).
  void contacts_reset() { f_max_sent_.fill(std::numeric_limits<double>::quiet_NaN()); }
  /// Start again from where the robot is: all four feet down at `anchors` (world), heading
  /// `yaw`, the base reference at `base_xy` and at rest, no swing, no pending gait, standing.
  /// For a robot that was moved by other means (a stand-up after torque off).
  void reanchor(const std::array<Vec3, kLegs>& anchors, double yaw, const Eigen::Vector2d& base_xy);

  // ---- the tick ----
  /// Returns the lift-off legs as bits 0–3, bit 4 when a requested gait took effect.
  int begin(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v, double dt);
  void start_swing(int leg, const Vec3& p1);
  /// The swing of `leg` goes on to the foothold `p1` instead (the command changed after its
  /// lift-off): the difference is added over the rest of its horizontal motion as a min-jerk
  /// blend, so the reference stays smooth (position, velocity and acceleration). False, and
  /// nothing changes, when the leg is not in a scheduled swing, less than half of its
  /// horizontal motion's time is left, or it was retargeted already (once per swing).
  bool retarget_swing(int leg, const Vec3& p1);
  /// Returns the touchdown legs as bits 0–3, and as bits 8–11 the stance legs of a static walk
  /// whose foothold gave way (kLostBit << leg): late again, reaching for the ground.
  int track(double dt);
  static constexpr int kLostBit = 1 << 8;
  void finish(double dt);

  // ---- state ----
  const GaitSpec& gait() const { return gait_; }
  double gait_t0() const { return t0_; }
  bool has_pending() const { return has_pending_; }
  double clock() const { return clock_; }
  double yaw() const { return yaw_; }
  bool waiting() const { return waiting_; }
  bool holding() const { return holding_; }
  bool stance(int leg) const { return stance_[static_cast<std::size_t>(leg)]; }
  double t_down(int leg) const { return t_down_[static_cast<std::size_t>(leg)]; }
  const Vec3& anchor(int leg) const { return anchor_[static_cast<std::size_t>(leg)]; }
  Vec3 foot_position(int leg) const;
  const FootPhase& phase(int leg) const { return phases_[static_cast<std::size_t>(leg)]; }
  ContactState contact_state(int leg) const { return detector_.state(leg); }
  /// Contact evidence of the last track(): normal force [N], speed [m/s], clearance [m], blocked.
  struct Evidence {
    double force_n = 0.0, speed = 0.0, clearance = 0.0;
    bool blocked = false;
  };
  const Evidence& evidence(int leg) const { return evidence_[static_cast<std::size_t>(leg)]; }
  /// Feet the state estimator may treat as fixed (stance for settle_s).
  std::array<bool, kLegs> estimator_contacts() const;
  // quantities of the last begin(), for the planner's footholds
  const Vec3& base_position() const { return base_W_; }
  const Vec3& base_velocity_world() const { return v_W_; }
  /// Each foot's contact-point velocity (world) at the last ``begin``: the sphere's lowest point,
  /// v − r ω × n with the terrain normal (what a slip detector reads; rows in leg order).
  const Eigen::Matrix<double, kLegs, 3>& contact_velocities() const { return contact_vel_; }
  const Vec3& command_velocity_world() const { return v_cmd_W_; }
  double tick_yaw() const { return tick_yaw_; }  ///< the yaw before this tick's increment
  const Vec3& command() const { return cmd_; }
  const Eigen::Vector2d& reference_xy() const { return ref_xy_; }
  const Eigen::Vector2d& reference_velocity() const { return ref_vel_; }
  const Eigen::Vector2d& com_offset_xy() const { return com_offset_xy_; }

 private:
  double ramp_time() const;
  bool hold_for_balance(const Eigen::Ref<const Eigen::VectorXd>& q, double dt) const;
  Mat3 yaw_rotation(double yaw) const;
  void apply_force_limits(double tc);
  void lose_foothold(int leg);
  void base_reference(double dt);
  /// The base origin's height the terrain estimate asks for above the point xy (world z) [m].
  double terrain_base_z(const Eigen::Vector2d& xy) const;

  std::shared_ptr<const RobotModel> model_;
  std::shared_ptr<KinematicsData> data_;
  WholeBodyController* ctrl_;
  LocomotionSetup setup_;
  ContactDetector detector_;
  GaitSpec gait_, pending_;
  double t0_ = 0.0;
  bool has_pending_ = false;
  Vec3 cmd_ = Vec3::Zero();
  Vec3 plane_n_ = Vec3::UnitZ(), normal_ = Vec3::UnitZ();
  double plane_offset_ = 0.0;
  // the base reference's glide to a new terrain estimate (base_reference): its normal and the
  // normal's rate; its height over the estimate's, and that offset's rate
  Vec3 glide_n_ = Vec3::UnitZ(), glide_nd_ = Vec3::Zero();
  double glide_dz_ = 0.0, glide_dzd_ = 0.0;
  bool terrain_snap_ = true, glide_ = false;
  double height_scale_ = 1.0, height_target_ = 1.0;  // the base's height over base_height, and its target

  double clock_ = 0.0, yaw_ = 0.0, tick_yaw_ = 0.0;
  bool waiting_ = false, holding_ = false, has_phases_ = false;
  long ticks_ = 0;
  std::array<FootPhase, kLegs> phases_{};
  std::array<bool, kLegs> stance_{}, sched_stance_{}, lifted_{}, has_reach_{};
  std::array<double, kLegs> t_down_{}, late_time_{}, f_max_sent_{};
  std::array<double, kLegs> load_ramp_{};  ///< the loading ramp each foot's touchdown began [s] (0: none)
  std::array<Vec3, kLegs> anchor_{}, p0_{}, p1_{}, reach_ref_{};
  std::array<Vec3, kLegs> retarget_{};       ///< a retargeted swing's added displacement [m]
  std::array<double, kLegs> retarget_s0_{};  ///< the swing phase it was added at
  std::array<Vec3, kLegs> rest_{};           ///< where each stance foot came to rest after settle_s
  std::array<double, kLegs> stance_time_{};  ///< how long each foot has stood [s] (the clock may stop)
  std::array<Evidence, kLegs> evidence_{};
  std::array<double, kLegs> swing_T_{};
  Vec3 base_W_ = Vec3::Zero(), v_W_ = Vec3::Zero(), v_cmd_W_ = Vec3::Zero(), c_B_ = Vec3::Zero();
  Eigen::Matrix<double, kLegs, 3> contact_vel_ = Eigen::Matrix<double, kLegs, 3>::Zero();
  Eigen::Vector2d com_offset_xy_ = Eigen::Vector2d::Zero(), ref_xy_, ref_vel_ = Eigen::Vector2d::Zero(), path_xy_;
  Eigen::Vector2d stop_dir_ = Eigen::Vector2d::Zero();  // the last commanded direction of motion
};

}  // namespace pronghorn
