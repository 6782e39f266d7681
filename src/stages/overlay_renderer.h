#pragma once
// Draws projected lanes onto the live frame, and the paper's difference image.
#include <opencv2/core.hpp>
#include <string>

#include "stages/lane_projector.h"

namespace sd {

struct OverlayRendererOptions {
  bool paste_pixels = true;    ///< paste the warped database pixels near the markers (paper)
  bool draw_polylines = true;  ///< draw the lane polylines on top (not in the paper)
  int line_thickness = 2;      ///< polyline thickness in pixels
  int border_px = 1;           ///< dark border on each side of a polyline, so it shows on bright concrete too

  template <class V>
  void visit(V& v) {
    v("paste_pixels", paste_pixels);
    v("draw_polylines", draw_polylines);
    v("line_thickness", line_thickness);
    v("border_px", border_px);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

class OverlayRenderer {
 public:
  explicit OverlayRenderer(OverlayRendererOptions options);
  /// The live frame with the projected lanes. H maps database pixels to live pixels. Never throws: an empty
  /// live frame gives an empty image; an empty database image or an unusable H only skips the pasting.
  cv::Mat render(const cv::Mat& live_bgr, const cv::Mat& db_bgr, const cv::Matx33d& H,
                 const ProjectedLanes& lanes) const;
  /// Draws lane polylines (yellow or white, with a dark border) onto a BGR image. Never throws.
  void drawLines(cv::Mat& image, const std::vector<LanePolyline>& lanes) const;
  /// The paper's I_out = (I_projected - I_live) / 2 + 128 on grey levels (CV_8U, live size); outside the
  /// warped area 128. Empty when an image is empty or H is unusable. Never throws.
  static cv::Mat differenceImage(const cv::Mat& live_bgr, const cv::Mat& db_bgr, const cv::Matx33d& H);
  const OverlayRendererOptions& options() const { return opt_; }

 private:
  OverlayRendererOptions opt_;
};

}  // namespace sd
