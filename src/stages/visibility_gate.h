#pragma once
// Decides, per live frame, which lanes the camera still sees itself: lane detection runs on the live frame
// too, and each lane polyline projected from the database is marked "live" when the live detection confirms
// it, "database" otherwise, with a confidence.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "stages/lane_detector.h"

namespace sd {

struct VisibilityGateOptions {
  double support_radius_px = 6.0;  ///< live marker pixels this close to a projected lane confirm it
  double min_support = 0.5;        ///< share of a lane's length confirmed by live pixels for "live"
  int min_live_marker_px =
      300;  ///< below this many live marker pixels the frame counts as "lanes not visible"

  template <class V>
  void visit(V& v) {
    v("support_radius_px", support_radius_px);
    v("min_support", min_support);
    v("min_live_marker_px", min_live_marker_px);
  }
  std::string check() const;
};

struct LaneSource {
  std::string source;       ///< "live" (the camera sees it) or "database" (projected from earlier imagery)
  double confidence = 0.0;  ///< in [0, 1]
  double live_support = 0;  ///< share of the lane's samples with live marker pixels nearby
};

struct VisibilityResult {
  bool live_lanes_visible = false;  ///< the live frame shows enough marker paint of its own
  int live_marker_px = 0;           ///< marker pixels detected on the live frame
  std::vector<LaneSource> lanes;    ///< one per projected lane polyline, same order
};

class VisibilityGate {
 public:
  explicit VisibilityGate(VisibilityGateOptions options);
  /// live: the detection on the live frame; projected: lane polylines from the database in live pixels;
  /// alignment_confidence: how much the alignment is trusted (e.g. from ECC correlation), in [0, 1].
  VisibilityResult assess(const LaneDetection& live, const std::vector<LanePolyline>& projected,
                          double alignment_confidence) const;
  const VisibilityGateOptions& options() const { return opt_; }

 private:
  VisibilityGateOptions opt_;
};

}  // namespace sd
