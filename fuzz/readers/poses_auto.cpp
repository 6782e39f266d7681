// Any pose log with its format detected by content (src/io/poses/registry.cpp): `replay --poses` without
// `--poses-format`.
#include "../support.h"
#include "io/poses/registry.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_auto) { sd::readPosesText(data, "fuzz.log", "auto", skipBadLines()); }
