// The locomotion planner's per-tick path (Eigen only). Each function mirrors the
// Python function named in its comment; the tests compare them one to one.
#include "pronghorn/locomotion.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <bitset>
#include <cmath>
#include <limits>

namespace pronghorn {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

/// Python's float modulo by 1 (result in [0, 1], the sign of the divisor).
double mod1(double x) {
  double r = std::fmod(x, 1.0);
  if (r < 0.0) r += 1.0;
  return r;
}

struct MinJerk {
  double m, dm, ddm;
};

MinJerk min_jerk(double s) {
  const double s2 = s * s, s3 = s2 * s;
  return {10 * s3 - 15 * s3 * s + 6 * s3 * s2, 30 * s2 - 60 * s3 + 30 * s3 * s, 60 * s - 180 * s2 + 120 * s3};
}

}  // namespace

// ---------------------------------------------------------------- gait.GaitScheduler.phases
std::array<FootPhase, kLegs> gait_phases(const GaitSpec& g, double t0, double t) {
  std::array<FootPhase, kLegs> out{};
  if (g.kind == GaitKind::kStand || g.duty >= 1.0) {
    for (auto& p : out) p = {true, 0.0, kInf};
    return out;
  }
  const double cycle = mod1((t - t0) / g.period);
  const double swing = 1.0 - g.duty;
  for (int i = 0; i < kLegs; ++i) {
    const double x = mod1(cycle - g.offsets[static_cast<std::size_t>(i)]);  // since lift-off, in cycles
    if (x < swing)
      out[static_cast<std::size_t>(i)] = {false, x / swing, (1.0 - x) * g.period};
    else
      out[static_cast<std::size_t>(i)] = {true, 0.0, (1.0 - x) * g.period};
  }
  return out;
}

// ---------------------------------------------------------------- gait.swing_profile
SwingSample swing_profile(const Vec3& p0, const Vec3& p1, double height, double s, double duration,
                          double horizontal_end) {
  s = std::min(std::max(s, 0.0), 1.0);
  const MinJerk v = min_jerk(s);
  MinJerk h = min_jerk(std::min(s / horizontal_end, 1.0));
  h.dm /= horizontal_end;
  h.ddm /= horizontal_end * horizontal_end;
  const double u = s * (1 - s), r = 1 - s;
  const double b = 64 * u * u * u;
  const double db = 192 * u * u * (1 - 2 * s);
  const double ddb = 64 * (6 * s * r * r * r - 18 * s * s * r * r + 6 * s * s * s * r);
  const Vec3 d = p1 - p0;
  const double T = duration, T2 = duration * duration;
  SwingSample out;
  out.pos << p0.x() + h.m * d.x(), p0.y() + h.m * d.y(), p0.z() + v.m * d.z() + b * height;
  out.vel << h.dm * d.x() / T, h.dm * d.y() / T, (v.dm * d.z() + db * height) / T;
  out.acc << h.ddm * d.x() / T2, h.ddm * d.y() / T2, (v.ddm * d.z() + ddb * height) / T2;
  return out;
}

