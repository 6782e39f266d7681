#pragma once
// The generic pose CSV, the project's own (what `safedrive poses --out` writes and what replay always read):
//
//   t_s,lat,lon[,alt_m][,heading_deg][,pitch_deg][,roll_deg][,speed_mps][,accuracy_m]
//
// one header row naming the columns (any order, extra columns ignored), t_s on the clock of the frame times
// (pts_time_s), lat/lon in degrees WGS84, heading clockwise from north, pitch positive nose up, roll positive
// right side down, an empty cell = not known (heading empty -> derived from motion).
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readGenericCsvText(const std::string& text, const std::string& source,
                                  const PoseReadOptions& options = {});
PoseReadResult readGenericCsvFile(const std::string& path, const PoseReadOptions& options = {});

/// Whether a first line is the generic CSV header (has t_s, lat and lon columns).
bool looksLikeGenericCsv(const std::string& first_line);

}  // namespace sd
