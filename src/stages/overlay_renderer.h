#pragma once
// Draws projected lanes onto the live frame, and the paper's difference image.
#include <opencv2/core.hpp>
#include <string>

#include "stages/lane_projector.h"

namespace sd {

struct OverlayRendererOptions {
  bool paste_pixels = true;    ///< paste the warped database pixels near the markers (paper)
  bool draw_polylines = true;  ///< draw the lane polylines on top
  int line_thickness = 2;      ///< polyline thickness in pixels

  template <class V>
  void visit(V& v) {
    v("paste_pixels", paste_pixels);
    v("draw_polylines", draw_polylines);
    v("line_thickness", line_thickness);
  }
  std::string check() const;
};

class OverlayRenderer {
 public:
  explicit OverlayRenderer(OverlayRendererOptions options);
  /// The live frame with the projected lanes. H maps database pixels to live pixels. Never throws.
  cv::Mat render(const cv::Mat& live_bgr, const cv::Mat& db_bgr, const cv::Matx33d& H,
                 const ProjectedLanes& lanes) const;
  /// The paper's I_out = (I_projected - I_live) / 2 + 128 on grey levels (CV_8U); outside the warped area
  /// 128.
  static cv::Mat differenceImage(const cv::Mat& live_bgr, const cv::Mat& db_bgr, const cv::Matx33d& H);
  const OverlayRendererOptions& options() const { return opt_; }

 private:
  OverlayRendererOptions opt_;
};

}  // namespace sd
