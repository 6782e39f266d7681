// GPX 1.1 tracks (src/io/poses/gpx.cpp): `replay --poses`, `db fetch-gsv --route`.
#include <exception>

#include "../support.h"
#include "io/poses/gpx.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_gpx) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readGpxText(data, "fuzz.gpx");
  } catch (const std::exception&) {
  }
  sd::readGpxText(data, "fuzz.gpx", skipBadLines());  // "skip": bad lines counted, the rest read
}
