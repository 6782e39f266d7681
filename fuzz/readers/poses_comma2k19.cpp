// comma2k19 u-blox CSV (src/io/poses/comma2k19.cpp): `replay --poses`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/comma2k19.h"

SD_FUZZ_READER(poses_comma2k19) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readComma2k19GnssText(data, "fuzz.csv", o); });
}
