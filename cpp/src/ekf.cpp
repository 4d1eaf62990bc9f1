// The leg-kinematics + IMU EKF (Eigen only; kinematics through RobotModel). The
// maths follow src/pronghorn/estimation/ekf.py line by line; the products with
// Φ and H exploit their structure (Φ differs from I only in its first 9 rows, H
// touches only δp, δφ and the stance feet) but are the same sums.
#include "pronghorn/ekf.hpp"

#include <Eigen/SVD>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace pronghorn {

namespace {

constexpr int kP = 0, kV = 3, kPhi = 6, kFeetCol = 9, kBa = 21, kBw = 24;
/// Off-diagonal nonzero 3 × 3 blocks (row, column) of the first 9 rows of Φ (its diagonal is I).
constexpr std::pair<int, int> kPhiBlocks[] = {{kP, kV},   {kP, kPhi}, {kP, kBa}, {kP, kBw},
                                              {kV, kPhi}, {kV, kBa},  {kV, kBw}, {kPhi, kBw}};
const Vec3 kGravity(0.0, 0.0, -9.81);

Mat3 skew(const Vec3& w) {
  Mat3 K;
  K << 0.0, -w(2), w(1), w(2), 0.0, -w(0), -w(1), w(0), 0.0;
  return K;
}

/// exp([w]×) (Rodrigues; second order below 1e-8 rad).
Mat3 exp_so3(const Vec3& w) {
  const double theta = w.norm();
  const Mat3 K = skew(w);
  if (theta < 1e-8) return Mat3::Identity() + K + 0.5 * K * K;
  return Mat3::Identity() + std::sin(theta) / theta * K + (1.0 - std::cos(theta)) / (theta * theta) * K * K;
}

/// Nearest rotation (polar factor U Vᵀ of the SVD).
Mat3 orthonormalize(const Mat3& R) {
  const Eigen::JacobiSVD<Mat3> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
  return svd.matrixU() * svd.matrixV().transpose();
}

/// Rotation matrix of a quaternion (x, y, z, w), normalised first.
Mat3 quat_to_matrix(const Eigen::Vector4d& quat) {
  const Eigen::Vector4d c = quat / quat.norm();
  const double x = c(0), y = c(1), z = c(2), w = c(3);
  Mat3 R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),  //
      2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),   //
      2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y);
  return R;
}

/// Unit quaternion (x, y, z, w) with w >= 0 (Shepperd's method).
Eigen::Vector4d matrix_to_quat(const Mat3& R) {
  const double tr = R.trace();
  Eigen::Vector4d q;
  if (tr > std::max(R(0, 0), std::max(R(1, 1), R(2, 2)))) {
    const double s = 2.0 * std::sqrt(1.0 + tr);
    q << (R(2, 1) - R(1, 2)) / s, (R(0, 2) - R(2, 0)) / s, (R(1, 0) - R(0, 1)) / s, 0.25 * s;
  } else if (R(0, 0) >= R(1, 1) && R(0, 0) >= R(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + R(0, 0) - R(1, 1) - R(2, 2));
    q << 0.25 * s, (R(0, 1) + R(1, 0)) / s, (R(0, 2) + R(2, 0)) / s, (R(2, 1) - R(1, 2)) / s;
  } else if (R(1, 1) >= R(2, 2)) {
    const double s = 2.0 * std::sqrt(1.0 + R(1, 1) - R(0, 0) - R(2, 2));
    q << (R(0, 1) + R(1, 0)) / s, 0.25 * s, (R(1, 2) + R(2, 1)) / s, (R(0, 2) - R(2, 0)) / s;
  } else {
    const double s = 2.0 * std::sqrt(1.0 + R(2, 2) - R(0, 0) - R(1, 1));
    q << (R(0, 2) + R(2, 0)) / s, (R(1, 2) + R(2, 1)) / s, 0.25 * s, (R(1, 0) - R(0, 1)) / s;
  }
  q /= q.norm();
  return q(3) < 0.0 ? Eigen::Vector4d(-q) : q;
}

bool positive(double x) { return std::isfinite(x) && x > 0.0; }

}  // namespace