// ---------------------------------------------------------------- support-triangle clamp
// Shrinking: every edge moves inward by the margin when the triangle is scaled about its
// incentre by (r − margin)/r, r the in-radius (the incentre is r away from all edges).
Eigen::Vector2d closest_in_triangle(const Eigen::Vector2d& p, const std::array<Eigen::Vector2d, 3>& tri, double margin,
                                    bool* inside) {
  const Eigen::Vector2d &a = tri[0], &b = tri[1], &c = tri[2];
  const double la = (b - c).norm(), lb = (c - a).norm(), lc = (a - b).norm();
  const double per = la + lb + lc;
  const Eigen::Vector2d inc = (la * a + lb * b + lc * c) / per;  // incentre
  const double area2 = std::abs((b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x()));
  const double r_in = area2 / per;
  const double k = std::max(r_in - margin, 0.0) / r_in;
  std::array<Eigen::Vector2d, 3> t;
  for (int i = 0; i < 3; ++i) t[static_cast<std::size_t>(i)] = inc + k * (tri[static_cast<std::size_t>(i)] - inc);
  bool all_pos = true, all_neg = true;
  for (int i = 0; i < 3; ++i) {
    const auto& t0 = t[static_cast<std::size_t>(i)];
    const auto& t1 = t[static_cast<std::size_t>((i + 1) % 3)];
    const double sgn = (t1.x() - t0.x()) * (p.y() - t0.y()) - (t1.y() - t0.y()) * (p.x() - t0.x());
    all_pos = all_pos && sgn >= 0;
    all_neg = all_neg && sgn <= 0;
  }
  if (all_pos || all_neg) {
    *inside = true;
    return p;
  }
  *inside = false;
  Eigen::Vector2d best = inc;
  double best_d = kInf;
  for (int i = 0; i < 3; ++i) {
    const auto& t0 = t[static_cast<std::size_t>(i)];
    const Eigen::Vector2d e = t[static_cast<std::size_t>((i + 1) % 3)] - t0;
    const double u = std::min(std::max((p - t0).dot(e) / std::max(e.squaredNorm(), 1e-24), 0.0), 1.0);
    const Eigen::Vector2d q = t0 + u * e;
    const double d = (p - q).norm();
    if (d < best_d) {
      best = q;
      best_d = d;
    }
  }
  return best;
}

// ---------------------------------------------------------------- contact.ContactDetector
ContactDetector::ContactDetector(const DetectorParams& p) : max_late_ticks(p.max_late_ticks), p_(p) {
  state_.fill(ContactState::kStance);
  const int window = std::min(std::max(p_.confirm_window, p_.confirm_ticks), 32);
  window_mask_ = window >= 32 ? ~std::uint32_t{0} : ((std::uint32_t{1} << window) - 1U);
}

ContactState ContactDetector::update(int foot, bool scheduled_stance, double swing_phase, double force_n, double speed,
                                     bool has_clearance, double clearance, bool blocked) {
  const auto i = static_cast<std::size_t>(foot);
  if (!std::isfinite(force_n)) force_n = 0.0;
  if (!std::isfinite(speed)) speed = kInf;
  const bool slow = speed <= p_.speed_max;
  const bool touching = (force_n >= p_.force_on || blocked) && slow;
  const bool arrived = has_clearance && std::abs(clearance) <= p_.clearance_tol && slow && force_n >= p_.arrive_force;
  ContactState s = state_[i];
  const bool evidence = touching || (arrived && scheduled_stance);
  // consecutive ticks of any evidence, or ticks within the window of a foot held up at the
  // expected ground's height (blocked there: kinematic evidence, whose force flickers as it slides)
  const bool held_at_ground = blocked && slow && has_clearance && std::abs(clearance) <= p_.clearance_tol;
  evidence_[i] = ((evidence_[i] << 1U) | (held_at_ground ? 1U : 0U)) & window_mask_;
  run_[i] = evidence ? run_[i] + 1 : 0;
  const bool confirmed =
      run_[i] >= p_.confirm_ticks || static_cast<int>(std::bitset<32>(evidence_[i]).count()) >= p_.confirm_ticks;
  if (s == ContactState::kStance || s == ContactState::kLost) {
    if (!scheduled_stance) {
      s = ContactState::kSwing;
      evidence_[i] = 0;  // a swing's evidence is its own
      run_[i] = 0;
    } else if (force_n < p_.force_off) {
      if (++low_[i] >= p_.off_ticks) s = ContactState::kLost;
    } else {
      low_[i] = 0;
      s = ContactState::kStance;
    }
  } else if (s == ContactState::kSwing) {
    if (touching && confirmed && swing_phase >= p_.early_phase) {
      s = ContactState::kStance;  // early touchdown
    } else if (scheduled_stance) {
      s = confirmed ? ContactState::kStance : ContactState::kLate;
      late_[i] = 0;
    }
  } else {  // late
    ++late_[i];
    if (confirmed || late_[i] >= max_late_ticks)
      s = ContactState::kStance;
    else if (!scheduled_stance)
      s = ContactState::kSwing;
  }
  if (s == ContactState::kStance && state_[i] != ContactState::kStance) low_[i] = 0;
  state_[i] = s;
  return s;
}

