// Any pose log with its format detected by content (src/io/poses/registry.cpp): `replay --poses` without
// `--poses-format`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/registry.h"

SD_FUZZ_READER(poses_auto) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readPosesText(data, "fuzz.log", "auto", o); });
}
