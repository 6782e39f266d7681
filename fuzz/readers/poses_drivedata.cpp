// DriveData LOCATION.log (the paper's phone app; src/io/poses/drivedata.cpp): `replay --poses`.
#include <exception>

#include "../support.h"
#include "io/poses/drivedata.h"

namespace {
sd::PoseReadOptions skipBadLines() {
  sd::PoseReadOptions o;
  o.bad_lines = sd::BadLinePolicy::kSkip;
  return o;
}
}  // namespace

SD_FUZZ_READER(poses_drivedata) {
  try {  // "stop" (the default): the first bad line ends the read
    sd::readDriveDataText(data, "fuzz_LOCATION.log");
  } catch (const std::exception&) {
  }
  sd::readDriveDataText(data, "fuzz_LOCATION.log",
                        skipBadLines());  // "skip": bad lines counted, the rest read
}
