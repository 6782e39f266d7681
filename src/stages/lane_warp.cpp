#include "stages/lane_warp.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/homography.h"

namespace sd {

namespace lane_warp {

bool inFront(const cv::Matx33d& Hn, const cv::Point2d& p) {
  return Hn(2, 0) * p.x + Hn(2, 1) * p.y + Hn(2, 2) > 1e-9;
}

cv::Rect landingBox(const cv::Matx33d& Hn, const cv::Rect& src_box, cv::Size live_size, int margin) {
  const cv::Rect live(cv::Point(0, 0), live_size);
  const cv::Point2d c[4] = {{src_box.x - 1.0, src_box.y - 1.0},
                            {src_box.x + src_box.width + 0.0, src_box.y - 1.0},
                            {src_box.x + src_box.width + 0.0, src_box.y + src_box.height + 0.0},
                            {src_box.x - 1.0, src_box.y + src_box.height + 0.0}};
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const auto& p : c) {
    if (!inFront(Hn, p)) return live;  // the box crosses the horizon of H: it may land anywhere
    const cv::Point2d q = applyH(Hn, p);
    x0 = std::min(x0, q.x);
    y0 = std::min(y0, q.y);
    x1 = std::max(x1, q.x);
    y1 = std::max(y1, q.y);
  }
  const double big = 4.0 * (live_size.width + live_size.height);
  x0 = std::clamp(std::floor(x0) - margin, -big, big);
  y0 = std::clamp(std::floor(y0) - margin, -big, big);
  x1 = std::clamp(std::ceil(x1) + margin, -big, big);
  y1 = std::clamp(std::ceil(y1) + margin, -big, big);
  const cv::Rect r(static_cast<int>(x0), static_cast<int>(y0), static_cast<int>(x1 - x0) + 1,
                   static_cast<int>(y1 - y0) + 1);
  return r & live;
}

void warpRegion(const cv::Mat& src, const cv::Matx33d& Hn, const cv::Rect& box, cv::Mat& dst_full, int interp,
                int border) {
  if (box.empty()) return;
  // Shifting by the box corner is exact in floating point for integer offsets, so the identity stays exact.
  const cv::Matx33d T(1, 0, -box.x, 0, 1, -box.y, 0, 0, 1);
  cv::Mat part = dst_full(box);
  cv::warpPerspective(src, part, cv::Mat(T * Hn), box.size(), interp, border, cv::Scalar::all(0));
}

cv::Mat footprint(cv::Size src_size, const cv::Matx33d& Hn, cv::Size live_size) {
  cv::Mat f = cv::Mat::zeros(live_size, CV_8U);
  const cv::Point2d c[4] = {{-0.5, -0.5},
                            {src_size.width - 0.5, -0.5},
                            {src_size.width - 0.5, src_size.height - 0.5},
                            {-0.5, src_size.height - 0.5}};
  constexpr int kShift = 8;
  std::vector<cv::Point> poly;
  const double lim = 1e6;
  for (const auto& p : c) {
    const cv::Point2d q = applyH(Hn, p);
    if (!inFront(Hn, p) || std::abs(q.x) > lim || std::abs(q.y) > lim) {
      // Part of the image maps through infinity: let the warp itself say which pixels it reaches.
      cv::warpPerspective(cv::Mat(src_size, CV_8U, cv::Scalar(255)), f, cv::Mat(Hn), live_size,
                          cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
      return f;
    }
    poly.emplace_back(cvRound(q.x * (1 << kShift)), cvRound(q.y * (1 << kShift)));
  }
  cv::fillConvexPoly(f, poly, cv::Scalar(255), cv::LINE_8, kShift);
  return f;
}

}  // namespace lane_warp

}  // namespace sd
