#include "sim/panorama.h"

#include "core/equirect.h"

namespace sd::sim {

cv::Mat perspectiveFromPanorama(const cv::Mat& pano, double pano_heading_deg, double heading_deg,
                                double pitch_deg, double fov_deg, int width, int height) {
  return perspectiveFromEquirect(pano, pano_heading_deg, heading_deg, pitch_deg, fov_deg, width, height);
}

}  // namespace sd::sim
