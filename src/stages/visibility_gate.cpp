#include "stages/visibility_gate.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace sd {

std::string VisibilityGateOptions::check() const {
  if (!(support_radius_px > 0)) return "support_radius_px must be > 0";
  if (!(min_support > 0 && min_support <= 1)) return "min_support must be in (0, 1]";
  if (min_live_marker_px < 0) return "min_live_marker_px must be >= 0";
  return {};
}

VisibilityGate::VisibilityGate(VisibilityGateOptions options) : opt_(std::move(options)) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("visibility: " + err);
}

VisibilityResult VisibilityGate::assess(const LaneDetection& live, const std::vector<LanePolyline>& projected,
                                        double alignment_confidence) const {
  VisibilityResult r;
  r.live_marker_px = live.marker_mask.empty() ? 0 : cv::countNonZero(live.marker_mask);
  r.live_lanes_visible = r.live_marker_px >= opt_.min_live_marker_px;
  cv::Mat dist;
  if (r.live_marker_px > 0) cv::distanceTransform(live.marker_mask == 0, dist, cv::DIST_L2, 3);
  const double align_conf = std::clamp(alignment_confidence, 0.0, 1.0);
  for (const auto& lane : projected) {
    LaneSource s;
    int samples = 0, supported = 0;
    for (size_t i = 0; i + 1 < lane.points.size(); ++i) {
      // Sample the segment every 2 px so long and short segments weigh by length.
      const cv::Point2f a = lane.points[i], b = lane.points[i + 1];
      const int n = std::max(1, static_cast<int>(cv::norm(b - a) / 2.0));
      for (int k = 0; k < n; ++k) {
        const cv::Point2f p = a + (b - a) * (static_cast<float>(k) / n);
        const int x = cvRound(p.x), y = cvRound(p.y);
        ++samples;
        if (!dist.empty() && x >= 0 && y >= 0 && x < dist.cols && y < dist.rows &&
            dist.at<float>(y, x) <= opt_.support_radius_px)
          ++supported;
      }
    }
    s.live_support = samples ? static_cast<double>(supported) / samples : 0.0;
    if (s.live_support >= opt_.min_support) {
      s.source = "live";
      s.confidence = s.live_support;  // the camera's own evidence
    } else {
      s.source = "database";
      s.confidence = align_conf;  // only as good as the alignment that put it there
    }
    r.lanes.push_back(s);
  }
  return r;
}

}  // namespace sd
