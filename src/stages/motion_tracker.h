#pragma once
// Frame-to-frame image motion for carrying an alignment forward between relocalizations: corners tracked by
// pyramidal Lucas-Kanade optical flow, a RANSAC homography from the previous frame to the current one.
// The road-level overlay is then H_db_to_current = H_prev_to_current * H_db_to_prev, so it never blinks.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct MotionTrackerOptions {
  int max_corners = 300;             ///< corners tracked per frame
  double quality_level = 0.01;       ///< GFTT quality relative to the best corner
  double min_distance_px = 8.0;      ///< spacing of tracked corners
  double working_scale = 0.5;        ///< frames are resized by this before tracking (speed)
  int lk_window_px = 21;             ///< Lucas-Kanade window side (working pixels)
  int lk_levels = 3;                 ///< pyramid levels
  double ransac_threshold_px = 2.0;  ///< RANSAC threshold, full-size pixels
  int min_inliers = 15;              ///< fewer inliers: "motion lost"
  double max_corner_shift_px =
      80;                         ///< a frame-to-frame homography moving a corner more than this is rejected
  double roi_top_fraction = 0.0;  ///< corners are taken below this fraction of the height (0 = whole frame:
                                  ///< scenery gives the camera's rotation, which is what moves the lanes)

  template <class V>
  void visit(V& v) {
    v("max_corners", max_corners);
    v("quality_level", quality_level);
    v("min_distance_px", min_distance_px);
    v("working_scale", working_scale);
    v("lk_window_px", lk_window_px);
    v("lk_levels", lk_levels);
    v("ransac_threshold_px", ransac_threshold_px);
    v("min_inliers", min_inliers);
    v("max_corner_shift_px", max_corner_shift_px);
    v("roi_top_fraction", roi_top_fraction);
  }
  std::string check() const;
};

struct MotionResult {
  bool ok = false;
  std::string reason;                  ///< why there is no motion estimate
  cv::Matx33d H = cv::Matx33d::eye();  ///< previous-frame pixels -> current-frame pixels (full size)
  int inliers = 0;
  /// Of those, in the upper half of the frame (above the horizon of a level camera: scenery, not road). The
  /// homography's motion near the horizon (yawRightDeg) is measured only where these support it.
  int inliers_above_middle = 0;
};

/// The camera's turn to the right between the two frames of a frame-to-frame homography (degrees): the shift
/// of the principal point's image, which lies near the horizon, where the road's and the scenery's parallax
/// from moving forward vanish and what is left is the rotation. NaN for a degenerate H.
double yawRightDeg(const cv::Matx33d& H, double fx, double cx, double cy);

/// Holds the previous frame; not thread-safe (one instance per stream, driven by a serial stage).
class MotionTracker {
 public:
  explicit MotionTracker(MotionTrackerOptions options);
  /// Motion from the previous frame given to track() to this one; the first frame gives ok=false. Never
  /// throws.
  MotionResult track(const cv::Mat& bgr);
  void reset();
  const MotionTrackerOptions& options() const { return opt_; }

 private:
  MotionTrackerOptions opt_;
  cv::Mat prev_grey_;
  std::vector<cv::Point2f> prev_points_;
  double scale_x_ = 1, scale_y_ = 1;
};

}  // namespace sd
