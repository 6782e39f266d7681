#include "stages/overlay_renderer.h"

#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "stages/lane_warp.h"

namespace sd {

namespace {

cv::Mat toBgr(const cv::Mat& in) {
  if (in.empty() || in.depth() != CV_8U) return {};
  if (in.channels() == 3) return in;
  cv::Mat out;
  if (in.channels() == 1) cv::cvtColor(in, out, cv::COLOR_GRAY2BGR);
  if (in.channels() == 4) cv::cvtColor(in, out, cv::COLOR_BGRA2BGR);
  return out;
}

cv::Mat toGray(const cv::Mat& in) {
  if (in.empty() || in.depth() != CV_8U) return {};
  if (in.channels() == 1) return in;
  cv::Mat out;
  if (in.channels() == 3) cv::cvtColor(in, out, cv::COLOR_BGR2GRAY);
  if (in.channels() == 4) cv::cvtColor(in, out, cv::COLOR_BGRA2GRAY);
  return out;
}

const cv::Scalar kYellow(0, 215, 255), kWhite(255, 255, 255), kBorder(25, 25, 25);
constexpr int kShift = 4;  // sub-pixel bits for drawing

}  // namespace

std::string OverlayRendererOptions::check() const {
  if (line_thickness < 1 || line_thickness > 50)
    return "line_thickness must be in 1..50, got " + std::to_string(line_thickness);
  if (border_px < 0 || border_px > 20) return "border_px must be in 0..20, got " + std::to_string(border_px);
  return {};
}

OverlayRenderer::OverlayRenderer(OverlayRendererOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("overlay: " + err);
}

cv::Mat OverlayRenderer::render(const cv::Mat& live_in, const cv::Mat& db_in, const cv::Matx33d& H,
                                const ProjectedLanes& lanes) const {
  const cv::Mat live = toBgr(live_in);
  if (live.empty()) return {};
  cv::Mat out = live.clone();
  try {
    const cv::Mat db = toBgr(db_in);
    if (opt_.paste_pixels && !db.empty() && isUsableH(H) && lanes.paste_mask.size() == live.size() &&
        lanes.paste_mask.type() == CV_8U) {
      // Only the pixels that are pasted are warped.
      const cv::Matx33d Hn = normalizeH(H);
      const cv::Mat paste = lanes.paste_mask & lane_warp::footprint(db.size(), Hn, live.size());
      const cv::Rect box = cv::boundingRect(paste);
      cv::Mat warped(live.size(), CV_8UC3);
      lane_warp::warpRegion(db, Hn, box, warped, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
      if (!box.empty()) warped(box).copyTo(out(box), paste(box));
    }
    drawLines(out, lanes.lanes);
  } catch (const cv::Exception&) {
    return live.clone();
  }
  return out;
}

void OverlayRenderer::drawLines(cv::Mat& image, const std::vector<LanePolyline>& lanes) const {
  if (!opt_.draw_polylines || image.empty() || image.type() != CV_8UC3) return;
  try {
    const double scale = 1 << kShift;
    for (const LanePolyline& pl : lanes) {
      std::vector<cv::Point> pts;
      for (const auto& p : pl.points) pts.emplace_back(cvRound(p.x * scale), cvRound(p.y * scale));
      if (pts.size() < 2) continue;
      if (opt_.border_px > 0)
        cv::polylines(image, pts, false, kBorder, opt_.line_thickness + 2 * opt_.border_px, cv::LINE_AA,
                      kShift);
      cv::polylines(image, pts, false, pl.color == "yellow" ? kYellow : kWhite, opt_.line_thickness,
                    cv::LINE_AA, kShift);
    }
  } catch (const cv::Exception&) {
    // a line that cannot be drawn is left out
  }
}

cv::Mat OverlayRenderer::differenceImage(const cv::Mat& live_in, const cv::Mat& db_in, const cv::Matx33d& H) {
  try {
    const cv::Mat live = toGray(live_in), db = toGray(db_in);
    if (live.empty() || db.empty() || !isUsableH(H)) return {};
    const cv::Matx33d Hn = normalizeH(H);
    cv::Mat warped, out;
    cv::warpPerspective(db, warped, cv::Mat(Hn), live.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    // 0.5 * projected - 0.5 * live + 128, rounded and saturated: 128 wherever the two agree.
    cv::addWeighted(warped, 0.5, live, -0.5, 128.0, out, CV_8U);
    out.setTo(128, lane_warp::footprint(db.size(), Hn, live.size()) == 0);
    return out;
  } catch (const cv::Exception&) {
    return {};
  }
}

}  // namespace sd
