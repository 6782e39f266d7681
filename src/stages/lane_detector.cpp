#include "stages/lane_detector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace sd {

namespace {

constexpr double kPi = 3.14159265358979323846;

bool validBounds(const std::array<int, 3>& lo, const std::array<int, 3>& hi) {
  for (int i = 0; i < 3; ++i)
    if (lo[i] < 0 || hi[i] > 255 || lo[i] > hi[i]) return false;
  return true;
}

cv::Mat toBgr8(const cv::Mat& in) {
  if (in.depth() != CV_8U) return {};
  if (in.channels() == 3) return in;
  cv::Mat out;
  if (in.channels() == 1) cv::cvtColor(in, out, cv::COLOR_GRAY2BGR);
  if (in.channels() == 4) cv::cvtColor(in, out, cv::COLOR_BGRA2BGR);
  return out;
}

// Per connected colour blob: moments for its shape, boundary pixels and how many of them Canny outlined.
struct Blob {
  long area = 0;
  double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  long boundary = 0, outlined = 0, yellow = 0;
  double length = 0, width = 0;  // main-axis extent and area / length, pixels
  double from_vertical_deg = 0;  // angle of the main axis from the image vertical
  bool keep = false;
};

void shapeOf(Blob& b) {
  const double n = static_cast<double>(b.area);
  const double mx = b.sx / n, my = b.sy / n;
  const double cxx = b.sxx / n - mx * mx, cyy = b.syy / n - my * my, cxy = b.sxy / n - mx * my;
  const double tr = cxx + cyy, det = cxx * cyy - cxy * cxy;
  const double l1 = tr / 2 + std::sqrt(std::max(0.0, tr * tr / 4 - det));
  // A unit pixel adds 1/12 of variance; a rectangle of length L has variance L^2 / 12 along its axis.
  b.length = std::sqrt(12.0 * l1 + 1.0);
  b.width = n / b.length;
  const double theta = 0.5 * std::atan2(2 * cxy, cxx - cyy);  // main axis from the image x axis
  b.from_vertical_deg = 90.0 - std::abs(theta) * 180.0 / kPi;
}

// A group of blobs that lie on one lane line, with x = f(t), t = (y - y0) / roi_height, fitted to row
// centres.
struct Track {
  std::vector<cv::Point3d> pts;  // (x, y, weight): the centre of each blob row
  std::array<double, 3> c{0, 0, 0};
  double ymin = 0, ymax = 0;
  long area = 0, yellow = 0;
  std::vector<int> labels;  // the blobs it is made of
};

class Fitter {
 public:
  Fitter(double y0, double roi_h, int degree, double w) : y0_(y0), h_(roi_h), degree_(degree), w_(w) {}

  void fit(Track& t) const {
    t.ymin = 1e18;
    t.ymax = -1e18;
    for (const auto& p : t.pts) {
      t.ymin = std::min(t.ymin, p.y);
      t.ymax = std::max(t.ymax, p.y);
    }
    // A short track cannot support a curvature estimate; its extrapolation would be wild.
    int deg = (t.ymax - t.ymin) >= 0.25 * h_ ? degree_ : 1;
    if (t.pts.size() < 3) deg = 0;
    const int n = static_cast<int>(t.pts.size());
    cv::Mat A(n, deg + 1, CV_64F), b(n, 1, CV_64F);
    for (int i = 0; i < n; ++i) {
      const double tt = (t.pts[i].y - y0_) / h_, sw = std::sqrt(t.pts[i].z);
      double v = 1;
      for (int k = 0; k <= deg; ++k, v *= tt) A.at<double>(i, k) = v * sw;
      b.at<double>(i) = t.pts[i].x * sw;
    }
    cv::Mat sol;
    t.c = {0, 0, 0};
    if (cv::solve(A, b, sol, cv::DECOMP_SVD))
      for (int k = 0; k <= deg; ++k) t.c[k] = sol.at<double>(k);
  }

