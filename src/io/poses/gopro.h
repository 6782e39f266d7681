#pragma once
// GoPro telemetry decoded from the GPMF track to CSV (one file per stream, all against video time t_video_s,
// so t_s = t_video_s, the clock of the clip's frame times):
//
// - GPS5.csv `t_video_s,lat_deg,lon_deg,alt_m,speed2d_mps,speed3d_mps,...,gps_fix,...`: the fixes, speed =
//   speed2d_mps, no heading (derived from motion); rows with gps_fix < 2 are no fix.
// - CORI.csv `t_video_s,w,x,y,z`: the camera's orientation per frame, a unit quaternion relative to the
//   camera's orientation at the start of the clip.
// - GRAV.csv `t_video_s,x,y,z`: the direction of gravity in the camera's axes (unit vector).
//
// Camera axes (an assumption about GoPro's frame, checked on the real MAX clip: gravity lies along +y for a
// camera held upright): x right, y down, z forward, as OpenCV's. Pitch (positive nose up) = -asin(g_z),
// roll (positive right side down) = atan2(g_x, g_y). CORI alone says nothing about gravity; with the first
// GRAV sample it does: g(t) = R(t) R(0)^-1 g(0), with R(t) the rotation of CORI at t (R maps a direction in
// the start's axes into the camera's axes at t). Measured on the MAX clip against the GRAV stream: 2.2 deg
// mean, 3.8 deg worst between the gravity directions (R taken the other way round: several times worse). The
// orientation stream (PoseReadResult::imu) comes from CORI with GRAV's first sample when both files exist,
// from GRAV alone when CORI is missing, and is empty when neither is there.
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readGoProGps5Text(const std::string& text, const std::string& source,
                                 const PoseReadOptions& options = {});
/// Pitch and roll from GRAV.csv text.
ImuLog goProGravToImu(const std::string& grav_text, const std::string& source);
/// Pitch and roll from CORI.csv text and the first gravity vector (camera axes at the start).
ImuLog goProCoriToImu(const std::string& cori_text, const std::string& source, double g0x, double g0y,
                      double g0z);
/// `path`: GPS5.csv, or the telemetry directory; CORI.csv and GRAV.csv beside it give the orientation.
PoseReadResult readGoProFile(const std::string& path, const PoseReadOptions& options = {});

bool looksLikeGoProGps5(const std::string& first_line);
/// Pitch and roll (degrees) of a camera whose gravity direction in its own axes is g.
void gravityToPitchRoll(double gx, double gy, double gz, double& pitch_deg, double& roll_deg);

}  // namespace sd
