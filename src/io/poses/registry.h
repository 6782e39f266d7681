#pragma once
// All pose-log formats behind one call: by name, or detected from the content ("auto").
//
//   csv        generic pose CSV (io/poses/generic_csv.h)     drivedata  DriveData LOCATION.log
//   nmea       NMEA 0183 RMC/GGA/VTG                          gpx        GPX 1.1 tracks
//   kitti      KITTI raw oxts directory                       gpsd       gpsd JSON log (TPV)
//   comma2k19  comma2k19 gnss_ublox.csv (or segment dir)      gopro      GoPro GPS5.csv (+ CORI/GRAV beside)
//
// Detection looks at the content, not the name: a directory is KITTI (timestamps.txt + data/), comma2k19
// (csv/gnss_ublox.csv) or GoPro (GPS5.csv); a file by its first non-blank line (NMEA sentence, JSON object
// with "class", a "<gpx" within the first 4 KiB, DriveData's "Timestamp ||" header, or a CSV header naming
// the columns of one of the CSV formats).
#include <string>
#include <vector>

#include "io/poses/pose_reader.h"

namespace sd {

/// The format names, in the order above.
const std::vector<std::string>& poseFormats();

/// The format of the file or directory at `path`; throws PoseFormatError naming it when none fits.
std::string detectPoseFormat(const std::string& path);
/// The format of a text (a file's content); "" when none fits (KITTI, a directory, never).
std::string detectPoseFormatText(const std::string& text);

/// Reads `path` in `format` ("auto": detected). Throws PoseFormatError naming the file, line and field.
PoseReadResult readPoses(const std::string& path, const std::string& format = "auto",
                         const PoseReadOptions& options = {});
/// Reads a text in `format` ("auto": detected; every format but kitti). For fuzzing and tests.
PoseReadResult readPosesText(const std::string& text, const std::string& source,
                             const std::string& format = "auto", const PoseReadOptions& options = {});

}  // namespace sd
