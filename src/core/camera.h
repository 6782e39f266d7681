#pragma once
// Pinhole camera intrinsics with optional OpenCV distortion coefficients.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct CameraIntrinsics {
  int width = 0;             ///< image width in pixels
  int height = 0;            ///< image height in pixels
  double fx = 0, fy = 0;     ///< focal lengths in pixels
  double cx = 0, cy = 0;     ///< principal point in pixels
  std::vector<double> dist;  ///< OpenCV distortion coefficients (k1 k2 p1 p2 [k3 ...]); empty = none

  /// Square pixels, centred principal point, horizontal field of view hfov_deg.
  static CameraIntrinsics fromFov(double hfov_deg, int width, int height);
  /// Reads an OpenCV calibration file (YAML/XML as written by calibrateCamera samples): keys
  /// image_width, image_height, camera_matrix (3x3), distortion_coefficients (1xN, optional).
  /// Throws std::runtime_error naming the file and the key at fault.
  static CameraIntrinsics loadCalibration(const std::string& path);

  cv::Matx33d K() const;
  double hfovDeg() const;
  double vfovDeg() const;
  /// The same camera at another resolution (scales focal length and principal point).
  CameraIntrinsics scaled(int new_width, int new_height) const;
  /// Empty when usable, else what is wrong.
  std::string check() const;
};

}  // namespace sd
