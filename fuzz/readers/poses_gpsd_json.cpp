// gpsd JSON logs (TPV reports; src/io/poses/gpsd_json.cpp): `replay --poses`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/gpsd_json.h"

SD_FUZZ_READER(poses_gpsd_json) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readGpsdJsonText(data, "fuzz.json", o); });
}
