#pragma once
// The paper's method on one live frame: live features -> candidate search -> ECC refinement -> lane detection
// on the chosen database view -> projection into the live frame -> overlay. Built from the stage classes;
// used by `safedrive align`, the benchmarks and the sequential runner.
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pipeline/config_loader.h"
#include "stages/relative_pose.h"

namespace sd {

struct AlignOutput {
  bool ok = false;
  std::string reason;   ///< why there is no alignment (first failing step)
  SearchResult search;  ///< candidates and the chosen view (search mode)
  PreparedViewPtr db;   ///< the database view aligned to
  MatchResult match;    ///< feature match of the chosen view
  EccResult ecc;        ///< refinement (ecc.H is the final homography)
  cv::Matx33d H_feature = cv::Matx33d::eye();
  cv::Matx33d H_refined = cv::Matx33d::eye();  ///< ECC: the whole scene (difference image)
  RelativePoseResult pose;                     ///< metric live pose against the view (and a neighbour)
  RoadPlaneResult road;                        ///< road-plane refinement (of the pose's H, else H_refined)
  cv::Matx33d H_road = cv::Matx33d::eye();     ///< the road plane: lanes and the overlay are drawn with it
  LaneDetection db_lanes;                      ///< lanes on the database view
  ProjectedLanes lanes;                        ///< lanes in the live frame (after fusion)
  LaneDetection live_lanes;                    ///< lanes the live frame shows itself (when fusion is on)
  LaneFusionResult fusion;                     ///< the projection checked against the live lanes
  cv::Matx33d H_draw = cv::Matx33d::eye();     ///< the homography the lanes are drawn with (H_road, fused)
  /// No alignment (ok false) with fusion on: `lanes` are the live frame's own, as the pipeline draws them,
  /// so the result is never worse than live-only detection (the paper, fusion off, draws nothing).
  bool live_only = false;
  std::vector<std::pair<std::string, double>> timings_ms;  ///< per step, in order
};

class Relocalizer {
 public:
  /// Builds the stages; throws std::invalid_argument when an option is invalid.
  explicit Relocalizer(const SafeDriveConfig& cfg);

  /// Full search around `guess` in `views`; `shape` carries the fov and size to request (the live camera's).
  AlignOutput alignSearch(const cv::Mat& live_bgr, const GeoPose& guess, const ViewRequest& shape,
                          const PreparedViewProvider& views) const;
  /// Aligns against one given database image (no search); `name` is reported as the candidate's file.
  AlignOutput alignDirect(const cv::Mat& live_bgr, const cv::Mat& db_bgr, const std::string& name = "") const;
  /// ECC refinement of a feature match, on the windows the two images share.
  EccResult refine(const cv::Mat& db_bgr, const cv::Mat& live_bgr, const MatchResult& match) const;
  /// The road-plane homography from the ECC one, for a database view and a live camera of fov live_fov_deg.
  /// With a metric pose (pose.ok), the pose's road homography refined nearby is used where the fit from the
  /// ECC one does not converge, and with relative_pose.road_best_of_starts whenever its road ZNCC is higher.
  RoadPlaneResult refineRoad(const View& db, const cv::Mat& live_bgr, const cv::Matx33d& H,
                             double live_fov_deg, const RelativePoseResult* pose = nullptr) const;
  /// The road homography checked against the lanes the live frame shows: where they are seen, the road fit's
  /// start H_start is drawn instead when its projection, fitted to them, agrees clearly better (by
  /// fusion.prefer_start_margin). `road` is returned as it is when fusion is off, when the live frame shows
  /// too little paint to judge by, or when the road fit did not move the start. `fused`, when given, receives
  /// the fusion of the returned homography when it was computed here (else it is left empty). metric_pose:
  /// as LaneFusion::fuse.
  RoadPlaneResult checkRoadAgainstLive(RoadPlaneResult road, const cv::Matx33d& H_start,
                                       const LaneDetection& db_lanes, const LaneDetection& live_lanes,
                                       const CameraIntrinsics& live_camera, double live_pitch_deg = 0,
                                       double live_roll_deg = 0,
                                       std::optional<LaneFusionResult>* fused = nullptr,
                                       bool metric_pose = false) const;
  /// Metric pose of the live camera against `db`, triangulating with a neighbour view fetched from `views`.
  /// `match` (db -> live, optional) guides the robust-feature attempt (relative_pose.guide_radius_px).
  RelativePoseResult relativePose(const PreparedView& db, const Features& live, cv::Size live_size,
                                  double live_fov_deg, const PreparedViewProvider& views,
                                  const MatchResult* match = nullptr) const;
  /// relative_pose.reanchor_back_m: when `pose` places the live camera behind `db` (or far ahead of it), the
  /// view nearest to reanchor_back_m behind the live camera is matched; when it matches, has a metric pose
  /// and is better placed, db, match and pose are replaced by it and true is returned. Never throws.
  bool reanchor(PreparedViewPtr& db, MatchResult& match, RelativePoseResult& pose, const Features& live,
                cv::Size live_size, double live_fov_deg, const PreparedViewProvider& views) const;
  /// Where no metric pose was found (pose.ok false), the views along the road from `db`
  /// (search.along_steps) replace it when one matches `live` better; the pose is then estimated for it.
  /// True when db and match (and pose) were replaced. Never throws.
  bool alongRoad(PreparedViewPtr& db, MatchResult& match, RelativePoseResult& pose, const Features& live,
                 cv::Size live_size, const ViewRequest& shape, const PreparedViewProvider& views) const;
  /// Overlay image and the paper's difference image of an alignment.
  cv::Mat renderOverlay(const cv::Mat& live_bgr, const AlignOutput& a) const;

  const FeatureMatcher& matcher() const { return matcher_; }
  const CandidateSearch& search() const { return search_; }
  const LaneDetector& laneDetector() const { return lanes_; }

 private:
  AlignOutput finish(const cv::Mat& live_bgr, AlignOutput out, double live_fov_deg) const;
  /// A failed alignment's result: with fusion on, the live frame's lanes as `lanes` (live_only).
  AlignOutput failed(const cv::Mat& live_bgr, AlignOutput out) const;
  RoadPlaneGeometry roadGeometry(const View& db, cv::Size live_size, double live_fov_deg) const;

  FeatureMatcher matcher_;
  CandidateSearch search_;
  SharedContentFilter shared_;
  EccRefiner ecc_;
  RoadPlaneRefiner road_;
  RoadPlaneRefiner road_near_pose_;  ///< the same, scanning only near a metric pose
  RelativePoseEstimator pose_;
  double camera_fov_deg_;
  LaneDetector lanes_;
  LaneProjector projector_;
  LaneFusion fusion_;
  OverlayRenderer overlay_;
};

}  // namespace sd
