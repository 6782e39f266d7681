#pragma once
// comma2k19 `gnss_ublox.csv` (`t_boot_s,lat_deg,lon_deg,speed_mps,utc_timestamp_ms,alt_m,bearing_deg`, the
// u-blox fixes at 10 Hz): t_s = t_boot_s (the clock of the segment's frames_pose.csv and video), heading =
// bearing_deg, speed, altitude. The path may also be the segment directory (csv/gnss_ublox.csv in it). No
// orientation: the segment's accelerometer gives pitch and roll through sd::imuLogFromComma2k19Accel
// (io/pose_log.h), passed with `--imu`.
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readComma2k19GnssText(const std::string& text, const std::string& source,
                                     const PoseReadOptions& options = {});
PoseReadResult readComma2k19GnssFile(const std::string& path, const PoseReadOptions& options = {});

bool looksLikeComma2k19Gnss(const std::string& first_line);
/// The gnss_ublox.csv of a segment directory, or "".
std::string comma2k19GnssIn(const std::string& dir);

}  // namespace sd