std::string EkfParams::validate() const {
  const std::pair<const char*, double> fields[] = {
      {"acc_noise", acc_noise},
      {"gyro_noise", gyro_noise},
      {"acc_bias_walk", acc_bias_walk},
      {"gyro_bias_walk", gyro_bias_walk},
      {"foot_noise_contact", foot_noise_contact},
      {"foot_noise_swing", foot_noise_swing},
      {"kinematics_noise", kinematics_noise},
      {"encoder_noise", encoder_noise},
      {"init_pos_std", init_pos_std},
      {"init_rot_std", init_rot_std},
      {"init_foot_std", init_foot_std},
      {"init_acc_bias_std", init_acc_bias_std},
      {"init_gyro_bias_std", init_gyro_bias_std},
  };
  for (const auto& [name, value] : fields)
    if (!positive(value)) return std::string("EKF parameter ") + name + " must be finite and > 0";
  if (!imu_offset.allFinite()) return "EKF parameter imu_offset must be finite";
  return {};
}

const char* ekf_status_message(EkfStatus s) {
  switch (s) {
    case EkfStatus::kOk:
      return "ok";
    case EkfStatus::kNotReset:
      return "call reset() before step()";
    case EkfStatus::kBadSize:
      return "input has the wrong size";
    case EkfStatus::kNonFinite:
      return "input contains NaN or Inf";
    case EkfStatus::kBadTimeStep:
      return "dt must be in (0, 1] s";
    case EkfStatus::kBadQuaternion:
      return "q has a zero quaternion";
    case EkfStatus::kDiverged:
      return "the filter diverged on this input (non-finite state)";
  }
  return "unknown status";
}

LeggedEkf::LeggedEkf(std::shared_ptr<const RobotModel> model, const std::array<std::string, kFeet>& foot_frames,
                     const std::array<double, kFeet>& foot_radii, const EkfParams& params)
    : model_(std::move(model)), params_(params) {
  if (!model_) throw std::invalid_argument("LeggedEkf needs a robot model");
  const std::string err = params_.validate();
  if (!err.empty()) throw std::invalid_argument(err);
  nj_ = model_->nj();
  for (int i = 0; i < kFeet; ++i) {
    frames_[i] = model_->frame_id(foot_frames[i]);
    if (frames_[i] < 0) throw std::invalid_argument("unknown foot frame '" + foot_frames[i] + "'");
    if (!(std::isfinite(foot_radii[i]) && foot_radii[i] >= 0.0))
      throw std::invalid_argument("foot radius must be finite and >= 0: " + foot_frames[i]);
    radii_[i] = foot_radii[i];
    jl_[i].setZero(3, nj_);
    ja_[i].setZero(3, nj_);
    s_[i].setZero();
  }
  r_ = params_.imu_offset;
  kin_ = model_->make_data();
  q_j_ = Eigen::VectorXd::Zero(nj_);
  qd_j_ = Eigen::VectorXd::Zero(nj_);
  q_fk_ = Eigen::VectorXd::Zero(nj_ + 7);
  q_fk_(6) = 1.0;
  J6_.setZero(6, nj_ + 6);
  T_.setZero();
  M_.setZero();
  X_.setZero();
  Pn_.setZero();
  feetn_.setZero();
  dx_.setZero();
  PHt_.setZero(kErr, kMaxMeas);
  K_.setZero(kErr, kMaxMeas);
  Z_.setZero(kErr, kMaxMeas);
  Kt_.setZero(kMaxMeas, kErr);
  S_.setZero(kMaxMeas, kMaxMeas);
  y_.setZero(kMaxMeas);
  llt_.compute(BMat<kMaxMeas, kMaxMeas>::Identity(kMaxMeas, kMaxMeas));
}

void LeggedEkf::leg_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q_j, const std::array<bool, kFeet>& feet) {
  q_fk_.tail(nj_) = q_j;
  model_->compute_kinematics(q_fk_, *kin_);
  Mat3 R_unused;
  for (int i = 0; i < kFeet; ++i) {
    if (!feet[i]) continue;  // only stance feet enter the update and the rolling model
    model_->frame_pose(frames_[i], *kin_, s_[i], R_unused);
    model_->frame_jacobian(frames_[i], *kin_, J6_);
    jl_[i] = J6_.block(0, 6, 3, nj_);
    ja_[i] = J6_.block(3, 6, 3, nj_);
  }
}

