#include "sim/road.h"

#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "core/units.h"

namespace sd::sim {

namespace {
Eigen::Vector2d fwd(double h) { return {std::sin(h), std::cos(h)}; }
Eigen::Vector2d right(double h) { return {std::cos(h), -std::sin(h)}; }
double posMod(double x, double m) {
  double r = std::fmod(x, m);
  return r < 0 ? r + m : r;
}
}  // namespace

const char* markerName(int m) {
  switch (m) {
    case kYellowSolid:
      return "yellow_solid";
    case kWhiteSolid:
      return "white_solid";
    case kWhiteDashed:
      return "white_dashed";
    case kStopLine:
      return "stop_line";
    case kCrosswalk:
      return "crosswalk";
    case kArrow:
      return "arrow";
    case kWord:
      return "word";
    default:
      return "none";
  }
}

RoadGeometry::RoadGeometry(const WorldOptions& opt) : opt_(opt) {
  const double h0 = opt.road_heading_deg * kDegToRad;
  Segment s1;
  s1.start = {0, 0};
  s1.h0 = h0;
  s1.len = opt.straight1_m;
  seg_.push_back(s1);
  const double ang = opt.curve_angle_deg * kDegToRad;
  double h = h0;
  Eigen::Vector2d p = s1.start + fwd(h0) * s1.len;
  double s = s1.len;
  if (std::abs(ang) > 1e-9) {
    Segment c;
    c.arc = true;
    c.s0 = s;
    c.start = p;
    c.h0 = h;
    c.sign = ang > 0 ? 1.0 : -1.0;
    c.len = opt.curve_radius_m * std::abs(ang);
    c.centre = p + c.sign * opt.curve_radius_m * right(h);
    seg_.push_back(c);
    h += ang;
    p = c.centre - c.sign * opt.curve_radius_m * right(h);
    s += c.len;
  }
  Segment s2;
  s2.s0 = s;
  s2.start = p;
  s2.h0 = h;
  s2.len = opt.straight2_m;
  seg_.push_back(s2);
  length_ = s + s2.len;
  for (Segment& g : seg_) {
    g.f = fwd(g.h0);
    g.r = right(g.h0);
  }

  const int n = opt.lanes_per_direction;
  const double w = opt.line_width_m;
  travel_half_ = n * opt.lane_width_m;
  half_width_ = travel_half_ + opt.parking_width_m;
  lines_.push_back({"edge_left", -travel_half_, false, false});
  for (int k = n - 1; k >= 1; --k)
    lines_.push_back({"divider_left_" + std::to_string(k), -k * opt.lane_width_m, false, true});
  lines_.push_back({"yellow_left", -(0.05 + w / 2), true, false});
  lines_.push_back({"yellow_right", 0.05 + w / 2, true, false});
  for (int k = 1; k < n; ++k)
    lines_.push_back({"divider_right_" + std::to_string(k), k * opt.lane_width_m, false, true});
  lines_.push_back({"edge_right", travel_half_, false, false});

  cross_half_ = opt.cross_road_width_m / 2;
  crosswalk0_ = cross_half_ + 0.5;
  crosswalk1_ = crosswalk0_ + opt.crosswalk_length_m;
  stop0_ = crosswalk1_ + 1.0;
  stop1_ = stop0_ + 0.5;

  // Decals are rasterised once; rows run from the far end (+s) to the near end, as a driver reads them.
  const double r = decal_res_m_;
  arrow_half_len_ = 2.5;
  arrow_half_w_ = 0.5;
  arrow_ = cv::Mat::zeros(static_cast<int>(2 * arrow_half_len_ / r), static_cast<int>(2 * arrow_half_w_ / r),
                          CV_8U);
  auto px = [&](double ds, double dd) {  // decal-local metres -> raster point
    return cv::Point(static_cast<int>(std::lround((dd + arrow_half_w_) / r)),
                     static_cast<int>(std::lround((arrow_half_len_ - ds) / r)));
  };
  std::vector<cv::Point> poly{px(-2.5, -0.13), px(1.0, -0.13), px(1.0, -0.45), px(2.5, 0.0),
                              px(1.0, 0.45),   px(1.0, 0.13),  px(-2.5, 0.13)};
  cv::fillPoly(arrow_, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar(255), cv::LINE_AA);

  int base = 0;
  const cv::Size ts = cv::getTextSize(opt.word, cv::FONT_HERSHEY_SIMPLEX, 1.0, 3, &base);
  cv::Mat text = cv::Mat::zeros(ts.height + 8, ts.width + 8, CV_8U);
  cv::putText(text, opt.word, cv::Point(4, ts.height + 4), cv::FONT_HERSHEY_SIMPLEX, 1.0, cv::Scalar(255), 3,
              cv::LINE_AA);
  word_half_w_ = std::min(1.35, 0.34 * opt.word.size());
  word_half_len_ = 1.2;  // letters 2.4 m long, stretched along the road as painted words are
  cv::resize(text, word_,
             cv::Size(static_cast<int>(2 * word_half_w_ / r), static_cast<int>(2 * word_half_len_ / r)), 0, 0,
             cv::INTER_LINEAR);
}

Eigen::Vector2d RoadGeometry::pointAt(double s, double d) const {
  const Segment* g = &seg_.front();
  for (const Segment& sg : seg_)
    if (s >= sg.s0) g = &sg;
  const double ls = s - g->s0;
  if (!g->arc) return g->start + g->f * ls + g->r * d;
  const double h = g->h0 + g->sign * ls / opt_.curve_radius_m;
  return g->centre - g->sign * opt_.curve_radius_m * right(h) + right(h) * d;
}

double RoadGeometry::headingDegAt(double s) const {
  const Segment* g = &seg_.front();
  for (const Segment& sg : seg_)
    if (s >= sg.s0) g = &sg;
  double h = g->h0;
  if (g->arc) h += g->sign * std::clamp(s - g->s0, 0.0, g->len) / opt_.curve_radius_m;
  double deg = std::fmod(h / kDegToRad, 360.0);
  return deg < 0 ? deg + 360.0 : deg;
}

void RoadGeometry::roadCoords(double x, double y, double& s_out, double& d_out) const {
  double best = 1e300;
  const Eigen::Vector2d P(x, y);
  for (std::size_t i = 0; i < seg_.size(); ++i) {
    const Segment& g = seg_[i];
    double ls, d, dist;
    if (!g.arc) {
      const Eigen::Vector2d v = P - g.start;
      ls = v.dot(g.f);
      d = v.dot(g.r);
      double lo = i == 0 ? -1e300 : 0.0, hi = i + 1 == seg_.size() ? 1e300 : g.len;
      const double c = std::clamp(ls, lo, hi);
      dist = std::hypot(c - ls, d);
    } else {
      const Eigen::Vector2d v = P - g.centre;
      const double rr = v.norm();
      const double R = opt_.curve_radius_m;
      d = g.sign * (R - rr);
      // Heading at the foot point: the radius from the centre points along -sign * right(h).
      const double h = std::atan2(g.sign * v.y(), -g.sign * v.x());
      double dh = std::remainder(h - g.h0, 2 * std::numbers::pi);
      ls = g.sign * dh * R;
      const double c = std::clamp(ls, 0.0, g.len);
      dist = c == ls ? std::abs(d) : (P - pointAt(g.s0 + c, 0)).norm();
    }
    if (dist < best) {
      best = dist;
      s_out = g.s0 + ls;
      d_out = d;
    }
  }
}

GroundInfo RoadGeometry::ground(double x, double y) const {
  GroundInfo g;
  roadCoords(x, y, g.s, g.d);
  const Segment& s1 = seg_.front();
  const Eigen::Vector2d v = Eigen::Vector2d(x, y) - s1.start;
  const double along = v.dot(s1.f);
  if (along < s1.len + opt_.cross_road_width_m) {
    g.a = along - opt_.intersection_station_m;
    g.b = v.dot(s1.r);
  }
  const double ad = std::abs(g.d), aa = std::abs(g.a);
  const bool cross = aa <= cross_half_ && std::abs(g.b) < 250.0;
  g.road = ad <= half_width_ || cross;
  if (!g.road)
    g.sidewalk = ad <= half_width_ + opt_.sidewalk_width_m ||
                 (aa <= cross_half_ + opt_.sidewalk_width_m && std::abs(g.b) < 250.0);
  return g;
}

bool RoadGeometry::linesPaintedAt(double s) const {
  return std::abs(s - opt_.intersection_station_m) >= stop0_ || s > opt_.straight1_m;
}

bool RoadGeometry::dashOn(double s) const {
  return posMod(s, opt_.dash_length_m + opt_.dash_gap_m) < opt_.dash_length_m;
}

double RoadGeometry::decal(const cv::Mat& m, double s, double d, double s_c, double d_c) const {
  const double hl = m.rows * decal_res_m_ / 2, hw = m.cols * decal_res_m_ / 2;
  const double ds = s - s_c, dd = d - d_c;
  if (std::abs(ds) >= hl || std::abs(dd) >= hw) return 0;
  const double fx = (dd + hw) / decal_res_m_ - 0.5, fy = (hl - ds) / decal_res_m_ - 0.5;
  const int x0 = std::clamp(static_cast<int>(std::floor(fx)), 0, m.cols - 2);
  const int y0 = std::clamp(static_cast<int>(std::floor(fy)), 0, m.rows - 2);
  const double tx = std::clamp(fx - x0, 0.0, 1.0), ty = std::clamp(fy - y0, 0.0, 1.0);
  const uchar* r0 = m.ptr<uchar>(y0);
  const uchar* r1 = m.ptr<uchar>(y0 + 1);
  const double v =
      (r0[x0] * (1 - tx) + r0[x0 + 1] * tx) * (1 - ty) + (r1[x0] * (1 - tx) + r1[x0 + 1] * tx) * ty;
  return v / 255.0;
}

PaintSample RoadGeometry::paint(const GroundInfo& g) const {
  PaintSample p;
  if (!g.road) return p;
  const double w2 = opt_.line_width_m / 2;
  const double aa = std::abs(g.a);
  const double ad = std::abs(g.d);
  if (ad > half_width_) {  // on the cross street, beyond the main road's curbs
    if (std::abs(g.b) < half_width_ + 1.0) return p;
    if (std::abs(aa - (0.05 + w2)) <= w2) return {kYellowSolid, 1.0};
    if (std::abs(aa - (cross_half_ - 0.6)) <= w2) return {kWhiteSolid, 1.0};
    return p;
  }
  if (aa <= cross_half_) return p;  // the intersection box itself carries no paint
  if (aa >= crosswalk0_ && aa <= crosswalk1_) {
    if (ad <= travel_half_ && posMod(g.d + 0.3, 1.2) < 0.6) return {kCrosswalk, 1.0};
    return p;
  }
  if (aa >= stop0_ && aa <= stop1_ && ad >= 0.3 && ad <= travel_half_ && ((g.a < 0) == (g.d > 0)))
    return {kStopLine, 1.0};
  if (aa < stop0_) return p;
  if (ad <= travel_half_ + w2) {
    for (const LaneLine& l : lines_) {
      if (std::abs(g.d - l.d) <= w2) {
        if (l.dashed && !dashOn(g.s)) return p;
        return {l.yellow ? kYellowSolid : (l.dashed ? kWhiteDashed : kWhiteSolid), 1.0};
      }
    }
  }
  const double lw = opt_.lane_width_m;
  if (double c = decal(arrow_, g.s, g.d, opt_.arrow_station_m, lw / 2); c > 0) return {kArrow, c};
  if (double c = decal(word_, g.s, g.d, opt_.word_station_m, lw * 1.5); c > 0) return {kWord, c};
  return p;
}

}  // namespace sd::sim