  /// x at row y; outside the rows the track covers it follows the tangent at the nearer end.
  double x(const Track& t, double y) const {
    const double ye = std::clamp(y, t.ymin, t.ymax);
    return raw(t, ye) + slope(t, ye) * (y - ye);
  }
  /// dx/dy at row y (tangent beyond the ends).
  double slope(const Track& t, double y) const {
    const double tt = (std::clamp(y, t.ymin, t.ymax) - y0_) / h_;
    return (t.c[1] + 2 * t.c[2] * tt) / h_;
  }
  /// Allowed perpendicular distance from a lane at row y: lanes crowd together towards the horizon.
  double tolerance(double y, double share) const { return std::max(0.005 * w_, share * w_ * (y - y0_) / h_); }

 private:
  double raw(const Track& t, double y) const {
    const double tt = (y - y0_) / h_;
    return t.c[0] + tt * (t.c[1] + tt * t.c[2]);
  }
  double y0_, h_;
  int degree_;
  double w_;
};

double angleBetweenDeg(double slope_a, double slope_b) {
  return std::abs(std::atan(slope_a) - std::atan(slope_b)) * 180.0 / kPi;
}

// Mean normalised distance of `pts` from track t (<= 1 means they lie on it), or a large value when they do
// not run in the same direction.
double fitCost(const Fitter& f, const Track& t, const std::vector<cv::Point3d>& pts, double pts_slope,
               const LaneDetectorOptions& o) {
  if (pts.empty()) return 1e9;
  double cost = 0, wsum = 0, ymean = 0;
  for (const auto& p : pts) {
    const double s = f.slope(t, p.y);
    const double perp = std::abs(f.x(t, p.y) - p.x) / std::sqrt(1 + s * s);
    cost += p.z * perp / f.tolerance(p.y, o.join_tolerance);
    wsum += p.z;
    ymean += p.z * p.y;
  }
  ymean /= wsum;
  if (!std::isnan(pts_slope) && angleBetweenDeg(pts_slope, f.slope(t, ymean)) > o.join_angle_deg) return 1e9;
  return cost / wsum;
}

// Slope dx/dy of a point set, NaN when it covers too few rows to have a direction of its own.
double slopeOf(const std::vector<cv::Point3d>& pts) {
  if (pts.size() < 8) return std::nan("");
  double sw = 0, sy = 0, sx = 0, syy = 0, sxy = 0;
  for (const auto& p : pts) {
    sw += p.z;
    sy += p.z * p.y;
    sx += p.z * p.x;
    syy += p.z * p.y * p.y;
    sxy += p.z * p.x * p.y;
  }
  const double vy = syy / sw - (sy / sw) * (sy / sw);
  if (vy < 1e-9) return std::nan("");
  return (sxy / sw - (sx / sw) * (sy / sw)) / vy;
}

// Samples x = f(y) from the bottom row of the road region up, stopping where the line leaves the image
// sideways.
LanePolyline sample(const Fitter& f, const Track& t, int w, int y_end, const LaneDetectorOptions& o) {
  LanePolyline pl;
  pl.color = 2 * t.yellow > t.area ? "yellow" : "white";
  const double bottom = o.extend_to_bottom ? y_end - 1 : t.ymax;
  std::vector<double> ys;
  for (double y = bottom; y > t.ymin; y -= o.polyline_step_px) ys.push_back(y);
  ys.push_back(t.ymin);
  const double xmax = w - 1;
  std::vector<cv::Point2d> raw;
  for (double y : ys) raw.emplace_back(f.x(t, y), y);
  auto inside = [&](const cv::Point2d& p) { return p.x >= 0 && p.x <= xmax; };
  // The point where the segment from a (inside) to b (outside) crosses the side edge.
  auto edgePoint = [&](const cv::Point2d& a, const cv::Point2d& b) {
    const double xe = b.x < 0 ? 0.0 : xmax;
    const double s = (xe - a.x) / (b.x - a.x);
    return cv::Point2f(static_cast<float>(xe), static_cast<float>(a.y + s * (b.y - a.y)));
  };
  size_t i = 0;
  while (i < raw.size() && !inside(raw[i])) ++i;
  if (i == raw.size()) return pl;
  if (i > 0) pl.points.push_back(edgePoint(raw[i], raw[i - 1]));
  for (; i < raw.size() && inside(raw[i]); ++i)
    pl.points.emplace_back(static_cast<float>(raw[i].x), static_cast<float>(raw[i].y));
  if (i < raw.size()) pl.points.push_back(edgePoint(raw[i - 1], raw[i]));
  return pl;
}

// The paint of the road region: colour masks (each cleaned by the top-hat when enabled) and Canny outlines.
struct Paint {
  cv::Mat white, yellow, edges;
};

Paint findPaint(const cv::Mat& roi, const LaneDetectorOptions& o) {
  Paint p;
  const int w = roi.cols;
  cv::inRange(roi, cv::Scalar(o.white_lo[0], o.white_lo[1], o.white_lo[2]),
              cv::Scalar(o.white_hi[0], o.white_hi[1], o.white_hi[2]), p.white);
  cv::inRange(roi, cv::Scalar(o.yellow_lo[0], o.yellow_lo[1], o.yellow_lo[2]),
              cv::Scalar(o.yellow_hi[0], o.yellow_hi[1], o.yellow_hi[2]), p.yellow);

  // White paint stands out in grey level, yellow paint in min(G, R) - B, which also separates it from beige
  // concrete and dry grass (both inside the paper's yellow range).
  cv::Mat gray, yellowness;
  if (o.canny_input == "gray" || o.tophat_width > 0) {
    cv::cvtColor(roi, gray, cv::COLOR_BGR2GRAY);
    cv::Mat ch[3];
    cv::split(roi, ch);
    cv::subtract(cv::min(ch[1], ch[2]), ch[0], yellowness);
  }
  if (o.tophat_width > 0) {
    const int len = std::max(3, static_cast<int>(std::lround(o.tophat_width * w)) | 1);
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(len, 1));
    cv::Mat th;
    cv::morphologyEx(gray, th, cv::MORPH_TOPHAT, k);
    p.white &= th >= o.min_contrast;
    cv::morphologyEx(yellowness, th, cv::MORPH_TOPHAT, k);
    p.yellow &= th >= o.min_contrast;
  }

