#pragma once
// Image-level effects of a condition, applied after the ray caster has lit the scene: glare and bloom, rain
// streaks, motion blur, sensor noise, JPEG compression. Random parts come from (seed, pixel) hashes.
#include <cstdint>
#include <opencv2/core.hpp>

#include "sim/sim_options.h"

namespace sd::sim {

/// Applies the camera effects of `c` to a BGR8 image in place.
void applyCameraEffects(cv::Mat& bgr, const ConditionOptions& c, std::uint64_t seed);

}  // namespace sd::sim
