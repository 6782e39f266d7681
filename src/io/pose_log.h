#pragma once
// Pose and IMU logs (formats.md), and converters from the real recordings in ../shared/data.
//
// Pose log: `t_s,lat,lon[,alt_m][,heading_deg][,pitch_deg][,roll_deg][,speed_mps][,accuracy_m]`, t_s on the
// same clock as the frame times' pts_time_s, an empty cell = not known (heading empty -> derived from
// motion). IMU log: `t_s,pitch_deg,roll_deg` (+ further columns, ignored). Readers check what the
// interpolator relies on: t_s strictly increasing, latitude in [-90, 90], longitude in
// [-180, 180], speed and accuracy not negative, at least one row; every error names file:line:column.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/geo_pose.h"

namespace sd {

struct PoseSample {
  double t_s = 0.0;
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  std::optional<double> alt_m;
  std::optional<double> heading_deg;  ///< course over ground / yaw, clockwise from north, [0, 360)
  std::optional<double> pitch_deg;
  std::optional<double> roll_deg;
  std::optional<double> speed_mps;
  std::optional<double> accuracy_m;
};

struct PoseLog {
  std::string source;  ///< the file it came from (for messages)
  std::vector<PoseSample> samples;
};

struct ImuSample {
  double t_s = 0.0;
  double pitch_deg = 0.0;
  double roll_deg = 0.0;
};

struct ImuLog {
  std::string source;
  std::vector<ImuSample> samples;
};

/// Reads a pose log in the generic CSV (io/poses/generic_csv.h), stopping at the first bad line. Throws
/// CsvError naming file:line:column. Other formats, detection and the bad-line policy: io/poses/registry.h.
PoseLog readPoseLog(const std::string& path);
/// Reads an IMU log. Throws CsvError naming file:line:column.
ImuLog readImuLog(const std::string& path);
/// Writes the formats.md layouts (coordinates with 9 decimals, empty cells for unknown values).
/// Throws std::runtime_error naming the file.
void writePoseLog(const std::string& path, const PoseLog& log);
void writeImuLog(const std::string& path, const ImuLog& log);

// ---- Converters for ../shared/data (each reads its columns by name and throws naming file:line:column) ----

/// comma2k19 gnss_ublox.csv (`t_boot_s,lat_deg,lon_deg,speed_mps,utc_timestamp_ms,alt_m,bearing_deg`, ~10
/// Hz): t_s = t_boot_s (the clock of frames_pose.csv), heading = bearing_deg, speed, altitude.
PoseLog poseLogFromComma2k19Gnss(const std::string& gnss_csv);

/// One row of comma2k19 frames_pose.csv: the fused (GNSS + IMU + vision) pose of one video frame.
struct FusedFramePose {
  double t_s = 0.0;              ///< t_boot_s
  GeoPose pose;                  ///< from the ECEF position (sd::ecefToGeo) and the orientation quaternion
  Eigen::Vector3d ecef_m;        ///< x_m, y_m, z_m
  Eigen::Vector3d ecef_vel_mps;  ///< vx_mps, vy_mps, vz_mps
  double speed_mps = 0.0;        ///< |velocity|
};

/// comma2k19 frames_pose.csv (`t_boot_s,...,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,qw,qx,qy,qz`, 20 fps). The
/// quaternion rotates the device frame (x forward, y right, z down) into ECEF; heading, pitch and roll are
/// those of the forward-looking camera (OpenCV axes: x = device y, y = device z, z = device x).
std::vector<FusedFramePose> readComma2k19FramesPose(const std::string& frames_pose_csv);

/// comma2k19 imu_accelerometer.csv (`t_boot_s,x,y,z`, m/s^2, axes forward/right/down, ~104 Hz) to pitch and
/// roll from the direction of gravity. The forward specific force is corrected by the vehicle's own
/// acceleration, the time derivative of `speed_log`'s speed (GNSS), without which braking reads as pitching
/// (4 deg of error on the real segment). Accelerations and the speed derivative are averaged over a centred
/// window of `window_s` seconds (offline: the window reaches half its length into the future).
ImuLog imuLogFromComma2k19Accel(const std::string& accel_csv, const PoseLog& speed_log,
                                double window_s = 1.0);

/// GoPro GPS5.csv (`t_video_s,lat_deg,lon_deg,alt_m,speed2d_mps,speed3d_mps,...,gps_fix,...`): t_s =
/// t_video_s (the clock of the clip's frame times), speed = speed2d_mps, no heading (derived from motion);
/// rows with gps_fix < 2 (no fix) are left out.
PoseLog poseLogFromGoProGps5(const std::string& gps5_csv);

}  // namespace sd
