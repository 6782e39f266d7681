#pragma once
// The one place where YAML config files map onto the options of every stage.
#include <string>
#include <vector>

#include "io/folder_view_source.h"
#include "io/mapillary_provider.h"
#include "io/provider_view_source.h"
#include "io/streetview_provider.h"
#include "pipeline/pipeline_options.h"
#include "stages/alignment_state.h"
#include "stages/alignment_tracker.h"
#include "stages/candidate_search.h"
#include "stages/ecc_refiner.h"
#include "stages/feature_matcher.h"
#include "stages/gps_offset.h"
#include "stages/lane_detector.h"
#include "stages/lane_fusion.h"
#include "stages/lane_projector.h"
#include "stages/motion_tracker.h"
#include "stages/overlay_renderer.h"
#include "stages/pose_interpolator.h"
#include "stages/prefetcher.h"
#include "stages/prior_alignment.h"
#include "stages/relative_pose.h"
#include "stages/road_plane_refiner.h"
#include "stages/shared_content.h"
#include "stages/visibility_gate.h"

namespace sd {

struct CameraOptions {
  double hfov_deg =
      60.0;  ///< horizontal field of view of the live camera (used when no calibration is given)
  std::string calibration;  ///< optional OpenCV calibration YAML (camera_matrix, distortion_coefficients)

  template <class V>
  void visit(V& v) {
    v("hfov_deg", hfov_deg);
    v("calibration", calibration);
  }
  std::string check() const;
};

struct SafeDriveConfig {
  std::string file;  ///< where it was read from ("" = built-in defaults)
  CameraOptions camera;
  FolderSourceOptions folder;
  FeatureMatcherOptions matcher;
  CandidateSearchOptions search;
  SharedContentOptions shared;
  EccRefinerOptions ecc;
  RelativePoseOptions relative_pose;
  RoadPlaneOptions road_plane;
  LaneDetectorOptions lanes;
  LaneFusionOptions fusion;
  PriorAlignmentOptions prior;
  GpsOffsetOptions gps_offset;  ///< the GPS error measured by drawn alignments corrects the next poses
  LaneProjectorOptions projector;
  OverlayRendererOptions overlay;
  PoseInterpolatorOptions pose;
  PrefetcherOptions prefetch;
  MotionTrackerOptions motion;
  AlignmentTrackerOptions track;      ///< tracking of the alignment on every frame (issue 8)
  AlignmentStateOptions track_state;  ///< its confidence over time
  VisibilityGateOptions visibility;
  PipelineOptions pipeline;
  StreetViewOptions streetview;   ///< `safedrive db fetch-gsv`, provider.service gsv
  MapillaryOptions mapillary;     ///< `safedrive db fetch-mapillary`, provider.service mapillary
  StoreProviderOptions provider;  ///< the network service behind an imagery store (replay, demo, align)

  /// Calls f(section_name, options) for every section, in file order.
  template <class F>
  void forEachSection(F&& f) {
    f("camera", camera);
    f("folder", folder);
    f("matcher", matcher);
    f("search", search);
    f("shared", shared);
    f("ecc", ecc);
    f("relative_pose", relative_pose);
    f("road_plane", road_plane);
    f("lanes", lanes);
    f("fusion", fusion);
    f("prior", prior);
    f("gps_offset", gps_offset);
    f("projector", projector);
    f("overlay", overlay);
    f("pose", pose);
    f("prefetch", prefetch);
    f("motion", motion);
    f("track", track);
    f("track_state", track_state);
    f("visibility", visibility);
    f("pipeline", pipeline);
    f("streetview", streetview);
    f("mapillary", mapillary);
    f("provider", provider);
  }
};

/// Reads a config file (empty path: config/default.yaml as compiled into the program) with
/// "section.key=value" overrides on top. Throws ConfigError naming the file and key for unknown keys, wrong
/// types and values that a stage's check() rejects.
SafeDriveConfig loadConfig(const std::string& path, const std::vector<std::string>& overrides = {});

/// The effective configuration as "section.key: value" lines (for logs and result files).
std::vector<std::pair<std::string, std::string>> dumpConfig(SafeDriveConfig& cfg);

}  // namespace sd
