#pragma once
// Perspective views cut out of an equirectangular panorama, as a Street View provider serves a request for
// (heading, pitch, fov). The panorama's column W/2 looks along pano_heading_deg (the capture car's heading),
// row 0 looks straight up.
#include <opencv2/core.hpp>

namespace sd::sim {

/// A width x height pinhole view (square pixels, horizontal fov) at compass heading and pitch, sampled
/// bilinearly from `pano` (BGR8, width = 2 * height).
cv::Mat perspectiveFromPanorama(const cv::Mat& pano, double pano_heading_deg, double heading_deg,
                                double pitch_deg, double fov_deg, int width, int height);

}  // namespace sd::sim