void ContactDetector::lose(int foot) {
  const auto i = static_cast<std::size_t>(foot);
  state_[i] = ContactState::kLate;
  late_[i] = low_[i] = run_[i] = 0;
  evidence_[i] = 0;
}

// ---------------------------------------------------------------- locomotion.LocomotionPlanner
LocomotionCore::LocomotionCore(std::shared_ptr<const RobotModel> model, WholeBodyController* ctrl,
                               const LocomotionSetup& setup, const DetectorParams& detector,
                               const std::array<Vec3, kLegs>& anchors, double yaw, const Eigen::Vector2d& base_xy)
    : model_(std::move(model)), data_(model_->make_data()), ctrl_(ctrl), setup_(setup), detector_(detector) {
  swing_T_.fill(0.0);
  reanchor(anchors, yaw, base_xy);
}

void LocomotionCore::reanchor(const std::array<Vec3, kLegs>& anchors, double yaw, const Eigen::Vector2d& base_xy) {
  std::string err;
  for (std::size_t i = 0; i < kLegs; ++i) ctrl_->set_task_active(setup_.foot_tasks[i], false, &err);
  stance_.fill(true);
  sched_stance_.fill(true);
  lifted_.fill(false);
  has_reach_.fill(false);
  t_down_.fill(-kInf);  // loaded: no ramp, and the estimator may trust every foot
  load_ramp_.fill(0.0);
  late_time_.fill(0.0);
  stance_time_.fill(0.0);  // they come to rest where they stand
  rest_ = anchors;
  anchor_ = p0_ = p1_ = anchors;
  for (auto& d : retarget_) d.setZero();
  detector_ = ContactDetector(detector_.params());
  gait_ = GaitSpec{};  // stand
  t0_ = clock_;
  has_pending_ = has_phases_ = false;
  waiting_ = holding_ = false;
  yaw_ = tick_yaw_ = yaw;
  cmd_.setZero();
  v_cmd_W_.setZero();
  ref_xy_ = path_xy_ = base_xy;
  ref_vel_.setZero();
  stop_dir_.setZero();
  terrain_snap_ = true;  // the planner's next set_terrain is where the robot stands
  contacts_reset();
}

void LocomotionCore::set_gait(const GaitSpec& g, double t0) {
  gait_ = g;
  t0_ = t0;
}

void LocomotionCore::request_gait(const GaitSpec& g) {
  pending_ = g;
  has_pending_ = true;
}

void LocomotionCore::set_terrain(const Vec3& plane_normal, double plane_offset, const Vec3& normal) {
  const double before = terrain_base_z(ref_xy_);
  plane_n_ = plane_normal;
  plane_offset_ = plane_offset;
  normal_ = normal;
  if (terrain_snap_ || !glide_) {
    glide_n_ = normal;
    glide_nd_.setZero();
    glide_dz_ = glide_dzd_ = 0.0;
    terrain_snap_ = false;
  } else {
    glide_dz_ += before - terrain_base_z(ref_xy_);  // the height glides from where it was
  }
}

double LocomotionCore::terrain_base_z(const Eigen::Vector2d& xy) const {
  const double ground = (plane_offset_ - plane_n_.x() * xy.x() - plane_n_.y() * xy.y()) / plane_n_.z();
  return ground + height_scale_ * params.base_height / normal_.z();
}

Vec3 LocomotionCore::foot_position(int leg) const {
  Vec3 p;
  Mat3 R;
  model_->frame_pose(setup_.foot_frames[static_cast<std::size_t>(leg)], *data_, p, R);
  return p;
}

std::array<bool, kLegs> LocomotionCore::estimator_contacts() const {
  std::array<bool, kLegs> out{};
  for (std::size_t i = 0; i < kLegs; ++i) out[i] = stance_[i] && clock_ - t_down_[i] >= params.settle_s;
  return out;
}

Mat3 LocomotionCore::yaw_rotation(double yaw) const {
  const double c = std::cos(yaw), s = std::sin(yaw);
  Mat3 R;
  R << c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0;
  return R;
}

