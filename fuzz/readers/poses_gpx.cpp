// GPX 1.1 tracks (src/io/poses/gpx.cpp): `replay --poses`, `db fetch-gsv --route`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/gpx.h"

SD_FUZZ_READER(poses_gpx) {
  sd::fuzz::underBothPolicies([&](const sd::PoseReadOptions& o) { sd::readGpxText(data, "fuzz.gpx", o); });
}
