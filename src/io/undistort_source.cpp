#include "io/undistort_source.h"

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

namespace sd {

CameraIntrinsics undistortedCamera(const CameraIntrinsics& calibration, int width, int height) {
  const CameraIntrinsics s = calibration.scaled(width, height);
  CameraIntrinsics c;
  c.width = width;
  c.height = height;
  c.fx = c.fy = s.fx;
  c.cx = 0.5 * width - 0.5;
  c.cy = 0.5 * height - 0.5;
  return c;
}

UndistortSource::UndistortSource(FrameSource& inner, const std::string& calibration_yaml) : inner_(inner) {
  if (calibration_yaml.empty()) return;
  calib_ = CameraIntrinsics::loadCalibration(calibration_yaml);
  calibration_path_ = calibration_yaml;
  calibrated_ = true;
}

UndistortSource::UndistortSource(FrameSource& inner, const CameraIntrinsics& calibration)
    : inner_(inner), calibrated_(true), calib_(calibration) {
  if (std::string err = calib_.check(); !err.empty()) throw std::invalid_argument("calibration: " + err);
}

std::string UndistortSource::describe() const {
  if (!calibrated_) return inner_.describe();
  return inner_.describe() + ", undistorted by " +
         (calibration_path_.empty() ? "a calibration" : calibration_path_);
}

void UndistortSource::ensureMaps(cv::Size size) {
  if (size == size_ && !map1_.empty()) return;
  size_ = size;
  const CameraIntrinsics src = calib_.scaled(size.width, size.height);
  out_ = undistortedCamera(calib_, size.width, size.height);
  cv::initUndistortRectifyMap(cv::Mat(src.K()), cv::Mat(src.dist), cv::Mat(), cv::Mat(out_.K()), size,
                              CV_16SC2, map1_, map2_);
  ++maps_computed_;
}

cv::Mat UndistortSource::undistort(const cv::Mat& image) {
  ensureMaps(image.size());
  cv::Mat out;
  cv::remap(image, out, map1_, map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

FrameRead UndistortSource::read() {
  if (failed_) return FrameRead::fail(error_);
  FrameRead r = inner_.read();
  if (!calibrated_ || r.status != FrameStatus::kFrame) return r;
  const cv::Size size = r.frame->image.size();
  if (!map1_.empty() && size != size_) {
    failed_ = true;
    error_ = inner_.describe() + ": frame " + std::to_string(r.frame->seq) + " is " +
             std::to_string(size.width) + "x" + std::to_string(size.height) + ", the first was " +
             std::to_string(size_.width) + "x" + std::to_string(size_.height) +
             " (the undistortion maps are for one size)";
    return FrameRead::fail(error_);
  }
  auto f = std::make_shared<Frame>(*r.frame);
  f->image = undistort(r.frame->image);
  return FrameRead::ok(std::move(f));
}

}  // namespace sd
