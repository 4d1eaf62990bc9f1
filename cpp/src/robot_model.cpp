// The one translation unit that includes Pinocchio (its algorithms come
// precompiled from libpinocchio_default through PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION).
#include "pronghorn/robot_model.hpp"

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#include <pinocchio/parsers/urdf.hpp>
#include <stdexcept>

namespace pronghorn {

namespace pin = pinocchio;

struct KinematicsData {
  explicit KinematicsData(const pin::Model& m) : data(m), zero_a(Eigen::VectorXd::Zero(m.nv)), J6(6, m.nv) {}
  pin::Data data;
  Eigen::VectorXd zero_a;
  pin::Data::Matrix6x J6;
};

struct RobotModel::Impl {
  pin::Model model;
};

RobotModel::RobotModel(const std::string& urdf_path, const std::vector<ContactPointSpec>& points)
    : impl_(std::make_unique<Impl>()) {
  pin::urdf::buildModel(urdf_path, pin::JointModelFreeFlyer(), impl_->model);
  auto& m = impl_->model;
  if (m.nv > kMaxNv) throw std::runtime_error("robot has more DoF than the core supports (kMaxNv)");
  for (const auto& p : points) {
    if (m.existFrame(p.name)) throw std::runtime_error("contact point name clashes with a frame: " + p.name);
    if (!m.existFrame(p.parent_frame)) throw std::runtime_error("unknown parent frame: " + p.parent_frame);
    const auto parent_id = m.getFrameId(p.parent_frame);
    const auto& parent = m.frames[parent_id];
    const pin::SE3 placement = parent.placement * pin::SE3(Mat3::Identity(), p.offset);
    const auto fid = m.addFrame(pin::Frame(p.name, parent.parentJoint, parent_id, placement, pin::OP_FRAME));
    point_names_.push_back(p.name);
    point_frames_.push_back(static_cast<int>(fid));
    if (!(p.radius >= 0.0)) throw std::runtime_error("contact radius must be >= 0: " + p.name);
    point_radii_.push_back(p.radius);
  }
}

RobotModel::~RobotModel() = default;

int RobotModel::nq() const { return impl_->model.nq; }
int RobotModel::nv() const { return impl_->model.nv; }

int RobotModel::point_index(const std::string& name) const {
  for (std::size_t i = 0; i < point_names_.size(); ++i)
    if (point_names_[i] == name) return static_cast<int>(i);
  return -1;
}

int RobotModel::frame_id(const std::string& name) const {
  if (!impl_->model.existFrame(name)) return -1;
  return static_cast<int>(impl_->model.getFrameId(name));
}

std::vector<std::string> RobotModel::joint_names() const {
  // names[0] = universe, names[1] = root_joint; then the actuated joints
  return {impl_->model.names.begin() + 2, impl_->model.names.end()};
}

Eigen::VectorXd RobotModel::effort_limit() const { return impl_->model.effortLimit.tail(nj()); }
Eigen::VectorXd RobotModel::lower_position_limit() const { return impl_->model.lowerPositionLimit.tail(nj()); }
Eigen::VectorXd RobotModel::upper_position_limit() const { return impl_->model.upperPositionLimit.tail(nj()); }

double RobotModel::total_mass() const {
  double mass = 0.0;
  for (const auto& inertia : impl_->model.inertias) mass += inertia.mass();
  return mass;
}

std::shared_ptr<KinematicsData> RobotModel::make_data() const { return std::make_shared<KinematicsData>(impl_->model); }

void RobotModel::compute(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                         KinematicsData& d) const {
  const auto& m = impl_->model;
  pin::crba(m, d.data, q);
  d.data.M.triangularView<Eigen::StrictlyLower>() = d.data.M.transpose().triangularView<Eigen::StrictlyLower>();
  pin::nonLinearEffects(m, d.data, q, v);    // h; leaves the joint velocities and a_gf (a with −g)
  pin::computeJointJacobians(m, d.data, q);  // placements oMi and the joint Jacobians
  // Zero-q̈ accelerations without gravity, for the drifts J̇ v: a = a_gf + ⁱX_W g, since
  // a_gf[0] = −g is carried down the tree by the same transforms. Saves a kinematics pass.
  for (pin::JointIndex i = 1; i < static_cast<pin::JointIndex>(m.njoints); ++i)
    d.data.a[i] = d.data.a_gf[i] + d.data.oMi[i].actInv(m.gravity);
}

void RobotModel::compute_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q, KinematicsData& d) const {
  pin::computeJointJacobians(impl_->model, d.data, q);  // forward kinematics (oMi) and the joint Jacobians
}

void RobotModel::compute_motion(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
                                KinematicsData& d) const {
  pin::forwardKinematics(impl_->model, d.data, q, v);
}

void RobotModel::frame_jacobian(int fid, KinematicsData& d, Eigen::Ref<BMat<6, kMaxNv>> J) const {
  d.J6.setZero();
  pin::getFrameJacobian(impl_->model, d.data, static_cast<pin::FrameIndex>(fid), pin::LOCAL_WORLD_ALIGNED, d.J6);
  J = d.J6;
}

Vec6 RobotModel::frame_drift(int fid, const KinematicsData& d) const {
  const auto acc = pin::getFrameClassicalAcceleration(impl_->model, d.data, static_cast<pin::FrameIndex>(fid),
                                                      pin::LOCAL_WORLD_ALIGNED);
  Vec6 out;
  out << acc.linear(), acc.angular();
  return out;
}

void RobotModel::frame_pose(int fid, const KinematicsData& d, Vec3& p_W, Mat3& R_W) const {
  const auto& frame = impl_->model.frames[static_cast<std::size_t>(fid)];
  const pin::SE3 oMf = d.data.oMi[frame.parentJoint] * frame.placement;
  p_W = oMf.translation();
  R_W = oMf.rotation();
}

Vec6 RobotModel::frame_velocity(int fid, const KinematicsData& d) const {
  const auto vel =
      pin::getFrameVelocity(impl_->model, d.data, static_cast<pin::FrameIndex>(fid), pin::LOCAL_WORLD_ALIGNED);
  Vec6 out;
  out << vel.linear(), vel.angular();
  return out;
}

const Eigen::MatrixXd& RobotModel::mass_matrix(const KinematicsData& d) const { return d.data.M; }
const Eigen::VectorXd& RobotModel::nonlinear_effects(const KinematicsData& d) const { return d.data.nle; }

}  // namespace pronghorn
