#pragma once
// DriveData, the paper's Android logger: `<log>_LOCATION.log`.
//
//   <a date line: always the epoch, a bug of the app>
//   Timestamp || Latitude || Longitude || Bearing || Altitude || Accuracy || UTC
//   t , lat , lon , bearing|NA , alt|NA , accuracy|NA , utc_ms
//
// t is milliseconds since boot, the clock of the stills' names (`<log>_IMG_<t>.jpg`), so t_s = t / 1000;
// bearing degrees clockwise from north (NA = unknown: derived from motion), accuracy metres. "LOCATION NULL"
// (the app's "no fix", sometimes with no newline after it) counts as no fix and the rest of its line is read.
// Lines before the header that are not rows (the date) are skipped. No pitch: the app's ACCEL.log is not read
// here (its axes depend on how the phone was mounted).
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readDriveDataText(const std::string& text, const std::string& source,
                                 const PoseReadOptions& options = {});
PoseReadResult readDriveDataFile(const std::string& path, const PoseReadOptions& options = {});

bool looksLikeDriveData(const std::string& head);

}  // namespace sd