// Loading/unloading ramp of a foot [s]: 40 % of a static walk's four-feet phase, at most
// load_ramp_max. A trot's four-feet phase is ~25 ms: ramps there cost more than they give
// (measured: 1 QP failure and 623 relaxed ticks with, 0 and 456 without).
double LocomotionCore::ramp_time() const {
  if (gait_.kind != GaitKind::kStaticWalk) return 0.0;
  const double overlap = gait_.period / 4.0 - gait_.swing_time();
  return std::min(params.load_ramp_max, std::max(0.4 * overlap, 0.0));
}

// In a static walk, whether to hold the schedule before a foot starts to unload: a foot
// starts unloading ramp_time() before its lift-off, and may only do so once the estimated
// CoM is inside the triangle of the three other feet with at least liftoff_margin.
// (Measured before this rule: a CoM 2.5 cm inside the edge with the base still accelerating
// put the ZMP on the edge, a stance foot unloaded to 0 N and lifted, and the next
// touchdown slipped by 1.3 m/s.) Uses the schedule and CoM offset of the previous tick.
bool LocomotionCore::hold_for_balance(const Eigen::Ref<const Eigen::VectorXd>& q, double dt) const {
  if (gait_.kind != GaitKind::kStaticWalk || params.liftoff_margin <= 0.0) return false;
  const double lead = ramp_time() + dt;
  const auto phases = has_phases_ ? phases_ : gait_phases(gait_, t0_, clock_);
  const Eigen::Vector2d com = q.head<2>() + com_offset_xy_;
  for (int leg = 0; leg < kLegs; ++leg) {
    const auto i = static_cast<std::size_t>(leg);
    if (!(stance_[i] && sched_stance_[i])) continue;
    const double ttl = phases[i].time_to_liftoff;
    if (!(lead - dt <= ttl && ttl < lead)) continue;  // it does not start unloading within the next tick
    std::array<Eigen::Vector2d, 3> tri;
    int n = 0;
    for (std::size_t o = 0; o < kLegs; ++o)
      if (o != i && stance_[o]) {
        if (n < 3) tri[static_cast<std::size_t>(n)] = anchor_[o].head<2>();
        ++n;
      }
    if (n != 3) return true;  // a foot is still in the air: wait
    bool inside = false;
    const Eigen::Vector2d c = closest_in_triangle(com, tri, params.liftoff_margin, &inside);
    if ((c - com).norm() > 1e-9) return true;
  }
  return false;
}

