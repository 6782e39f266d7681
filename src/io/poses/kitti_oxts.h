#pragma once
// KITTI raw oxts: a directory `oxts/` with `timestamps.txt` (one `YYYY-MM-DD HH:MM:SS.nnnnnnnnn` per line)
// and `data/NNNNNNNNNN.txt` (one line of 30 numbers per file, the file's number = the timestamps line - 1):
// lat lon alt roll pitch yaw vn ve vf vl vu ax ay az af al au wx wy wz wf wl wu pos_accuracy vel_accuracy
// navstat numsats posmode velmode orimode.
//
// Orientation, from the OXTS axes (x forward, y left, z up; roll, pitch, yaw in radians, yaw 0 = east and
// counter-clockwise, pitch positive = nose down, roll positive = left side up) to the stream's: heading =
// (90 - yaw_deg) mod 360, pitch_deg = -pitch (positive nose up), roll_deg = roll (left side up = right side
// down, the stream's positive roll). speed = |(vn, ve)|, accuracy = pos_accuracy. t_s = the timestamp as Unix
// seconds (the clock of KITTI's image timestamps.txt, so frames and fixes agree).
#include <string>
#include <vector>

#include "io/poses/pose_reader.h"

namespace sd {

/// `data[i]` is the text of data/<i>.txt (nullopt: the file is missing), `dir` names the directory in
/// messages.
PoseReadResult readKittiOxtsTexts(const std::string& timestamps_text,
                                  const std::vector<std::optional<std::string>>& data, const std::string& dir,
                                  const PoseReadOptions& options = {});
/// `path`: the oxts directory, or the drive directory holding oxts/.
PoseReadResult readKittiOxtsDir(const std::string& path, const PoseReadOptions& options = {});

/// The oxts directory under `path` (itself or path/oxts), or "" when it is none.
std::string kittiOxtsDir(const std::string& path);

}  // namespace sd
