#pragma once
// Lane-pixel agreement with a distance tolerance, as used by the tests and `safedrive eval`.
#include <opencv2/core.hpp>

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

}  // namespace sd