EkfStatus LeggedEkf::reset(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v) {
  if (q.size() != nq()) return fail(EkfStatus::kBadSize, "q has the wrong size (7 + joints)");
  if (v.size() != nv()) return fail(EkfStatus::kBadSize, "v has the wrong size (6 + joints)");
  if (!q.allFinite()) return fail(EkfStatus::kNonFinite, "q contains NaN or Inf");
  if (!v.allFinite()) return fail(EkfStatus::kNonFinite, "v contains NaN or Inf");
  const Eigen::Vector4d quat = q.segment<4>(3);
  if (quat.norm() < 1e-9) return fail(EkfStatus::kBadQuaternion, "q has a zero quaternion");
  const Mat3 R = quat_to_matrix(quat);
  leg_kinematics(q.tail(nj_), {true, true, true, true});
  const Vec3 p_base = q.head<3>();
  R_ = R;
  omega_ = v.segment<3>(3);
  p_ = p_base + R * r_;
  v_ = R * (v.head<3>() + omega_.cross(r_));
  for (int i = 0; i < kFeet; ++i) feet_.row(i) = (p_base + R * s_[i]).transpose();
  ba_.setZero();
  bw_.setZero();
  const EkfParams& pp = params_;
  VecErr diag;
  diag.segment<3>(kP).setConstant(pp.init_pos_std * pp.init_pos_std);
  diag.segment<3>(kV).setConstant(pp.init_pos_std * pp.init_pos_std);
  diag.segment<3>(kPhi).setConstant(pp.init_rot_std * pp.init_rot_std);
  diag.segment<12>(kFeetCol).setConstant(pp.init_foot_std * pp.init_foot_std);
  diag.segment<3>(kBa).setConstant(pp.init_acc_bias_std * pp.init_acc_bias_std);
  diag.segment<3>(kBw).setConstant(pp.init_gyro_bias_std * pp.init_gyro_bias_std);
  P_ = diag.asDiagonal();
  q_j_ = q.tail(nj_);
  qd_j_ = v.tail(nj_);
  initialized_ = true;
  error_ = "ok";
  return EkfStatus::kOk;
}

EkfStatus LeggedEkf::step(const Eigen::Ref<const Eigen::VectorXd>& acc, const Eigen::Ref<const Eigen::VectorXd>& gyro,
                          const Eigen::Ref<const Eigen::VectorXd>& q_j, const Eigen::Ref<const Eigen::VectorXd>& qd_j,
                          const std::array<bool, kFeet>& contacts, double dt) {
  if (!initialized_) return fail(EkfStatus::kNotReset, "call reset() before step()");
  if (acc.size() != 3) return fail(EkfStatus::kBadSize, "acc must have shape (3,)");
  if (gyro.size() != 3) return fail(EkfStatus::kBadSize, "gyro must have shape (3,)");
  if (q_j.size() != nj_) return fail(EkfStatus::kBadSize, "q_j has the wrong size (one per joint)");
  if (qd_j.size() != nj_) return fail(EkfStatus::kBadSize, "qd_j has the wrong size (one per joint)");
  if (!acc.allFinite()) return fail(EkfStatus::kNonFinite, "acc contains NaN or Inf");
  if (!gyro.allFinite()) return fail(EkfStatus::kNonFinite, "gyro contains NaN or Inf");
  if (!q_j.allFinite()) return fail(EkfStatus::kNonFinite, "q_j contains NaN or Inf");
  if (!qd_j.allFinite()) return fail(EkfStatus::kNonFinite, "qd_j contains NaN or Inf");
  if (!(std::isfinite(dt) && dt > 0.0 && dt <= 1.0)) return fail(EkfStatus::kBadTimeStep, "dt must be in (0, 1] s");

  const Vec3 a = acc, w = gyro;
  leg_kinematics(q_j, contacts);
  predict(a, w, contacts, dt);
  if (params_.rolling_feet) {
    // sphere centre of a stance foot rolling on flat ground: v = ω × (r n), ω from the old state
    const Vec3 omega_B = w - bw_;
    for (int i = 0; i < kFeet; ++i) {
      if (!contacts[i]) continue;
      const Vec3 w_B = omega_B + ja_[i] * qd_j;
      const Vec3 vel = (R_ * w_B).cross(Vec3(0.0, 0.0, radii_[i]));
      feetn_.row(i) += dt * vel.transpose();
    }
  }
  if (!(update(contacts) && Pn_.allFinite() && pn_.allFinite() && vn_.allFinite() && Rn_.allFinite() &&
        feetn_.allFinite() && ban_.allFinite() && bwn_.allFinite()))
    return fail(EkfStatus::kDiverged, "the filter diverged on this input (non-finite state)");
  // commit
  p_ = pn_;
  v_ = vn_;
  R_ = Rn_;
  feet_ = feetn_;
  ba_ = ban_;
  bw_ = bwn_;
  P_ = Pn_;
  omega_ = w - bw_;
  q_j_ = q_j;
  qd_j_ = qd_j;
  error_ = "ok";
  return EkfStatus::kOk;
}

