#pragma once
// Metric pose of the live camera relative to a database view, from what we know (issue 7, "geometry that
// uses what we know").
//
// A database drive is a sequence of views with known poses. Two of them (the chosen view V0 and a neighbour
// V1 a few metres along the road) see the same facades, poles and cars from a known baseline, so their
// matched corners triangulate to metric 3-D points in V0's camera axes. The live frame's corners matched to
// V0's then give the live camera's pose by PnP (RANSAC), in metres, whatever the road shows: snow, a
// blacked-out or painted-out road do not matter, and the database view may be tens of metres ahead or
// behind. The road plane n^T X = h in V0's axes (n from V0's pitch and roll, h its camera height above the
// road, its own field) then maps by the plane-induced homography
//     H_road = K_live (R + t n^T / h) K_db^-1,     X_live = R X_db + t.
#include <opencv2/core.hpp>
#include <string>

#include "core/camera.h"
#include "io/view_source.h"
#include "stages/feature_matcher.h"

namespace sd {

struct RelativePoseOptions {
  bool enabled = false;         ///< false: no metric pose (the paper has none)
  double baseline_m = 4.0;      ///< the neighbour view is requested this far ahead of V0 (then behind)
  double min_baseline_m = 1.0;  ///< a neighbour nearer than this to V0 gives too little parallax
  /// Where the view at baseline_m is V0 itself or none (a store whose views lie far apart: panoramas or
  /// Street View every 10 m), the neighbour is looked for at 2, 3, ... x baseline_m, up to this far. 0: at
  /// baseline_m only.
  double max_baseline_m = 0.0;
  double ratio = 0.8;       ///< ratio test of the epipolar-guided matches between the database views
  double live_ratio = 0.9;  ///< 2-NN ratio test (both ways) of the live corners against the structure
  double max_triangulation_px = 1.5;   ///< triangulated points reprojecting worse than this are dropped
  double min_depth_m = 2.0;            ///< triangulated points nearer than this are dropped
  double max_depth_m = 120.0;          ///< and farther (too little parallax to be metric)
  double pnp_reprojection_px = 3.0;    ///< RANSAC threshold of the PnP on the live frame
  int pnp_iterations = 300;            ///< RANSAC iterations of the PnP
  int min_inliers = 12;                ///< fewer PnP inliers: no metric pose
  double max_lateral_m = 4.0;          ///< a live camera farther sideways than this from V0 is not believed
  double max_distance_m = 40.0;        ///< nor one farther than this from V0
  double max_rotation_deg = 25;        ///< nor one turned by more than this against V0
  double camera_height_m = 1.4;        ///< V0's height above the road when its view does not give one
  double refine_lateral_m = 0.3;       ///< the photometric road fit then scans only this far sideways
  double refine_longitudinal_m = 1.0;  ///< and this far along the road
  double refine_min_gain = 0.0;        ///< and keeps its result when the road ZNCC rises by this much
  /// > 0: when the pose puts the live camera behind the matched view (whose image then starts beyond the
  /// live camera's near road) or more than reanchor_ahead_m ahead of it, the view nearest to this far behind
  /// the live camera is matched and, when it matches and is better placed, replaces it. 0: off.
  double reanchor_back_m = 0.0;
  double reanchor_ahead_m = 3.0;  ///< a live camera up to this far ahead of the view keeps it
  /// true: with a pose, the road plane is fitted photometrically from both the feature homography and the
  /// pose's road homography, and the fit with the higher road ZNCC is kept. false: the fit from the feature
  /// homography is kept whenever it converged (the pose's is used only when it did not).
  bool road_best_of_starts = false;
  /// true: when the corners (the fast tier's ORB) give no pose, the matcher's robust-tier features (SIFT)
  /// of the three images are triangulated and matched as well and pooled with them in one PnP (night and
  /// mixed weather: too few ORB corners match the structure). Needs matcher.robust_tier. false: corners only.
  bool robust_features = false;
  /// > 0: in that pooled attempt, a live match of a structure point must lie within this many pixels of where
  /// the view's feature-match homography puts it (the facades' homography is a good guess a few metres on;
  /// unguided, most of mixed weather's matches are wrong). 0: anywhere (2-NN ratio test both ways).
  double guide_radius_px = 0.0;
  /// PnP inliers a pose from that pooled attempt needs at least (and at least min_inliers)
  int robust_min_inliers = 12;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("baseline_m", baseline_m);
    v("min_baseline_m", min_baseline_m);
    v("max_baseline_m", max_baseline_m);
    v("ratio", ratio);
    v("live_ratio", live_ratio);
    v("max_triangulation_px", max_triangulation_px);
    v("min_depth_m", min_depth_m);
    v("max_depth_m", max_depth_m);
    v("pnp_reprojection_px", pnp_reprojection_px);
    v("pnp_iterations", pnp_iterations);
    v("min_inliers", min_inliers);
    v("max_lateral_m", max_lateral_m);
    v("max_distance_m", max_distance_m);
    v("max_rotation_deg", max_rotation_deg);
    v("camera_height_m", camera_height_m);
    v("refine_lateral_m", refine_lateral_m);
    v("refine_longitudinal_m", refine_longitudinal_m);
    v("refine_min_gain", refine_min_gain);
    v("reanchor_back_m", reanchor_back_m);
    v("reanchor_ahead_m", reanchor_ahead_m);
    v("road_best_of_starts", road_best_of_starts);
    v("robust_features", robust_features);
    v("guide_radius_px", guide_radius_px);
    v("robust_min_inliers", robust_min_inliers);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

struct RelativePoseResult {
  bool ok = false;
  std::string reason;                       ///< why there is no metric pose
  cv::Matx33d R = cv::Matx33d::eye();       ///< V0 camera axes -> live camera axes
  cv::Vec3d t = {0, 0, 0};                  ///< X_live = R X_db + t, metres
  double lateral_m = 0;                     ///< live camera centre right of V0's, on the road (metres)
  double forward_m = 0;                     ///< and ahead of it
  int structure_points = 0;                 ///< triangulated from V0 and V1
  bool robust_features = false;             ///< the robust tier's features were pooled in
  int correspondences = 0;                  ///< of them matched in the live frame
  int inliers = 0;                          ///< PnP inliers
  double baseline_m = 0;                    ///< between V0 and V1
  cv::Matx33d H_road = cv::Matx33d::eye();  ///< V0 pixels -> live pixels of the road plane
  double time_ms = 0;
};

class RelativePoseEstimator {
 public:
  /// Throws std::invalid_argument with check()'s message for invalid options.
  explicit RelativePoseEstimator(RelativePoseOptions options);
  /// v0/f0: the chosen database view and its features, v1/f1: a neighbour database view, live/K_live: the
  /// live frame's features and intrinsics. pool_robust: the robust tier's features (already computed, see
  /// FeatureMatcher::ensureRobust) are triangulated and matched too, and their correspondences pooled with
  /// the corners' in one PnP. H_guide (with pool_robust and guide_radius_px > 0): V0 -> live homography of
  /// the view's feature match; the pooled attempt's live matches must lie near its prediction. Never throws.
  RelativePoseResult estimate(const View& v0, const Features& f0, const View& v1, const Features& f1,
                              const Features& live, const CameraIntrinsics& K_live, bool pool_robust = false,
                              const cv::Matx33d* H_guide = nullptr) const;
  const RelativePoseOptions& options() const { return opt_; }

 private:
  RelativePoseOptions opt_;
};

}  // namespace sd
