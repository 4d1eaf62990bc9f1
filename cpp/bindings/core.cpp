// nanobind bindings of the pronghorn core. Errors from the core (a false
// return with a reason, or a Status) become Python exceptions in one place:
// raise_if().
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include "pronghorn/controller.hpp"
#include "pronghorn/ekf.hpp"
#include "pronghorn/locomotion.hpp"
#include "pronghorn/torque_guard.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace pronghorn;

namespace {

void raise_if(bool ok, const std::string& error) {
  if (!ok) throw nb::value_error(error.c_str());
}

template <int N>
Eigen::Matrix<double, N, 1> fixed(const Eigen::Ref<const Eigen::VectorXd>& x, const char* what) {
  if (x.size() != N)
    throw nb::value_error(
        (std::string(what) + ": expected " + std::to_string(N) + " values, got " + std::to_string(x.size())).c_str());
  return x;
}

Mat3 rotation_from_quat_xyzw(const Eigen::Ref<const Eigen::VectorXd>& quat) {
  const Eigen::Vector4d c = fixed<4>(quat, "quaternion (x, y, z, w)");
  if (!c.allFinite()) throw nb::value_error("quaternion contains NaN or Inf");
  if (std::abs(c.norm() - 1.0) > 1e-3) throw nb::value_error("quaternion is not unit norm (|norm - 1| > 1e-3)");
  return Eigen::Quaterniond(c(3), c(0), c(1), c(2)).normalized().toRotationMatrix();
}

std::array<bool, 6> mask_from(const std::vector<bool>& m) {
  if (m.size() != 6) throw nb::value_error("task mask: expected 6 booleans [x y z roll pitch yaw]");
  std::array<bool, 6> out{};
  for (std::size_t i = 0; i < 6; ++i) out[i] = m[i];
  return out;
}

void check_state(const RobotModel& m, const Eigen::Ref<const Eigen::VectorXd>& q,
                 const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (q.size() != m.nq() || v.size() != m.nv())
    throw nb::value_error(
        ("q and v must have sizes " + std::to_string(m.nq()) + " and " + std::to_string(m.nv())).c_str());
  if (!q.allFinite() || !v.allFinite()) throw nb::value_error("q or v contains NaN or Inf");
}

int frame_or_raise(const RobotModel& m, const std::string& name) {
  const int fid = m.frame_id(name);
  if (fid < 0) throw nb::value_error(("unknown frame '" + name + "'").c_str());
  return fid;
}

/// Convenience evaluator for tests and tools (allocates; not the real-time path).
struct Evaluator {
  std::shared_ptr<const RobotModel> model;
  std::shared_ptr<KinematicsData> data;
};

/// Contact flags: a sequence of 4 truthy values (bool, numpy bool, 0/1).
std::array<bool, LeggedEkf::kFeet> contact_flags(nb::handle contacts) {
  constexpr int n = LeggedEkf::kFeet;
  const char* msg = "contacts must have 4 flags, one per foot";
  PyObject* o = contacts.ptr();
  if (PyUnicode_Check(o) || PyBytes_Check(o)) throw nb::value_error(msg);
  const Py_ssize_t len = PyObject_Length(o);
  if (len != n) {
    if (len < 0) PyErr_Clear();
    throw nb::value_error(msg);
  }
  std::array<bool, n> out{};
  for (int i = 0; i < n; ++i) {
    PyObject* item = PySequence_GetItem(o, i);
    const int truth = item ? PyObject_IsTrue(item) : -1;
    Py_XDECREF(item);
    if (truth < 0) {
      PyErr_Clear();
      throw nb::value_error(msg);
    }
    out[static_cast<std::size_t>(i)] = truth == 1;
  }
  return out;
}

void raise_if(EkfStatus s, const LeggedEkf& f) {
  if (s != EkfStatus::kOk) throw nb::value_error(f.error());
}

GaitSpec gait_spec(int kind, double period, double duty, const std::array<double, kLegs>& offsets, double step_height) {
  if (kind < 0 || kind > 2) throw nb::value_error("gait kind must be 0 (stand), 1 (static_walk) or 2 (trot)");
  if (!(std::isfinite(period) && period > 0.0)) throw nb::value_error("gait period must be > 0");
  if (!(std::isfinite(duty) && duty > 0.0 && duty <= 1.0)) throw nb::value_error("gait duty must be in (0, 1]");
  if (!(std::isfinite(step_height) && step_height >= 0.0)) throw nb::value_error("step height must be >= 0");
  for (double o : offsets)
    if (!(o >= 0.0 && o < 1.0)) throw nb::value_error("gait offsets must be four fractions in [0, 1)");
  return {static_cast<GaitKind>(kind), period, duty, offsets, step_height};
}

int leg_or_raise(int leg) {
  if (leg < 0 || leg >= kLegs) throw nb::value_error("leg index must be 0..3 (LF, LH, RF, RH)");
  return leg;
}

std::tuple<bool, double, double> phase_tuple(const FootPhase& p) {
  return {p.stance, p.swing_phase, p.time_to_liftoff};
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "pronghorn C++ core: Pinocchio dynamics, projected inverse dynamics, impedance and the contact QP";

  nb::enum_<Status>(m, "Status")
      .value("OK", Status::kOk)
      .value("QP_RELAXED", Status::kQpRelaxed)
      .value("QP_FAILED", Status::kQpFailed)
      .value("BAD_SIZE", Status::kBadSize)
      .value("NON_FINITE", Status::kNonFinite)
      .value("BAD_QUATERNION", Status::kBadQuaternion)
      .value("NOT_READY", Status::kNotReady)
      .value("TASK_OVERFLOW", Status::kTaskOverflow);
  m.def("status_message", [](Status s) { return std::string(status_message(s)); });

  nb::class_<RobotModel>(m, "RobotModel")
      .def(
          "__init__",
          [](RobotModel* self, const std::string& urdf,
             const std::vector<std::tuple<std::string, std::string, std::array<double, 3>, double>>& points) {
            std::vector<ContactPointSpec> specs;
            for (const auto& [name, parent, off, radius] : points)
              specs.push_back({name, parent, Vec3(off[0], off[1], off[2]), radius});
            try {
              new (self) RobotModel(urdf, specs);
            } catch (const std::exception& e) {
              throw nb::value_error(e.what());
            }
          },
          "urdf_path"_a, "points"_a,
          "Load a URDF with a free-flyer root and add contact spheres (name, parent_frame, centre offset, radius).")
      .def_prop_ro("nq", &RobotModel::nq)
      .def_prop_ro("nv", &RobotModel::nv)
      .def_prop_ro("nj", &RobotModel::nj)
      .def_prop_ro("joint_names", &RobotModel::joint_names)
      .def_prop_ro("effort_limit", &RobotModel::effort_limit)
      .def_prop_ro("lower_position_limit", &RobotModel::lower_position_limit)
      .def_prop_ro("upper_position_limit", &RobotModel::upper_position_limit)
      .def_prop_ro("total_mass", &RobotModel::total_mass)
      .def_prop_ro("point_names",
                   [](const RobotModel& r) {
                     std::vector<std::string> out;
                     for (int i = 0; i < r.num_points(); ++i) out.push_back(r.point_name(i));
                     return out;
                   })
      .def("has_frame", [](const RobotModel& r, const std::string& n) { return r.frame_id(n) >= 0; });

  nb::class_<Evaluator>(m, "Kinematics", "Evaluate M, h, Jacobians, drifts and poses at a state (tests and tools).")
      .def(
          "__init__",
          [](Evaluator* self, std::shared_ptr<RobotModel> model) { new (self) Evaluator{model, model->make_data()}; },
          "model"_a)
      .def(
          "compute",
          [](Evaluator& e, const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v) {
            check_state(*e.model, q, v);
            e.model->compute(q, v, *e.data);
          },
          "q"_a, "v"_a)
      .def(
          "compute_motion",
          [](Evaluator& e, const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v) {
            check_state(*e.model, q, v);
            e.model->compute_motion(q, v, *e.data);
          },
          "q"_a, "v"_a, "Placements and velocities only (frame_pose, frame_velocity); what the planner's tick uses.")
      .def("mass_matrix", [](Evaluator& e) { return Eigen::MatrixXd(e.model->mass_matrix(*e.data)); })
      .def("nonlinear_effects", [](Evaluator& e) { return Eigen::VectorXd(e.model->nonlinear_effects(*e.data)); })
      .def(
          "frame_jacobian",
          [](Evaluator& e, const std::string& name) {
            BMat<6, kMaxNv> J(6, e.model->nv());
            e.model->frame_jacobian(frame_or_raise(*e.model, name), *e.data, J);
            return Eigen::MatrixXd(J);
          },
          "frame"_a, "6 × nv LOCAL_WORLD_ALIGNED Jacobian.")
      .def(
          "frame_drift",
          [](Evaluator& e, const std::string& name) {
            return Eigen::VectorXd(e.model->frame_drift(frame_or_raise(*e.model, name), *e.data));
          },
          "frame"_a, "J̇ v: classical linear and angular acceleration at zero q̈ (world axes).")
      .def(
          "frame_pose",
          [](Evaluator& e, const std::string& name) {
            Vec3 p;
            Mat3 R;
            e.model->frame_pose(frame_or_raise(*e.model, name), *e.data, p, R);
            return std::make_tuple(Eigen::Vector3d(p), Eigen::Matrix3d(R));
          },
          "frame"_a)
      .def(
          "frame_position",
          [](Evaluator& e, const std::string& name) {
            Vec3 p;
            Mat3 R;
            e.model->frame_pose(frame_or_raise(*e.model, name), *e.data, p, R);
            return Eigen::Vector3d(p);
          },
          "frame"_a, "The frame's origin in the world (frame_pose's position without its rotation).")
      .def(
          "frame_positions",
          [](Evaluator& e, const std::vector<std::string>& names) {
            Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> out(names.size(), 3);
            Vec3 p;
            Mat3 R;
            for (size_t i = 0; i < names.size(); ++i) {
              e.model->frame_pose(frame_or_raise(*e.model, names[i]), *e.data, p, R);
              out.row(static_cast<Eigen::Index>(i)) = p.transpose();
            }
            return out;
          },
          "frames"_a, "The frames' origins in the world, one row each (n × 3): one call for a set of feet.")
      .def(
          "frame_velocity",
          [](Evaluator& e, const std::string& name) {
            return Eigen::VectorXd(e.model->frame_velocity(frame_or_raise(*e.model, name), *e.data));
          },
          "frame"_a)
      .def_prop_ro(
          "model", [](const Evaluator& e) { return std::const_pointer_cast<RobotModel>(e.model); },
          "The RobotModel it evaluates.");

  nb::class_<EkfParams>(m, "EkfParams", "Noise model of LeggedEkf (see pronghorn.estimation.EkfParams).")
      .def(nb::init<>())
      .def_rw("acc_noise", &EkfParams::acc_noise)
      .def_rw("gyro_noise", &EkfParams::gyro_noise)
      .def_rw("acc_bias_walk", &EkfParams::acc_bias_walk)
      .def_rw("gyro_bias_walk", &EkfParams::gyro_bias_walk)
      .def_rw("foot_noise_contact", &EkfParams::foot_noise_contact)
      .def_rw("foot_noise_swing", &EkfParams::foot_noise_swing)
      .def_rw("kinematics_noise", &EkfParams::kinematics_noise)
      .def_rw("encoder_noise", &EkfParams::encoder_noise)
      .def_rw("init_pos_std", &EkfParams::init_pos_std)
      .def_rw("init_rot_std", &EkfParams::init_rot_std)
      .def_rw("init_foot_std", &EkfParams::init_foot_std)
      .def_rw("init_acc_bias_std", &EkfParams::init_acc_bias_std)
      .def_rw("init_gyro_bias_std", &EkfParams::init_gyro_bias_std)
      .def_rw("rolling_feet", &EkfParams::rolling_feet)
      .def_prop_rw(
          "imu_offset", [](const EkfParams& p) { return Vec3(p.imu_offset); },
          [](EkfParams& p, const Eigen::Ref<const Eigen::VectorXd>& r) { p.imu_offset = fixed<3>(r, "imu_offset"); },
          "IMU position in the base frame [m].")
      .def("validate", [](const EkfParams& p) { return p.validate(); }, "Empty string if valid, else the reason.");

  using Vec = const Eigen::Ref<const Eigen::VectorXd>&;
  nb::class_<LeggedEkf>(m, "LeggedEkf",
                        "Bloesch et al. (2013) leg-kinematics + IMU error-state EKF (pronghorn.estimation.ekf).")
      .def(
          "__init__",
          [](LeggedEkf* self, std::shared_ptr<RobotModel> model, const std::array<std::string, 4>& foot_frames,
             const std::array<double, 4>& foot_radii,
             const EkfParams& params) { new (self) LeggedEkf(model, foot_frames, foot_radii, params); },
          "model"_a, "foot_frames"_a, "foot_radii"_a, "params"_a = EkfParams{},
          "Foot frames (sphere centres, leg order) and their radii; raises ValueError on bad parameters.")
      .def(
          "reset", [](LeggedEkf& f, Vec q, Vec v) { raise_if(f.reset(q, v), f); }, "q"_a, "v"_a,
          "Initialise from (q, v) in Pinocchio conventions; feet by forward kinematics.")
      .def(
          "step",
          [](LeggedEkf& f, Vec acc, Vec gyro, Vec q_j, Vec qd_j, nb::handle contacts, double dt) {
            raise_if(f.step(acc, gyro, q_j, qd_j, contact_flags(contacts), dt), f);
          },
          "acc"_a, "gyro"_a, "q_j"_a, "qd_j"_a, "contacts"_a, "dt"_a,
          "IMU prediction + stance-leg update; ValueError on bad input or divergence (state unchanged).")
      .def(
          "state",
          [](const LeggedEkf& f) {
            Eigen::VectorXd q(f.nq()), v(f.nv());
            f.state(q, v);
            return std::make_tuple(q, v);
          },
          "(q, v): [p_WB, quat_WB (x y z w), q_j], [v_B, omega_B, qd_j].")
      .def_prop_ro("initialized", &LeggedEkf::initialized)
      .def_prop_ro("nj", &LeggedEkf::nj)
      .def_prop_ro("p_W", [](const LeggedEkf& f) { return Vec3(f.p_W()); })
      .def_prop_ro("v_W", [](const LeggedEkf& f) { return Vec3(f.v_W()); })
      .def_prop_ro("R_WB", [](const LeggedEkf& f) { return Mat3(f.R_WB()); })
      .def_prop_ro("feet_W", [](const LeggedEkf& f) { return LeggedEkf::FeetMat(f.feet_W()); })
      .def_prop_ro("bias_acc", [](const LeggedEkf& f) { return Vec3(f.bias_acc()); })
      .def_prop_ro("bias_gyro", [](const LeggedEkf& f) { return Vec3(f.bias_gyro()); })
      .def_prop_ro("omega_B", [](const LeggedEkf& f) { return Vec3(f.omega_B()); })
      .def_prop_ro("covariance", [](const LeggedEkf& f) { return LeggedEkf::MatErr(f.covariance()); })
      .def_prop_ro("params", [](const LeggedEkf& f) { return f.params(); });

  nb::class_<WholeBodyController>(m, "WholeBodyController")
      .def(
          "__init__",
          [](WholeBodyController* self, std::shared_ptr<RobotModel> model, double control_period, bool prioritized_base,
             double mu, double damping, double f_min, double chain_sigma) {
            if (!(control_period > 0.0 && control_period < 1.0))
              throw nb::value_error("control_period must be in (0, 1) s");
            if (!(damping > 0.0 && damping < 1.0)) throw nb::value_error("damping must be in (0, 1)");
            if (!(f_min >= 0.0 && std::isfinite(f_min))) throw nb::value_error("f_min must be finite and >= 0");
            if (!(chain_sigma >= 0.0 && chain_sigma < 1.0))
              throw nb::value_error("chain_sigma must be in [0, 1) m/rad");
            ControllerOptions opt;
            opt.chain_sigma = chain_sigma;
            opt.control_period = control_period;
            opt.prioritized_base = prioritized_base;
            opt.damping = damping;
            opt.qp.f_min = f_min;
            new (self) WholeBodyController(model, opt);
            std::string err;
            if (!self->set_mu(mu, &err)) {
              self->~WholeBodyController();
              throw nb::value_error(err.c_str());
            }
          },
          "model"_a, "control_period"_a = 1.0 / 400.0, "prioritized_base"_a = true, "mu"_a = 0.6, "damping"_a = 1e-3,
          "f_min"_a = 0.0, "chain_sigma"_a = 0.005)
      .def(
          "set_contacts",
          [](WholeBodyController& c, const std::vector<std::string>& names) {
            std::string err;
            raise_if(c.set_contacts(names, &err), err);
          },
          "names"_a, "Active contact set: any subset of feet and prongs (empty = flight).")
      .def(
          "set_contact_normals",
          [](WholeBodyController& c, const Eigen::Ref<const Eigen::MatrixXd>& normals) {
            if (normals.rows() != c.num_contacts() || normals.cols() != 3)
              throw nb::value_error("contact normals must be k × 3 for the k active contacts");
            for (int i = 0; i < c.num_contacts(); ++i)  // all checked before any is set
              if (!normals.row(i).allFinite() || normals.row(i).norm() < 1e-6)
                throw nb::value_error("contact normal must be finite and non-zero");
            std::string err;
            for (int i = 0; i < c.num_contacts(); ++i)
              raise_if(c.set_contact_normal(i, normals.row(i).transpose(), &err), err);
          },
          "normals"_a)
      .def(
          "set_contact_mu",
          [](WholeBodyController& c, const Eigen::Ref<const Eigen::VectorXd>& mu) {
            if (mu.size() != c.num_contacts())
              throw nb::value_error("contact friction coefficients must be k values for the k active contacts");
            for (int i = 0; i < c.num_contacts(); ++i)  // all checked before any is set
              if (!(mu(i) > 0.0) || std::isnan(mu(i)))
                throw nb::value_error("a contact's friction coefficient must be > 0 (inf for the global mu)");
            std::string err;
            for (int i = 0; i < c.num_contacts(); ++i) raise_if(c.set_contact_mu(i, mu(i), &err), err);
          },
          "mu"_a,
          "Each active contact's friction coefficient (the QP uses min(mu, it); inf: mu; set_contacts resets all).")
      .def(
          "set_contact_force_references",
          [](WholeBodyController& c, const Eigen::Ref<const Eigen::MatrixXd>& f) {
            if (f.rows() != c.num_contacts() || f.cols() != 3)
              throw nb::value_error("contact force references must be k × 3 for the k active contacts");
            if (!f.allFinite()) throw nb::value_error("contact force references contain NaN or Inf");
            std::string err;
            for (int i = 0; i < c.num_contacts(); ++i)
              raise_if(c.set_contact_force_reference(i, f.row(i).transpose(), &err), err);
          },
          "forces"_a,
          "Each active contact's tangential force reference (k × 3, world axes) [N], pursued with the "
          "tangential weight: a friction probe's sideways load (set_contacts resets all to 0).")
      .def(
          "set_max_normal_force",
          [](WholeBodyController& c, int index, double f_max) {
            std::string err;
            raise_if(c.set_max_normal_force(index, f_max, &err), err);
          },
          "index"_a, "f_max"_a,
          "Upper bound of the normal force of the index-th active contact [N] (inf: none; "
          "set_contacts resets all bounds).")
      .def(
          "add_task",
          [](WholeBodyController& c, const std::string& frame, const std::vector<bool>& mask, int priority) {
            std::string err;
            const int i = c.add_task(frame, mask_from(mask), priority, &err);
            raise_if(i >= 0, err);
            return i;
          },
          "frame"_a, "mask"_a, "priority"_a,
          "Task on a frame or contact point; mask selects [x y z roll pitch yaw]; priority 0 = swing, 1 = base.")
      .def(
          "add_joint_task",
          [](WholeBodyController& c, const std::vector<std::string>& joints, int priority) {
            const auto names = c.model().joint_names();
            std::vector<int> idx;
            for (const auto& j : joints) {
              const auto it = std::find(names.begin(), names.end(), j);
              if (it == names.end()) throw nb::value_error(("unknown joint '" + j + "'").c_str());
              idx.push_back(static_cast<int>(it - names.begin()));
            }
            std::string err;
            const int i = c.add_joint_task(idx, priority, &err);
            raise_if(i >= 0, err);
            return i;
          },
          "joints"_a, "priority"_a,
          "Joint-space (posture) task on 1-6 actuated joints: q̈_des = q̈_d − kd (q̇ − q̇_d) − kp (q − q_d).")
      .def(
          "set_joint_task_reference",
          [](WholeBodyController& c, int i, const Eigen::Ref<const Eigen::VectorXd>& q,
             const Eigen::Ref<const Eigen::VectorXd>& v, const Eigen::Ref<const Eigen::VectorXd>& a) {
            std::string err;
            raise_if(c.set_joint_task_reference(i, q, v, a, &err), err);
          },
          "index"_a, "q"_a, "v"_a, "a"_a)
      .def(
          "set_task_active",
          [](WholeBodyController& c, int i, bool a) {
            std::string err;
            raise_if(c.set_task_active(i, a, &err), err);
          },
          "index"_a, "active"_a)
      .def(
          "set_task_mask",
          [](WholeBodyController& c, int i, const std::vector<bool>& mask) {
            std::string err;
            raise_if(c.set_task_mask(i, mask_from(mask), &err), err);
          },
          "index"_a, "mask"_a)
      .def(
          "set_task_gains",
          [](WholeBodyController& c, int i, const Eigen::Ref<const Eigen::VectorXd>& kp,
             const Eigen::Ref<const Eigen::VectorXd>& kd) {
            std::string err;
            raise_if(c.set_task_gains(i, fixed<6>(kp, "kp"), fixed<6>(kd, "kd"), &err), err);
          },
          "index"_a, "kp"_a, "kd"_a, "Acceleration-level gains per axis: ẍ_des = ẍ_d − kd ė − kp e.")
      .def(
          "set_task_reference",
          [](WholeBodyController& c, int i, const Eigen::Ref<const Eigen::VectorXd>& p,
             const Eigen::Ref<const Eigen::VectorXd>& quat_xyzw, const Eigen::Ref<const Eigen::VectorXd>& v,
             const Eigen::Ref<const Eigen::VectorXd>& a) {
            std::string err;
            const Vec3 pp = fixed<3>(p, "position");
            if (!pp.allFinite()) throw nb::value_error("task reference contains NaN or Inf");
            raise_if(c.set_task_reference(i, pp, rotation_from_quat_xyzw(quat_xyzw), fixed<6>(v, "velocity"),
                                          fixed<6>(a, "acceleration"), &err),
                     err);
          },
          "index"_a, "position"_a, "quat_xyzw"_a, "velocity"_a, "acceleration"_a)
      .def_prop_rw(
          "mu", [](WholeBodyController& c) { return c.options().qp.mu; },
          [](WholeBodyController& c, double mu) {
            std::string err;
            raise_if(c.set_mu(mu, &err), err);
          })
      .def_prop_rw(
          "tangential_weight", [](WholeBodyController& c) { return c.options().qp.tangential_weight; },
          [](WholeBodyController& c, double w) {
            if (!(std::isfinite(w) && w >= 0.0 && w <= 100.0))
              throw nb::value_error("tangential_weight must be in [0, 100]");
            c.options().qp.tangential_weight = w;
          },
          "Weight of the tangential contact forces in the contact QP's cost (0: torques only).")
      .def_prop_rw(
          "prioritized_base", [](WholeBodyController& c) { return c.options().prioritized_base; },
          [](WholeBodyController& c, bool b) { c.options().prioritized_base = b; })
      .def_prop_rw(
          "actuated_hierarchy", [](WholeBodyController& c) { return c.options().actuated_hierarchy; },
          [](WholeBodyController& c, bool b) { c.options().actuated_hierarchy = b; },
          "Run the hierarchy on the accelerations the joints can produce (False: least-squares τ_m).")
      .def_prop_rw(
          "relaxed_keeps_swing", [](WholeBodyController& c) { return c.options().relaxed_keeps_swing; },
          [](WholeBodyController& c, bool b) { c.options().relaxed_keeps_swing = b; },
          "The relaxed QP leaves the joints no contact moves (a swing leg's) to their task.")
      .def_prop_ro("passive_dim", &WholeBodyController::passive_dim)
      .def(
          "compute",
          [](WholeBodyController& c, const Eigen::Ref<const Eigen::VectorXd>& q,
             const Eigen::Ref<const Eigen::VectorXd>& v) {
            const Status s = c.compute(q, v);
            if (s == Status::kBadSize || s == Status::kNonFinite || s == Status::kBadQuaternion ||
                s == Status::kNotReady || s == Status::kTaskOverflow)
              throw nb::value_error(status_message(s));
            return s;
          },
          "q"_a, "v"_a, "One control tick; returns the Status (OK, QP_RELAXED or QP_FAILED).")
      .def_prop_ro("tau", [](const WholeBodyController& c) { return Eigen::VectorXd(c.tau()); })
      .def_prop_ro("tau_m", [](const WholeBodyController& c) { return Eigen::VectorXd(c.tau_m()); })
      .def_prop_ro("tau_c", [](const WholeBodyController& c) { return Eigen::VectorXd(c.tau_c()); })
      .def_prop_ro(
          "contact_forces", [](const WholeBodyController& c) { return Eigen::VectorXd(c.lambda()); },
          "λ* (3k, world axes), the controller's contact-force estimate.")
      .def_prop_ro("qdd", [](const WholeBodyController& c) { return Eigen::VectorXd(c.qdd()); })
      .def_prop_ro("contact_rank", &WholeBodyController::contact_rank)
      .def_prop_ro("num_contacts", &WholeBodyController::num_contacts)
      .def_prop_ro(
          "contact_names",
          [](const WholeBodyController& c) {
            std::vector<std::string> names;
            for (int i : c.contacts()) names.push_back(c.model().point_name(i));
            return names;
          },
          "The active contact points' names, in the order of ``contact_forces``.")
      .def_prop_ro("status", &WholeBodyController::last_status)
      .def_prop_ro("saturated", &WholeBodyController::saturated)
      .def_prop_ro("qp_iterations", &WholeBodyController::qp_iterations)
      .def(
          "task_error",
          [](const WholeBodyController& c, int i) {
            if (i < 0 || i >= c.num_tasks()) throw nb::value_error("task index out of range");
            return Eigen::VectorXd(c.task(i).error);
          },
          "index"_a, "[p − p_d; log(R R_dᵀ)] (world axes) at the last tick.")
      .def(
          "task_reference",
          [](const WholeBodyController& c, int i) {
            if (i < 0 || i >= c.num_tasks()) throw nb::value_error("task index out of range");
            const Task& t = c.task(i);
            return std::make_tuple(Eigen::Vector3d(t.p_d), Eigen::VectorXd(t.v_d), Eigen::VectorXd(t.a_d));
          },
          "index"_a, "The task's reference (p_d, v_d, a_d) as last set (world axes).")
      .def(
          "task_velocity",
          [](const WholeBodyController& c, int i) {
            if (i < 0 || i >= c.num_tasks()) throw nb::value_error("task index out of range");
            return Eigen::VectorXd(c.task(i).velocity);
          },
          "index"_a)
      .def(
          "force_estimate",
          [](const WholeBodyController& c, int i) {
            if (i < 0 || i >= c.num_tasks()) throw nb::value_error("task index out of range");
            return Eigen::VectorXd(c.task(i).force_estimate);
          },
          "index"_a, "Eq. 12 external force estimate on a swing-level task (6, world axes; unselected axes 0).")
      .def("projector", [](const WholeBodyController& c) { return Eigen::MatrixXd(c.projector()); })
      .def("hierarchy_residual", [](const WholeBodyController& c) { return Eigen::MatrixXd(c.hierarchy_residual()); })
      .def("constrained_inverse_inertia",
           [](const WholeBodyController& c) { return Eigen::MatrixXd(c.constrained_inverse_inertia()); });
  // ---- the locomotion planner's per-tick path (pronghorn.planning.locomotion) ----
  m.def(
      "gait_phases",
      [](int kind, double period, double duty, const std::array<double, kLegs>& offsets, double step_height, double t0,
         double t) {
        const auto ph = gait_phases(gait_spec(kind, period, duty, offsets, step_height), t0, t);
        std::vector<std::tuple<bool, double, double>> out;
        for (const auto& p : ph) out.push_back(phase_tuple(p));
        return out;
      },
      "kind"_a, "period"_a, "duty"_a, "offsets"_a, "step_height"_a, "t0"_a, "t"_a,
      "(stance, swing_phase, time_to_liftoff) of each leg (LF, LH, RF, RH); see GaitScheduler.phases.");
  m.def(
      "swing_profile",
      [](const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, double height, double s, double duration,
         double horizontal_end) {
        if (!(duration > 0.0)) throw nb::value_error("swing duration must be > 0");
        if (!(horizontal_end > 0.0 && horizontal_end <= 1.0)) throw nb::value_error("horizontal_end must be in (0, 1]");
        const SwingSample x = swing_profile(p0, p1, height, s, duration, horizontal_end);
        return std::make_tuple(Eigen::Vector3d(x.pos), Eigen::Vector3d(x.vel), Eigen::Vector3d(x.acc));
      },
      "p0"_a, "p1"_a, "height"_a, "s"_a, "duration"_a, "horizontal_end"_a = 1.0);
  m.def(
      "closest_in_triangle",
      [](const Eigen::Vector2d& p, const Eigen::Matrix<double, 3, 2>& tri, double margin) {
        bool inside = false;
        const std::array<Eigen::Vector2d, 3> t{tri.row(0).transpose(), tri.row(1).transpose(), tri.row(2).transpose()};
        const Eigen::Vector2d c = closest_in_triangle(p, t, margin, &inside);
        return std::make_tuple(Eigen::Vector2d(c), inside);
      },
      "p"_a, "triangle"_a, "margin"_a, "(closest point inside the shrunk triangle, whether p was inside).");

  nb::class_<TorqueGuard>(m, "TorqueGuard", "The safety layer's per-tick torque guard (see SafetyLayer.filter).")
      .def(nb::init<const Eigen::VectorXd&, const Eigen::VectorXd&, const Eigen::VectorXd&, const Eigen::VectorXd&,
                    double>(),
           "effort"_a, "lower"_a, "upper"_a, "velocity"_a, "damping"_a)
      .def_prop_ro("size", &TorqueGuard::size)
      .def(
          "apply",
          [](const TorqueGuard& g, const Eigen::Ref<const Eigen::VectorXd>& tau,
             const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v, bool fallen,
             bool guard_joints) {
            const auto n = static_cast<Eigen::Index>(g.size());
            if (tau.size() != n || q.size() != n || v.size() != n) {
              throw nb::value_error(
                  ("TorqueGuard.apply: tau, q and v must have " + std::to_string(n) + " values").c_str());
            }
            Eigen::VectorXd out(n);
            const GuardFlags f = g.apply(tau, q, v, fallen, guard_joints, out);
            return std::make_tuple(out, f.guarded, f.saturated);
          },
          "tau"_a, "q"_a, "v"_a, "fallen"_a, "guard_joints"_a,
          "(torque, guarded, saturated): damping when fallen or non-finite, joint guards, effort clamp.");

  nb::class_<DetectorParams>(m, "ContactDetectorParams", "Thresholds of ContactDetector (see DetectorParams).")
      .def(nb::init<>())
      .def_rw("force_on", &DetectorParams::force_on)
      .def_rw("force_off", &DetectorParams::force_off)
      .def_rw("speed_max", &DetectorParams::speed_max)
      .def_rw("early_phase", &DetectorParams::early_phase)
      .def_rw("off_ticks", &DetectorParams::off_ticks)
      .def_rw("clearance_tol", &DetectorParams::clearance_tol)
      .def_rw("confirm_ticks", &DetectorParams::confirm_ticks)
      .def_rw("confirm_window", &DetectorParams::confirm_window)
      .def_rw("arrive_force", &DetectorParams::arrive_force)
      .def_rw("max_late_ticks", &DetectorParams::max_late_ticks);

  nb::class_<ContactDetector>(m, "ContactDetector", "The touchdown state machine of pronghorn.planning.contact.")
      .def(nb::init<const DetectorParams&>(), "params"_a)
      .def(
          "update",
          [](ContactDetector& d, int foot, bool scheduled, double phase, double force, double speed,
             std::optional<double> clearance, bool blocked) {
            return static_cast<int>(d.update(leg_or_raise(foot), scheduled, phase, force, speed, clearance.has_value(),
                                             clearance.value_or(0.0), blocked));
          },
          "foot"_a, "scheduled_stance"_a, "swing_phase"_a, "force_n"_a, "speed"_a, "clearance"_a = nb::none(),
          "blocked"_a = false, "New state: 0 swing, 1 stance, 2 late, 3 lost.")
      .def(
          "lose", [](ContactDetector& d, int foot) { d.lose(leg_or_raise(foot)); }, "foot"_a,
          "The foot's foothold gave way: late again, its next touchdown on fresh evidence.")
      .def_rw("max_late_ticks", &ContactDetector::max_late_ticks);

  nb::class_<LocomotionCoreParams>(m, "LocomotionCoreParams", "The per-tick parameters (see LocomotionParams).")
      .def(nb::init<>())
      .def_rw("base_height", &LocomotionCoreParams::base_height)
      .def_rw("shift_omega", &LocomotionCoreParams::shift_omega)
      .def_rw("margin", &LocomotionCoreParams::margin)
      .def_rw("liftoff_margin", &LocomotionCoreParams::liftoff_margin)
      .def_rw("load_ramp_max", &LocomotionCoreParams::load_ramp_max)
      .def_rw("reach_speed", &LocomotionCoreParams::reach_speed)
      .def_rw("reach_depth", &LocomotionCoreParams::reach_depth)
      .def_rw("block_depth", &LocomotionCoreParams::block_depth)
      .def_rw("late_wait_s", &LocomotionCoreParams::late_wait_s)
      .def_rw("late_wait_trot_s", &LocomotionCoreParams::late_wait_trot_s)
      .def_rw("horizontal_end", &LocomotionCoreParams::horizontal_end)
      .def_rw("settle_s", &LocomotionCoreParams::settle_s)
      .def_rw("drop_depth", &LocomotionCoreParams::drop_depth)
      .def_rw("reach_speed_trot", &LocomotionCoreParams::reach_speed_trot)
      .def_rw("lean_speed", &LocomotionCoreParams::lean_speed);

  nb::class_<LocomotionCore>(m, "LocomotionCore",
                             "The planner's per-tick path: begin → start_swing per lift-off → track → finish.")
      .def_ro_static("LOST_BIT", &LocomotionCore::kLostBit,
                     "track(): LOST_BIT << leg, a stance foot that lost its foothold")
      .def(
          "__init__",
          [](LocomotionCore* self, std::shared_ptr<RobotModel> model, WholeBodyController& ctrl,
             const std::vector<std::string>& feet, const std::array<double, kLegs>& radius,
             const std::array<int, kLegs>& foot_tasks, int base_task, int base_rot_task, double weight,
             const DetectorParams& detector, const Eigen::Matrix<double, kLegs, 3>& anchors, double yaw,
             const Eigen::Vector2d& base_xy) {
            if (feet.size() != kLegs) throw nb::value_error("four feet (LF, LH, RF, RH)");
            LocomotionSetup setup;
            for (int i = 0; i < kLegs; ++i) {
              const int pt = model->point_index(feet[static_cast<std::size_t>(i)]);
              if (pt < 0)
                throw nb::value_error(("unknown contact point '" + feet[static_cast<std::size_t>(i)] + "'").c_str());
              setup.foot_frames[static_cast<std::size_t>(i)] = model->point_frame(pt);
              const double r = radius[static_cast<std::size_t>(i)];
              if (!(std::isfinite(r) && r >= 0.0)) throw nb::value_error("foot radii must be finite and >= 0");
              setup.radius[static_cast<std::size_t>(i)] = r;  // the sphere's, also with a fixed-centre model
            }
            for (int t : foot_tasks)
              if (t < 0 || t >= ctrl.num_tasks()) throw nb::value_error("foot task index out of range");
            if (base_task < 0 || base_task >= ctrl.num_tasks() || base_rot_task < 0 ||
                base_rot_task >= ctrl.num_tasks())
              throw nb::value_error("base task index out of range");
            if (!(std::isfinite(weight) && weight > 0.0)) throw nb::value_error("weight must be > 0");
            setup.foot_tasks = foot_tasks;
            setup.base_task = base_task;
            setup.base_rot_task = base_rot_task;
            setup.weight = weight;
            std::array<Vec3, kLegs> a;
            for (int i = 0; i < kLegs; ++i) a[static_cast<std::size_t>(i)] = anchors.row(i).transpose();
            new (self) LocomotionCore(model, &ctrl, setup, detector, a, yaw, base_xy);
          },
          "model"_a, "ctrl"_a, "feet"_a, "radius"_a, "foot_tasks"_a, "base_task"_a, "base_rot_task"_a, "weight"_a,
          "detector"_a, "anchors"_a, "yaw"_a, "base_xy"_a, nb::keep_alive<1, 3>())
      .def_rw("params", &LocomotionCore::params)
      .def(
          "set_gait",
          [](LocomotionCore& c, int kind, double period, double duty, const std::array<double, kLegs>& offsets,
             double step_height, double t0) { c.set_gait(gait_spec(kind, period, duty, offsets, step_height), t0); },
          "kind"_a, "period"_a, "duty"_a, "offsets"_a, "step_height"_a, "t0"_a)
      .def(
          "request_gait",
          [](LocomotionCore& c, int kind, double period, double duty, const std::array<double, kLegs>& offsets,
             double step_height) { c.request_gait(gait_spec(kind, period, duty, offsets, step_height)); },
          "kind"_a, "period"_a, "duty"_a, "offsets"_a, "step_height"_a)
      .def("clear_request", &LocomotionCore::clear_request)
      .def(
          "set_command",
          [](LocomotionCore& c, const Eigen::Vector3d& cmd) {
            if (!cmd.allFinite()) throw nb::value_error("velocity command contains NaN or Inf");
            c.set_command(cmd);
          },
          "cmd"_a)
      .def(
          "set_terrain",
          [](LocomotionCore& c, const Eigen::Vector3d& plane_normal, double offset, const Eigen::Vector3d& normal) {
            if (!plane_normal.allFinite() || !normal.allFinite() || !std::isfinite(offset) || plane_normal.z() < 0.1 ||
                normal.z() < 0.1)
              throw nb::value_error("terrain normals must be finite and point up");
            c.set_terrain(plane_normal, offset, normal);
          },
          "plane_normal"_a, "plane_offset"_a, "normal"_a)
      .def("contacts_reset", &LocomotionCore::contacts_reset)
      .def(
          "reanchor",
          [](LocomotionCore& c, const Eigen::Matrix<double, kLegs, 3>& anchors, double yaw,
             const Eigen::Vector2d& base_xy) {
            if (!anchors.allFinite() || !std::isfinite(yaw) || !base_xy.allFinite())
              throw nb::value_error("reanchor: anchors, yaw and base position must be finite");
            std::array<Vec3, kLegs> a;
            for (int i = 0; i < kLegs; ++i) a[static_cast<std::size_t>(i)] = anchors.row(i).transpose();
            c.reanchor(a, yaw, base_xy);
          },
          "anchors"_a, "yaw"_a, "base_xy"_a,
          "All four feet down at anchors (4 × 3, world), standing, heading yaw, the base reference at base_xy.")
      .def(
          "begin",
          [](LocomotionCore& c, const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v,
             double dt) {
            if (q.size() < 7 || v.size() < 6 || !q.allFinite() || !v.allFinite())
              throw nb::value_error("q and v must be finite robot states");
            if (!(dt > 0.0 && dt < 1.0)) throw nb::value_error("dt must be in (0, 1) s");
            return c.begin(q, v, dt);
          },
          "q"_a, "v"_a, "dt"_a, "Bits 0–3: legs lifting off now; bit 4: a requested gait took effect.")
      .def(
          "start_swing",
          [](LocomotionCore& c, int leg, const Eigen::Vector3d& p1) {
            if (!p1.allFinite()) throw nb::value_error("foothold contains NaN or Inf");
            c.start_swing(leg_or_raise(leg), p1);
          },
          "leg"_a, "foothold"_a)
      .def(
          "retarget_swing",
          [](LocomotionCore& c, int leg, const Eigen::Vector3d& p1) {
            if (!p1.allFinite()) throw nb::value_error("foothold contains NaN or Inf");
            return c.retarget_swing(leg_or_raise(leg), p1);
          },
          "leg"_a, "foothold"_a,
          "Move a swing's foothold on its way (smoothly); False when it is not in the first half of its motion.")
      .def("track", &LocomotionCore::track, "dt"_a,
           "Bits 0–3: legs that touched down; bits 8–11: stance legs whose foothold gave way (late again).")
      .def("finish", &LocomotionCore::finish, "dt"_a)
      .def_prop_ro("clock", &LocomotionCore::clock)
      .def_prop_ro("yaw", &LocomotionCore::yaw)
      .def_prop_ro("tick_yaw", &LocomotionCore::tick_yaw)
      .def_prop_ro("waiting", &LocomotionCore::waiting)
      .def_prop_ro("holding", &LocomotionCore::holding)
      .def_prop_ro("gait_kind", [](const LocomotionCore& c) { return static_cast<int>(c.gait().kind); })
      .def_prop_ro("gait_t0", &LocomotionCore::gait_t0)
      .def_prop_ro("has_pending", &LocomotionCore::has_pending)
      .def_prop_ro("stance",
                   [](const LocomotionCore& c) {
                     std::array<bool, kLegs> out{};
                     for (int i = 0; i < kLegs; ++i) out[static_cast<std::size_t>(i)] = c.stance(i);
                     return out;
                   })
      .def_prop_ro("t_down",
                   [](const LocomotionCore& c) {
                     std::array<double, kLegs> out{};
                     for (int i = 0; i < kLegs; ++i) out[static_cast<std::size_t>(i)] = c.t_down(i);
                     return out;
                   })
      .def("anchor", [](const LocomotionCore& c, int leg) { return Eigen::Vector3d(c.anchor(leg_or_raise(leg))); })
      .def("foot_position",
           [](const LocomotionCore& c, int leg) { return Eigen::Vector3d(c.foot_position(leg_or_raise(leg))); })
      .def("phase", [](const LocomotionCore& c, int leg) { return phase_tuple(c.phase(leg_or_raise(leg))); })
      .def("contact_state",
           [](const LocomotionCore& c, int leg) { return static_cast<int>(c.contact_state(leg_or_raise(leg))); })
      .def("estimator_contacts", &LocomotionCore::estimator_contacts)
      .def(
          "evidence",
          [](const LocomotionCore& c, int leg) {
            const auto& e = c.evidence(leg_or_raise(leg));
            return std::make_tuple(e.force_n, e.speed, e.clearance, e.blocked);
          },
          "leg"_a, "Contact evidence of the last track(): (normal force, speed, clearance, blocked).")
      .def_prop_ro("base_position", [](const LocomotionCore& c) { return Eigen::Vector3d(c.base_position()); })
      .def_prop_ro(
          "contact_velocities", [](const LocomotionCore& c) { return Eigen::MatrixXd(c.contact_velocities()); },
          "Each foot's contact-point velocity (4 × 3, world) at the last begin: v − r ω × n.")
      .def_prop_ro("base_velocity_world",
                   [](const LocomotionCore& c) { return Eigen::Vector3d(c.base_velocity_world()); })
      .def(
          "set_height_scale",
          [](LocomotionCore& c, double target) {
            if (!(std::isfinite(target) && target > 0.0 && target <= 1.0))
              throw nb::value_error("height scale must be in (0, 1]");
            c.set_height_scale(target);
          },
          "target"_a, "The base's height over the terrain as a fraction of base_height (reached at lean_speed).")
      .def_prop_ro("height_scale", &LocomotionCore::height_scale)
      .def_prop_rw(
          "terrain_glide", [](const LocomotionCore& c) { return c.terrain_glide(); },
          [](LocomotionCore& c, bool on) { c.set_terrain_glide(on); },
          "Whether the base's tilt and height glide to a new terrain estimate (else: taken at once)")
      .def_prop_ro("command_velocity_world",
                   [](const LocomotionCore& c) { return Eigen::Vector3d(c.command_velocity_world()); })
      .def_prop_ro("reference_xy", [](const LocomotionCore& c) { return Eigen::Vector2d(c.reference_xy()); })
      .def_prop_ro("reference_velocity",
                   [](const LocomotionCore& c) { return Eigen::Vector2d(c.reference_velocity()); })
      .def_prop_ro("com_offset_xy", [](const LocomotionCore& c) { return Eigen::Vector2d(c.com_offset_xy()); });
}