  // The original code blurred each colour mask and ran Canny on it ("mask"); "gray" runs it on the feature
  // images instead, so that only paint with a sharp boundary against the road has an outline.
  auto canny = [&](const cv::Mat& src, cv::Mat& dst) {
    cv::Mat b;  // a fresh buffer: blurring into a header of src would blur the colour mask itself
    if (o.blur_ksize > 1) {
      cv::GaussianBlur(src, b, cv::Size(o.blur_ksize, o.blur_ksize), o.blur_sigma);
    } else {
      b = src;
    }
    cv::Canny(b, dst, o.canny_low, o.canny_high, 3);
  };
  cv::Mat e2;
  canny(o.canny_input == "mask" ? p.white : gray, p.edges);
  canny(o.canny_input == "mask" ? p.yellow : yellowness, e2);
  p.edges |= e2;
  return p;
}

// Connected blobs of each colour (white and yellow apart, so that a yellow line on bright concrete stays one
// blob), measured in one pass and judged as paint or not.
struct Blobs {
  cv::Mat labels;  // CV_32S, 0 = no paint
  std::vector<Blob> blobs;
};

Blobs measureBlobs(const Paint& p, const LaneDetectorOptions& o) {
  Blobs r;
  const int w = p.white.cols, rh = p.white.rows;
  cv::Mat ylabels;
  const int nw = cv::connectedComponents(p.white, r.labels, 8, CV_32S);
  const int ny = cv::connectedComponents(p.yellow, ylabels, 8, CV_32S);
  cv::add(ylabels, cv::Scalar(nw - 1), r.labels, p.yellow, CV_32S);
  const int n = nw + ny - 1;

  // Boundary pixels, and whether an outline passes within support_radius_px of them. The ROI border is not a
  // boundary (replicated), so blobs cut by it are judged on their real sides only.
  const cv::Mat cross = cv::getStructuringElement(cv::MORPH_CROSS, cv::Size(3, 3));
  cv::Mat inner, inner_yellow, near_edge;
  cv::erode(p.white, inner, cross, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  cv::erode(p.yellow, inner_yellow, cross, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
  inner |= inner_yellow;
  const int rad = o.support_radius_px;
  cv::dilate(p.edges, near_edge,
             cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * rad + 1, 2 * rad + 1)));

  r.blobs.resize(static_cast<size_t>(n));
  for (int y = 0; y < rh; ++y) {
    const int* L = r.labels.ptr<int>(y);
    const uchar* I = inner.ptr<uchar>(y);
    const uchar* E = near_edge.ptr<uchar>(y);
    const uchar* Y = p.yellow.ptr<uchar>(y);
    for (int x = 0; x < w; ++x) {
      if (L[x] == 0) continue;
      Blob& b = r.blobs[static_cast<size_t>(L[x])];
      ++b.area;
      b.sx += x;
      b.sy += y;
      b.sxx += double(x) * x;
      b.sxy += double(x) * y;
      b.syy += double(y) * y;
      if (Y[x]) ++b.yellow;
      if (!I[x]) {
        ++b.boundary;
        if (E[x]) ++b.outlined;
      }
    }
  }
  for (int i = 1; i < n; ++i) {
    Blob& b = r.blobs[static_cast<size_t>(i)];
    if (b.area == 0 || b.area < o.min_component_px) continue;
    shapeOf(b);
    if (o.min_edge_support > 0 && b.boundary > 0 &&
        static_cast<double>(b.outlined) < o.min_edge_support * static_cast<double>(b.boundary))
      continue;
    if (o.max_marker_width > 0 && b.width > o.max_marker_width * w) continue;
    if (o.min_elongation > 0 && b.length < o.min_elongation * b.width) continue;
    if (b.from_vertical_deg > o.max_lane_angle_deg) continue;
    b.keep = true;
  }
  return r;
}

