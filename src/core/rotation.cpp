#include "core/rotation.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>

#include "core/geodesy.h"
#include "core/units.h"

namespace sd {

Eigen::Matrix3d cameraToEnu(double heading_deg, double pitch_deg, double roll_deg) {
  const double h = heading_deg * kDegToRad, p = pitch_deg * kDegToRad, r = roll_deg * kDegToRad;
  // Forward and right before roll; down completes the right-handed triad x=right, y=down, z=forward.
  Eigen::Vector3d f(std::sin(h) * std::cos(p), std::cos(h) * std::cos(p), std::sin(p));
  Eigen::Vector3d right(std::cos(h), -std::sin(h), 0.0);
  Eigen::Vector3d down = f.cross(right);
  // Roll turns right and down about forward (clockwise as seen from behind the camera).
  Eigen::Vector3d right_r = std::cos(r) * right + std::sin(r) * down;
  Eigen::Vector3d down_r = -std::sin(r) * right + std::cos(r) * down;
  Eigen::Matrix3d R;
  R.col(0) = right_r;
  R.col(1) = down_r;
  R.col(2) = f;
  return R;
}

cv::Matx33d rotationHomography(const CameraIntrinsics& from, double from_heading_deg, double from_pitch_deg,
                               double from_roll_deg, const CameraIntrinsics& to, double to_heading_deg,
                               double to_pitch_deg, double to_roll_deg) {
  Eigen::Matrix3d Rf = cameraToEnu(from_heading_deg, from_pitch_deg, from_roll_deg);
  Eigen::Matrix3d Rt = cameraToEnu(to_heading_deg, to_pitch_deg, to_roll_deg);
  Eigen::Matrix3d R = Rt.transpose() * Rf;
  Eigen::Matrix3d Kf, Kt;
  cv::Matx33d kf = from.K(), kt = to.K();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      Kf(i, j) = kf(i, j);
      Kt(i, j) = kt(i, j);
    }
  Eigen::Matrix3d H = Kt * R * Kf.inverse();
  H /= H(2, 2);
  cv::Matx33d out;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) out(i, j) = H(i, j);
  return out;
}

Eigen::Matrix3d quaternionToMatrix(double w, double x, double y, double z) {
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

void enuToHeadingPitchRoll(const Eigen::Matrix3d& R, double& heading_deg, double& pitch_deg,
                           double& roll_deg) {
  const Eigen::Vector3d f = R.col(2);
  pitch_deg = std::asin(std::clamp(f.z(), -1.0, 1.0)) / kDegToRad;
  heading_deg = wrap360(std::atan2(f.x(), f.y()) / kDegToRad);
  Eigen::Matrix3d R0 = cameraToEnu(heading_deg, pitch_deg, 0.0);
  // Roll is the angle from the unrolled right axis to the actual one, about forward.
  const Eigen::Vector3d right0 = R0.col(0), down0 = R0.col(1), right = R.col(0);
  roll_deg = std::atan2(right.dot(down0), right.dot(right0)) / kDegToRad;
}

Eigen::Vector3d roadNormalDownInCamera(double pitch_deg, double roll_deg) {
  return cameraToEnu(0.0, pitch_deg, roll_deg).transpose() * Eigen::Vector3d(0, 0, -1);
}

Eigen::Vector3d roadRightInCamera(const Eigen::Vector3d& n) {
  const Eigen::Vector3d right = Eigen::Vector3d(1, 0, 0) - n * n.x();
  const double len = right.norm();
  return len < 1e-6 ? Eigen::Vector3d::Zero() : Eigen::Vector3d(right / len);
}

}  // namespace sd
