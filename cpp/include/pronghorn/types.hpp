// Common types of the pronghorn core: bounded-size Eigen matrices (inline
// storage, so a tick never touches the heap) and the status codes that the
// real-time path returns instead of throwing.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace pronghorn {

/// Largest generalized velocity dimension the core supports (6 + 18 joints).
constexpr int kMaxNv = 24;
/// Largest number of simultaneously active contact points.
constexpr int kMaxContacts = 8;
/// Largest stacked task dimension of one priority level.
constexpr int kMaxTaskDim = 24;
/// Largest number of tasks.
constexpr int kMaxTasks = 16;
/// Largest number of task rows over all levels (kMaxTasks tasks of 6 axes).
constexpr int kMaxStackDim = 6 * kMaxTasks;
constexpr int kMaxContactDim = 3 * kMaxContacts;

/// Dynamic-size matrix with compile-time maximum sizes: storage is inline.
template <int MaxRows, int MaxCols>
using BMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, MaxRows, MaxCols>;
template <int MaxRows>
using BVec = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, MaxRows, 1>;

using MatNv = BMat<kMaxNv, kMaxNv>;
using VecNv = BVec<kMaxNv>;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;

/// Result of a controller tick. Anything but kOk or kQpRelaxed means the
/// output torque is a fallback that the safety layer must look at.
enum class Status : std::int32_t {
  kOk = 0,             ///< hard QP solved
  kQpRelaxed = 1,      ///< hard QP failed; relaxed QP (P B tau_c = 0 softened) solved
  kQpFailed = 2,       ///< both QPs failed; tau = saturated tau_m, lambda = 0
  kBadSize = 3,        ///< input of the wrong size
  kNonFinite = 4,      ///< NaN or Inf in an input
  kBadQuaternion = 5,  ///< base quaternion far from unit norm
  kNotReady = 6,       ///< compute() called before any task was set up
  kTaskOverflow = 7,   ///< more than kMaxTaskDim task rows in one priority level
};

/// One-line human-readable reason for a status.
const char* status_message(Status s);

}  // namespace pronghorn