void LeggedEkf::predict(const Vec3& acc, const Vec3& gyro, const std::array<bool, kFeet>& stance, double dt) {
  const EkfParams& pp = params_;
  const Mat3& R = R_;
  const Vec3 f = acc - ba_;
  const Vec3 w = gyro - bw_;
  const Vec3 Rf = R * f;
  const Vec3 a_W = Rf + kGravity;
  pn_ = p_ + dt * v_ + 0.5 * dt * dt * a_W;
  vn_ = v_ + dt * a_W;
  Rn_ = orthonormalize(R * exp_so3(dt * w));
  feetn_ = feet_;
  ban_ = ba_;
  bwn_ = bw_;

  // Φ = I + A dt + (A dt)²/2 + (A dt)³/6 with A[p,v] = I, A[v,φ] = −[R f]×, A[v,b_a] = −R,
  // A[φ,b_w] = −R: rows 9:27 of Φ are identity rows; T holds rows 0:9.
  const Mat3 F = skew(Rf);
  const Mat3 FR = F * R;
  const double dt2 = dt * dt, dt3 = dt2 * dt;
  T_.setZero();
  T_.block<9, 9>(0, 0).setIdentity();
  T_.block<3, 3>(kP, kV) = dt * Mat3::Identity();
  T_.block<3, 3>(kP, kPhi) = -0.5 * dt2 * F;
  T_.block<3, 3>(kP, kBa) = -0.5 * dt2 * R;
  T_.block<3, 3>(kP, kBw) = dt3 / 6.0 * FR;
  T_.block<3, 3>(kV, kPhi) = -dt * F;
  T_.block<3, 3>(kV, kBa) = -dt * R;
  T_.block<3, 3>(kV, kBw) = 0.5 * dt2 * FR;
  T_.block<3, 3>(kPhi, kBw) = -dt * R;

  // Φ P Φᵀ over the nonzero blocks of T: M = Φ P (rows 0:9 change), then M Φᵀ (columns 0:9)
  M_ = P_;
  for (const auto& [r, c] : kPhiBlocks) M_.middleRows<3>(r).noalias() += T_.block<3, 3>(r, c) * P_.middleRows<3>(c);
  Pn_ = M_;
  for (const auto& [r, c] : kPhiBlocks)
    Pn_.middleCols<3>(r).noalias() += M_.middleCols<3>(c) * T_.block<3, 3>(r, c).transpose();

  // Q_d = ½ (Φ Q_c Φᵀ + Q_c) dt, Q_c diagonal (R Σ Rᵀ = Σ for the isotropic IMU noises)
  VecErr qc;
  qc.segment<3>(kP).setZero();
  qc.segment<3>(kV).setConstant(pp.acc_noise * pp.acc_noise);
  qc.segment<3>(kPhi).setConstant(pp.gyro_noise * pp.gyro_noise);
  for (int i = 0; i < kFeet; ++i) {
    const double sigma = stance[i] ? pp.foot_noise_contact : pp.foot_noise_swing;
    qc.segment<3>(kFeetCol + 3 * i).setConstant(sigma * sigma);
  }
  qc.segment<3>(kBa).setConstant(pp.acc_bias_walk * pp.acc_bias_walk);
  qc.segment<3>(kBw).setConstant(pp.gyro_bias_walk * pp.gyro_bias_walk);
  const Eigen::Matrix<double, 9, kErr> TQ = T_ * qc.asDiagonal();
  Eigen::Matrix<double, 9, 9> top = Eigen::Matrix<double, 9, 9>::Zero();  // T Q_c Tᵀ (T is zero on the feet)
  for (const int c : {kP, kV, kPhi, kBa, kBw}) top.noalias() += TQ.middleCols<3>(c) * T_.middleCols<3>(c).transpose();
  const double h = 0.5 * dt;
  Pn_.topLeftCorner<9, 9>() += h * top;
  Pn_.topRightCorner<9, kErr - 9>() += h * TQ.rightCols<kErr - 9>();
  Pn_.bottomLeftCorner<kErr - 9, 9>() += h * TQ.rightCols<kErr - 9>().transpose();
  Pn_.diagonal().tail<kErr - 9>() += h * qc.tail<kErr - 9>();  // Φ Q_c Φᵀ on the identity rows of Φ
  Pn_.diagonal() += h * qc;                                    // + Q_c
  Pn_ = (0.5 * (Pn_ + Pn_.transpose())).eval();
}

