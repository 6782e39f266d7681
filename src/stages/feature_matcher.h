#pragma once
// Feature-based matching (paper, section "Feature-based Matching"): corners with a minimum spacing, ORB
// descriptors, 2-NN ratio test in both directions plus a cross-check, RANSAC homography. Score = inliers.
#include <memory>
#include <mutex>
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

  // Photometric normalisation, applied before detection and description to every image the matcher extracts
  // (the database view's features are extracted once, so live and database go through the same function).
  /// An image whose mean grey level is below this is brightened by the gamma that takes its mean to
  /// gamma_target_mean (dark frames: night, dusk). 0 = off (paper).
  double gamma_dark_mean = 0;
  double gamma_target_mean = 110;  ///< grey level a dark image's mean is brought to by the gamma
  /// > 0: CLAHE (contrast-limited adaptive histogram equalisation) on the grey (luminance) image with this
  /// clip limit, after the gamma; brings back the contrast fog and night take away. 0 = off (paper).
  double clahe_clip_limit = 0;
  int clahe_tiles = 8;  ///< CLAHE tiles per image side
  /// Median filter of this odd size before the gamma and CLAHE (removes sensor noise, rain streaks and snow
  /// flakes thinner than about half of it, keeps edges). 0 or 1 = off (paper).
  int denoise_ksize = 0;

  // Detection mask: no features from the road in front of the car (snow, wet or dark road: degraded and
  // unlike the clear image) or from the ego vehicle. Applied to every image extracted: features of the
  // database image's road can only match the live frame's road, which is excluded.
  bool road_mask = false;            ///< exclude the road trapezoid and the bonnet strip below (paper: off)
  double road_mask_top = 0.55;       ///< top edge of the trapezoid, fraction of image height (below horizon)
  double road_mask_top_width = 0.3;  ///< width of its top edge, fraction of image width, centred
  double road_mask_bottom_width = 1.2;  ///< width at the image's bottom row, fraction of image width, centred
  double bonnet_fraction = 0.0;         ///< bottom strip (ego vehicle's bonnet) excluded, fraction of height
  /// The normalisation (when on) also feeds the fast tier; false: only the robust tier sees it, and the fast
  /// tier keeps the images as they are (its tuned behaviour on clear and worn frames, where road texture
  /// helps).
  bool fast_tier_normalised = true;
  bool fast_tier_masked =
      true;  ///< the detection mask (when on) also applies to the fast tier; false: robust only

  // Robust second tier: used when the fast tier (above) finds fewer than robust_below_inliers inliers.
  /// "none" (paper), "sift" (SIFT keypoints with RootSIFT descriptors, L2 matching) or "akaze" (binary
  /// MLDB descriptors, Hamming matching). Its features are computed on first need and kept with the view. Its
  /// RANSAC pools its own cross-checked matches with the fast tier's ORB ones (each alone may be a few
  /// short).
  std::string robust_tier = "none";
  int robust_below_inliers = 0;    ///< run the tier when the fast tier has fewer inliers (< min_matches: 0)
  int robust_max_features = 1000;  ///< most keypoints kept per image (strongest first)
  double robust_working_scale = 1.0;  ///< images are resized by this factor for the robust tier (<= 1)
  double robust_ratio = 0.8;          ///< 2-NN ratio test of the robust tier (both ways, plus cross-check)
  double robust_threshold = 0.0;  ///< SIFT contrast threshold / AKAZE detector threshold; 0 = the library's
  /// > 0: a robust-tier match must lie within this fraction of the image width of the same position in the
  /// other image (the search asks for a view at the pose guess's heading and pitch, so the scene moves
  /// little). The ratio test and cross-check then run among those neighbours only, which keeps repetitive
  /// facades, rain and snow from masking the true match. 0 = anywhere (a general image pair, e.g. graf).
  double robust_max_shift = 0.0;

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
    v("gamma_dark_mean", gamma_dark_mean);
    v("gamma_target_mean", gamma_target_mean);
    v("clahe_clip_limit", clahe_clip_limit);
    v("clahe_tiles", clahe_tiles);
    v("denoise_ksize", denoise_ksize);
    v("road_mask", road_mask);
    v("road_mask_top", road_mask_top);
    v("road_mask_top_width", road_mask_top_width);
    v("road_mask_bottom_width", road_mask_bottom_width);
    v("bonnet_fraction", bonnet_fraction);
    v("fast_tier_normalised", fast_tier_normalised);
    v("fast_tier_masked", fast_tier_masked);
    v("robust_tier", robust_tier);
    v("robust_below_inliers", robust_below_inliers);
    v("robust_max_features", robust_max_features);
    v("robust_working_scale", robust_working_scale);
    v("robust_ratio", robust_ratio);
    v("robust_threshold", robust_threshold);
    v("robust_max_shift", robust_max_shift);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

