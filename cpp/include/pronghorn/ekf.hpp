// LeggedEkf: error-state EKF fusing an IMU and stance-leg kinematics (Bloesch et
// al., RSS 2013), the C++ twin of pronghorn.estimation.ekf (whose module
// docstring is the specification; the NumPy ReferenceEkf is the oracle).
//
//   * State at the IMU point: p, v (world), R (world ← base), 4 foot centres,
//     accelerometer and gyroscope biases. Error state (27): δp 0:3, δv 3:6,
//     δφ 6:9 (global orientation error, R = exp([δφ]×) R̂), δp_1..4 9:21,
//     δb_a 21:24, δb_w 24:27.
//   * Prediction: Φ = exp(A dt) (cubic, exact for the nilpotent chain),
//     Q_d = ½ (Φ Q_c Φᵀ + Q_c) dt; stance foot centres roll with ω × r n.
//   * Update: s_i = FK_i(q_j) − r, h_i = R̂ᵀ (p̂_i − p̂), noise σ_kin² I + J Σ_enc Jᵀ,
//     Joseph form, covariance reset for the injected orientation error.
//
// All workspace is preallocated: step() does not touch the heap after construction
// and reports bad input or divergence through EkfStatus, leaving the state unchanged.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <string>

#include "pronghorn/robot_model.hpp"

namespace pronghorn {

/// Noise model of the filter (continuous-time densities; see the Python EkfParams).
struct EkfParams {
  double acc_noise = 0.0025;          ///< accelerometer white noise [m/s²/√Hz]
  double gyro_noise = 2.5e-4;         ///< gyroscope white noise [rad/s/√Hz]
  double acc_bias_walk = 0.001;       ///< accelerometer bias random walk [m/s²/√s]
  double gyro_bias_walk = 1e-4;       ///< gyroscope bias random walk [rad/s/√s]
  double foot_noise_contact = 0.002;  ///< foot random walk in contact [m/√s]
  double foot_noise_swing = 10.0;     ///< foot random walk out of contact [m/√s]
  double kinematics_noise = 0.001;    ///< leg-kinematics model error [m]
  double encoder_noise = 0.0005;      ///< joint encoder noise [rad]
  double init_pos_std = 0.001;        ///< initial std of position and velocity [m, m/s]
  double init_rot_std = 0.001;        ///< initial std of the orientation [rad]
  double init_foot_std = 0.001;       ///< initial std of the foot positions [m]
  double init_acc_bias_std = 0.1;     ///< initial std of the accelerometer bias [m/s²]
  double init_gyro_bias_std = 0.005;  ///< initial std of the gyroscope bias [rad/s]
  Vec3 imu_offset = Vec3::Zero();     ///< IMU position in the base frame [m]
  bool rolling_feet = true;           ///< stance foot centres roll (v = ω_shank × r n)

  /// Empty if valid (every density and std finite and > 0, offset finite), else the reason.
  std::string validate() const;
};

/// Outcome of reset() / step(). Anything but kOk leaves the filter unchanged.
enum class EkfStatus : std::int32_t {
  kOk = 0,
  kNotReset = 1,       ///< step() before reset()
  kBadSize = 2,        ///< an input of the wrong size
  kNonFinite = 3,      ///< NaN or Inf in an input
  kBadTimeStep = 4,    ///< dt not in (0, 1] s
  kBadQuaternion = 5,  ///< reset() with a (near) zero quaternion
  kDiverged = 6,       ///< the update produced a non-finite state; the previous one is kept
};

const char* ekf_status_message(EkfStatus s);

class LeggedEkf {
 public:
  static constexpr int kFeet = 4;
  static constexpr int kErr = 27;
  static constexpr int kMaxMeas = 3 * kFeet;
  static constexpr int kMaxJoints = kMaxNv - 6;
  using MatErr = Eigen::Matrix<double, kErr, kErr>;
  using VecErr = Eigen::Matrix<double, kErr, 1>;
  using FeetMat = Eigen::Matrix<double, kFeet, 3, Eigen::RowMajor>;

  /// `foot_frames`: frames (contact points) of the sphere centres in leg order; `foot_radii`:
  /// their radii (for the rolling model). Throws std::invalid_argument on an unknown frame,
  /// a bad radius or bad parameters (construction is not on the real-time path).
  LeggedEkf(std::shared_ptr<const RobotModel> model, const std::array<std::string, kFeet>& foot_frames,
            const std::array<double, kFeet>& foot_radii, const EkfParams& params = EkfParams{});

  /// Initialise from a known state (q = [p_WB, quat_WB (x y z w), q_j], v = [v_B, ω_B, q̇_j]);
  /// the feet are placed by forward kinematics. The quaternion is normalised.
  EkfStatus reset(const Eigen::Ref<const Eigen::VectorXd>& q, const Eigen::Ref<const Eigen::VectorXd>& v);

