#pragma once
// gpsd JSON logs (what `gpspipe -w` writes: one JSON object per line). TPV reports become fixes; the other
// classes (VERSION, DEVICES, WATCH, SKY, ...) are skipped. TPV: `time` ISO 8601 UTC (very old gpsd: float
// seconds) -> t_s Unix seconds, `lat`, `lon`, `altHAE` (else `alt`), `track` (deg true) -> heading, `speed`
// (m/s), accuracy = the RMS of `epx` and `epy` (m). `mode` 0/1 (no fix) or a TPV without lat/lon or time:
// no fix (counted, not a bad line). A TPV with the time of the previous one (gpsd reports an epoch again as
// more sentences arrive) refines that fix instead of adding one. A line that is not a JSON object is a bad
// line.
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readGpsdJsonText(const std::string& text, const std::string& source,
                                const PoseReadOptions& options = {});
PoseReadResult readGpsdJsonFile(const std::string& path, const PoseReadOptions& options = {});

bool looksLikeGpsdJson(const std::string& first_line);

/// One TPV object to a pose sample; nullopt when it carries no fix. Throws std::runtime_error naming the
/// field for a wrong type or value. Shared with a live gpsd source.
struct GpsdFix {
  PoseSample sample;
  int mode = 0;
};
std::optional<GpsdFix> gpsdTpvToSample(const std::string& json_line, std::string* bad_field = nullptr);

}  // namespace sd
