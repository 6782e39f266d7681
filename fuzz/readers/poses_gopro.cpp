// GoPro GPS5 CSV (src/io/poses/gopro.cpp): `replay --poses`.
#include "../support.h"
#include "io/poses/gopro.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_gopro) { sd::readGoProGps5Text(data, "GPS5.csv", skipBadLines()); }
