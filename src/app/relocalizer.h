#pragma once
// The paper's method on one live frame: live features -> candidate search -> ECC refinement -> lane detection
// on the chosen database view -> projection into the live frame -> overlay. Built from the stage classes;
// used by `safedrive align`, the benchmarks and the sequential runner.
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "app/config_loader.h"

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
  RoadPlaneResult road;                        ///< road-plane refinement of H_refined
  cv::Matx33d H_road = cv::Matx33d::eye();     ///< the road plane: lanes and the overlay are drawn with it
  LaneDetection db_lanes;                      ///< lanes on the database view
  ProjectedLanes lanes;                        ///< lanes in the live frame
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
  RoadPlaneResult refineRoad(const View& db, const cv::Mat& live_bgr, const cv::Matx33d& H,
                             double live_fov_deg) const;
  /// Overlay image and the paper's difference image of an alignment.
  cv::Mat renderOverlay(const cv::Mat& live_bgr, const AlignOutput& a) const;

  const FeatureMatcher& matcher() const { return matcher_; }
  const CandidateSearch& search() const { return search_; }
  const LaneDetector& laneDetector() const { return lanes_; }

 private:
  AlignOutput finish(const cv::Mat& live_bgr, AlignOutput out, double live_fov_deg) const;

  FeatureMatcher matcher_;
  CandidateSearch search_;
  SharedContentFilter shared_;
  EccRefiner ecc_;
  RoadPlaneRefiner road_;
  double camera_fov_deg_;
  LaneDetector lanes_;
  LaneProjector projector_;
  OverlayRenderer overlay_;
};

}  // namespace sd