// The centre of each row of each kept blob: the data the lane polynomials are fitted to. Indexed like blobs.
std::vector<std::vector<cv::Point3d>> rowCentres(const Blobs& b, int y0) {
  const size_t n = b.blobs.size();
  std::vector<std::vector<cv::Point3d>> rows(n);
  std::vector<double> sum(n, 0.0), cnt(n, 0.0);
  std::vector<int> touched;
  for (int y = 0; y < b.labels.rows; ++y) {
    const int* L = b.labels.ptr<int>(y);
    for (int x = 0; x < b.labels.cols; ++x) {
      const auto l = static_cast<size_t>(L[x]);
      if (l == 0 || !b.blobs[l].keep) continue;
      if (cnt[l] == 0) touched.push_back(L[x]);
      sum[l] += x;
      cnt[l] += 1;
    }
    for (int t : touched) {
      const auto l = static_cast<size_t>(t);
      rows[l].emplace_back(sum[l] / cnt[l], y0 + y, cnt[l]);
      sum[l] = cnt[l] = 0;
    }
    touched.clear();
  }
  return rows;
}

void absorb(const Fitter& f, Track& into, const Track& from) {
  into.pts.insert(into.pts.end(), from.pts.begin(), from.pts.end());
  into.labels.insert(into.labels.end(), from.labels.begin(), from.labels.end());
  into.area += from.area;
  into.yellow += from.yellow;
  f.fit(into);
}

