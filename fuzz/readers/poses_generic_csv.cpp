// The generic pose CSV (src/io/poses/generic_csv.cpp): `replay --poses`, what `safedrive poses` writes.
#include <exception>

#include "../support.h"
#include "io/poses/generic_csv.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_generic_csv) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readGenericCsvText(data, "fuzz.csv");
  } catch (const std::exception&) {
  }
  sd::readGenericCsvText(data, "fuzz.csv", skipBadLines());  // "skip": bad lines counted, the rest read
}
