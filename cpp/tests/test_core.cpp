// GoogleTest suite of the core: projector identities, dynamics closure,
// decoupling, hierarchy and allocation-freedom of a tick; the EKF at rest,
// its input checks and allocation-freedom. The URDF comes from
// the environment variable PRONGHORN_URDF (the repaired ANYmal C file that
// `python -m pronghorn.model` writes); `make test` sets it.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <atomic>
#include <cstdlib>
#include <limits>
#include <new>
#include <random>

#include "pronghorn/controller.hpp"
#include "pronghorn/ekf.hpp"
#include "pronghorn/torque_guard.hpp"

// ---- heap allocation counter (global operator new) ----
static std::atomic<long> g_allocations{0};
static std::atomic<bool> g_counting{false};
void* operator new(std::size_t n) {
  if (g_counting.load()) ++g_allocations;
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void* operator new[](std::size_t n) {
  if (g_counting.load()) ++g_allocations;
  void* p = std::malloc(n ? n : 1);
  if (!p) throw std::bad_alloc();
  return p;
}
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace pronghorn;

namespace {

std::shared_ptr<RobotModel> make_model() {
  const char* urdf = std::getenv("PRONGHORN_URDF");
  if (!urdf) throw std::runtime_error("set PRONGHORN_URDF to the repaired ANYmal C URDF");
  std::vector<ContactPointSpec> pts;
  for (const char* leg : {"LF", "LH", "RF", "RH"}) pts.push_back({leg, std::string(leg) + "_FOOT", Vec3(0, 0, 0.0225)});
  pts.push_back({"prong_left", "base", Vec3(0.22, 0.09, -0.26), 0.02});
  pts.push_back({"prong_right", "base", Vec3(0.22, -0.09, -0.26), 0.02});
  return std::make_shared<RobotModel>(urdf, pts);
}

Eigen::VectorXd stand_q() {
  Eigen::VectorXd q(19);
  q << 0, 0, 0.55, 0, 0, 0, 1, -0.1, 0.7, -1.0, -0.1, -0.7, 1.0, 0.1, 0.7, -1.0, 0.1, -0.7, 1.0;
  return q;
}

struct Fixture : ::testing::Test {
  void SetUp() override {
    model = make_model();
    ctrl = std::make_unique<WholeBodyController>(model, ControllerOptions{});
    std::string err;
    base = ctrl->add_task("base", {true, true, true, true, true, true}, 1, &err);
    ASSERT_GE(base, 0) << err;
    q = stand_q();
    std::mt19937 rng(3);
    std::normal_distribution<double> n(0.0, 1.0);
    v = Eigen::VectorXd::Zero(18);
    for (int i = 0; i < 18; ++i) v(i) = 0.2 * n(rng);
    // reference 2 cm away so the tasks do work
    ASSERT_TRUE(
        ctrl->set_task_reference(base, Vec3(0.02, -0.01, 0.53), Mat3::Identity(), Vec6::Zero(), Vec6::Zero(), &err));
  }
  std::shared_ptr<RobotModel> model;
  std::unique_ptr<WholeBodyController> ctrl;
  int base = -1;
  Eigen::VectorXd q, v;
};

void expect_projector_identities(const WholeBodyController& c, const BMat<kMaxContactDim, kMaxNv>& Jc, int rank) {
  const MatNv P = c.projector();
  EXPECT_LT((P * P - P).norm(), 1e-10);
  EXPECT_LT((P - P.transpose()).norm(), 1e-10);
  EXPECT_LT((Jc * P).norm(), 1e-10);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(P);
  int rank_p = 0;
  for (int i = 0; i < svd.singularValues().size(); ++i) rank_p += svd.singularValues()(i) > 1e-8 ? 1 : 0;
  EXPECT_EQ(rank_p, 18 - rank);
  EXPECT_EQ(c.contact_rank(), rank);
}

BMat<kMaxContactDim, kMaxNv> contact_jacobian(const RobotModel& m, const std::vector<std::string>& names,
                                              const Eigen::VectorXd& q, const Eigen::VectorXd& v) {
  auto d = m.make_data();
  m.compute(q, v, *d);
  BMat<kMaxContactDim, kMaxNv> Jc(3 * static_cast<int>(names.size()), 18);
  BMat<6, kMaxNv> J(6, 18);
  for (std::size_t i = 0; i < names.size(); ++i) {
    const int point = m.point_index(names[i]);
    m.frame_jacobian(m.point_frame(point), *d, J);
    // material point at the bottom of the sphere (flat ground): v_c = v_o + ω × (0, 0, −r)
    const Vec3 down(0, 0, -m.point_radius(point));
    for (int j = 0; j < 18; ++j)
      Jc.block<3, 1>(3 * static_cast<int>(i), j) = J.block<3, 1>(0, j) + J.block<3, 1>(3, j).cross(down);
  }
  return Jc;
}

}  // namespace

TEST_F(Fixture, ProjectorIdentitiesForEveryContactSet) {
  const std::vector<std::pair<std::vector<std::string>, int>> sets = {
      {{"LF", "LH", "RF", "RH"}, 12},
      {{"LH", "RF", "RH"}, 9},
      {{"prong_left", "LH", "RH"}, 9},
      {{"prong_left", "prong_right", "LH", "RH"}, 11},
      {{}, 0},
  };
  for (const auto& [names, rank] : sets) {
    std::string err;
    ASSERT_TRUE(ctrl->set_contacts(names, &err)) << err;
    ctrl->compute(q, v);
    expect_projector_identities(*ctrl, contact_jacobian(*model, names, q, v), rank);
  }
}

TEST_F(Fixture, OutputClosesTheFullDynamicsAndDecouples) {
  for (const std::vector<std::string>& names : {std::vector<std::string>{"LF", "LH", "RF", "RH"},
                                                {"LH", "RF", "RH"},
                                                {"prong_left", "prong_right", "LH", "RH"}}) {
    std::string err;
    ASSERT_TRUE(ctrl->set_contacts(names, &err)) << err;
    const Status s = ctrl->compute(q, Eigen::VectorXd::Zero(18));
    // On three legs the nominal CoM lies on the support diagonal: the hard QP may
    // legitimately fail there, the relaxed one must not.
    if (names.size() == 3) {
      ASSERT_NE(s, Status::kQpFailed) << status_message(s);
    } else {
      ASSERT_EQ(s, Status::kOk) << status_message(s);
    }
    auto d = model->make_data();
    model->compute(q, Eigen::VectorXd::Zero(18), *d);
    const auto Jc = contact_jacobian(*model, names, q, Eigen::VectorXd::Zero(18));
    Eigen::VectorXd Btau = Eigen::VectorXd::Zero(18);
    Btau.tail(12) = ctrl->tau();
    const Eigen::VectorXd residual =
        model->mass_matrix(*d) * ctrl->qdd() + model->nonlinear_effects(*d) - Btau - Jc.transpose() * ctrl->lambda();
    EXPECT_LT(residual.norm(), 1e-6) << "contacts " << names.size();
    EXPECT_LT((Jc * ctrl->qdd()).norm(), 1e-6);  // v = 0: no drift
    // P B τ_c = 0 (the hard QP's promise)
    Eigen::VectorXd Btc = Eigen::VectorXd::Zero(18);
    Btc.tail(12) = ctrl->tau_c();
    if (s == Status::kOk) EXPECT_LT((ctrl->projector() * Btc).norm(), 1e-6);
    // friction pyramid and torque limits
    for (int c = 0; c < static_cast<int>(names.size()); ++c) {
      const Vec3 f = ctrl->lambda().segment<3>(3 * c);
      EXPECT_GE(f.z(), -1e-6);
      EXPECT_LE(std::abs(f.x()), 0.6 / std::sqrt(2.0) * f.z() + 1e-6);
      EXPECT_LE(std::abs(f.y()), 0.6 / std::sqrt(2.0) * f.z() + 1e-6);
    }
    EXPECT_LE(ctrl->tau().cwiseAbs().maxCoeff(), 80.0 + 1e-9);
  }
}

TEST_F(Fixture, RelaxedQpLeavesTheSwingLegToItsTask) {
  // On three legs at μ 0.05 the hard QP is infeasible; the relaxed QP may trade tracking for
  // friction with the stance legs, never with a joint no contact moves (the lifted leg's)
  std::string err;
  const std::vector<std::string> names{"LH", "RF", "RH"};
  ASSERT_TRUE(ctrl->set_contacts(names, &err)) << err;
  ASSERT_TRUE(ctrl->set_mu(0.05, &err)) << err;
  const Eigen::VectorXd v0 = Eigen::VectorXd::Zero(18);
  ctrl->options().relaxed_keeps_swing = true;
  ASSERT_EQ(ctrl->compute(q, v0), Status::kQpRelaxed);
  const auto Jc = contact_jacobian(*model, names, q, v0);
  int free = 0;
  for (int j = 0; j < 12; ++j) {
    if (!Jc.col(6 + j).isZero(0.0)) continue;
    ++free;
    ASSERT_LE(std::abs(ctrl->tau_m()(j)), 80.0);
    EXPECT_NEAR(ctrl->tau_c()(j), 0.0, 1e-9) << "joint " << j;
  }
  EXPECT_EQ(free, 3);
  EXPECT_GT(ctrl->tau_c().norm(), 1e-3);  // the stance legs' τ_c did change
  // locomotion's default: the relaxed QP may bend the swing leg
  ctrl->options().relaxed_keeps_swing = false;
  ASSERT_EQ(ctrl->compute(q, v0), Status::kQpRelaxed);
  double swing_tau_c = 0.0;
  for (int j = 0; j < 12; ++j)
    if (Jc.col(6 + j).isZero(0.0)) swing_tau_c = std::max(swing_tau_c, std::abs(ctrl->tau_c()(j)));
  EXPECT_GT(swing_tau_c, 0.1);
}

TEST_F(Fixture, SwingTaskIsUnaffectedByTheBaseTask) {
  std::string err;
  // Lying on both prongs and the rear feet (the hard QP is feasible there), LF in the air in 3D.
  ASSERT_TRUE(ctrl->set_contacts({"prong_left", "prong_right", "LH", "RH"}, &err));
  const int foot = ctrl->add_task("LF", {true, true, true, false, false, false}, 0, &err);
  ASSERT_GE(foot, 0) << err;
  auto d = model->make_data();
  model->compute(q, v, *d);
  ASSERT_EQ(ctrl->compute(q, v), Status::kOk);
  EXPECT_LT(ctrl->hierarchy_residual().norm(), 1e-8);
  // change the base reference: the foot's commanded acceleration must not change
  BMat<6, kMaxNv> Jf(6, 18);
  model->frame_jacobian(model->frame_id("LF"), *d, Jf);
  const Vec6 drift = model->frame_drift(model->frame_id("LF"), *d);
  const Vec6 acc1 = Jf * ctrl->qdd() + drift;
  ASSERT_TRUE(ctrl->set_task_reference(base, Vec3(-0.03, 0.04, 0.50), Eigen::AngleAxisd(0.1, Vec3::UnitX()).matrix(),
                                       Vec6::Zero(), Vec6::Zero(), &err));
  ASSERT_EQ(ctrl->compute(q, v), Status::kOk);
  const Vec6 acc2 = Jf * ctrl->qdd() + drift;
  EXPECT_LT((acc1.head<3>() - acc2.head<3>()).norm(), 1e-6);
  EXPECT_GT((ctrl->qdd()).norm(), 1e-3);
}

TEST_F(Fixture, TrotPairRealizesTheSwingLevelExactly) {
  // Two diagonal feet: a rigid rotation about the line through them moves no joint, so the
  // constrained space (12) has one passive direction. The swing level must still get exactly
  // its acceleration, whatever the base asks, and the output must close the full dynamics;
  // the least-squares torque (actuated_hierarchy off) realizes neither level, which is what
  // this test tells apart.
  std::string err;
  ASSERT_TRUE(ctrl->set_contacts({"LF", "RH"}, &err)) << err;
  const std::array<std::string, 2> swing = {"RF", "LH"};
  std::array<int, 2> feet{};
  auto d = model->make_data();
  model->compute(q, v, *d);
  for (std::size_t i = 0; i < 2; ++i) {
    feet[i] = ctrl->add_task(swing[i], {true, true, true, false, false, false}, 0, &err);
    ASSERT_GE(feet[i], 0) << err;
    Vec3 p;
    Mat3 R;
    model->frame_pose(model->frame_id(swing[i]), *d, p, R);
    ASSERT_TRUE(ctrl->set_task_reference(feet[i], p + Vec3(0.02, 0.0, 0.04), Mat3::Identity(), Vec6::Zero(),
                                         Vec6::Zero(), &err));
  }
  const auto Jc = contact_jacobian(*model, {"LF", "RH"}, q, v);
  auto swing_error = [&]() {  // realized minus commanded swing acceleration [m/s²]
    double e = 0.0;
    for (std::size_t i = 0; i < 2; ++i) {
      BMat<6, kMaxNv> J(6, 18);
      const int fid = model->frame_id(swing[i]);
      model->frame_jacobian(fid, *d, J);
      const Vec3 acc = (J * ctrl->qdd()).head<3>() + model->frame_drift(fid, *d).head<3>();
      e = std::max(e, (acc - ctrl->task(feet[i]).acc_des.head<3>()).norm());
    }
    return e;
  };
  ASSERT_NE(ctrl->compute(q, v), Status::kQpFailed);
  EXPECT_EQ(ctrl->passive_dim(), 1);
  ASSERT_FALSE(ctrl->saturated());
  EXPECT_LT(swing_error(), 1e-6) << "swing acceleration error";
  Eigen::VectorXd Btau = Eigen::VectorXd::Zero(18);
  Btau.tail(12) = ctrl->tau();
  const Eigen::VectorXd residual =
      model->mass_matrix(*d) * ctrl->qdd() + model->nonlinear_effects(*d) - Btau - Jc.transpose() * ctrl->lambda();
  EXPECT_LT(residual.norm(), 1e-6);
  // a different base reference leaves the swing acceleration alone
  const Vec6 acc_des0 = ctrl->task(feet[0]).acc_des;
  ASSERT_TRUE(ctrl->set_task_reference(base, Vec3(-0.03, 0.04, 0.50), Eigen::AngleAxisd(0.1, Vec3::UnitX()).matrix(),
                                       Vec6::Zero(), Vec6::Zero(), &err));
  ASSERT_NE(ctrl->compute(q, v), Status::kQpFailed);
  EXPECT_LT(swing_error(), 1e-6);
  EXPECT_LT((ctrl->task(feet[0]).acc_des - acc_des0).norm(), 1e-12);
  // the least-squares torque misses the swing level
  ctrl->options().actuated_hierarchy = false;
  ctrl->compute(q, v);
  EXPECT_GT(swing_error(), 1e-2);
}

TEST_F(Fixture, EmptyContactSetIsAFlightPhase) {
  std::string err;
  ASSERT_TRUE(ctrl->set_contacts({}, &err));
  EXPECT_EQ(ctrl->compute(q, v), Status::kOk);
  EXPECT_LT((ctrl->projector() - MatNv::Identity(18, 18)).norm(), 1e-12);
  EXPECT_TRUE(ctrl->tau().allFinite());
}

TEST_F(Fixture, BadInputIsRejectedWithFiniteOutput) {
  std::string err;
  ASSERT_TRUE(ctrl->set_contacts({"LF", "LH", "RF", "RH"}, &err));
  Eigen::VectorXd bad = q;
  bad(4) = std::nan("");
  EXPECT_EQ(ctrl->compute(bad, v), Status::kNonFinite);
  EXPECT_TRUE(ctrl->tau().allFinite());
  EXPECT_EQ(ctrl->compute(q.head(10), v), Status::kBadSize);
  bad = q;
  bad.segment<4>(3) << 0, 0, 0, 2;
  EXPECT_EQ(ctrl->compute(bad, v), Status::kBadQuaternion);
  EXPECT_FALSE(ctrl->set_contacts({"LF", "LF"}, &err));
  EXPECT_FALSE(ctrl->set_contacts({"nose"}, &err));
  EXPECT_FALSE(ctrl->set_mu(0.0, &err));
  EXPECT_LT(ctrl->add_task("no_such_frame", {true, true, true, false, false, false}, 0, &err), 0);
}

TEST_F(Fixture, TickAllocatesNoHeapMemoryAfterWarmUp) {
  std::string err;
  const int foot = ctrl->add_task("LF_FOOT", {true, true, true, true, true, false}, 0, &err);
  ASSERT_GE(foot, 0);
  const std::vector<std::vector<std::string>> sets = {{"LF", "LH", "RF", "RH"},
                                                      {"LH", "RF", "RH"},
                                                      {"prong_left", "prong_right", "LH", "RH"},
                                                      {"LH", "RF"}};  // a trot pair: one passive direction
  for (const auto& names : sets) {
    ASSERT_TRUE(ctrl->set_contacts(names, &err));
    ctrl->set_task_active(foot, names.size() <= 3, &err);
    for (int i = 0; i < 3; ++i) ctrl->compute(q, v);  // warm-up
    g_allocations = 0;
    g_counting = true;
    for (int i = 0; i < 50; ++i) ctrl->compute(q, v);
    g_counting = false;
    EXPECT_EQ(g_allocations.load(), 0) << "contacts " << names.size();
  }
}

TEST_F(Fixture, StructuredQpEqualsTheDenseQp) {
  // Same problem through the block-diagonal path (feet on separate legs) and the dense one.
  const std::vector<std::string> names = {"LF", "LH", "RF", "RH"};
  const auto Jc = contact_jacobian(*model, names, q, v);
  BVec<kMaxContactDim> lambda0(12);
  lambda0 << 2, -1, 120, -3, 2, 140, 1, 3, 130, -2, -2, 125;
  VecNv r0 = VecNv::Zero(18);
  r0.head(6) = Jc.leftCols(6).transpose() * lambda0;
  r0.tail(12) << 3, -8, 12, -2, 9, -11, 4, -7, 13, -1, 8, -12;
  BMat<kMaxContacts, 3> normals(4, 3);
  normals.setZero();
  normals.col(2).setOnes();
  const BVec<kMaxNv> tau_m = BVec<kMaxNv>::Zero(12), tau_max = BVec<kMaxNv>::Constant(12, 80.0);
  int legs[kMaxContacts][3];
  for (int c = 0; c < 4; ++c)
    for (int a = 0; a < 3; ++a) legs[c][a] = 3 * (model->point_index(names[c])) + a;  // LF, LH, RF, RH order
  ContactQp qp(12, 6);
  ContactQp::Settings s;
  BVec<kMaxContactDim> l_dense, l_struct;
  BVec<kMaxNv> t_dense, t_struct;
  ASSERT_EQ(qp.solve_hard(4, Jc, normals, r0, tau_m, tau_max, s, l_dense, t_dense), QpOutcome::kSolved);
  ASSERT_TRUE(qp.structured_equality(4, Jc, normals, r0, tau_m, tau_max, s, legs, l_struct, t_struct));
  EXPECT_LT((l_dense - l_struct).norm(), 1e-6 * l_dense.norm());
  EXPECT_LT((t_dense - t_struct).norm(), 1e-6 * (1.0 + t_dense.norm()));
}

TEST_F(Fixture, PseudoInverseAndParticularSolution) {
  // J_c⁺ b solves J_c x = b with x in range(J_cᵀ) (P x = 0); particular_solve solves J_c x = b.
  for (const std::vector<std::string>& names :
       {std::vector<std::string>{"LF", "LH", "RF", "RH"}, {"prong_left", "prong_right", "LH", "RH"}}) {
    const auto Jc = contact_jacobian(*model, names, q, v);
    ContactProjection proj;
    proj.compute(Jc, 18, 1e-8);
    BVec<kMaxContactDim> b = Jc * Eigen::VectorXd::LinSpaced(18, -1.0, 1.0);  // consistent right-hand side
    VecNv x, s;
    proj.pinv_solve(b, x);
    proj.particular_solve(b, s);
    EXPECT_LT((Jc * x - b).norm(), 1e-9);
    EXPECT_LT((Jc * s - b).norm(), 1e-9);
    EXPECT_LT((proj.projector() * x).norm(), 1e-9);
  }
}

// ---------------------------------------------------------------- EKF

namespace {

struct EkfFixture : ::testing::Test {
  void SetUp() override {
    model = make_model();
    ekf = std::make_unique<LeggedEkf>(model, std::array<std::string, 4>{"LF", "LH", "RF", "RH"},
                                      std::array<double, 4>{0.03, 0.03, 0.03, 0.03}, params());
    q = stand_q();
    q.segment<4>(3) << 0.0, 0.0, std::sin(0.2), std::cos(0.2);  // yawed by 0.4 rad
    v = Eigen::VectorXd::Zero(18);
    ASSERT_EQ(ekf->reset(q, v), EkfStatus::kOk);
    R0 = Eigen::Quaterniond(q(6), q(3), q(4), q(5)).toRotationMatrix();
    acc = R0.transpose() * Vec3(0.0, 0.0, 9.81);  // specific force of a robot at rest
    gyro.setZero();
    q_j = q.tail(12);
    qd_j = Eigen::VectorXd::Zero(12);
  }
  static EkfParams params() {
    EkfParams p;
    p.imu_offset = Vec3(0.2488, 0.00835, 0.04628);
    return p;
  }
  std::shared_ptr<RobotModel> model;
  std::unique_ptr<LeggedEkf> ekf;
  Eigen::VectorXd q, v, q_j, qd_j;
  Mat3 R0;
  Eigen::VectorXd acc = Eigen::VectorXd::Zero(3), gyro = Eigen::VectorXd::Zero(3);
};

}  // namespace

TEST_F(EkfFixture, PerfectReadingsOfAStandingRobotKeepTheEstimate) {
  for (const std::array<bool, 4>& stance :
       {std::array<bool, 4>{true, true, true, true}, {true, false, false, true}, {false, false, false, false}}) {
    ASSERT_EQ(ekf->reset(q, v), EkfStatus::kOk);
    const LeggedEkf::FeetMat feet0 = ekf->feet_W();
    for (int k = 0; k < 2000; ++k) ASSERT_EQ(ekf->step(acc, gyro, q_j, qd_j, stance, 0.0025), EkfStatus::kOk);
    Eigen::VectorXd qe(19), ve(18);
    ekf->state(qe, ve);
    EXPECT_LT((qe.head<3>() - q.head<3>()).norm(), 1e-9);
    EXPECT_NEAR(std::abs(qe.segment<4>(3).dot(q.segment<4>(3))), 1.0, 1e-12);
    EXPECT_LT((ekf->R_WB() - R0).norm(), 1e-9);
    EXPECT_LT(ve.norm(), 1e-9);
    EXPECT_LT(ekf->bias_acc().norm(), 1e-9);
    EXPECT_LT(ekf->bias_gyro().norm(), 1e-9);
    EXPECT_LT((ekf->feet_W() - feet0).norm(), 1e-9);
    const LeggedEkf::MatErr P = ekf->covariance();
    EXPECT_EQ((P - P.transpose()).norm(), 0.0);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<LeggedEkf::MatErr>(P).eigenvalues().minCoeff(), 0.0);
    for (int i = 0; i < 4; ++i) {  // stance feet stay known, swing feet become unknown
      const double var = P.block<3, 3>(9 + 3 * i, 9 + 3 * i).trace() / 3.0;
      if (stance[i]) {
        EXPECT_LT(var, 1e-4);
      } else {
        EXPECT_GT(var, 1.0);
      }
    }
  }
}

