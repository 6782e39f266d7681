#include "stages/shared_content.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/image_util.h"

namespace sd {

namespace {
// Grey-level standard deviation a grid window needs in both images (above sensor noise and JPEG blocking).
constexpr double kMinGridStdDev = 4.0;

struct WindowNcc {
  double ncc = 0, sd_a = 0, sd_b = 0;
};

/// Normalised cross-correlation of two CV_8U windows of one size, and their grey-level standard deviations.
WindowNcc windowNcc(const cv::Mat& a, const cv::Mat& b) {
  std::int64_t sa = 0, sb = 0, saa = 0, sbb = 0, sab = 0;
  for (int y = 0; y < a.rows; ++y) {
    const uchar* pa = a.ptr<uchar>(y);
    const uchar* pb = b.ptr<uchar>(y);
    for (int x = 0; x < a.cols; ++x) {
      const int u = pa[x], v = pb[x];
      sa += u;
      sb += v;
      saa += u * u;
      sbb += v * v;
      sab += u * v;
    }
  }
  const double n = static_cast<double>(a.total());
  const double va = static_cast<double>(saa) - static_cast<double>(sa) * sa / n;
  const double vb = static_cast<double>(sbb) - static_cast<double>(sb) * sb / n;
  const double cab = static_cast<double>(sab) - static_cast<double>(sa) * sb / n;
  WindowNcc r;
  r.sd_a = std::sqrt(std::max(0.0, va) / n);
  r.sd_b = std::sqrt(std::max(0.0, vb) / n);
  r.ncc = va > 0 && vb > 0 ? cab / std::sqrt(va * vb) : 0.0;
  return r;
}
}  // namespace

std::string SharedContentOptions::check() const {
  if (!(min_ncc >= 0 && min_ncc <= 1)) return "min_ncc must be in [0, 1]";
  if (window_px < 3 || window_px % 2 == 0) return "window_px must be an odd number >= 3";
  if (grid_step_px < 0 || grid_step_px > 10000) return "grid_step_px must be in [0, 10000] (0 = off)";
  if (grid_step_px > 0 && !(min_ncc > 0))
    return "grid_step_px needs min_ncc > 0 (the grid windows are tested)";
  return {};
}

SharedContentFilter::SharedContentFilter(SharedContentOptions options) : opt_(options) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("shared: " + err);
}

std::vector<cv::Point2f> SharedContentFilter::filter(const cv::Mat& db_bgr, const cv::Mat& live_bgr,
                                                     const cv::Matx33d& H,
                                                     const std::vector<cv::Point2f>& db_points) const {
  if (opt_.min_ncc <= 0 || db_points.empty() || db_bgr.empty() || live_bgr.empty()) return db_points;
  try {
    const cv::Mat db = toGrey(db_bgr);
    cv::Mat live_in_db, valid;
    // Live pixels at database coordinates: x_db -> H x_db in the live frame.
    cv::warpPerspective(toGrey(live_bgr), live_in_db, cv::Mat(H), db.size(),
                        cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar(0));
    cv::warpPerspective(cv::Mat(live_bgr.size(), CV_8U, cv::Scalar(255)), valid, cv::Mat(H), db.size(),
                        cv::INTER_NEAREST | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar(0));
    // Valid pixels counted by an integral image: each window's test is then four reads, not a count over
    // its pixels (one per inlier and grid window: most of this filter's time went there).
    cv::Mat valid_sum;
    cv::integral(valid, valid_sum, CV_32S);
    auto validCount = [&](const cv::Rect& w) {
      const auto at = [&](int y, int x) { return valid_sum.at<std::int32_t>(y, x); };
      return (at(w.y + w.height, w.x + w.width) - at(w.y, w.x + w.width) - at(w.y + w.height, w.x) +
              at(w.y, w.x)) /
             255;
    };
    const int half = opt_.window_px / 2;
    const cv::Rect bounds(0, 0, db.cols, db.rows);
    auto shared = [&](const cv::Point2f& p, bool need_texture) {
      const cv::Rect w =
          cv::Rect(cvRound(p.x) - half, cvRound(p.y) - half, opt_.window_px, opt_.window_px) & bounds;
      if (w.width < 3 || w.height < 3) return false;
      if (validCount(w) < w.area()) return false;  // partly outside the live frame
      // The NCC from integer sums over the window (TM_CCOEFF_NORMED of two same-size windows, exact; a
      // fifth of what matchTemplate costs on a window this size). A flat window says nothing (OpenCV gives
      // NaN for it, which fails min_ncc): 0 here.
      const WindowNcc n = windowNcc(db(w), live_in_db(w));
      // A grid window may fall on flat content (sky, a plain wall), whose NCC says nothing: it must show
      // structure in both images. An inlier's window has a corner at its centre.
      if (need_texture) return n.sd_a >= kMinGridStdDev && n.sd_b >= kMinGridStdDev && n.ncc >= opt_.min_ncc;
      return n.ncc >= opt_.min_ncc;
    };
    std::vector<cv::Point2f> kept;
    for (const auto& p : db_points)
      if (shared(p, false)) kept.push_back(p);
    if (opt_.grid_step_px > 0) {
      const int step = opt_.grid_step_px;
      for (int y = step / 2; y < db.rows; y += step)
        for (int x = step / 2; x < db.cols; x += step) {
          const cv::Point2f p(static_cast<float>(x), static_cast<float>(y));
          if (shared(p, true)) kept.push_back(p);
        }
    }
    return kept;
  } catch (const cv::Exception&) {
    return db_points;
  }
}

}  // namespace sd