int LocomotionCore::begin(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                          double dt) {
  const double late_s = gait_.kind != GaitKind::kTrot ? params.late_wait_s : params.late_wait_trot_s;
  detector_.max_late_ticks = std::max(1, static_cast<int>(std::lround(late_s / dt)));
  waiting_ = false;
  for (int leg = 0; leg < kLegs; ++leg) waiting_ = waiting_ || detector_.state(leg) == ContactState::kLate;
  holding_ = !waiting_ && hold_for_balance(q, dt);
  if (!(waiting_ || holding_)) clock_ += dt;
  int events = 0;
  if (has_pending_) {  // GaitScheduler.update: switch when every foot is down
    const auto now = gait_phases(gait_, t0_, clock_);
    bool all_down = true;
    for (const auto& p : now) all_down = all_down && p.stance;
    if (all_down) {
      t0_ = clock_;
      if (gait_.kind == GaitKind::kStaticWalk && pending_.kind == GaitKind::kStaticWalk) {
        // One static walk for another (a slower one on a steep ramp) goes on where it was: the
        // leg due to lift next still does, as far through its slot's time for the base shift. A
        // new cycle from its start had a hind leg swing again two slots after its last swing, and
        // the one it skipped took a 34-cm stride and slid (measured, 25° ramp).
        std::size_t next = 0;
        for (std::size_t i = 1; i < kLegs; ++i)
          if (now[i].time_to_liftoff < now[next].time_to_liftoff) next = i;
        const double shift_old = gait_.period / kLegs - gait_.swing_time();
        const double shift_new = pending_.period / kLegs - pending_.swing_time();
        const double wait = shift_old > 0.0 ? now[next].time_to_liftoff * std::max(shift_new, 0.0) / shift_old : 0.0;
        t0_ = clock_ - mod1(pending_.offsets[next] - wait / pending_.period) * pending_.period;
      }
      gait_ = pending_;
      has_pending_ = false;
      sched_stance_.fill(true);
      events |= 1 << kLegs;
    }
  }
  phases_ = gait_phases(gait_, t0_, clock_);
  has_phases_ = true;
  if (++ticks_ % 8 == 1) {  // the CoM moves slowly relative to the base: 50 Hz is enough
    model_->compute(q, v, *data_);
    // CoM relative to the base origin from M's linear-angular block, m [c]×ᵀ in base axes
    const Eigen::MatrixXd& M = model_->mass_matrix(*data_);
    c_B_ = Vec3(M(1, 5), M(2, 3), M(0, 4)) / M(0, 0);
  } else {
    model_->compute_motion(q, v, *data_);
  }
  base_W_ = q.head<3>();
  const Mat3 R_WB = Eigen::Quaterniond(q(6), q(3), q(4), q(5)).normalized().toRotationMatrix();
  com_offset_xy_ = (R_WB * c_B_).head<2>();
  v_W_ = R_WB * v.head<3>();
  tick_yaw_ = yaw_;
  v_cmd_W_ = yaw_rotation(yaw_) * Vec3(cmd_.x(), cmd_.y(), 0.0);
  yaw_ += cmd_.z() * dt;
  for (int leg = 0; leg < kLegs; ++leg) {
    const auto i = static_cast<std::size_t>(leg);
    const bool was_scheduled = sched_stance_[i];
    sched_stance_[i] = phases_[i].stance;
    lifted_[i] = false;
    if (stance_[i] && was_scheduled && !phases_[i].stance) events |= 1 << leg;  // scheduled lift-off
  }
  return events;
}

void LocomotionCore::start_swing(int leg, const Vec3& p1) {
  const auto i = static_cast<std::size_t>(leg);
  p0_[i] = foot_position(leg);
  p1_[i] = p1;
  retarget_[i].setZero();
  swing_T_[i] = gait_.swing_time();
  stance_[i] = false;
  lifted_[i] = true;
  late_time_[i] = 0.0;
  has_reach_[i] = false;
  detector_.update(leg, false, 0.0, 0.0, 0.0, false, 0.0, false);
  std::string err;
  ctrl_->set_task_active(setup_.foot_tasks[i], true, &err);
}

bool LocomotionCore::retarget_swing(int leg, const Vec3& p1) {
  const auto i = static_cast<std::size_t>(leg);
  const FootPhase& ph = phases_[i];
  const double he = params.horizontal_end;
  if (stance_[i] || ph.stance || detector_.state(leg) != ContactState::kSwing) return false;
  if (ph.swing_phase > 0.5 * he || swing_T_[i] <= 0.0 || !retarget_[i].isZero()) return false;
  retarget_[i] = p1 - p1_[i];
  retarget_s0_[i] = ph.swing_phase;
  p1_[i] = p1;
  return true;
}