TEST_F(EkfFixture, BadInputIsRejectedAndLeavesTheStateUnchanged) {
  const std::array<bool, 4> all{true, true, true, true};
  ASSERT_EQ(ekf->step(acc, gyro, q_j, qd_j, all, 0.0025), EkfStatus::kOk);
  const LeggedEkf::MatErr P1 = ekf->covariance();
  const Vec3 p1 = ekf->p_W();
  const LeggedEkf::FeetMat f1 = ekf->feet_W();
  Eigen::VectorXd nan_acc = acc;
  nan_acc(1) = std::numeric_limits<double>::quiet_NaN();
  Eigen::VectorXd inf_qd = qd_j;
  inf_qd(4) = std::numeric_limits<double>::infinity();
  const Eigen::VectorXd huge_acc = Vec3(1e200, 0.0, 0.0);  // finite, but overflows the covariance
  EXPECT_EQ(ekf->step(nan_acc, gyro, q_j, qd_j, all, 0.0025), EkfStatus::kNonFinite);
  EXPECT_EQ(ekf->step(acc, gyro, q_j, inf_qd, all, 0.0025), EkfStatus::kNonFinite);
  EXPECT_EQ(ekf->step(acc.head(2), gyro, q_j, qd_j, all, 0.0025), EkfStatus::kBadSize);
  EXPECT_EQ(ekf->step(acc, gyro, q_j.head(11), qd_j, all, 0.0025), EkfStatus::kBadSize);
  EXPECT_EQ(ekf->step(acc, gyro, q_j, qd_j, all, 0.0), EkfStatus::kBadTimeStep);
  EXPECT_EQ(ekf->step(acc, gyro, q_j, qd_j, all, 1.5), EkfStatus::kBadTimeStep);
  EXPECT_EQ(ekf->step(acc, gyro, q_j, qd_j, all, std::numeric_limits<double>::quiet_NaN()), EkfStatus::kBadTimeStep);
  EXPECT_EQ(ekf->step(huge_acc, gyro, q_j, qd_j, all, 0.0025), EkfStatus::kDiverged);
  EXPECT_STREQ(ekf->error(), "the filter diverged on this input (non-finite state)");
  Eigen::VectorXd bad_q = q;
  bad_q.segment<4>(3).setZero();
  EXPECT_EQ(ekf->reset(bad_q, v), EkfStatus::kBadQuaternion);
  EXPECT_EQ(ekf->reset(q, v.head(17)), EkfStatus::kBadSize);
  EXPECT_EQ(ekf->covariance(), P1);
  EXPECT_EQ(ekf->p_W(), p1);
  EXPECT_EQ(ekf->feet_W(), f1);
  LeggedEkf fresh(model, {"LF", "LH", "RF", "RH"}, {0.03, 0.03, 0.03, 0.03});
  EXPECT_EQ(fresh.step(acc, gyro, q_j, qd_j, all, 0.0025), EkfStatus::kNotReset);
  EkfParams bad = params();
  bad.gyro_noise = -1.0;
  EXPECT_THROW(LeggedEkf(model, {"LF", "LH", "RF", "RH"}, {0.03, 0.03, 0.03, 0.03}, bad), std::invalid_argument);
  EXPECT_THROW(LeggedEkf(model, {"LF", "LH", "RF", "nose"}, {0.03, 0.03, 0.03, 0.03}), std::invalid_argument);
}

