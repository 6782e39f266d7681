// comma2k19 u-blox CSV (src/io/poses/comma2k19.cpp): `replay --poses`.
#include <exception>

#include "../support.h"
#include "io/poses/comma2k19.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_comma2k19) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readComma2k19GnssText(data, "fuzz.csv");
  } catch (const std::exception&) {
  }
  sd::readComma2k19GnssText(data, "fuzz.csv", skipBadLines());  // "skip": bad lines counted, the rest read
}
