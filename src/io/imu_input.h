#pragma once
// IMU / orientation logs for pitch and roll, in three layouts told apart by their header (columns by name,
// extra columns ignored, io/csv.h):
//
//   t_s,pitch_deg,roll_deg   pitch and roll as the project uses them (io/pose_log.h readImuLog)
//   t_s,qw,qx,qy,qz          an orientation quaternion (w first) rotating vectors from the body frame into
//   the
//                            local level frame; body axes x forward, y right, z down (FRD), level frame x
//                            north, y east, z down (NED), as aircraft AHRS units and most IMU fusion
//                            filters report it. Pitch and roll are the Z-Y-X (yaw-pitch-roll) Euler angles of
//                            that rotation: pitch = asin(-R20), roll = atan2(R21, R22). Yaw is not used (the
//                            heading comes from the GPS course). |q| must be 1 within 1 %.
//   t_s,ax,ay,az             accelerometer specific force in m/s^2, body axes FRD (at rest and level: 0, 0,
//                            -9.81). Pitch = atan2(ax, hypot(ay, az)), roll = atan2(-ay, -az) of the mean
//                            over the trailing window_s seconds (causal: no sample after t is used, as live).
//                            The vehicle's own acceleration reads as pitch (1 m/s^2 of braking ~ 5.8 deg):
//                            with a speed log it is taken out (the speed change between the newest fix at or
//                            before t and the newest one at least max(window, 1 s) earlier, over their time).
//
// In every layout: pitch positive nose up, roll positive right side down (the camera convention of
// core/rotation.h; the camera is taken to be aligned with the body's forward axis), t_s strictly increasing
// on the frames' clock. Errors name file:line:column.
#include <string>

#include "io/pose_log.h"

namespace sd {

struct ImuInputOptions {
  double accel_window_s = 0.5;         ///< accelerometer: trailing averaging window
  const PoseLog* speed_log = nullptr;  ///< accelerometer: speeds to take the vehicle's acceleration out
};

/// Which layout a header is: "attitude", "quaternion", "accelerometer", or empty when none.
std::string imuLayout(const std::vector<std::string>& header);

/// Reads any of the three layouts. Throws CsvError naming the file (and line and column), listing the
/// accepted headers when the file is none of them.
ImuLog readImuInput(const std::string& path, const ImuInputOptions& options = {});

/// Pitch and roll (degrees, the project's convention) of a unit quaternion body FRD -> NED.
void quaternionPitchRoll(double qw, double qx, double qy, double qz, double& pitch_deg, double& roll_deg);
/// Pitch and roll (degrees) from a specific force in body FRD axes.
void gravityPitchRoll(double ax, double ay, double az, double& pitch_deg, double& roll_deg);

}  // namespace sd
