#pragma once
// Feature-based matching (paper, section "Feature-based Matching"): corners with a minimum spacing, ORB
// descriptors, 2-NN ratio test in both directions plus a cross-check, RANSAC homography. Score = inliers.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

// Defaults reproduce the paper and its code (original-code.md); config/default.yaml holds the faster
// settings.
struct FeatureMatcherOptions {
  /// "gftt" (goodFeaturesToTrack, paper) or "fast" (FAST corners ranked by a Harris score, spaced out).
  std::string detector = "gftt";
  int fast_threshold = 20;       ///< "fast" only: FAST intensity threshold (grey levels)
  int max_corners = 1000;        ///< most corners kept per image
  double quality_level = 0.01;   ///< corners weaker than this fraction of the strongest are dropped
  double min_distance_px = 5.0;  ///< minimum spacing between corners, pixels of the working image
  bool use_harris = true;        ///< rank corners by the Harris response (paper) instead of Shi-Tomasi / FAST
  int blur_ksize = 5;            ///< Gaussian blur before detection (odd; 0 or 1 = none)
  double working_scale = 1.0;    ///< images are resized by this factor before detection (<= 1)
  /// ORB intensity-centroid orientation per point. The paper code described its corners unoriented, which
  /// fails on rotated views (graf img1->img2: 5 matches unoriented, 134 oriented).
  bool oriented = false;
  /// ORB describes (and orients on) the blurred image instead of the original (paper code: the original).
  bool describe_blurred = false;
  double ratio = 0.7;       ///< 2-NN ratio test: best distance < ratio * second best (paper: 30 % reduction)
  bool cross_check = true;  ///< keep a match only if the reverse matching agrees
  /// Both directions' 2-NN from one pass over the distance matrix with the CPU's popcount: the same matches
  /// as cv::BFMatcher (the paper's), in a tenth of the time.
  bool fused_knn = false;
  double ransac_threshold_px = 3.5;  ///< RANSAC reprojection threshold, pixels of the full-size image
  int ransac_max_iters = 2000;       ///< RANSAC iterations at most (what a view that does not match costs)
  double ransac_confidence = 0.995;  ///< RANSAC confidence
  /// > 0: after the first RANSAC, each database point is matched again among the live points within this
  /// radius (full-size px) of its predicted position, and RANSAC runs again on that larger set. 0 = off
  /// (paper).
  double guided_radius_px = 0;
  int guided_max_distance = 96;   ///< guided matches with a larger Hamming distance (of 256 bits) are dropped
  double refit_threshold_px = 0;  ///< > 0: final least-squares refit on the inliers within this of the model
  int min_matches = 4;            ///< fewer matches (or inliers) than this is "no match"; at least 4
  int grid_cells = 0;  ///< n > 0: keep the best grid_max_per_cell inliers per cell of n x n, re-estimate
  int grid_max_per_cell = 40;  ///< matches kept per cell in that second pass
  /// A homography that scales the image's area by more than max_scale_change^2 (or less than its inverse) is
  /// rejected as degenerate.
  double max_scale_change = 4.0;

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
    v("describe_blurred", describe_blurred);
    v("ratio", ratio);
    v("cross_check", cross_check);
    v("fused_knn", fused_knn);
    v("ransac_threshold_px", ransac_threshold_px);
    v("ransac_max_iters", ransac_max_iters);
    v("ransac_confidence", ransac_confidence);
    v("guided_radius_px", guided_radius_px);
    v("guided_max_distance", guided_max_distance);
    v("refit_threshold_px", refit_threshold_px);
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
  int matches = 0;                       ///< matches that passed ratio test and cross-check (first pass)
  int inliers = 0;                       ///< RANSAC inliers: the score (after guided matching, when on)
  std::vector<cv::Point2f> db_points;    ///< inlier points in the database image
  std::vector<cv::Point2f> live_points;  ///< the same inliers in the live image
};

class FeatureMatcher {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit FeatureMatcher(FeatureMatcherOptions options);
  /// Corners + descriptors of a CV_8UC1/3/4 image. Empty Features (no throw) for empty, tiny, flat or other
  /// images.
  Features extract(const cv::Mat& image) const;
  /// Matches database features against live features. Never throws.
  MatchResult match(const Features& db, const Features& live) const;
  const FeatureMatcherOptions& options() const { return opt_; }

 private:
  FeatureMatcherOptions opt_;
};

}  // namespace sd