// Greedy grouping: the blobs covering the most rows seed lanes; every other blob joins the lane it lies on
// (or seeds a new one); then lanes that meet are merged, and weak ones dropped.
std::vector<Track> groupLanes(const Fitter& f, const Blobs& b,
                              const std::vector<std::vector<cv::Point3d>>& rows, int roi_h, double image_area,
                              const LaneDetectorOptions& o) {
  std::vector<int> order;
  for (size_t i = 1; i < b.blobs.size(); ++i)
    if (b.blobs[i].keep && !rows[i].empty()) order.push_back(static_cast<int>(i));
  std::stable_sort(order.begin(), order.end(), [&](int a, int c) {
    return rows[static_cast<size_t>(a)].size() > rows[static_cast<size_t>(c)].size();
  });
  // Bounds the work on frames full of speckle (noise, gravel): grouping is quadratic in the blobs.
  if (order.size() > static_cast<size_t>(o.max_lane_blobs))
    order.resize(static_cast<size_t>(o.max_lane_blobs));
  std::vector<Track> tracks;
  for (int l : order) {
    const auto& pts = rows[static_cast<size_t>(l)];
    Track one;
    one.pts = pts;
    one.labels = {l};
    one.area = b.blobs[static_cast<size_t>(l)].area;
    one.yellow = b.blobs[static_cast<size_t>(l)].yellow;
    const double s = slopeOf(pts);
    double best = 1.0;
    int best_t = -1;
    for (size_t t = 0; t < tracks.size(); ++t) {
      const double c = fitCost(f, tracks[t], pts, s, o);
      if (c <= best) {
        best = c;
        best_t = static_cast<int>(t);
      }
    }
    if (best_t < 0) {
      f.fit(one);
      tracks.push_back(std::move(one));
    } else {
      absorb(f, tracks[static_cast<size_t>(best_t)], one);
    }
  }
  // Lanes seeded by two separate dashes may only meet once both have grown.
  for (bool merged = true; merged;) {
    merged = false;
    for (size_t i = 0; i < tracks.size() && !merged; ++i)
      for (size_t j = i + 1; j < tracks.size() && !merged; ++j) {
        if (fitCost(f, tracks[i], tracks[j].pts, slopeOf(tracks[j].pts), o) > 1.0) continue;
        absorb(f, tracks[i], tracks[j]);
        tracks.erase(tracks.begin() + static_cast<long>(j));
        merged = true;
      }
  }
  std::erase_if(tracks, [&](const Track& t) {
    return t.ymax - t.ymin + 1 < o.min_lane_span * roi_h ||
           static_cast<double>(t.area) < o.min_lane_area * image_area;
  });
  std::stable_sort(tracks.begin(), tracks.end(),
                   [](const Track& a, const Track& c) { return a.area > c.area; });
  if (tracks.size() > static_cast<size_t>(o.max_lanes)) tracks.resize(static_cast<size_t>(o.max_lanes));
  return tracks;
}

}  // namespace

std::string LaneDetectorOptions::check() const {
  auto num = [](double v) { return std::to_string(v); };
  if (!(roi_top_fraction >= 0 && roi_top_fraction < 1))
    return "roi_top_fraction must be in [0, 1), got " + num(roi_top_fraction);
  if (!(roi_bottom_fraction > roi_top_fraction && roi_bottom_fraction <= 1))
    return "roi_bottom_fraction must be in (roi_top_fraction, 1], got " + num(roi_bottom_fraction);
  if (!validBounds(white_lo, white_hi)) return "white_lo/white_hi must be 0..255 with white_lo <= white_hi";
  if (!validBounds(yellow_lo, yellow_hi))
    return "yellow_lo/yellow_hi must be 0..255 with yellow_lo <= yellow_hi";
  if (blur_ksize < 1 || blur_ksize % 2 == 0 || blur_ksize > 31)
    return "blur_ksize must be odd and in 1..31, got " + std::to_string(blur_ksize);
  if (!(blur_sigma >= 0)) return "blur_sigma must be >= 0, got " + num(blur_sigma);
  if (!(canny_low >= 0)) return "canny_low must be >= 0, got " + num(canny_low);
  if (!(canny_high >= canny_low)) return "canny_high must be >= canny_low, got " + num(canny_high);
  if (canny_input != "mask" && canny_input != "gray")
    return "canny_input must be \"mask\" or \"gray\", got \"" + canny_input + "\"";
  if (!(tophat_width >= 0 && tophat_width <= 0.5))
    return "tophat_width must be in [0, 0.5] (0 = off), got " + num(tophat_width);
  if (!(min_contrast >= 0 && min_contrast <= 255))
    return "min_contrast must be in [0, 255], got " + num(min_contrast);
  if (support_radius_px < 0 || support_radius_px > 20)
    return "support_radius_px must be in 0..20, got " + std::to_string(support_radius_px);
  if (!(min_edge_support >= 0 && min_edge_support <= 1))
    return "min_edge_support must be in [0, 1], got " + num(min_edge_support);
  if (min_component_px < 0) return "min_component_px must be >= 0, got " + std::to_string(min_component_px);
  if (!(max_marker_width >= 0 && max_marker_width <= 1))
    return "max_marker_width must be in [0, 1] (0 = no limit), got " + num(max_marker_width);
  if (!(min_elongation >= 0)) return "min_elongation must be >= 0, got " + num(min_elongation);
  if (!(max_lane_angle_deg >= 0 && max_lane_angle_deg <= 90))
    return "max_lane_angle_deg must be in [0, 90], got " + num(max_lane_angle_deg);
  if (!(join_tolerance > 0 && join_tolerance <= 1))
    return "join_tolerance must be in (0, 1], got " + num(join_tolerance);
  if (!(join_angle_deg >= 0 && join_angle_deg <= 90))
    return "join_angle_deg must be in [0, 90], got " + num(join_angle_deg);
  if (poly_degree < 1 || poly_degree > 2)
    return "poly_degree must be 1 or 2, got " + std::to_string(poly_degree);
  if (!(min_lane_span >= 0 && min_lane_span <= 1))
    return "min_lane_span must be in [0, 1], got " + num(min_lane_span);
  if (!(min_lane_area >= 0 && min_lane_area <= 1))
    return "min_lane_area must be in [0, 1], got " + num(min_lane_area);
  if (max_lane_blobs < 1) return "max_lane_blobs must be >= 1, got " + std::to_string(max_lane_blobs);
  if (max_lanes < 0) return "max_lanes must be >= 0, got " + std::to_string(max_lanes);
  if (polyline_step_px < 1) return "polyline_step_px must be >= 1, got " + std::to_string(polyline_step_px);
  return {};
}

