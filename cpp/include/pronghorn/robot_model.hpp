// RobotModel: the only place that includes Pinocchio. It loads a URDF with a
// free-flyer root, adds contact-point frames, and evaluates kinematics and
// dynamics into preallocated buffers (Model/Data split, allocation-free).
//
// Conventions (Pinocchio free flyer): q = [p_WB (3), quat_WB (x y z w), q_j],
// v = [v_B (3, base linear velocity in the base frame), omega_B (3), qd_j].
// Jacobians are LOCAL_WORLD_ALIGNED: the rows give the velocity of the frame
// origin and the angular velocity, both in world axes.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "pronghorn/types.hpp"

namespace pronghorn {

/// A contact point rigidly attached to a URDF frame.
struct ContactPointSpec {
  std::string name;          ///< unique name, becomes a frame of the model
  std::string parent_frame;  ///< URDF frame it is attached to
  Vec3 offset;               ///< position in parent_frame [m]: the centre of the contact sphere
  double radius = 0.0;       ///< sphere radius [m]; 0 for a point contact
};

struct KinematicsData;  // opaque: wraps pinocchio::Data

/// Fixed robot parameters; evaluation goes into a KinematicsData.
class RobotModel {
 public:
  /// Throws std::runtime_error on a bad URDF or unknown parent frame
  /// (construction is not on the real-time path).
  RobotModel(const std::string& urdf_path, const std::vector<ContactPointSpec>& points);
  ~RobotModel();
  RobotModel(const RobotModel&) = delete;
  RobotModel& operator=(const RobotModel&) = delete;

  int nq() const;
  int nv() const;
  int nj() const { return nv() - 6; }
  int num_points() const { return static_cast<int>(point_frames_.size()); }
  /// Index of a contact point by name, -1 if unknown.
  int point_index(const std::string& name) const;
  /// Pinocchio frame id of a frame (URDF frame or contact point), -1 if unknown.
  int frame_id(const std::string& name) const;
  const std::string& point_name(int i) const { return point_names_[i]; }
  int point_frame(int i) const { return point_frames_[i]; }
  double point_radius(int i) const { return point_radii_[i]; }
  std::vector<std::string> joint_names() const;
  Eigen::VectorXd effort_limit() const;
  Eigen::VectorXd lower_position_limit() const;
  Eigen::VectorXd upper_position_limit() const;
  double total_mass() const;

  std::shared_ptr<KinematicsData> make_data() const;

  /// M (upper+lower filled), h = C(q,v) v + g(q), frame placements, zero-acceleration
  /// frame accelerations (for drifts) and joint Jacobians at (q, v).
  void compute(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
               KinematicsData& d) const;

  /// Kinematics only: joint placements and joint Jacobians at q (what frame_pose and
  /// frame_jacobian need); mass matrix, h, velocities and drifts are not updated.
  void compute_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q, KinematicsData& d) const;

  /// Placements and velocities at (q, v) (what frame_pose and frame_velocity need; a
  /// third of compute()'s cost: no M, h, Jacobians or drifts).
  void compute_motion(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                      KinematicsData& d) const;

  /// 6 × nv LOCAL_WORLD_ALIGNED Jacobian of frame `fid` into J (must be 6 × nv).
  void frame_jacobian(int fid, KinematicsData& d, Eigen::Ref<BMat<6, kMaxNv>> J) const;
  /// Classical acceleration of the frame origin and angular acceleration with
  /// zero joint acceleration (J̇ v, world axes).
  Vec6 frame_drift(int fid, const KinematicsData& d) const;
  /// Placement of a frame in the world.
  void frame_pose(int fid, const KinematicsData& d, Vec3& p_W, Mat3& R_W) const;
  /// Linear velocity of the frame origin and angular velocity (world axes).
  Vec6 frame_velocity(int fid, const KinematicsData& d) const;

  /// Mass matrix (nv × nv, symmetric) and nonlinear effects h from the last compute().
  const Eigen::MatrixXd& mass_matrix(const KinematicsData& d) const;
  const Eigen::VectorXd& nonlinear_effects(const KinematicsData& d) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::vector<std::string> point_names_;
  std::vector<int> point_frames_;
  std::vector<double> point_radii_;
};

}  // namespace pronghorn