int LocomotionCore::track(double dt) {
  int events = 0;
  const Vec3& n = normal_;
  for (int leg = 0; leg < kLegs; ++leg) {
    const auto i = static_cast<std::size_t>(leg);
    const Vec6 tw = model_->frame_velocity(setup_.foot_frames[i], *data_);
    contact_vel_.row(leg) = (tw.head<3>() - setup_.radius[i] * tw.tail<3>().cross(n)).transpose();
  }
  std::string err;
  int k = 0;  // the active contact index of the next stance leg
  for (int leg = 0; leg < kLegs; ++leg) {
    const auto i = static_cast<std::size_t>(leg);
    if (stance_[i]) {
      // A foothold that gives way: a foot put down on a crest's edge slid off it (it had read
      // 180-200 N on the impact and was confirmed), hovered unloaded, and dropped 5 cm at
      // 1 m/s when its load ramp began; kept in the contact set, the relaxed QP gave it up to
      // 18 kN in the air and the robot was thrown (25° descent, seed 0, measured). Into its
      // ground along its own contact normal, so a foot sliding over the ground is not lost.
      // Measured from where the foot came to rest settle_s after its touchdown: a foot confirmed
      // at the expected ground's height may still be up to clearance_tol above the ground, and
      // settles onto it; and, in a stand, from where it stands now (the feet the robot started on
      // sank 3-7 mm under it: solo12 measured 5 such "losses" in 2 s of walking on flat ground).
      const Vec3 nk = k < ctrl_->num_contacts() ? ctrl_->contact_normal(k) : normal_;
      ++k;
      const bool settling = stance_time_[i] < params.settle_s || gait_.kind != GaitKind::kStaticWalk;
      stance_time_[i] += dt;
      const Vec3 p_foot = foot_position(leg);
      if (settling) rest_[i] = p_foot;
      if (!settling && params.drop_depth > 0.0 && nk.dot(rest_[i] - p_foot) > params.drop_depth) {
        lose_foothold(leg);
        events |= kLostBit << leg;
      } else {
        continue;
      }
    }
    const FootPhase& ph = phases_[i];
    const int task = setup_.foot_tasks[i];
    if (!lifted_[i]) {
      // contact evidence from the foot's force estimate (eq. 12), its speed and its
      // clearance above the terrain estimate
      Vec3 p_foot;
      Mat3 R;
      model_->frame_pose(setup_.foot_frames[i], *data_, p_foot, R);
      const double speed = model_->frame_velocity(setup_.foot_frames[i], *data_).head<3>().norm();
      const double f_n = ctrl_->task(task).force_estimate.head<3>().dot(n);
      const double clearance = p_foot.dot(n) - plane_offset_ - setup_.radius[i];
      // a late foot that stays above its reaching-down reference is stopped by the ground
      // (the force estimate builds slowly there: the top-priority foot task lifts the body
      // instead, measured 10–30 N after 0.5 s while the reference was 7 cm below); with at
      // least force_off, since a leg stretched to its reach limit also stops short of its
      // reference, in the air (measured on the slope's crest, 10 cm above the ramp)
      const bool blocked =
          has_reach_[i] && n.dot(p_foot - reach_ref_[i]) > params.block_depth && f_n >= detector_.params().force_off;
      evidence_[i] = {f_n, speed, clearance, blocked};
      const ContactState s =
          detector_.update(leg, ph.stance, ph.stance ? 1.0 : ph.swing_phase, f_n, speed, true, clearance, blocked);
      if (s == ContactState::kStance) {  // touchdown: early, on time or late
        stance_[i] = true;
        ctrl_->set_task_active(task, false, &err);
        anchor_[i] = p_foot;
        has_reach_[i] = false;
        t_down_[i] = clock_;
        load_ramp_[i] = ramp_time();
        stance_time_[i] = 0.0;
        events |= 1 << leg;
        continue;
      }
    }
    Vec6 v6 = Vec6::Zero(), a6 = Vec6::Zero();
    Vec3 pos;
    if (detector_.state(leg) == ContactState::kLate) {  // keep reaching down along the normal
      // a trot's foot reaches faster: its diagonal partner and the other pair hold the body
      // on three feet meanwhile, the clock stopped
      const double reach = gait_.kind == GaitKind::kTrot ? params.reach_speed_trot : params.reach_speed;
      late_time_[i] += dt;
      const double depth = std::min(reach * late_time_[i], params.reach_depth);
      pos = p1_[i] - depth * n;
      if (depth < params.reach_depth) v6.head<3>() = -reach * n;
      reach_ref_[i] = pos;
      has_reach_[i] = true;
    } else {
      const Vec3& d = retarget_[i];
      const SwingSample s =
          swing_profile(p0_[i], p1_[i] - d, gait_.step_height, ph.swing_phase, swing_T_[i], params.horizontal_end);
      pos = s.pos;
      v6.head<3>() = s.vel;
      a6.head<3>() = s.acc;
      if (!d.isZero()) {  // a retargeted swing: the difference blended in over the rest of its motion
        const double window = params.horizontal_end - retarget_s0_[i];
        const double x = std::min(std::max((ph.swing_phase - retarget_s0_[i]) / window, 0.0), 1.0);
        const MinJerk g = min_jerk(x);
        const double T = window * swing_T_[i];
        pos += g.m * d;
        v6.head<3>() += (g.dm / T) * d;
        a6.head<3>() += (g.ddm / (T * T)) * d;
      }
    }
    ctrl_->set_task_reference(task, pos, Mat3::Identity(), v6, a6, &err);
  }
  return events;
}

