#pragma once
// Lane-pixel agreement with a distance tolerance, as used by the tests and `safedrive eval`.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct PixelScore {
  double precision = 0;  ///< share of predicted pixels within tol of a truth pixel
  double recall = 0;     ///< share of truth pixels within tol of a predicted pixel
  double f1 = 0;
  long predicted = 0;  ///< predicted pixel count
  long truth = 0;      ///< truth pixel count
};

/// Both masks CV_8U, non-zero = lane pixel, same size. Empty prediction and empty truth: all zero.
PixelScore scoreLanePixels(const cv::Mat& predicted, const cv::Mat& truth, double tol_px);

/// One lane-marker paint line of a hand-made truth: its centre as a polyline in image pixels.
struct TruthPolyline {
  std::vector<cv::Point2d> points;  ///< centre of the paint, in order along the line
  std::string color;                ///< "white" or "yellow"
  std::string style;                ///< "solid" or "dashed"
};

/// The lane truth of one image: centre polylines, and optionally the paint width to rasterise them with.
struct PolylineTruth {
  cv::Size size;                     ///< image size the polylines are in
  std::vector<TruthPolyline> lines;  ///< every visible lane-marker paint line
  double paint_width_px = 0;         ///< paint width at the bottom row; 0 = rasterise as 1-px centre lines
  double horizon_y = 0;              ///< row where the paint width has shrunk to 0 (perspective taper)
};

/// Points every `step_px` (arc length) along each polyline, both ends included.
std::vector<cv::Point2d> samplePolylines(const std::vector<TruthPolyline>& lines, double step_px = 1.0);

/// CV_8U mask of the truth: 1-px centre lines, or (paint_width_px > 0) the paint, its width shrinking
/// linearly from paint_width_px at the bottom row to 1 px at horizon_y.
cv::Mat rasterisePolylineTruth(const PolylineTruth& truth);

/// Lane pixels against polyline truth: precision = share of predicted pixels within tol_px of the rasterised
/// truth; recall = share of truth points (sampled every 1 px along the polylines, inside the image) within
/// tol_px of a predicted pixel; F1. `truth` of the result counts the sampled points. predicted: CV_8U,
/// non-zero = lane, of truth.size. Empty prediction: precision and recall 0.
PixelScore scoreAgainstPolylines(const cv::Mat& predicted, const PolylineTruth& truth, double tol_px);

}  // namespace sd