void LeggedEkf::times_Ht(const MatErr& X, BMat<kErr, kMaxMeas>& out) const {
  // H_k = [−Rᵀ (δp), Rᵀ [d_k]× (δφ), Rᵀ (δp_i)]: (X Hᵀ)_k = (X_i − X_p − X_φ [d_k]×) R
  out.resize(kErr, 3 * m_);
  for (int k = 0; k < m_; ++k) {
    const int i = idx_[k];
    out.middleCols<3>(3 * k).noalias() =
        (X.middleCols<3>(kFeetCol + 3 * i) - X.middleCols<3>(kP) - X.middleCols<3>(kPhi) * skew(d_[k])) * Rn_;
  }
}

bool LeggedEkf::update(const std::array<bool, kFeet>& stance) {
  m_ = 0;
  for (int i = 0; i < kFeet; ++i)
    if (stance[i]) idx_[m_++] = i;
  if (m_ == 0) return true;
  const EkfParams& pp = params_;
  const int m = 3 * m_;
  const Mat3 Rt = Rn_.transpose();
  const double enc = pp.encoder_noise * pp.encoder_noise;
  const double kin = pp.kinematics_noise * pp.kinematics_noise;
  y_.resize(m);
  for (int k = 0; k < m_; ++k) {
    const int i = idx_[k];
    d_[k] = feetn_.row(i).transpose() - pn_;
    y_.segment<3>(3 * k) = (s_[i] - r_) - Rt * d_[k];
    Rk_[k] = kin * Mat3::Identity() + enc * jl_[i] * jl_[i].transpose();
  }
  // P Hᵀ and S = H P Hᵀ + R_n
  times_Ht(Pn_, PHt_);
  S_.resize(m, m);
  for (int k = 0; k < m_; ++k) {
    const int i = idx_[k];
    S_.middleRows<3>(3 * k).noalias() =
        Rt * (PHt_.middleRows<3>(kFeetCol + 3 * i) - PHt_.middleRows<3>(kP) + skew(d_[k]) * PHt_.middleRows<3>(kPhi));
    S_.block<3, 3>(3 * k, 3 * k) += Rk_[k];
  }
  // K = P Hᵀ S⁻¹
  llt_.compute(S_);
  if (llt_.info() != Eigen::Success) return false;
  Kt_.resize(m, kErr);
  Kt_.noalias() = PHt_.transpose();
  llt_.solveInPlace(Kt_);
  K_.resize(kErr, m);
  K_.noalias() = Kt_.transpose();
  dx_.noalias() = K_ * y_;
  // Joseph form (I − K H) P (I − K H)ᵀ + K R_n Kᵀ, associated as X − (X Hᵀ − K R_n) Kᵀ with
  // X = (I − K H) P = P − K (P Hᵀ)ᵀ. (Expanding it further, Z = P Hᵀ − K S, cancels the large
  // swing-foot variances at touchdown: measured 2e-9 instead of 1e-13 against the reference.)
  X_ = Pn_;
  X_.noalias() -= K_ * PHt_.transpose();
  times_Ht(X_, Z_);
  for (int k = 0; k < m_; ++k) Z_.middleCols<3>(3 * k).noalias() -= K_.middleCols<3>(3 * k) * Rk_[k];
  Pn_ = X_;
  Pn_.noalias() -= Z_ * K_.transpose();

  // inject the error; covariance reset for the global orientation error
  const Vec3 dphi = dx_.segment<3>(kPhi);
  pn_ += dx_.segment<3>(kP);
  vn_ += dx_.segment<3>(kV);
  Rn_ = orthonormalize(exp_so3(dphi) * Rn_);
  for (int i = 0; i < kFeet; ++i) feetn_.row(i) += dx_.segment<3>(kFeetCol + 3 * i).transpose();
  ban_ += dx_.segment<3>(kBa);
  bwn_ += dx_.segment<3>(kBw);
  const Mat3 G = Mat3::Identity() + 0.5 * skew(dphi);  // δφ⁺ ≈ (I + ½[dφ]×) δφ − dφ
  const Eigen::Matrix<double, 3, kErr> rows = G * Pn_.middleRows<3>(kPhi);
  Pn_.middleRows<3>(kPhi) = rows;
  const Eigen::Matrix<double, kErr, 3> cols = Pn_.middleCols<3>(kPhi) * G.transpose();
  Pn_.middleCols<3>(kPhi) = cols;
  Pn_ = (0.5 * (Pn_ + Pn_.transpose())).eval();
  return true;
}

void LeggedEkf::state(Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> v) const {
  q.head<3>() = p_W();
  q.segment<4>(3) = matrix_to_quat(R_);
  q.tail(nj_) = q_j_;
  v.head<3>() = R_.transpose() * v_W();
  v.segment<3>(3) = omega_;
  v.tail(nj_) = qd_j_;
}

}  // namespace pronghorn