// The foot reaches down from where it is, as a late foot, and the schedule waits for it.
void LocomotionCore::lose_foothold(int leg) {
  const auto i = static_cast<std::size_t>(leg);
  stance_[i] = false;
  p0_[i] = p1_[i] = foot_position(leg);
  retarget_[i].setZero();
  late_time_[i] = 0.0;
  has_reach_[i] = false;
  detector_.lose(leg);
  std::string err;
  ctrl_->set_task_active(setup_.foot_tasks[i], true, &err);
}

void LocomotionCore::finish(double dt) {
  apply_force_limits(clock_);
  base_reference(dt);
}

void LocomotionCore::apply_force_limits(double tc) {  // _apply_force_limits
  // A foot loads over the ramp its touchdown began, whatever the gait is now: a static walk
  // that became a stand on the tick after a touchdown left that foot's bound at 0 N (a stand
  // has no ramps), and the QP kept it a contact with no load; it rose off the ground, the
  // estimator trusted it as fixed, and the robot slid 5 cm while it shifted onto three legs
  // (E-stop at 0.30 m, seed 1, measured). It unloads over this gait's ramp before a lift-off.
  const double ramp = ramp_time();
  std::string err;
  int k = 0;
  for (std::size_t i = 0; i < kLegs; ++i) {
    if (!stance_[i]) continue;
    double scale = kInf;
    if (load_ramp_[i] > 0.0) scale = (tc - t_down_[i]) / load_ramp_[i];
    if (ramp > 0.0) scale = std::min(scale, phases_[i].time_to_liftoff / ramp);
    const double f_max = scale < 1.0 ? setup_.weight * std::max(scale, 0.0) : kInf;
    if (!(f_max_sent_[static_cast<std::size_t>(k)] == f_max)) {  // one call per change, not per tick
      ctrl_->set_max_normal_force(k, f_max, &err);
      f_max_sent_[static_cast<std::size_t>(k)] = f_max;
    }
    ++k;
  }
}

