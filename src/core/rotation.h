#pragma once
// Camera orientation and the homographies of pure rotation.
// Camera axes follow OpenCV: x right, y down, z forward. World axes are local east-north-up (ENU).
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"

namespace sd {

/// Rotation taking camera coordinates to ENU for a camera with the given heading, pitch and roll (degrees).
Eigen::Matrix3d cameraToEnu(double heading_deg, double pitch_deg, double roll_deg = 0.0);

/// Homography mapping pixels of a view (K_from, orientation "from") to the view from the same centre with
/// (K_to, orientation "to"): H = K_to * R_to^T * R_from * K_from^-1.
cv::Matx33d rotationHomography(const CameraIntrinsics& from, double from_heading_deg, double from_pitch_deg,
                               double from_roll_deg, const CameraIntrinsics& to, double to_heading_deg,
                               double to_pitch_deg, double to_roll_deg);

/// The road normal pointing down (towards the road) in the axes of a camera with this pitch and roll.
Eigen::Vector3d roadNormalDownInCamera(double pitch_deg, double roll_deg);
/// The camera's right axis laid onto the road plane of normal n (unit; zero when the camera looks straight
/// down the normal's x axis, which no road camera does).
Eigen::Vector3d roadRightInCamera(const Eigen::Vector3d& n);

/// Unit quaternion (w, x, y, z) -> rotation matrix, and back.
Eigen::Matrix3d quaternionToMatrix(double w, double x, double y, double z);

/// Heading, pitch and roll (degrees) of a camera whose camera-to-ENU rotation is R.
void enuToHeadingPitchRoll(const Eigen::Matrix3d& R_enu_from_cam, double& heading_deg, double& pitch_deg,
                           double& roll_deg);

}  // namespace sd
