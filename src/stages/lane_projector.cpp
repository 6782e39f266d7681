#include "stages/lane_projector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "stages/lane_warp.h"

namespace sd {

namespace {

// Liang-Barsky: clips segment a-b to [0, w-1] x [0, h-1]; false when nothing of it is inside. Sets a_cut /
// b_cut when that end was moved onto the border.
bool clipSegment(cv::Point2d& a, cv::Point2d& b, cv::Size size, bool& a_cut, bool& b_cut) {
  const double xmax = size.width - 1.0, ymax = size.height - 1.0;
  const double dx = b.x - a.x, dy = b.y - a.y;
  double t0 = 0, t1 = 1;
  const double p[4] = {-dx, dx, -dy, dy};
  const double q[4] = {a.x, xmax - a.x, a.y, ymax - a.y};
  for (int i = 0; i < 4; ++i) {
    if (p[i] == 0) {
      if (q[i] < 0) return false;
      continue;
    }
    const double t = q[i] / p[i];
    if (p[i] < 0) {
      t0 = std::max(t0, t);
    } else {
      t1 = std::min(t1, t);
    }
    if (t0 > t1) return false;
  }
  const cv::Point2d a0 = a;
  a_cut = t0 > 0;
  b_cut = t1 < 1;
  if (a_cut) a = a0 + t0 * cv::Point2d(dx, dy);
  if (b_cut) b = a0 + t1 * cv::Point2d(dx, dy);
  return true;
}

// Maps one polyline through H and cuts it into the pieces that fall inside the live image. Vertices that H
// sends behind the camera (w <= 0) break the line.
void projectPolyline(const LanePolyline& in, const cv::Matx33d& Hn, cv::Size size,
                     std::vector<LanePolyline>& out) {
  std::vector<cv::Point2d> src(in.points.begin(), in.points.end()), dst;
  if (src.size() < 2) return;
  cv::perspectiveTransform(src, dst, Hn);
  LanePolyline piece;
  piece.color = in.color;
  piece.style = in.style;
  auto flush = [&]() {
    if (piece.points.size() >= 2) out.push_back(piece);
    piece.points.clear();
  };
  for (size_t i = 0; i + 1 < src.size(); ++i) {
    if (!lane_warp::inFront(Hn, src[i]) || !lane_warp::inFront(Hn, src[i + 1])) {
      flush();
      continue;
    }
    cv::Point2d a = dst[i], b = dst[i + 1];
    bool a_cut = false, b_cut = false;
    if (!clipSegment(a, b, size, a_cut, b_cut)) {
      flush();
      continue;
    }
    if (a_cut || piece.points.empty()) {
      flush();
      piece.points.emplace_back(static_cast<float>(a.x), static_cast<float>(a.y));
    }
    piece.points.emplace_back(static_cast<float>(b.x), static_cast<float>(b.y));
    if (b_cut) flush();  // left the image
  }
  flush();
}

}  // namespace

std::string LaneProjectorOptions::check() const {
  if (vicinity_px < 0 || vicinity_px > 100)
    return "vicinity_px must be in 0..100, got " + std::to_string(vicinity_px);
  return {};
}

LaneProjector::LaneProjector(LaneProjectorOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("projector: " + err);
}

ProjectedLanes LaneProjector::project(const LaneDetection& db, const cv::Matx33d& H,
                                      cv::Size live_size) const {
  ProjectedLanes out;
  if (live_size.width <= 0 || live_size.height <= 0) return out;
  out.marker_mask = cv::Mat::zeros(live_size, CV_8U);
  out.paste_mask = cv::Mat::zeros(live_size, CV_8U);
  if (!isUsableH(H) || db.marker_mask.empty() || db.marker_mask.type() != CV_8U) return out;
  try {
    const cv::Matx33d Hn = normalizeH(H);
    const bool edges_ok =
        !db.edge_mask.empty() && db.edge_mask.size() == db.marker_mask.size() && db.edge_mask.type() == CV_8U;
    cv::Mat any = edges_ok ? (db.marker_mask | db.edge_mask) : db.marker_mask;
    const cv::Rect src_box = cv::boundingRect(any);
    // Only the part of the live frame the markers can land in is warped (the road: about half of it).
    const cv::Rect box =
        src_box.empty() ? cv::Rect() : lane_warp::landingBox(Hn, src_box, live_size, opt_.vicinity_px + 2);
    // Nearest neighbour keeps the masks binary, and exactly the input under the identity.
    lane_warp::warpRegion(db.marker_mask, Hn, box, out.marker_mask, cv::INTER_NEAREST, cv::BORDER_CONSTANT);
    cv::threshold(out.marker_mask, out.marker_mask, 0, 255, cv::THRESH_BINARY);
    cv::Mat outlines = cv::Mat::zeros(live_size, CV_8U);
    if (edges_ok)
      lane_warp::warpRegion(db.edge_mask, Hn, box, outlines, cv::INTER_NEAREST, cv::BORDER_CONSTANT);
    if (opt_.paste_interior) outlines |= out.marker_mask;
    if (opt_.vicinity_px > 0 && !box.empty()) {
      const int k = 2 * opt_.vicinity_px + 1;
      cv::Mat part = out.paste_mask(box);
      cv::dilate(outlines(box), part, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
    } else {
      outlines.copyTo(out.paste_mask);
    }
    // Only where the database image actually lands in the live frame.
    out.paste_mask &= lane_warp::footprint(db.marker_mask.size(), Hn, live_size);

    for (const LanePolyline& pl : db.lanes) projectPolyline(pl, Hn, live_size, out.lanes);
  } catch (const cv::Exception&) {
    ProjectedLanes empty;
    empty.marker_mask = cv::Mat::zeros(live_size, CV_8U);
    empty.paste_mask = cv::Mat::zeros(live_size, CV_8U);
    return empty;
  }
  return out;
}

}  // namespace sd
