// NMEA 0183 logs (RMC, GGA, VTG; src/io/poses/nmea.cpp): `replay --poses`, `safedrive poses`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/nmea.h"

SD_FUZZ_READER(poses_nmea) {
  sd::fuzz::underBothPolicies([&](const sd::PoseReadOptions& o) { sd::readNmeaText(data, "fuzz.nmea", o); });
}
