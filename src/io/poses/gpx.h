#pragma once
// GPX 1.1 tracks: every <trkpt lat=".." lon=".."> of every <trk><trkseg>, with <ele> (metres) and <time>
// (ISO 8601, UTC) when present, and the Garmin TrackPointExtension's <gpxtpx:course> (degrees) and
// <gpxtpx:speed> (m/s) when present (any namespace prefix). Core GPX 1.1 has no course: the heading is left
// unknown and the interpolator derives it from consecutive points.
// With time: t_s = Unix time. A track with no <time> at all gets t_s = the point's index (1 s apart), a
// stand-in clock for inspection and for building stores, not for replaying a video. A track where only some
// points have a time: the untimed ones are bad lines.
#include <string>

#include "io/poses/pose_reader.h"

namespace sd {

PoseReadResult readGpxText(const std::string& text, const std::string& source,
                           const PoseReadOptions& options = {});
PoseReadResult readGpxFile(const std::string& path, const PoseReadOptions& options = {});

bool looksLikeGpx(const std::string& head);

}  // namespace sd
