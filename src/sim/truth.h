#pragma once
// Ground truth of the synthetic recordings and scoring against it.
//
// Layout (under a synth output folder OUT, see src/sim/README.md):
//   OUT/truth/live.jsonl            one JSON object per live frame (frame, t_s, pose, station/lateral, files,
//   lanes) OUT/truth/db.jsonl              the same per database image OUT/truth/{live,db}/NNNNNN_mask.png
//   8-bit, 255 = visible lane-marker paint (occlusion respected, any condition)
//   OUT/truth/{live,db}/NNNNNN_labels.png  8-bit Marker class per pixel (sim/road.h)
//   OUT/truth/world.json            origin, road layout, marker legend
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geo_pose.h"
#include "core/lane_metrics.h"
#include "sim/world.h"

namespace sd::sim {

struct TruthLane {
  std::string id;                   ///< line id ("yellow_left", "divider_right_1", "edge_right", ...)
  std::string color;                ///< "yellow" | "white"
  std::string style;                ///< "solid" | "dashed"
  std::vector<cv::Point2f> points;  ///< visible part (of a dashed line: one dash) in pixels, bottom upwards
};

struct TruthFrame {
  int frame = 0;   ///< index from 0
  double t_s = 0;  ///< pts of the live frame (database: 0)
  GeoPose pose;    ///< exact camera pose (alt_m = height above the road)
  double station_m = 0, lateral_m = 0;
  double fov_deg = 0;  ///< horizontal field of view
  int width = 0, height = 0;
  std::string image;   ///< image file relative to OUT
  std::string mask;    ///< truth mask relative to OUT
  std::string labels;  ///< label image relative to OUT (may be empty)
  long paint_px = 0;   ///< non-zero pixels of the mask
  std::vector<TruthLane> lanes;
};

/// The visible parts of the main road's longitudinal lines in a perspective view, from the exact geometry;
/// `depth` (z-depth of the rendered view) removes the parts hidden behind cars, poles and buildings; lines
/// end where they become thinner than one pixel (z-depth > line width * fx).
std::vector<TruthLane> truthLanes(const World& world, const GeoPose& pose, const CameraIntrinsics& K,
                                  const cv::Mat& depth);

nlohmann::json truthToJson(const TruthFrame& f);
TruthFrame truthFromJson(const nlohmann::json& j);

/// Score of a predicted lane mask against one frame's truth.
struct LaneScore {
  PixelScore at3;  ///< 3 px tolerance
  PixelScore at5;  ///< 5 px tolerance
  double mean_line_dist_px =
      -1;  ///< mean distance from truth polyline points to the nearest predicted pixel (-1: no prediction)
  long line_points = 0;  ///< polyline points that went into the mean
};
/// predicted/truth: CV_8U, non-zero = lane pixel, same size (an empty `predicted` Mat counts as no
/// prediction).
LaneScore scoreLaneMask(const cv::Mat& predicted, const cv::Mat& truth_mask,
                        const std::vector<TruthLane>& lanes);

/// The truth of one synth output folder.
class TruthSet {
 public:
  /// `dir` is the synth output folder OUT (or OUT/truth). Throws naming the file at fault.
  static TruthSet load(const std::string& dir);
  const std::vector<TruthFrame>& live() const { return live_; }
  const std::vector<TruthFrame>& db() const { return db_; }
  /// Reads a frame's truth mask (CV_8U); throws naming the file when missing.
  cv::Mat mask(const TruthFrame& f) const;
  /// Absolute path of a file named relative to OUT.
  std::string path(const std::string& relative) const;
  /// Scores a predicted mask against live frame `frame` (the lead's align test and `safedrive eval` use
  /// this).
  LaneScore scoreLive(int frame, const cv::Mat& predicted) const;

 private:
  std::string root_;
  std::vector<TruthFrame> live_, db_;
};

}  // namespace sd::sim
