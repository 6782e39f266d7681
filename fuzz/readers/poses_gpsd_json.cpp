// gpsd JSON logs (TPV reports; src/io/poses/gpsd_json.cpp): `replay --poses`.
#include <exception>

#include "../support.h"
#include "io/poses/gpsd_json.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_gpsd_json) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readGpsdJsonText(data, "fuzz.json");
  } catch (const std::exception&) {
  }
  sd::readGpsdJsonText(data, "fuzz.json", skipBadLines());  // "skip": bad lines counted, the rest read
}
