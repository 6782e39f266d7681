#pragma once
// Perspective views cut out of an equirectangular panorama (W = 2 H, column W/2 looks along the panorama's
// heading, row 0 straight up): what a Street View provider serves for (heading, pitch, fov), and what the
// imagery store renders from its stored panoramas.
#include <opencv2/core.hpp>

namespace sd {

/// A width x height pinhole view (square pixels, horizontal fov) at compass heading and pitch, sampled
/// bilinearly from `pano` (BGR8, width = 2 * height).
cv::Mat perspectiveFromEquirect(const cv::Mat& pano, double pano_heading_deg, double heading_deg,
                                double pitch_deg, double fov_deg, int width, int height);

}  // namespace sd
