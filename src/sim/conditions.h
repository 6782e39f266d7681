#pragma once
// Image-level effects of a condition, applied after the ray caster has lit the scene: glare and bloom, rain
// streaks, motion blur, sensor noise, JPEG compression. Random parts come from (seed, pixel) hashes.
#include <cstdint>
#include <opencv2/core.hpp>

#include "sim/sim_options.h"

namespace sd::sim {

/// The paper's evaluation 1 on a real dashcam frame: the road area (a trapezoid from the bottom edge to 60 %
/// of the height, centred a little right of the middle) painted black, as "parts of road is painted black".
cv::Mat paintRoadBlack(const cv::Mat& dashcam_bgr);

/// Applies the camera effects of `c` to a BGR8 image in place.
void applyCameraEffects(cv::Mat& bgr, const ConditionOptions& c, std::uint64_t seed);

}  // namespace sd::sim
