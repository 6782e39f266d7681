#include "core/camera.h"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include "core/units.h"

namespace sd {

CameraIntrinsics CameraIntrinsics::fromFov(double hfov_deg, int width, int height) {
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = 0.5 * width / std::tan(0.5 * hfov_deg * kDegToRad);
  c.cx = 0.5 * width - 0.5;
  c.cy = 0.5 * height - 0.5;
  return c;
}

CameraIntrinsics CameraIntrinsics::loadCalibration(const std::string& path) {
  cv::FileStorage fs;
  try {
    fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": cannot parse calibration file: " + e.what());
  }
  if (!fs.isOpened()) throw std::runtime_error(path + ": cannot open calibration file");
  CameraIntrinsics c;
  auto need = [&](const char* key) {
    cv::FileNode n = fs[key];
    if (n.empty()) throw std::runtime_error(path + ": missing key '" + key + "'");
    return n;
  };
  c.width = static_cast<int>(need("image_width"));
  c.height = static_cast<int>(need("image_height"));
  cv::Mat K;
  need("camera_matrix") >> K;
  if (K.rows != 3 || K.cols != 3) throw std::runtime_error(path + ": 'camera_matrix' must be 3x3");
  K.convertTo(K, CV_64F);
  c.fx = K.at<double>(0, 0);
  c.fy = K.at<double>(1, 1);
  c.cx = K.at<double>(0, 2);
  c.cy = K.at<double>(1, 2);
  cv::FileNode dn = fs["distortion_coefficients"];
  if (!dn.empty()) {
    cv::Mat D;
    dn >> D;
    D.convertTo(D, CV_64F);
    D = D.reshape(1, 1);
    c.dist.assign(D.begin<double>(), D.end<double>());
  }
  if (auto err = c.check(); !err.empty()) throw std::runtime_error(path + ": " + err);
  return c;
}

cv::Matx33d CameraIntrinsics::K() const { return {fx, 0, cx, 0, fy, cy, 0, 0, 1}; }

double CameraIntrinsics::hfovDeg() const { return 2.0 * std::atan(0.5 * width / fx) / kDegToRad; }
double CameraIntrinsics::vfovDeg() const { return 2.0 * std::atan(0.5 * height / fy) / kDegToRad; }

CameraIntrinsics CameraIntrinsics::scaled(int new_width, int new_height) const {
  CameraIntrinsics c = *this;
  const double sx = static_cast<double>(new_width) / width;
  const double sy = static_cast<double>(new_height) / height;
  c.width = new_width;
  c.height = new_height;
  c.fx = fx * sx;
  c.fy = fy * sy;
  c.cx = (cx + 0.5) * sx - 0.5;
  c.cy = (cy + 0.5) * sy - 0.5;
  return c;
}

std::string CameraIntrinsics::check() const {
  if (width <= 0 || height <= 0) return "image size must be positive";
  if (!(fx > 0) || !(fy > 0)) return "focal lengths must be positive";
  if (!std::isfinite(cx) || !std::isfinite(cy)) return "principal point must be finite";
  if (!dist.empty() && dist.size() != 4 && dist.size() != 5 && dist.size() != 8 && dist.size() != 12 &&
      dist.size() != 14)
    return "distortion_coefficients must have 4, 5, 8, 12 or 14 values";
  return {};
}

}  // namespace sd
