#include "core/equirect.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "core/camera.h"
#include "core/rotation.h"
#include "core/units.h"

namespace sd {

cv::Mat perspectiveFromEquirect(const cv::Mat& pano, double pano_heading_deg, double heading_deg,
                                double pitch_deg, double fov_deg, int width, int height) {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(fov_deg, width, height);
  const Eigen::Matrix3d R = cameraToEnu(heading_deg, pitch_deg, 0.0);
  const int W = pano.cols, H = pano.rows;
  cv::Mat mapx(height, width, CV_32F), mapy(height, width, CV_32F);
  for (int v = 0; v < height; ++v) {
    auto* mx = mapx.ptr<float>(v);
    auto* my = mapy.ptr<float>(v);
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d d =
          (R.col(0) * ((u - K.cx) / K.fx) + R.col(1) * ((v - K.cy) / K.fy) + R.col(2)).normalized();
      const double az = std::atan2(d.x(), d.y()) / kDegToRad;
      const double el = std::asin(std::clamp(d.z(), -1.0, 1.0)) / kDegToRad;
      double rel = std::remainder(az - pano_heading_deg, 360.0);  // [-180, 180]
      // Pixel centres: column j covers azimuth ((j + 0.5) / W - 0.5) * 360 relative to the pano heading.
      mx[u] = static_cast<float>((rel / 360.0 + 0.5) * W - 0.5 + 1.0);  // +1: the wrapped border column
      my[u] = static_cast<float>((90.0 - el) / 180.0 * H - 0.5);
    }
  }
  // One wrapped column on each side lets bilinear sampling cross the 180 degree seam.
  cv::Mat padded;
  cv::copyMakeBorder(pano, padded, 0, 0, 1, 1, cv::BORDER_WRAP);
  cv::Mat out;
  cv::remap(padded, out, mapx, mapy, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return out;
}

}  // namespace sd
