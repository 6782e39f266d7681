#pragma once
// A frame source that undistorts another one with a camera calibration, so that the method downstream sees an
// ideal pinhole camera.
//
// The output camera has square pixels, the principal point at the image centre and the calibrated horizontal
// focal length fx (the calibration scaled to the frame size): its horizontal field of view is exactly the
// calibration's (CameraIntrinsics::hfovDeg), which is what the pipeline's geometry takes. So the calibrated
// fx, fy, cx, cy and distortion all act on the frames, through the remap, and a FOV-only geometry is exact
// for the output. The maps (cv::initUndistortRectifyMap, fixed-point CV_16SC2) are computed once, for the
// size of the first frame; a later frame of another size is an error naming the source.
//
// Without a calibration (empty path) frames pass through untouched.
#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "core/camera.h"
#include "io/frame_source.h"

namespace sd {

/// The pinhole camera an undistorted frame of `calibration` (at any size) is in: fx at that size, fy = fx,
/// centred principal point, no distortion.
CameraIntrinsics undistortedCamera(const CameraIntrinsics& calibration, int width, int height);

class UndistortSource : public FrameSource {
 public:
  /// Reads the calibration YAML (CameraIntrinsics::loadCalibration; throws naming the file) unless the path
  /// is empty. `inner` must outlive this source.
  UndistortSource(FrameSource& inner, const std::string& calibration_yaml);
  UndistortSource(FrameSource& inner, const CameraIntrinsics& calibration);

  FrameRead read() override;
  std::optional<std::int64_t> frameCount() const override { return inner_.frameCount(); }
  std::optional<double> frameRate() const override { return inner_.frameRate(); }
  std::string describe() const override;

  bool active() const { return calibrated_; }
  /// The output camera, once the first frame was read (its size fixes it).
  const CameraIntrinsics& output() const { return out_; }
  /// How many times the maps were computed (once per run).
  int mapsComputed() const { return maps_computed_; }

  /// Undistorts one image (computing the maps on first use or a size change). For tests and tools.
  cv::Mat undistort(const cv::Mat& image);

 private:
  void ensureMaps(cv::Size size);

  FrameSource& inner_;
  bool calibrated_ = false;
  std::string calibration_path_;
  CameraIntrinsics calib_;
  CameraIntrinsics out_;
  cv::Size size_;
  cv::Mat map1_, map2_;
  int maps_computed_ = 0;
  bool failed_ = false;
  std::string error_;
};

}  // namespace sd
