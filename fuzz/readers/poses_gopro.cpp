// GoPro GPS5 CSV (src/io/poses/gopro.cpp): `replay --poses`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/gopro.h"

SD_FUZZ_READER(poses_gopro) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readGoProGps5Text(data, "GPS5.csv", o); });
}
