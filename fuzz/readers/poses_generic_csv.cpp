// The generic pose CSV (src/io/poses/generic_csv.cpp): `replay --poses`, what `safedrive poses` writes.
#include "../pose_policies.h"
#include "../support.h"
#include "io/poses/generic_csv.h"

SD_FUZZ_READER(poses_generic_csv) {
  sd::fuzz::underBothPolicies(
      [&](const sd::PoseReadOptions& o) { sd::readGenericCsvText(data, "fuzz.csv", o); });
}
