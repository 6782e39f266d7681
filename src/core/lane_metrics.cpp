#include "core/lane_metrics.h"

#include <algorithm>
#include <cmath>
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

std::vector<cv::Point2d> samplePolylines(const std::vector<TruthPolyline>& lines, double step_px) {
  std::vector<cv::Point2d> out;
  if (!(step_px > 0)) return out;
  for (const auto& l : lines) {
    if (l.points.empty()) continue;
    out.push_back(l.points.front());
    double carry = 0;  // arc length since the last sample
    for (size_t i = 1; i < l.points.size(); ++i) {
      const cv::Point2d a = l.points[i - 1], b = l.points[i];
      const double len = std::hypot(b.x - a.x, b.y - a.y);
      double s = step_px - carry;
      for (; s <= len; s += step_px) out.push_back(a + (b - a) * (s / len));
      carry = len - (s - step_px);
    }
    if (l.points.size() > 1 && carry > 1e-9) out.push_back(l.points.back());
  }
  return out;
}

cv::Mat rasterisePolylineTruth(const PolylineTruth& truth) {
  cv::Mat mask = cv::Mat::zeros(truth.size, CV_8U);
  const double bottom = truth.size.height - 1.0;
  const double span = bottom - truth.horizon_y;
  for (const auto& l : truth.lines) {
    if (truth.paint_width_px <= 0 || span <= 0) {
      std::vector<cv::Point> pts;
      for (const auto& p : l.points) pts.emplace_back(cvRound(p.x), cvRound(p.y));
      if (pts.size() == 1) pts.push_back(pts.front());
      cv::polylines(mask, pts, false, cv::Scalar(255), 1, cv::LINE_8);
      continue;
    }
    // Paint of perspective width: a disc at every 0.5 px along the centre line.
    for (const auto& p : samplePolylines({l}, 0.5)) {
      const double w =
          std::max(1.0, truth.paint_width_px * std::clamp((p.y - truth.horizon_y) / span, 0.0, 1.0));
      if (w <= 1.5)
        cv::circle(mask, {cvRound(p.x), cvRound(p.y)}, 0, cv::Scalar(255), -1);
      else
        cv::circle(mask, {cvRound(p.x), cvRound(p.y)}, cvRound((w - 1) / 2), cv::Scalar(255), -1);
    }
  }
  return mask;
}

PixelScore scoreAgainstPolylines(const cv::Mat& predicted, const PolylineTruth& truth, double tol_px) {
  CV_Assert(predicted.size() == truth.size && predicted.type() == CV_8U);
  PixelScore s;
  const cv::Mat truth_mask = rasterisePolylineTruth(truth);
  auto [p, np] = shareWithin(predicted, truth_mask, tol_px);
  s.precision = p;
  s.predicted = np;
  const cv::Rect inside({0, 0}, truth.size);
  std::vector<cv::Point> pts;
  for (const auto& q : samplePolylines(truth.lines, 1.0)) {
    const cv::Point r(cvRound(q.x), cvRound(q.y));
    if (inside.contains(r)) pts.push_back(r);
  }
  s.truth = static_cast<long>(pts.size());
  if (!pts.empty() && np > 0) {
    cv::Mat inv = (predicted == 0), dist;
    cv::distanceTransform(inv, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
    long hit = 0;
    for (const auto& r : pts) hit += dist.at<float>(r) <= static_cast<float>(tol_px);
    s.recall = static_cast<double>(hit) / static_cast<double>(pts.size());
  }
  s.f1 = (s.precision + s.recall) > 0 ? 2 * s.precision * s.recall / (s.precision + s.recall) : 0.0;
  return s;
}

}  // namespace sd
