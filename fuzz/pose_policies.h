#pragma once
// The pose-log readers' fuzz targets (fuzz/readers/poses_*.cpp) read each input under both bad-line policies.
#include <exception>

#include "io/poses/pose_reader.h"

namespace sd::fuzz {

/// read(options) under "stop" (the default: the first bad line ends the read; its clean error is swallowed so
/// that the second read runs too), then under "skip" (bad lines counted, the rest read; its clean error ends
/// the input as any reader's does).
template <class Read>
void underBothPolicies(Read read) {
  try {
    read(PoseReadOptions{});
  } catch (const std::exception&) {
  }
  PoseReadOptions skip;
  skip.bad_lines = BadLinePolicy::kSkip;
  read(skip);
}

}  // namespace sd::fuzz
