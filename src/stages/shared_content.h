#pragma once
// Keeps the inlier points whose surroundings the two images really share, before ECC.
//
// The paper masks ECC with windows around the database image's inlier points, assuming every window shows
// content common to both images. A window that straddles something only one image has (a painted-out road,
// a parked car, snow) pulls ECC off the true alignment. This filter warps the live frame into the database
// image by the feature homography and keeps a point only when the normalised cross-correlation of its two
// windows reaches min_ncc.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct SharedContentOptions {
  double min_ncc = 0.0;  ///< keep a window when NCC(db, warped live) >= this; 0 = keep all (the paper)
  int window_px = 41;    ///< window side, pixels of the database image (the ECC mask window)
  /// > 0 (needs min_ncc > 0): windows centred on a grid of this step over the database image are tested as
  /// well, and those that pass join the inlier windows, so that ECC weighs all the content the two images
  /// share, not only where features happened to match: a homography fitted to one part of the overlap is
  /// extrapolated to the rest (graf img1->img3: inliers on x < 640 of 800, corner error 2.2 px). 0 = off.
  int grid_step_px = 0;

  template <class V>
  void visit(V& v) {
    v("min_ncc", min_ncc);
    v("window_px", window_px);
    v("grid_step_px", grid_step_px);
  }
  std::string check() const;
};

class SharedContentFilter {
 public:
  explicit SharedContentFilter(SharedContentOptions options);
  /// The subset of db_points whose windows agree, then the grid points whose windows agree (grid_step_px);
  /// db_points unchanged when min_ncc is 0. H maps database pixels to live pixels. Never throws (on failure
  /// the points are returned unfiltered).
  std::vector<cv::Point2f> filter(const cv::Mat& db_bgr, const cv::Mat& live_bgr, const cv::Matx33d& H,
                                  const std::vector<cv::Point2f>& db_points) const;
  const SharedContentOptions& options() const { return opt_; }

 private:
  SharedContentOptions opt_;
};

}  // namespace sd
