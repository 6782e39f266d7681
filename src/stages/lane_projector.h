#pragma once
// Projects the lane markers found on the database image into the live frame through the final homography.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stages/lane_detector.h"

namespace sd {

struct LaneProjectorOptions {
  /// Live pixels within this many pixels (square neighbourhood) of a projected marker outline are pasted. The
  /// original code box-blurred the outlines with a 10x10 kernel, which reaches 5 px.
  int vicinity_px = 5;
  bool paste_interior =
      true;  ///< also paste the marker paint itself, however wide (the original pasted outlines only)

  template <class V>
  void visit(V& v) {
    v("vicinity_px", vicinity_px);
    v("paste_interior", paste_interior);
  }
  /// Empty when valid, else what is wrong, naming the key.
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
  /// H maps database pixels to live pixels. Never throws; an unusable H or an empty detection gives empty
  /// (all-zero) masks of live_size and no lanes.
  ProjectedLanes project(const LaneDetection& db_lanes, const cv::Matx33d& H, cv::Size live_size) const;
  const LaneProjectorOptions& options() const { return opt_; }

 private:
  LaneProjectorOptions opt_;
};

}  // namespace sd
