#pragma once
// Projects the lane markers found on the database image into the live frame through the final homography.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stages/lane_detector.h"

namespace sd {

struct LaneProjectorOptions {
  int vicinity_px =
      10;  ///< pixels within this distance of a marker outline are projected (original code: 10)

  template <class V>
  void visit(V& v) {
    v("vicinity_px", vicinity_px);
  }
  std::string check() const;
};

struct ProjectedLanes {
  cv::Mat marker_mask;              ///< CV_8U live-image size: projected marker paint
  cv::Mat paste_mask;               ///< CV_8U live-image size: pixels to paste from the warped database image
  std::vector<LanePolyline> lanes;  ///< polylines in live-image pixels (clipped to the image)
};

class LaneProjector {
 public:
  explicit LaneProjector(LaneProjectorOptions options);
  /// H maps database pixels to live pixels. Never throws.
  ProjectedLanes project(const LaneDetection& db_lanes, const cv::Matx33d& H, cv::Size live_size) const;
  const LaneProjectorOptions& options() const { return opt_; }

 private:
  LaneProjectorOptions opt_;
};

}  // namespace sd
