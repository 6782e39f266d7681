// DriveData LOCATION.log (the paper's phone app; src/io/poses/drivedata.cpp): `replay --poses`.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/drivedata.h"

SD_FUZZ_READER(poses_drivedata) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readDriveDataText(data, "fuzz_LOCATION.log", o); });
}