/// The robust tier's keypoints and descriptors of one image, computed on first need (thread-safe) and
/// shared by the copies of the Features they belong to.
struct RobustFeatures {
  cv::Mat image;        ///< normalised grey image at the robust tier's scale (released once described)
  cv::Mat mask;         ///< detection mask at that scale (empty: none)
  double scale = 1.0;   ///< robust working scale
  std::once_flag once;  ///< guards the one computation
  std::vector<cv::Point2f> points;  ///< keypoints, full-size image pixels
  cv::Mat descriptors;              ///< RootSIFT (CV_32F) or AKAZE (CV_8U) rows, one per point
  double extract_ms = 0;            ///< what computing them cost
};

/// Corners and descriptors of one image, in full-size pixel coordinates.
struct Features {
  std::vector<cv::Point2f> points;  ///< corner positions, full-size image pixels
  cv::Mat descriptors;              ///< one ORB descriptor row per point (CV_8U, 32 bytes)
  cv::Size image_size;              ///< full-size image the points refer to
  /// The robust tier's features (null when the tier is off); computed by the first match that needs them.
  std::shared_ptr<RobustFeatures> robust;
};

struct MatchResult {
  bool ok = false;                       ///< false: "no match", see reason
  std::string reason;                    ///< why there is no homography
  cv::Matx33d H = cv::Matx33d::eye();    ///< maps database-image pixels to live-image pixels (when ok)
  int matches = 0;                       ///< matches that passed ratio test and cross-check (first pass)
  int inliers = 0;                       ///< RANSAC inliers: the score (after guided matching, when on)
  std::vector<cv::Point2f> db_points;    ///< inlier points in the database image (when ok)
  std::vector<cv::Point2f> live_points;  ///< the same inliers in the live image
  std::string tier = "fast";             ///< tier that produced this result: "fast", "sift" or "akaze"
  double time_ms = 0;                    ///< time of the whole match (both tiers when the second ran)
  int fast_inliers = 0;                  ///< inliers of the fast tier (0 when it found no homography)
  double fast_ms = 0;                    ///< time of the fast tier
  bool robust_tried = false;             ///< the robust tier ran (the fast tier found too few inliers)
  int robust_inliers = 0;                ///< inliers of the robust tier, when it ran
  /// time of the robust tier, when it ran, with the computation of features it had to compute for this call
  double robust_ms = 0;
};

class FeatureMatcher {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit FeatureMatcher(FeatureMatcherOptions options);
  /// Corners + descriptors of a CV_8UC1/3/4 image. Empty Features (no throw) for empty, tiny, flat or other
  /// images.
  Features extract(const cv::Mat& image) const;
  /// Matches database features against live features: the fast tier, then the robust tier when the fast one
  /// finds too few inliers (the better of the two is returned). Never throws.
  MatchResult match(const Features& db, const Features& live) const;
  /// The fast tier alone (tier "fast", with its time): what a search scores every candidate with first.
  MatchResult matchFastTier(const Features& db, const Features& live) const;
  /// True when `fast` (a matchFastTier result) has too few inliers and the robust tier is on.
  bool wantsRobust(const MatchResult& fast) const;
  /// The robust tier after a fast-tier result: the better of the two, with both tiers' figures. Returns
  /// `fast` unchanged when wantsRobust(fast) is false. Never throws.
  MatchResult upgrade(const Features& db, const Features& live, MatchResult fast) const;
  /// Computes the robust tier's features of `f` now unless they are already (thread-safe, once per image).
  /// False when `f` has none (the tier is off) or none were found. Never throws.
  bool ensureRobust(const Features& f) const;
  /// Features whose fast tier was loaded (an imagery store's cache) get the robust tier's state extract()
  /// gives, computed on first need as there: without it a stored view never reaches the robust tier. No-op
  /// when the tier is off or `f` has it already. Never throws.
  void attachRobust(Features& f, const cv::Mat& image) const;
  /// The photometric normalisation extract() applies (grey CV_8U in, grey CV_8U out; input untouched).
  cv::Mat normalise(const cv::Mat& grey) const;
  /// The detection mask (255 = features allowed) for an image of this size; empty when the mask is off.
  cv::Mat detectionMask(cv::Size size) const;
  const FeatureMatcherOptions& options() const { return opt_; }

 private:
  MatchResult matchFast(const Features& db, const Features& live) const;
  MatchResult matchRobust(const Features& db, const Features& live) const;
  void computeRobust(RobustFeatures& rf) const;
  /// The robust tier's lazy state of a normalised grey image (computed by computeRobust on first need).
  std::shared_ptr<RobustFeatures> robustState(const cv::Mat& normalised) const;
  FeatureMatcherOptions opt_;
};

}  // namespace sd
