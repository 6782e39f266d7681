// NMEA 0183 logs (RMC, GGA, VTG; src/io/poses/nmea.cpp): `replay --poses`, `safedrive poses`.
#include <exception>

#include "../support.h"
#include "io/poses/nmea.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_nmea) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readNmeaText(data, "fuzz.nmea");
  } catch (const std::exception&) {
  }
  sd::readNmeaText(data, "fuzz.nmea", skipBadLines());  // "skip": bad lines counted, the rest read
}
