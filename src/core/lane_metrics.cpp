#include "core/lane_metrics.h"

#include <opencv2/imgproc.hpp>

namespace sd {

namespace {
// Share of `from` pixels that lie within tol of a non-zero `to` pixel, and the count of `from` pixels.
std::pair<double, long> shareWithin(const cv::Mat& from, const cv::Mat& to, double tol_px) {
  const long n = cv::countNonZero(from);
  if (n == 0) return {0.0, 0};
  if (cv::countNonZero(to) == 0) return {0.0, n};
  cv::Mat inv = (to == 0);  // distanceTransform measures distance to the nearest zero pixel
  cv::Mat dist;
  cv::distanceTransform(inv, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  cv::Mat near = (dist <= static_cast<float>(tol_px)) & (from != 0);
  return {static_cast<double>(cv::countNonZero(near)) / static_cast<double>(n), n};
}
}  // namespace

PixelScore scoreLanePixels(const cv::Mat& predicted, const cv::Mat& truth, double tol_px) {
  PixelScore s;
  CV_Assert(predicted.size() == truth.size() && predicted.type() == CV_8U && truth.type() == CV_8U);
  auto [p, np] = shareWithin(predicted, truth, tol_px);
  auto [r, nt] = shareWithin(truth, predicted, tol_px);
  s.precision = p;
  s.recall = r;
  s.predicted = np;
  s.truth = nt;
  s.f1 = (p + r) > 0 ? 2 * p * r / (p + r) : 0.0;
  return s;
}

}  // namespace sd