TEST_F(EkfFixture, StepAllocatesNoHeapMemoryAfterWarmUp) {
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 1.0);
  const std::array<std::array<bool, 4>, 4> sets = {
      {{true, true, true, true}, {true, false, false, true}, {false, true, true, true}, {false, false, false, false}}};
  for (int i = 0; i < 3; ++i) ekf->step(acc, gyro, q_j, qd_j, sets[0], 0.0025);  // warm-up
  g_allocations = 0;
  g_counting = true;
  for (int k = 0; k < 200; ++k) {
    for (int i = 0; i < 3; ++i) gyro(i) = 0.01 * n(rng);
    ekf->step(acc, gyro, q_j, qd_j, sets[static_cast<std::size_t>(k / 10) % 4], 0.0025);
  }
  Eigen::VectorXd qe(19), ve(18);
  ekf->state(qe, ve);
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  EXPECT_TRUE(qe.allFinite());
}

// The torque guard against its definition, joint by joint: clamp, guards, damping, NaN.
TEST(TorqueGuard, ClampsGuardsAndDampsAsSpecified) {
  const Eigen::Vector3d effort(10.0, 20.0, 30.0), lo(-1.0, -1.0, -1.0), hi(1.0, 1.0, 1.0), vel(5.0, 5.0, 5.0);
  const pronghorn::TorqueGuard g(effort, lo, hi, vel, 2.0);
  Eigen::VectorXd out(3);
  // within every limit: unchanged, no flag
  auto f = g.apply(Eigen::Vector3d(1.0, -2.0, 3.0), Eigen::Vector3d::Zero(), Eigen::Vector3d(0.1, 0.1, 0.1), false,
                   true, out);
  EXPECT_EQ(out, Eigen::Vector3d(1.0, -2.0, 3.0));
  EXPECT_FALSE(f.guarded);
  EXPECT_FALSE(f.saturated);
  // saturation on joint 1 only
  f = g.apply(Eigen::Vector3d(1.0, -25.0, 3.0), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), false, true, out);
  EXPECT_EQ(out, Eigen::Vector3d(1.0, -20.0, 3.0));
  EXPECT_TRUE(f.saturated);
  // joint 0 too fast, joint 2 past its upper limit moving out: damped (-2 v) when guarding
  const Eigen::Vector3d q(0.0, 0.0, 1.2), v(6.0, 0.5, 0.5);
  f = g.apply(Eigen::Vector3d(1.0, 1.0, 1.0), q, v, false, true, out);
  EXPECT_TRUE(f.guarded);
  EXPECT_EQ(out, Eigen::Vector3d(-10.0, 1.0, -1.0));
  EXPECT_TRUE(f.saturated);  // -12 clamped to -10
  // counted, not damped, when not guarding; past the limit moving back in: not guarded
  f = g.apply(Eigen::Vector3d(1.0, 1.0, 1.0), q, Eigen::Vector3d(0.0, 0.0, -0.5), false, false, out);
  EXPECT_FALSE(f.guarded);
  f = g.apply(Eigen::Vector3d(1.0, 1.0, 1.0), q, v, false, false, out);
  EXPECT_TRUE(f.guarded);
  EXPECT_EQ(out, Eigen::Vector3d(1.0, 1.0, 1.0));
  // a NaN torque or a fall: damping on every joint
  const double nan = std::numeric_limits<double>::quiet_NaN();
  g.apply(Eigen::Vector3d(nan, 0.0, 0.0), Eigen::Vector3d::Zero(), Eigen::Vector3d(1.0, -1.0, 2.0), false, true, out);
  EXPECT_EQ(out, Eigen::Vector3d(-2.0, 2.0, -4.0));
  g.apply(Eigen::Vector3d(1.0, 1.0, 1.0), Eigen::Vector3d::Zero(), Eigen::Vector3d(1.0, -1.0, 2.0), true, true, out);
  EXPECT_EQ(out, Eigen::Vector3d(-2.0, 2.0, -4.0));
  EXPECT_THROW(pronghorn::TorqueGuard(effort, hi, lo, vel, 2.0), std::invalid_argument);
  EXPECT_THROW(pronghorn::TorqueGuard(effort, lo, hi, vel, 0.0), std::invalid_argument);
}