void LocomotionCore::base_reference(double dt) {  // _base_reference
  // The commanded path moves a "nominal" point; in a static walk the base target is the point
  // of the next support triangle, shrunk by the margin, closest to it; a critically damped
  // second-order filter makes the reference smooth (velocity and acceleration).
  Eigen::Vector2d v_path = (waiting_ || holding_) ? Eigen::Vector2d::Zero() : Eigen::Vector2d(v_cmd_W_.head<2>());
  path_xy_ += v_path * dt;
  // Stopping at a trot: the base runs past the point where the command stopped; pulling it back
  // there made it walk backwards (measured: -0.14 m/s 0.4 s after the command reached zero). While
  // the command is zero the path point follows the base along the last direction of motion.
  if (gait_.kind == GaitKind::kTrot) {
    if (v_cmd_W_.head<2>().norm() > 1e-6) {
      stop_dir_ = v_cmd_W_.head<2>().normalized();
    } else {
      const double ahead = (base_W_.head<2>() - path_xy_).dot(stop_dir_);
      if (ahead > 0.0) path_xy_ += ahead * stop_dir_;
    }
  }
  Eigen::Vector2d target = path_xy_;
  if (gait_.kind == GaitKind::kStaticWalk) {
    std::size_t next = 0;  // the next leg to swing: in the air, or the soonest to lift off
    double soonest = kInf;
    for (std::size_t i = 0; i < kLegs; ++i) {
      const double key = stance_[i] ? phases_[i].time_to_liftoff : 0.0;
      if (key < soonest) {
        soonest = key;
        next = i;
      }
    }
    std::array<Eigen::Vector2d, 3> tri;
    int n = 0;
    for (std::size_t i = 0; i < kLegs; ++i)
      if (i != next) tri[static_cast<std::size_t>(n++)] = anchor_[i].head<2>();
    // the CoM, not the base origin, goes into the triangle: it sits 7 cm below the base,
    // 2.4 cm downhill of it on a 20° slope
    const Eigen::Vector2d com_target = target + com_offset_xy_;
    bool inside = true;
    const Eigen::Vector2d clamped = closest_in_triangle(com_target, tri, params.margin, &inside);
    if (!inside) {
      // the clamped target stands still: feeding the command's velocity forward drove the
      // reference 1.3 cm past the margin during swings (measured on the bridge)
      v_path.setZero();
      target = clamped - com_offset_xy_;
    }
  }
  const double w = params.shift_omega;
  const Eigen::Vector2d acc = w * w * (target - ref_xy_) + 2 * w * (v_path - ref_vel_);
  ref_vel_ += acc * dt;
  ref_xy_ += ref_vel_ * dt;
  // The base's tilt and height follow the terrain estimate, which steps at touchdowns: a step
  // in the reference asked the base PD for it at once (a 1.8° step in pitch on a 25° ramp:
  // 3 rad/s² while three feet held it at their friction limits, measured). They glide to it,
  // critically damped, with their rates and accelerations fed forward.
  if (!glide_) {  // the terrain estimate as it is, no rates fed forward (set_terrain_glide)
    glide_n_ = normal_;
    glide_nd_.setZero();
    glide_dz_ = glide_dzd_ = 0.0;
  }
  const Vec3 n_acc = w * w * (normal_ - glide_n_) - 2 * w * glide_nd_;
  glide_nd_ += n_acc * dt;
  glide_n_ = (glide_n_ + glide_nd_ * dt).normalized();
  glide_nd_ -= glide_n_.dot(glide_nd_) * glide_n_;  // a unit vector's rate is tangent to it
  const Vec3 omega_tilt = glide_n_.cross(glide_nd_);
  const Vec3 alpha_tilt = glide_n_.cross(n_acc);
  const double dz_acc = -w * w * glide_dz_ - 2 * w * glide_dzd_;
  glide_dzd_ += dz_acc * dt;
  glide_dz_ += glide_dzd_ * dt;
  const Vec3 tilt(-glide_n_.y(), glide_n_.x(), 0.0);  // ẑ × n
  const double st = tilt.norm();
  const Mat3 tilt_R = st > 1e-12 ? Mat3(Eigen::AngleAxisd(std::asin(std::min(st, 1.0)), tilt / st)) : Mat3::Identity();
  // base origin at base_height along the normal above the terrain point under it; moving over a
  // ramp while gliding, it rises along the ramp's gradient
  const Eigen::Vector2d grad =
      glide_ ? Eigen::Vector2d(-plane_n_.x() / plane_n_.z(), -plane_n_.y() / plane_n_.z()) : Eigen::Vector2d::Zero();
  // the height on steep ground (set_height_scale), approached at lean_speed, its rate fed forward
  const double max_step = params.base_height > 0.0 ? params.lean_speed * dt / params.base_height : 0.0;
  const double dscale = std::min(std::max(height_target_ - height_scale_, -max_step), max_step);
  height_scale_ += dscale;
  const double lean_rate = dt > 0.0 ? dscale / dt * params.base_height / normal_.z() : 0.0;
  const Vec3 p_ref(ref_xy_.x(), ref_xy_.y(), terrain_base_z(ref_xy_) + glide_dz_);
  const Mat3 R = tilt_R * yaw_rotation(yaw_);
  Vec6 vref, aref;
  vref << ref_vel_.x(), ref_vel_.y(), grad.dot(ref_vel_) + glide_dzd_ + lean_rate, omega_tilt.x(), omega_tilt.y(),
      omega_tilt.z() + cmd_.z();
  aref << acc.x(), acc.y(), grad.dot(acc) + dz_acc, alpha_tilt.x(), alpha_tilt.y(), alpha_tilt.z();
  std::string err;
  ctrl_->set_task_reference(setup_.base_task, p_ref, R, vref, aref, &err);
  ctrl_->set_task_reference(setup_.base_rot_task, p_ref, R, vref, aref, &err);
}

}  // namespace pronghorn