  /// One IMU prediction and one stance-leg update. acc, gyro: IMU sample (IMU frame = base axes);
  /// q_j, qd_j: encoders; contacts: stance flag per foot; dt: time since the last step [s].
  EkfStatus step(const Eigen::Ref<const Eigen::VectorXd>& acc, const Eigen::Ref<const Eigen::VectorXd>& gyro,
                 const Eigen::Ref<const Eigen::VectorXd>& q_j, const Eigen::Ref<const Eigen::VectorXd>& qd_j,
                 const std::array<bool, kFeet>& contacts, double dt);

  /// One-line reason of the last non-OK status (names the input), "ok" otherwise.
  const char* error() const { return error_; }
  bool initialized() const { return initialized_; }
  int nq() const { return nj_ + 7; }
  int nv() const { return nj_ + 6; }
  int nj() const { return nj_; }
  const EkfParams& params() const { return params_; }

  /// Base origin position and velocity (world axes).
  Vec3 p_W() const { return p_ - R_ * r_; }
  Vec3 v_W() const { return v_ - R_ * omega_.cross(r_); }
  const Mat3& R_WB() const { return R_; }
  /// Foot sphere centres in the world, one row per foot.
  const FeetMat& feet_W() const { return feet_; }
  const Vec3& bias_acc() const { return ba_; }
  const Vec3& bias_gyro() const { return bw_; }
  /// Bias-corrected angular velocity of the last step (base axes).
  const Vec3& omega_B() const { return omega_; }
  /// Covariance of the (IMU-point) error state.
  const MatErr& covariance() const { return P_; }
  /// (q, v) in Pinocchio conventions (v_B in base axes, ω the bias-corrected gyro, joints from
  /// the last encoder reading); q and v must have sizes nq() and nv().
  void state(Eigen::Ref<Eigen::VectorXd> q, Eigen::Ref<Eigen::VectorXd> v) const;

 private:
  EkfStatus fail(EkfStatus s, const char* why) {
    error_ = why;
    return s;
  }
  /// Foot positions (base frame, base at the origin) and Jacobian rows of the flagged feet.
  void leg_kinematics(const Eigen::Ref<const Eigen::VectorXd>& q_j, const std::array<bool, kFeet>& feet);
  void predict(const Vec3& acc, const Vec3& gyro, const std::array<bool, kFeet>& stance, double dt);
  /// false if S = H P Hᵀ + R_n is not positive definite (divergence).
  bool update(const std::array<bool, kFeet>& stance);
  /// out = X Hᵀ for the current stance set (27 × m).
  void times_Ht(const MatErr& X, BMat<kErr, kMaxMeas>& out) const;

  std::shared_ptr<const RobotModel> model_;
  std::shared_ptr<KinematicsData> kin_;
  std::array<int, kFeet> frames_{};
  std::array<double, kFeet> radii_{};
  EkfParams params_;
  int nj_ = 0;
  Vec3 r_ = Vec3::Zero();
  const char* error_ = "ok";
  bool initialized_ = false;

  // committed state
  Vec3 p_ = Vec3::Zero(), v_ = Vec3::Zero(), ba_ = Vec3::Zero(), bw_ = Vec3::Zero(), omega_ = Vec3::Zero();
  Mat3 R_ = Mat3::Identity();
  FeetMat feet_ = FeetMat::Zero();
  MatErr P_ = MatErr::Identity();
  Eigen::VectorXd q_j_, qd_j_;

  // candidate state of the step in progress
  Vec3 pn_, vn_, ban_, bwn_;
  Mat3 Rn_;
  FeetMat feetn_;
  MatErr Pn_;

  // workspace
  Eigen::VectorXd q_fk_;  // [0 0 0 0 0 0 1 q_j]
  BMat<6, kMaxNv> J6_;
  std::array<Vec3, kFeet> s_;                                                              // FK foot positions (base)
  std::array<Eigen::Matrix<double, 3, Eigen::Dynamic, 0, 3, kMaxJoints>, kFeet> jl_, ja_;  // leg Jacobians
  Eigen::Matrix<double, 9, kErr> T_;  // rows 0:9 of Φ (rows 9:27 are identity rows)
  MatErr M_, X_;
  std::array<int, kFeet> idx_{};  // stance feet of the update
  std::array<Vec3, kFeet> d_;     // p̂_i − p̂ of the stance feet
  std::array<Mat3, kFeet> Rk_;    // measurement noise blocks
  int m_ = 0;
  BMat<kErr, kMaxMeas> PHt_, K_, Z_;
  BMat<kMaxMeas, kErr> Kt_;
  BMat<kMaxMeas, kMaxMeas> S_;
  BVec<kMaxMeas> y_;
  VecErr dx_;
  Eigen::LLT<BMat<kMaxMeas, kMaxMeas>> llt_;
};

}  // namespace pronghorn
