#pragma once
#include <CLI/CLI.hpp>
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

struct PosesArgs {
  std::string input;
  std::string format = "auto";
  std::string bad_lines = "stop";
  std::string out;      ///< the generic pose CSV
  std::string imu_out;  ///< the orientation stream as an IMU CSV (t_s,pitch_deg,roll_deg), when wanted
};

/// Reads any pose log and writes it as the generic CSV (io/poses/generic_csv.h). A fix with no pitch/roll of
/// its own takes them from the format's orientation stream (the newest sample at or before the fix, no older
/// than 0.5 s), so the CSV carries what the format knows. Returns what was read.
PoseReadResult convertPoses(const PosesArgs& a);

/// `safedrive poses FILE [--poses-format F] [--bad-lines stop|skip] --out CSV [--imu-out CSV]`.
void addPosesCommand(CLI::App& app);

}  // namespace sd
