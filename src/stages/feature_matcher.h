#pragma once
// Feature-based matching (paper, section "Feature-based Matching"): corners with a minimum spacing, ORB
// descriptors, 2-NN ratio test in both directions plus a cross-check, RANSAC homography. Score = inliers.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct FeatureMatcherOptions {
  std::string detector =
      "gftt";  ///< "gftt" (goodFeaturesToTrack, paper) or "fast" (FAST ranked by Harris, quicker)
  int fast_threshold = 20;       ///< "fast" only: FAST intensity threshold (grey levels)
  int max_corners = 1000;        ///< most corners kept per image
  double quality_level = 0.01;   ///< GFTT quality relative to the best corner
  double min_distance_px = 5.0;  ///< minimum spacing between corners, pixels of the working image
  bool use_harris = true;        ///< GFTT with the Harris response (paper) instead of Shi-Tomasi
  int blur_ksize = 5;            ///< Gaussian blur before detection (odd; 0 or 1 = none)
  double working_scale = 1.0;    ///< images are resized by this factor before detection (<= 1)
  bool oriented = false;         ///< ORB intensity-centroid orientation per point (the paper code had none)
  double ratio = 0.7;       ///< 2-NN ratio test: best distance < ratio * second best (paper: 30 % reduction)
  bool cross_check = true;  ///< keep a match only if the reverse matching agrees
  bool fused_knn = false;   ///< both directions' 2-NN in one pass with hardware popcount (same result as
                            ///< cv::BFMatcher, which the paper used, at a fraction of the time)
  double ransac_threshold_px = 3.5;  ///< RANSAC reprojection threshold, pixels of the full-size image
  int ransac_max_iters = 2000;       ///< RANSAC iterations at most
  double ransac_confidence = 0.995;  ///< RANSAC confidence
  double guided_radius_px =
      0;  ///< > 0: after RANSAC, re-match each point near its predicted position (full-size px)
  int guided_max_distance = 96;  ///< guided matches farther than this (Hamming bits of 256) are dropped
  int min_matches = 4;           ///< fewer matches than this (or inliers) is "no match"; at least 4
  int grid_cells = 0;  ///< n > 0: second pass keeps the best grid_max_per_cell inliers in each of n x n cells
  int grid_max_per_cell = 40;  ///< matches kept per cell in that second pass
  double max_scale_change =
      4.0;  ///< reject a homography that scales the image area by more than this squared

  template <class V>
  void visit(V& v) {
    v("detector", detector);
    v("fast_threshold", fast_threshold);
    v("max_corners", max_corners);
    v("quality_level", quality_level);
    v("min_distance_px", min_distance_px);
    v("use_harris", use_harris);
    v("blur_ksize", blur_ksize);
    v("working_scale", working_scale);
    v("oriented", oriented);
    v("ratio", ratio);
    v("cross_check", cross_check);
    v("fused_knn", fused_knn);
    v("ransac_threshold_px", ransac_threshold_px);
    v("ransac_max_iters", ransac_max_iters);
    v("ransac_confidence", ransac_confidence);
    v("guided_radius_px", guided_radius_px);
    v("guided_max_distance", guided_max_distance);
    v("min_matches", min_matches);
    v("grid_cells", grid_cells);
    v("grid_max_per_cell", grid_max_per_cell);
    v("max_scale_change", max_scale_change);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

/// Corners and descriptors of one image, in full-size pixel coordinates.
struct Features {
  std::vector<cv::Point2f> points;  ///< corner positions, full-size image pixels
  cv::Mat descriptors;              ///< one ORB descriptor row per point (CV_8U, 32 bytes)
  cv::Size image_size;              ///< full-size image the points refer to
};

struct MatchResult {
  bool ok = false;                       ///< false: "no match", see reason
  std::string reason;                    ///< why there is no homography
  cv::Matx33d H = cv::Matx33d::eye();    ///< maps database-image pixels to live-image pixels (when ok)
  int matches = 0;                       ///< matches that passed ratio test and cross-check
  int inliers = 0;                       ///< RANSAC inliers: the score
  std::vector<cv::Point2f> db_points;    ///< inlier points in the database image
  std::vector<cv::Point2f> live_points;  ///< the same inliers in the live image
};

class FeatureMatcher {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit FeatureMatcher(FeatureMatcherOptions options);
  /// Corners + descriptors of a BGR or grey image. Empty Features (no throw) for empty/tiny/flat images.
  Features extract(const cv::Mat& image) const;
  /// Matches database features against live features. Never throws.
  MatchResult match(const Features& db, const Features& live) const;
  const FeatureMatcherOptions& options() const { return opt_; }

 private:
  FeatureMatcherOptions opt_;
};

}  // namespace sd