LaneDetector::LaneDetector(LaneDetectorOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("lanes: " + err);
}

LaneDetection LaneDetector::detect(const cv::Mat& bgr_in) const {
  LaneDetection out;
  try {
    const cv::Mat bgr = toBgr8(bgr_in);
    if (bgr.empty()) return out;
    const int w = bgr.cols, h = bgr.rows;
    out.marker_mask = cv::Mat::zeros(h, w, CV_8U);
    out.edge_mask = cv::Mat::zeros(h, w, CV_8U);
    const int y0 = std::clamp(static_cast<int>(std::lround(opt_.roi_top_fraction * h)), 0, h);
    const int y1 = std::clamp(static_cast<int>(std::lround(opt_.roi_bottom_fraction * h)), y0, h);
    if (y0 >= y1) return out;
    const int rh = y1 - y0;

    const Paint paint = findPaint(bgr.rowRange(y0, y1), opt_);
    const Blobs blobs = measureBlobs(paint, opt_);
    const Fitter fitter(y0, rh, opt_.poly_degree, w);
    std::vector<Track> tracks;
    if (opt_.max_lanes > 0)
      tracks = groupLanes(fitter, blobs, rowCentres(blobs, y0), rh, static_cast<double>(w) * h, opt_);
    for (const Track& t : tracks) {
      LanePolyline pl = sample(fitter, t, w, y1, opt_);
      if (pl.points.size() >= 2) out.lanes.push_back(std::move(pl));
    }

    // Filled paint of the kept blobs (only those on a lane when mask_lanes_only), and the outlines beside it.
    std::vector<uchar> lut(blobs.blobs.size(), 0);
    if (opt_.mask_lanes_only) {
      for (const Track& t : tracks)
        for (int l : t.labels) lut[static_cast<size_t>(l)] = 255;
    } else {
      for (size_t i = 1; i < lut.size(); ++i) lut[i] = blobs.blobs[i].keep ? 255 : 0;
    }
    cv::Mat roi_mask = out.marker_mask.rowRange(y0, y1);
    for (int y = 0; y < rh; ++y) {
      const int* L = blobs.labels.ptr<int>(y);
      uchar* M = roi_mask.ptr<uchar>(y);
      for (int x = 0; x < w; ++x) M[x] = lut[static_cast<size_t>(L[x])];
    }
    const int k = 2 * opt_.support_radius_px + 3;
    cv::Mat near_mask, roi_edges = out.edge_mask.rowRange(y0, y1);
    cv::dilate(roi_mask, near_mask, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
    cv::bitwise_and(paint.edges, near_mask, roi_edges);
  } catch (const cv::Exception&) {
    return LaneDetection{};
  } catch (const std::exception&) {
    return LaneDetection{};
  }
  return out;
}

}  // namespace sd
