#include "stages/lane_detector.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/image_util.h"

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
  long faint = 0;                // pixels white by the strong-contrast tier only (white_strong_lo)
  double length = 0, width = 0;  // main-axis extent and area / length, pixels
  double from_vertical_deg = 0;  // angle of the main axis from the image vertical
  double dxdy = 0;               // slope of the main axis, dx per dy (large: near horizontal)
  int minx = 1 << 30, maxx = -1, miny = 1 << 30, maxy = -1;  // bounding box, ROI pixels
  bool keep = false;   // a paint blob: a lane piece (or, classify_markings, any marking)
  bool small = false;  // too small to be judged alone; may join a lane line (attach_far_paint)
  MarkingClass cls = MarkingClass::kNone;  // classify_markings: what the blob was found to be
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
  const double st = std::sin(theta);
  b.dxdy = std::abs(st) < 1e-9 ? 1e9 : std::cos(theta) / st;
}

// A group of blobs that lie on one lane line, with x = f(t), t = (y - y0) / roi_height, fitted to row
// centres.
struct Track {
  std::vector<cv::Point3d> pts;  // (x, y, weight): the centre of each blob row
  std::array<double, 3> c{0, 0, 0};
  double ymin = 0, ymax = 0;
  long area = 0, yellow = 0;
  std::vector<int> labels;  // the blobs it is made of
  bool alone = false;       // a short line kept without long lines beside it: not extended to the bottom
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
  double width() const { return w_; }
  double bottom() const { return y0_ + h_ - 1; }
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
  const double bottom = o.extend_to_bottom && !t.alone ? y_end - 1 : t.ymax;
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

// How sizes on the road scale with the image row: in proportion to the distance below the horizon, 1 at the
// bottom row of the road region (a flat road seen by a level camera).
struct RowScale {
  double y_h = 0, y_ref = 1;  // image rows: horizon, bottom row of the road region
  double at(double y) const {
    if (y_ref <= y_h + 1) return 1.0;
    return std::clamp((y - y_h) / (y_ref - y_h), 0.0, 1.0);
  }
};

// Paint width of a track at the bottom row of the road region: the median of its rows' widths, each divided
// by its row's scale (so near and far rows agree).
double trackWidth(const Track& t, const RowScale& rs) {
  std::vector<double> v;
  for (const auto& p : t.pts)
    if (rs.at(p.y) > 0.02) v.push_back(p.z / rs.at(p.y));
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Image rows on which track t has paint (its points lie on whole rows).
long rowsWithPaint(const Track& t) {
  std::vector<double> rows;
  rows.reserve(t.pts.size());
  for (const auto& p : t.pts) rows.push_back(std::floor(p.y));
  std::sort(rows.begin(), rows.end());
  return static_cast<long>(std::unique(rows.begin(), rows.end()) - rows.begin());
}

// Mean normalised distance of the paint rows `pts` from the centre of track t (<= 1: they lie on the line's
// paint). Each row's centre may be off the line by half the line's paint width at that row (tw: its width at
// the bottom row), half the row's own width and 2 px; beyond the rows the track covers, where its polynomial
// is extrapolated, by 4 % of the distance more; no row may be much wider than the line. Much tighter than
// join_tolerance: texture beside a line (speckle of bright concrete, a kerb) does not join it, far dashes on
// it do.
double onLineCost(const Fitter& f, const Track& t, double tw, const std::vector<cv::Point3d>& pts,
                  const RowScale& rs) {
  if (pts.empty()) return 1e9;
  double cost = 0, wsum = 0;
  for (const auto& p : pts) {
    const double beyond = std::max({0.0, t.ymin - p.y, p.y - t.ymax});
    const double lw = tw * rs.at(p.y);
    // A row far wider than the line is something else crossing it (a kerb, a barrier's foot).
    if (p.z > 2.0 * lw + 3.0) return 1e9;
    const double tol = 0.5 * lw + 0.5 * p.z + 2.0 + 0.04 * beyond;
    cost += p.z * std::abs(f.x(t, p.y) - p.x) / tol;
    wsum += p.z;
  }
  return cost / wsum;
}

// Grey level minus its opening by a window whose size follows the row (bands of rows share one size, within
// 25%): what is brighter than the road within the window. With `need`, only its non-zero pixels are asked
// for: a band without any is skipped and the others are opened on the columns that hold them plus the
// window's reach (the same values there as on whole rows; 0 elsewhere).
cv::Mat rowTophat(const cv::Mat& src, const LaneDetectorOptions& o, const RowScale& rs, int y0, int w,
                  const cv::Mat* need = nullptr) {
  auto lenAt = [&](int r) {
    return std::max(o.tophat_min_px, static_cast<int>(std::lround(o.tophat_width * w * rs.at(y0 + r)))) | 1;
  };
  cv::Mat out(src.size(), CV_8U, cv::Scalar(0)), open;
  for (int a = 0; a < src.rows;) {
    const int la = lenAt(a);
    int c = a + 1;
    while (c < src.rows && lenAt(c) <= la + la / 4 + 2) ++c;
    const int len = lenAt(c - 1);
    const int ext = o.tophat_square ? len / 2 : 0;
    const int ra = std::max(0, a - ext), rc = std::min(src.rows, c + ext);
    int ca = 0, cc = src.cols;
    if (need) {
      const cv::Rect box = cv::boundingRect(need->rowRange(a, c));
      if (box.area() == 0) {
        a = c;
        continue;
      }
      ca = std::max(0, box.x - len);
      cc = std::min(src.cols, box.x + box.width + len);
    }
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(len, o.tophat_square ? len : 1));
    cv::morphologyEx(src(cv::Range(ra, rc), cv::Range(ca, cc)), open, cv::MORPH_OPEN, k);
    cv::Mat dst = out(cv::Range(a, c), cv::Range(ca, cc));
    cv::subtract(src(cv::Range(a, c), cv::Range(ca, cc)), open.rowRange(a - ra, c - ra), dst);
    a = c;
  }
  return out;
}

// Thin far paint blurred below white_lo (the white_strong_lo tier): every channel at least white_strong_lo,
// standing strong_contrast out of a square window strong_window_lines line widths across (not a patch of
// concrete), and not warm (sunlit concrete and barriers are: red at most strong_max_warmth above blue). Only
// blobs (with the bright paint `white`) that are mostly faint keep it: a faint rim around bright paint (a
// blurred edge) would change the bright paint's shape, and with it what it is classified as; a far dash may
// have a few bright pixels. Returns the faint pixels kept (never any of `white`). ch: roi's B, G, R planes.
cv::Mat faintPaint(const cv::Mat& roi, const cv::Mat (&ch)[3], const cv::Mat& gray, const cv::Mat& white,
                   const LaneDetectorOptions& o, const RowScale& rs, int y0) {
  cv::Mat faint, warm;
  cv::inRange(roi, cv::Scalar::all(o.white_strong_lo), cv::Scalar::all(255), faint);
  cv::subtract(ch[2], ch[0], warm);  // red above blue; 0 for bluish paint
  faint &= (warm <= o.strong_max_warmth) & ~white;
  if (cv::countNonZero(faint) == 0) return faint;
  LaneDetectorOptions thin = o;
  thin.tophat_width = o.strong_window_lines * o.line_width;
  thin.tophat_square = true;
  faint &= rowTophat(gray, thin, rs, y0, roi.cols, &faint) >= o.strong_contrast;
  if (cv::countNonZero(faint) == 0) return faint;
  cv::Mat lab;
  const int nl = cv::connectedComponents(faint | white, lab, 8, CV_32S);
  std::vector<long> faint_n(static_cast<size_t>(nl), 0), bright_n(static_cast<size_t>(nl), 0);
  for (int y = 0; y < lab.rows; ++y) {
    const int* L = lab.ptr<int>(y);
    const uchar* F = faint.ptr<uchar>(y);
    for (int x = 0; x < lab.cols; ++x)
      if (L[x] > 0) ++(F[x] ? faint_n : bright_n)[static_cast<size_t>(L[x])];
  }
  for (int y = 0; y < lab.rows; ++y) {
    const int* L = lab.ptr<int>(y);
    uchar* F = faint.ptr<uchar>(y);
    for (int x = 0; x < lab.cols; ++x)
      if (F[x] && faint_n[static_cast<size_t>(L[x])] <= bright_n[static_cast<size_t>(L[x])]) F[x] = 0;
  }
  return faint;
}

// The paint of the road region: colour masks (each cleaned by the top-hat when enabled) and Canny outlines.
struct Paint {
  cv::Mat white, yellow, edges;
  cv::Mat faint;  // white by the strong-contrast tier only (empty when it is off)
};

Paint findPaint(const cv::Mat& roi, const LaneDetectorOptions& o, const RowScale& rs, int y0) {
  Paint p;
  const int w = roi.cols;
  cv::inRange(roi, cv::Scalar(o.white_lo[0], o.white_lo[1], o.white_lo[2]),
              cv::Scalar(o.white_hi[0], o.white_hi[1], o.white_hi[2]), p.white);
  cv::inRange(roi, cv::Scalar(o.yellow_lo[0], o.yellow_lo[1], o.yellow_lo[2]),
              cv::Scalar(o.yellow_hi[0], o.yellow_hi[1], o.yellow_hi[2]), p.yellow);

  if (o.yellow_min_chroma > 0) {
    for (int y = 0; y < roi.rows; ++y) {
      const cv::Vec3b* P = roi.ptr<cv::Vec3b>(y);
      uchar* Y = p.yellow.ptr<uchar>(y);
      for (int x = 0; x < roi.cols; ++x) {
        if (!Y[x]) continue;
        const int m = std::min(P[x][1], P[x][2]);
        if (m - P[x][0] < o.yellow_min_chroma * m) Y[x] = 0;
      }
    }
  }
  // White paint stands out in grey level, yellow paint in min(G, R) - B, which also separates it from beige
  // concrete and dry grass (both inside the paper's yellow range).
  cv::Mat gray, yellowness, ch[3];
  if (o.canny_input == "gray" || o.tophat_width > 0) {
    cv::cvtColor(roi, gray, cv::COLOR_BGR2GRAY);
    cv::split(roi, ch);
    cv::subtract(cv::min(ch[1], ch[2]), ch[0], yellowness);
  }
  if (o.tophat_width > 0 && o.tophat_per_row) {
    // Only the colour masks' pixels are asked for: the top-hat only ever removes paint.
    p.white &= rowTophat(gray, o, rs, y0, w, &p.white) >= o.min_contrast;
    if (o.white_strong_lo > 0) {
      p.faint = faintPaint(roi, ch, gray, p.white, o, rs, y0);
      p.white |= p.faint;
    }
    p.yellow &= rowTophat(yellowness, o, rs, y0, w, &p.yellow) >= o.min_contrast;
  } else if (o.tophat_width > 0) {
    const int len = std::max(3, static_cast<int>(std::lround(o.tophat_width * w)) | 1);
    const cv::Mat k = cv::getStructuringElement(cv::MORPH_RECT, cv::Size(len, o.tophat_square ? len : 1));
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
    const uchar* F = p.faint.empty() ? nullptr : p.faint.ptr<uchar>(y);
    for (int x = 0; x < w; ++x) {
      if (L[x] == 0) continue;
      Blob& b = r.blobs[static_cast<size_t>(L[x])];
      ++b.area;
      if (F != nullptr && F[x]) ++b.faint;
      b.minx = std::min(b.minx, x);
      b.maxx = std::max(b.maxx, x);
      b.miny = std::min(b.miny, y);
      b.maxy = std::max(b.maxy, y);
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
    if (b.area == 0) continue;
    if (b.area < o.min_component_px) {
      // Far paint is a few pixels: it may still join a lane line it lies on (attach_far_paint).
      if (o.classify_markings && o.attach_far_paint) {
        shapeOf(b);
        b.small = true;
      }
      continue;
    }
    shapeOf(b);
    if (o.min_edge_support > 0 && b.boundary > 0 &&
        static_cast<double>(b.outlined) < o.min_edge_support * static_cast<double>(b.boundary))
      continue;
    if (o.classify_markings) {  // the shape is judged by classifyBlobs, relative to the row's scale
      b.keep = true;
      continue;
    }
    if (o.max_marker_width > 0 && b.width > o.max_marker_width * w) continue;
    if (o.min_elongation > 0 && b.length < o.min_elongation * b.width) continue;
    if (b.from_vertical_deg > o.max_lane_angle_deg) continue;
    b.keep = true;
  }
  return r;
}

// One row of one blob: its extent and the sum of its x (for the row centre). Rows in image coordinates.
struct Run {
  int y = 0, minx = 0, maxx = 0, cnt = 0;
  double sum = 0;
};

// The rows of each kept (or small) blob, top down. Indexed like blobs.
std::vector<std::vector<Run>> rowRuns(const Blobs& b, int y0) {
  const size_t n = b.blobs.size();
  std::vector<std::vector<Run>> runs(n);
  std::vector<Run> cur(n);
  std::vector<int> touched;
  for (int y = 0; y < b.labels.rows; ++y) {
    const int* L = b.labels.ptr<int>(y);
    for (int x = 0; x < b.labels.cols; ++x) {
      const auto l = static_cast<size_t>(L[x]);
      if (l == 0 || !(b.blobs[l].keep || b.blobs[l].small)) continue;
      Run& r = cur[l];
      if (r.cnt == 0) {
        touched.push_back(L[x]);
        r.minx = x;
      }
      r.maxx = x;
      r.sum += x;
      ++r.cnt;
    }
    for (int t : touched) {
      const auto l = static_cast<size_t>(t);
      cur[l].y = y0 + y;
      runs[l].push_back(cur[l]);
      cur[l] = Run{};
    }
    touched.clear();
  }
  return runs;
}

// The centre of each row of each lane piece: the data the lane polynomials are fitted to. Indexed like blobs.
std::vector<std::vector<cv::Point3d>> rowCentres(const Blobs& b, const std::vector<std::vector<Run>>& runs) {
  std::vector<std::vector<cv::Point3d>> rows(b.blobs.size());
  for (size_t l = 1; l < b.blobs.size(); ++l) {
    if (!b.blobs[l].keep || b.blobs[l].cls != MarkingClass::kNone) continue;
    for (const Run& r : runs[l]) rows[l].emplace_back(r.sum / r.cnt, r.y, r.cnt);
  }
  return rows;
}

// A marking made of one blob or of several side by side (crosswalk bars, letters).
struct MarkingGroup {
  MarkingClass cls = MarkingClass::kOther;
  std::vector<int> labels;
};

// classify_markings: which kept blobs are not lane paint. A transverse line (its axis does not run towards
// the horizon in view) is a stop line; wide blobs side by side are a crosswalk (solid bars) or a word
// (letters); a single piece whose head is much wider than its shaft is an arrow. The rest stay lane pieces
// (cls kNone) for the lane grouping. Sizes are judged in line widths at the blob's row.
// max_ragged: the marking_max_ragged in force (0 on a day frame).
std::vector<MarkingGroup> classifyBlobs(Blobs& b, const std::vector<std::vector<Run>>& runs,
                                        const RowScale& rs, int y0, int w, const LaneDetectorOptions& o,
                                        double max_ragged) {
  std::vector<MarkingGroup> groups;
  const size_t n = b.blobs.size();
  std::vector<double> fill(n, 1.0), scale(n, 1.0);
  std::vector<int> wide;  // white blobs wider than a lane line: bars, letters
  for (size_t l = 1; l < n; ++l) {
    Blob& bl = b.blobs[l];
    if (!bl.keep || runs[l].empty()) continue;
    const double cx = bl.sx / bl.area, cy = y0 + bl.sy / bl.area;
    scale[l] = std::max(1.0, o.line_width * w * rs.at(cy));
    long span = 0;
    std::vector<int> widths;
    for (const Run& r : runs[l]) {
      span += r.maxx - r.minx + 1;
      widths.push_back(r.maxx - r.minx + 1);
    }
    fill[l] = static_cast<double>(bl.area) / static_cast<double>(std::max(1L, span));
    const double elong = bl.length / std::max(1.0, bl.width);
    // Where the main axis meets the horizon row: near the image for lines along the road.
    const double x_h = cx + (rs.y_h - cy) * bl.dxdy;
    const bool longitudinal = std::abs(bl.dxdy) < 1e8 && std::abs(x_h - 0.5 * w) <= 1.0 * w;
    const double nw = bl.width / scale[l];
    // A stop line is thin across (0.3-0.6 m seen at a grazing angle); a car or a kerb in the sun is not.
    const double nlen = bl.length / scale[l];
    // Paint found mostly by the strong-contrast tier is a far, thin lane piece or nothing: a car's bumper
    // would pass for a stop line.
    if (bl.faint > 0) {
      if (elong < o.min_elongation || !longitudinal || bl.from_vertical_deg > o.max_lane_angle_deg ||
          nw > o.max_line_width_ratio) {
        bl.keep = false;
        bl.small = true;
      }
      continue;
    }
    // Stop lines and arrows are straight-edged: a ragged blob of their shape is snow or slush.
    const double ragged =
        static_cast<double>(bl.boundary) / std::max(1.0, 2.0 * (bl.length + bl.width) - 4.0);
    const bool too_ragged = max_ragged > 0 && ragged > max_ragged;
    // Stop lines are white (a yellow transverse line is the centre line of a crossing street), and judged
    // away from the horizon, where a sign or a car looks as flat as paint.
    if (elong >= 3 && !longitudinal && nw <= 3.0 && nlen >= 8 && bl.yellow * 2 < bl.area &&
        rs.at(cy) >= 0.08) {
      if (too_ragged) {
        bl.keep = false;
        continue;
      }
      bl.cls = MarkingClass::kStopLine;
      groups.push_back({MarkingClass::kStopLine, {static_cast<int>(l)}});
      continue;
    }
    // Arrow: a long piece whose widest rows are far wider than its typical row.
    if (nw <= o.max_line_width_ratio && elong >= 2 && widths.size() >= 6 && nw >= 1.2 && nlen >= 6) {
      std::vector<int> sw = widths;
      std::nth_element(sw.begin(), sw.begin() + static_cast<long>(sw.size() / 2), sw.end());
      const double med = sw[sw.size() / 2];
      const double mx = *std::max_element(widths.begin(), widths.end());
      // Seen from close by, the head (far) and the shaft (near) differ in scale: their widths are compared
      // at one scale, the head's widest row against the shaft's narrow quarter of rows (white arrows only).
      std::vector<double> wn;
      for (const Run& r : runs[l]) wn.push_back((r.maxx - r.minx + 1) / std::max(0.05, rs.at(r.y)));
      std::sort(wn.begin(), wn.end());
      const bool head = bl.yellow * 2 < bl.area && wn.back() >= 2.5 * wn[wn.size() / 4];
      if ((mx >= 2.2 * med || head) && mx >= 3 * scale[l]) {
        if (too_ragged) {
          bl.keep = false;
          continue;
        }
        bl.cls = MarkingClass::kArrow;
        groups.push_back({MarkingClass::kArrow, {static_cast<int>(l)}});
        continue;
      }
    }
    // Wide: across its axis, or along its rows (bars seen obliquely are thin across their axis).
    const double nrw = static_cast<double>(bl.area) / static_cast<double>(runs[l].size()) / scale[l];
    // Next to the horizon a sign or a car looks as flat as paint: bars and letters are looked for below.
    if (bl.yellow * 2 < bl.area && (nw >= 1.5 || nrw >= 2.5) && rs.at(cy) >= 0.08)
      wide.push_back(static_cast<int>(l));
    if (nw > o.max_line_width_ratio) {
      bl.cls = MarkingClass::kOther;  // a group below, or a marking alone
    } else if (elong < o.min_elongation || !longitudinal || bl.from_vertical_deg > o.max_lane_angle_deg) {
      // Not a lane piece on its own (a far dot, a speck): it may only join a lane line found without it.
      bl.keep = false;
      bl.small = true;
    }
  }
  // Wide white blobs side by side on the same rows: crosswalk bars or letters.
  std::vector<int> parent(n);
  for (size_t i = 0; i < n; ++i) parent[i] = static_cast<int>(i);
  auto find = [&](int x) {
    while (parent[static_cast<size_t>(x)] != x)
      x = parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    return x;
  };
  for (size_t i = 0; i < wide.size(); ++i)
    for (size_t j = i + 1; j < wide.size(); ++j) {
      const Blob& a = b.blobs[static_cast<size_t>(wide[i])];
      const Blob& c = b.blobs[static_cast<size_t>(wide[j])];
      const int ov = std::min(a.maxy, c.maxy) - std::max(a.miny, c.miny) + 1;
      const int hmin = std::min(a.maxy - a.miny, c.maxy - c.miny) + 1;
      if (ov < hmin / 2) continue;
      const int gap = std::max(a.minx, c.minx) - std::min(a.maxx, c.maxx) - 1;
      const double s = 0.5 * (scale[static_cast<size_t>(wide[i])] + scale[static_cast<size_t>(wide[j])]);
      const double bw = 0.5 * (a.maxx - a.minx + c.maxx - c.minx + 2);
      if (gap > 8 * s || gap > 2.5 * bw) continue;
      parent[static_cast<size_t>(find(wide[i]))] = find(wide[j]);
    }
  std::vector<std::vector<int>> members(n);
  for (int l : wide) members[static_cast<size_t>(find(l))].push_back(l);
  for (auto& m : members) {
    if (m.empty()) continue;
    double f = 0;
    long area = 0;
    for (int l : m) {
      f += fill[static_cast<size_t>(l)] * b.blobs[static_cast<size_t>(l)].area;
      area += b.blobs[static_cast<size_t>(l)].area;
    }
    f /= static_cast<double>(std::max(1L, area));
    MarkingClass c = MarkingClass::kNone;
    if (static_cast<int>(m.size()) >= o.min_crosswalk_bars)
      c = f >= 0.75 ? MarkingClass::kCrosswalk : MarkingClass::kWord;
    else if (m.size() >= 2 && f < 0.75)
      c = MarkingClass::kWord;
    if (c == MarkingClass::kNone) continue;
    for (int l : m) b.blobs[static_cast<size_t>(l)].cls = c;
    groups.push_back({c, m});
  }
  // Single blobs too wide for a lane line and in no group are not paint: cars, bright concrete, kerbs.
  for (size_t l = 1; l < n; ++l) {
    Blob& bl = b.blobs[l];
    if (bl.keep && bl.cls == MarkingClass::kOther) {
      bl.keep = false;
      bl.cls = MarkingClass::kNone;
    }
  }
  for (const auto& g : groups)
    for (int l : g.labels) b.blobs[static_cast<size_t>(l)].cls = g.cls;
  return groups;
}

void absorb(const Fitter& f, Track& into, const Track& from) {
  into.pts.insert(into.pts.end(), from.pts.begin(), from.pts.end());
  into.labels.insert(into.labels.end(), from.labels.begin(), from.labels.end());
  into.area += from.area;
  into.yellow += from.yellow;
  f.fit(into);
}

// The image row where the long lines' tangents at their far ends meet (the median over pairs of lines in
// clearly different directions): the horizon of the road plane, also on a curve. NaN without two such lines.
double horizonOf(const Fitter& f, const std::vector<Track>& tracks, double min_span) {
  std::vector<double> ys;
  for (size_t i = 0; i < tracks.size(); ++i)
    for (size_t j = i + 1; j < tracks.size(); ++j) {
      const Track &a = tracks[i], &b = tracks[j];
      if (a.ymax - a.ymin + 1 < min_span || b.ymax - b.ymin + 1 < min_span) continue;
      const double sa = f.slope(a, a.ymin), sb = f.slope(b, b.ymin);
      if (std::abs(std::atan(sa) - std::atan(sb)) < 0.2) continue;
      const double xa = f.x(a, a.ymin), xb = f.x(b, b.ymin);
      ys.push_back((xb - xa + sa * a.ymin - sb * b.ymin) / (sa - sb));
    }
  if (ys.empty()) return std::nan("");
  std::nth_element(ys.begin(), ys.begin() + static_cast<long>(ys.size() / 2), ys.end());
  return ys[ys.size() / 2];
}

// Greedy grouping: the blobs covering the most rows seed lanes; every other blob joins the lane it lies on
// (or seeds a new one); then lanes that meet are merged, and weak ones dropped.
std::vector<Track> groupLanes(const Fitter& f, const Blobs& b,
                              const std::vector<std::vector<cv::Point3d>>& rows, int roi_h, double image_area,
                              const LaneDetectorOptions& o,
                              const std::vector<std::vector<cv::Point3d>>* small, const RowScale& rs,
                              double* horizon) {
  const double y_h = rs.y_h;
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
  if (small != nullptr) {
    // Far dashes are dots near the horizon: each joins the line it lies on, so a dashed line reaches as
    // far as its paint does.
    std::vector<double> tw(tracks.size());
    for (size_t t = 0; t < tracks.size(); ++t) tw[t] = trackWidth(tracks[t], rs);
    for (size_t l = 1; l < small->size(); ++l) {
      const auto& pts = (*small)[l];
      if (pts.empty()) continue;
      double best = 1.0;
      int best_t = -1;
      for (size_t t = 0; t < tracks.size(); ++t) {
        // Only lines long enough on their own are extended: dots alone would make lines out of texture.
        if (tracks[t].ymax - tracks[t].ymin + 1 < o.min_lane_span * roi_h) continue;
        const double c = onLineCost(f, tracks[t], tw[t], pts, rs);
        if (c <= best) {
          best = c;
          best_t = static_cast<int>(t);
        }
      }
      if (best_t < 0) continue;
      Track& t = tracks[static_cast<size_t>(best_t)];
      t.pts.insert(t.pts.end(), pts.begin(), pts.end());
      t.labels.push_back(static_cast<int>(l));
      for (const auto& p : pts) t.area += static_cast<long>(p.z);
      t.yellow += b.blobs[l].yellow;
    }
    for (Track& t : tracks) f.fit(t);
  }
  auto long_enough = [&](const Track& t) { return t.ymax - t.ymin + 1 >= o.min_lane_span * roi_h; };
  // A short line (one dash of a dashed line, the rest too far or hidden) is a lane line when it runs towards
  // the point on the horizon where the long lines meet (classify_markings: the markings that also do,
  // crosswalk bars and arrows, are already told apart).
  // Where the long lines' tangents at row y meet the horizon: parallel lines on the road share it at any
  // one distance, also on a curve (NaN without two long lines to show it).
  std::vector<const Track*> longs;
  for (const Track& t : tracks)
    if (long_enough(t)) longs.push_back(&t);
  auto vpAt = [&](double y) {
    if (longs.size() < 2) return std::nan("");
    std::vector<double> v;
    for (const Track* t : longs) v.push_back(f.x(*t, y) + (y_h - y) * f.slope(*t, y));
    std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  std::vector<char> drop(tracks.size(), 0);
  for (size_t i = 0; i < tracks.size(); ++i) {
    const Track& t = tracks[i];
    if (static_cast<double>(t.area) < o.min_lane_area * image_area) {
      drop[i] = 1;
    } else if (!long_enough(t)) {
      // ... and reaches well below the horizon (signs and poles stand next to it).
      if (small == nullptr || !o.short_lines || t.pts.size() < 8) {
        drop[i] = 1;
      } else if (longs.size() < 2) {
        // No long lines to show the vanishing point (beyond an intersection, whose box carries no paint,
        // only the far lines are seen): a short line along the road reaches below the horizon and runs
        // towards the point of it straight ahead.
        const double yc = 0.5 * (t.ymin + t.ymax);
        const double xh = f.x(t, yc) + (y_h - yc) * f.slope(t, yc);
        drop[i] =
            t.ymax < y_h + 0.05 * (f.bottom() - y_h) || !(std::abs(xh - 0.5 * f.width()) <= 0.1 * f.width());
        // Its paint ends where the intersection box begins: it is drawn only where it is.
        tracks[i].alone = true;
      } else if (t.ymax < y_h + 0.15 * (f.bottom() - y_h)) {
        drop[i] = 1;
      } else {
        const double yc = 0.5 * (t.ymin + t.ymax);
        const double vp = vpAt(yc);
        const double xh = f.x(t, yc) + (y_h - yc) * f.slope(t, yc);
        drop[i] = !(std::abs(xh - vp) <= 0.05 * f.width());
      }
    }
  }
  for (size_t i = tracks.size(); i-- > 0;)
    if (drop[i]) tracks.erase(tracks.begin() + static_cast<long>(i));
  if (small != nullptr && horizon != nullptr) {
    // The horizon where the long lines meet: paint lies below it, so a line whose paint all lies next to
    // it (signs, vegetation, cars far ahead) is not a lane line.
    *horizon = horizonOf(f, tracks, o.min_lane_span * roi_h);
    // Only a horizon near the expected one is believed (a pitch of a few degrees): lines meeting far from
    // it are not the road's.
    if (!(std::abs(*horizon - y_h) <= 0.3 * roi_h)) *horizon = std::nan("");
    if (!std::isnan(*horizon)) {
      const double yh = *horizon;
      for (size_t i = tracks.size(); i-- > 0;)
        if (tracks[i].ymax < yh + 0.1 * (f.bottom() - yh))
          tracks.erase(tracks.begin() + static_cast<long>(i));
    }
  }
  std::stable_sort(tracks.begin(), tracks.end(),
                   [](const Track& a, const Track& c) { return a.area > c.area; });
  if (tracks.size() > static_cast<size_t>(o.max_lanes)) tracks.resize(static_cast<size_t>(o.max_lanes));
  return tracks;
}

// The road's edges for far_chains. A line's lateral place on the road is the dx/dy of its ray from the
// vanishing point (its lateral offset on the ground in camera heights). A single solid line that is the
// outermost long line on its side is an edge of the road: no lane line lies beyond it (there lie a
// barrier's top edge, rails, the other carriageway, all parallel to the road, so that they run to the
// vanishing point too). A double line (a centre line: two tracks side by side, or one blob about twice as
// wide as the other lines) is not an edge: the lanes of the other direction lie beyond it.
struct RoadEdges {
  double k_lo = 1e18, k_hi = -1e18;       // lateral places of the outermost long lines (left, right)
  bool edge_lo = false, edge_hi = false;  // that line is an edge of the road
  double lane_k = 0;                      // one lane's width in the same units (0: unknown)
  bool beyond(double k) const {
    return lane_k > 0 && ((edge_lo && k < k_lo - 0.2 * lane_k) || (edge_hi && k > k_hi + 0.2 * lane_k));
  }
};

RoadEdges roadEdges(const Fitter& f, const std::vector<Track>& tracks, double xv, double yh,
                    const RowScale& rs, int roi_h, const LaneDetectorOptions& o) {
  struct Line {
    double k, width;
    bool solid;
  };
  std::vector<Line> lines;
  std::vector<double> any_k;  // every line's place, short ones too (the partner of a double line)
  for (const Track& t : tracks) {
    if (t.ymax < yh + 4) continue;
    const double k = (f.x(t, t.ymax) - xv) / (t.ymax - yh);
    any_k.push_back(k);
    const double span = t.ymax - t.ymin + 1;
    if (t.alone || span < o.min_lane_span * roi_h) continue;
    // A single yellow line is an edge too, solid or broken (worn, or its far paint faint): yellow lies left
    // of the traffic, at the carriageway's edge or as the centre line, which is double where lanes lie beyond
    // it.
    const bool yellow = t.yellow * 2 > t.area;
    lines.push_back({k, trackWidth(t, rs),
                     yellow || static_cast<double>(rowsWithPaint(t)) >= o.dashed_max_coverage * span});
  }
  RoadEdges e;
  if (lines.empty()) return e;
  double k_left = -1e18, k_right = 1e18;
  size_t lo = 0, hi = 0;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].k < lines[lo].k) lo = i;
    if (lines[i].k > lines[hi].k) hi = i;
    if (lines[i].k < 0) k_left = std::max(k_left, lines[i].k);
    if (lines[i].k >= 0) k_right = std::min(k_right, lines[i].k);
  }
  e.k_lo = lines[lo].k;
  e.k_hi = lines[hi].k;
  // One lane: the ego lane, or twice the nearest line's offset when less (the camera is about central in
  // its lane, and one of the ego lane's lines may be missing).
  e.lane_k = 2 * std::min(std::abs(e.k_lo), std::abs(e.k_hi));
  if (k_left > -1e17 && k_right < 1e17) e.lane_k = std::min(e.lane_k, k_right - k_left);
  auto edge = [&](size_t i) {
    if (!lines[i].solid) return false;
    int near = 0;  // lines within a quarter lane of it: itself, and the partner of a double line
    for (double k : any_k) near += std::abs(k - lines[i].k) < 0.25 * e.lane_k ? 1 : 0;
    if (near > 1) return false;
    std::vector<double> others;
    for (size_t j = 0; j < lines.size(); ++j)
      if (j != i) others.push_back(lines[j].width);
    double ref = 2.0 * o.line_width * f.width();  // without other lines: twice a lane line's width
    if (!others.empty()) {
      std::nth_element(others.begin(), others.begin() + static_cast<long>(others.size() / 2), others.end());
      ref = 1.6 * others[others.size() / 2];
    }
    return lines[i].width < ref;  // wider: both lines of a double line in one blob
  };
  e.edge_lo = e.k_lo < 0 && edge(lo);  // an edge on the left lies left of the camera
  e.edge_hi = e.k_hi > 0 && edge(hi);
  return e;
}

// far_chains: lane lines made of dots only. Paint blobs on no lane line and in no marking, each no wider than
// a lane line at its row, that lie on one straight line through the vanishing point of the lines found
// (their far-end tangents at the horizon; straight ahead without any) become a lane line of their own,
// drawn where its dots are. Each dot seeds a ray from the vanishing point; the dots near the ray are refitted
// to a free line twice (the vanishing point is known to a few pixels only) and the line is kept when it
// still runs to it. The best-supported line is taken first, its dots removed, and so on.
void farChains(const Fitter& f, Blobs& blobs, const std::vector<std::vector<Run>>& runs,
               std::vector<Track>& tracks, double horizon, const RowScale& rs, int y0, int roi_h,
               const LaneDetectorOptions& o) {
  const double w = f.width();
  const double yh = std::isnan(horizon) ? rs.y_h : horizon;
  std::vector<double> xs;
  for (const Track& t : tracks)
    if (!t.alone && t.ymax - t.ymin + 1 >= o.min_lane_span * roi_h)
      xs.push_back(f.x(t, t.ymin) + (yh - t.ymin) * f.slope(t, t.ymin));
  double xv = 0.5 * w;
  if (!xs.empty()) {
    std::nth_element(xs.begin(), xs.begin() + static_cast<long>(xs.size() / 2), xs.end());
    xv = xs[xs.size() / 2];
  }
  const double vp_tol = (xs.empty() ? 0.1 : 0.05) * w;
  // (no edges when the rule is off: beyond() is then false everywhere)
  const RoadEdges edges = o.far_chain_solid_edges ? roadEdges(f, tracks, xv, yh, rs, roi_h, o) : RoadEdges{};
  struct Dot {
    int label;
    double x, y, lw;  // centre (image pixels), lane-line paint width at its row
    double area;
  };
  std::vector<Dot> dots;
  for (size_t l = 1; l < blobs.blobs.size(); ++l) {
    const Blob& b = blobs.blobs[l];
    if (b.cls != MarkingClass::kNone || !(b.small || b.keep) || runs[l].empty() || b.area == 0) continue;
    const double cy = y0 + b.sy / static_cast<double>(b.area), cx = b.sx / static_cast<double>(b.area);
    if (cy < yh + 2) continue;  // paint lies below the horizon
    const double lw = o.line_width * w * rs.at(cy);
    if (b.width > 2 * lw + 2) continue;
    dots.push_back({static_cast<int>(l), cx, cy, lw, static_cast<double>(b.area)});
  }
  // Bounds the work on frames full of speckle (the search is quadratic in the dots).
  if (dots.size() > 400) return;
  std::vector<char> used(dots.size(), 0);
  // Distance of a dot from the line through p with unit direction d; the dot's tolerance.
  auto dist = [](const Dot& q, const cv::Point2d& p, const cv::Point2d& d) {
    return std::abs((q.x - p.x) * d.y - (q.y - p.y) * d.x);
  };
  auto tol = [](const Dot& q) { return 1.0 + 0.5 * q.lw; };
  struct Line {
    std::vector<size_t> members;
    double score = 0;
  };
  auto lineFrom = [&](size_t seed) {
    Line best;
    cv::Point2d p(xv, yh), d(dots[seed].x - xv, dots[seed].y - yh);
    const double n0 = std::hypot(d.x, d.y);
    if (n0 < 1) return best;
    d *= 1.0 / n0;
    for (int iter = 0; iter < 3; ++iter) {
      std::vector<size_t> m;
      for (size_t j = 0; j < dots.size(); ++j)
        if (!used[j] && dist(dots[j], p, d) <= (iter == 0 ? 3.0 : 1.0) * tol(dots[j])) m.push_back(j);
      if (m.size() < 2) return Line{};
      // Weighted total least squares: the line through the dots' centroid along their main axis.
      double sw = 0, mx = 0, my = 0;
      for (size_t j : m) sw += dots[j].area, mx += dots[j].area * dots[j].x, my += dots[j].area * dots[j].y;
      mx /= sw, my /= sw;
      double cxx = 0, cyy = 0, cxy = 0;
      for (size_t j : m) {
        const double dx = dots[j].x - mx, dy = dots[j].y - my;
        cxx += dots[j].area * dx * dx, cyy += dots[j].area * dy * dy, cxy += dots[j].area * dx * dy;
      }
      const double th = 0.5 * std::atan2(2 * cxy, cxx - cyy);
      p = {mx, my};
      d = {std::cos(th), std::sin(th)};
      best.members = m;
    }
    // Only the dots on the final line, all of whose paint lies on it (not a stop line it crosses, not a
    // number plate or a wheel it passes): a ground line of horizontal width lw at its row is lw * |d.y|
    // thick across a line of direction d (thin for a line far to the side, which is almost horizontal in the
    // image), plus 1.75 px for the paint's blurred boundary and the pixel grid.
    std::vector<size_t> m;
    for (size_t j : best.members) {
      if (!(dist(dots[j], p, d) <= tol(dots[j]))) continue;
      const double thick = 1.75 + 0.5 * dots[j].lw * std::abs(d.y);
      bool on = true;
      for (const Run& r : runs[static_cast<size_t>(dots[j].label)]) {
        const Dot a{0, static_cast<double>(r.minx), static_cast<double>(r.y), 0, 0};
        const Dot c{0, static_cast<double>(r.maxx), static_cast<double>(r.y), 0, 0};
        on = on && dist(a, p, d) <= thick && dist(c, p, d) <= thick;
      }
      if (on) m.push_back(j);
    }
    best.members = m;
    if (static_cast<int>(m.size()) < o.far_chain_min_dots) return Line{};
    // It runs to the vanishing point, and along the road (not across it: a stop line, a crossing street).
    if (std::abs(d.y) < 1e-3 || !(dist(Dot{0, xv, yh, 0, 0}, p, d) <= vp_tol)) return Line{};
    if (std::atan2(std::abs(d.x), std::abs(d.y)) * 180.0 / kPi > 85.0) return Line{};
    if (edges.beyond(d.x / d.y)) return Line{};
    // Paint covers a share of the line it makes (dashes 3 m in 12 m, a far line's steps almost all of
    // it); dots strewn by chance along a ray are far apart.
    double lo = 1e18, hi = -1e18, covered = 0, faint_area = 0;
    int dashes = 0;  // dots that are dashes: long along the line (a speck of gravel or grass is not)
    for (size_t j : m) {
      double a = 1e18, c = -1e18;
      for (const Run& r : runs[static_cast<size_t>(dots[j].label)])
        for (const int x : {r.minx, r.maxx}) {
          const double s = (x - p.x) * d.x + (r.y - p.y) * d.y;
          a = std::min(a, s), c = std::max(c, s);
        }
      lo = std::min(lo, a), hi = std::max(hi, c);
      covered += c - a + 1;
      best.score += dots[j].area;
      const Blob& bl = blobs.blobs[static_cast<size_t>(dots[j].label)];
      if (bl.faint > 0) faint_area += dots[j].area;
      if (c - a + 1 >= o.faint_chain_dash_lw * dots[j].lw) ++dashes;
    }
    if (hi - lo < 0.03 * w || covered < 0.15 * (hi - lo + 1)) return Line{};
    // A chain mostly of faint paint (white_strong_lo) holds at least two dashes: faint specks strewn along a
    // verge or a shoulder's edge line up to the vanishing point too.
    if (faint_area * 2 > best.score && dashes < 2) return Line{};
    return best;
  };
  while (tracks.size() < static_cast<size_t>(o.max_lanes)) {
    Line best;
    for (size_t i = 0; i < dots.size(); ++i) {
      if (used[i]) continue;
      Line l = lineFrom(i);
      if (l.score > best.score) best = std::move(l);
    }
    if (best.members.empty()) break;
    Track t;
    for (size_t j : best.members) {
      used[j] = 1;
      const auto l = static_cast<size_t>(dots[j].label);
      for (const Run& r : runs[l]) t.pts.emplace_back(r.sum / r.cnt, r.y, r.cnt);
      t.labels.push_back(dots[j].label);
      t.area += blobs.blobs[l].area;
      t.yellow += blobs.blobs[l].yellow;
      blobs.blobs[l].cls = MarkingClass::kLaneLine;
    }
    t.alone = true;
    f.fit(t);
    tracks.push_back(std::move(t));
  }
}

}  // namespace

const char* markingClassName(MarkingClass c) {
  switch (c) {
    case MarkingClass::kNone:
      return "none";
    case MarkingClass::kLaneLine:
      return "lane_line";
    case MarkingClass::kStopLine:
      return "stop_line";
    case MarkingClass::kCrosswalk:
      return "crosswalk";
    case MarkingClass::kArrow:
      return "arrow";
    case MarkingClass::kWord:
      return "word";
    case MarkingClass::kOther:
      return "other";
  }
  return "other";
}

std::string LaneDetectorOptions::check() const {
  if (!(roi_top_fraction >= 0 && roi_top_fraction < 1))
    return "roi_top_fraction must be in [0, 1), got " + formatNumber(roi_top_fraction);
  if (!(roi_bottom_fraction > roi_top_fraction && roi_bottom_fraction <= 1))
    return "roi_bottom_fraction must be in (roi_top_fraction, 1], got " + formatNumber(roi_bottom_fraction);
  if (!(dark_mean >= 0 && dark_mean < 255))
    return "dark_mean must be in [0, 255) (0 = off), got " + formatNumber(dark_mean);
  if (!(dark_target_mean > 0 && dark_target_mean < 255))
    return "dark_target_mean must be in (0, 255), got " + formatNumber(dark_target_mean);
  if (!validBounds(white_lo, white_hi)) return "white_lo/white_hi must be 0..255 with white_lo <= white_hi";
  if (!validBounds(yellow_lo, yellow_hi))
    return "yellow_lo/yellow_hi must be 0..255 with yellow_lo <= yellow_hi";
  if (blur_ksize < 1 || blur_ksize % 2 == 0 || blur_ksize > 31)
    return "blur_ksize must be odd and in 1..31, got " + std::to_string(blur_ksize);
  if (!(blur_sigma >= 0)) return "blur_sigma must be >= 0, got " + formatNumber(blur_sigma);
  if (!(canny_low >= 0)) return "canny_low must be >= 0, got " + formatNumber(canny_low);
  if (!(canny_high >= canny_low)) return "canny_high must be >= canny_low, got " + formatNumber(canny_high);
  if (canny_input != "mask" && canny_input != "gray")
    return "canny_input must be \"mask\" or \"gray\", got \"" + canny_input + "\"";
  if (!(yellow_min_chroma >= 0 && yellow_min_chroma < 1))
    return "yellow_min_chroma must be in [0, 1), got " + formatNumber(yellow_min_chroma);
  if (!(tophat_width >= 0 && tophat_width <= 0.5))
    return "tophat_width must be in [0, 0.5] (0 = off), got " + formatNumber(tophat_width);
  if (tophat_min_px < 1 || tophat_min_px > 255)
    return "tophat_min_px must be in 1..255, got " + std::to_string(tophat_min_px);
  if (!(horizon_fraction >= 0 && horizon_fraction < 1))
    return "horizon_fraction must be in [0, 1), got " + formatNumber(horizon_fraction);
  if (!(line_width > 0 && line_width <= 0.5))
    return "line_width must be in (0, 0.5], got " + formatNumber(line_width);
  if (!(max_line_width_ratio >= 1))
    return "max_line_width_ratio must be >= 1, got " + formatNumber(max_line_width_ratio);
  if (!(marking_max_ragged == 0 || (marking_max_ragged >= 0.5 && marking_max_ragged <= 10)))
    return "marking_max_ragged must be 0 (off) or in [0.5, 10], got " + formatNumber(marking_max_ragged);
  if (min_crosswalk_bars < 2)
    return "min_crosswalk_bars must be >= 2, got " + std::to_string(min_crosswalk_bars);
  if (far_chain_min_dots < 3)
    return "far_chain_min_dots must be >= 3, got " + std::to_string(far_chain_min_dots);
  if (!(dashed_max_coverage >= 0 && dashed_max_coverage <= 1))
    return "dashed_max_coverage must be in [0, 1], got " + formatNumber(dashed_max_coverage);
  if (!(white_strong_lo >= 0 && white_strong_lo <= 255))
    return "white_strong_lo must be in [0, 255] (0 = off), got " + std::to_string(white_strong_lo);
  if (!(strong_contrast > 0 && strong_contrast <= 255))
    return "strong_contrast must be in (0, 255], got " + formatNumber(strong_contrast);
  if (!(strong_window_lines >= 1 && strong_window_lines <= 20))
    return "strong_window_lines must be in [1, 20], got " + formatNumber(strong_window_lines);
  if (!(strong_max_warmth >= 0 && strong_max_warmth <= 255))
    return "strong_max_warmth must be in [0, 255], got " + formatNumber(strong_max_warmth);
  if (!(faint_chain_dash_lw >= 0 && faint_chain_dash_lw <= 20))
    return "faint_chain_dash_lw must be in [0, 20], got " + formatNumber(faint_chain_dash_lw);
  if (!(min_contrast >= 0 && min_contrast <= 255))
    return "min_contrast must be in [0, 255], got " + formatNumber(min_contrast);
  if (support_radius_px < 0 || support_radius_px > 20)
    return "support_radius_px must be in 0..20, got " + std::to_string(support_radius_px);
  if (!(min_edge_support >= 0 && min_edge_support <= 1))
    return "min_edge_support must be in [0, 1], got " + formatNumber(min_edge_support);
  if (min_component_px < 0) return "min_component_px must be >= 0, got " + std::to_string(min_component_px);
  if (!(max_marker_width >= 0 && max_marker_width <= 1))
    return "max_marker_width must be in [0, 1] (0 = no limit), got " + formatNumber(max_marker_width);
  if (!(min_elongation >= 0)) return "min_elongation must be >= 0, got " + formatNumber(min_elongation);
  if (!(max_lane_angle_deg >= 0 && max_lane_angle_deg <= 90))
    return "max_lane_angle_deg must be in [0, 90], got " + formatNumber(max_lane_angle_deg);
  if (!(join_tolerance > 0 && join_tolerance <= 1))
    return "join_tolerance must be in (0, 1], got " + formatNumber(join_tolerance);
  if (!(join_angle_deg >= 0 && join_angle_deg <= 90))
    return "join_angle_deg must be in [0, 90], got " + formatNumber(join_angle_deg);
  if (poly_degree < 1 || poly_degree > 2)
    return "poly_degree must be 1 or 2, got " + std::to_string(poly_degree);
  if (!(min_lane_span >= 0 && min_lane_span <= 1))
    return "min_lane_span must be in [0, 1], got " + formatNumber(min_lane_span);
  if (!(min_lane_area >= 0 && min_lane_area <= 1))
    return "min_lane_area must be in [0, 1], got " + formatNumber(min_lane_area);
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
    cv::Mat bgr = toBgr8(bgr_in);
    if (bgr.empty()) return out;
    bool dark = false;  // scaled up as a night frame (dark_mean)
    if (opt_.dark_mean > 0) {
      // A dark frame (night, dusk, a tunnel) is brought to the exposure a camera's gain would have given:
      // scaled so that its mean grey level is dark_target_mean (the paint thresholds are absolute).
      const cv::Scalar m = cv::mean(bgr);
      const double mean = (m[0] + m[1] + m[2]) / 3.0;
      if (mean < opt_.dark_mean && mean >= 1.0) {
        dark = true;
        cv::Mat scaled;
        bgr.convertTo(scaled, -1, opt_.dark_target_mean / mean, 0.0);
        bgr = scaled;
      }
    }
    const int w = bgr.cols, h = bgr.rows;
    out.marker_mask = cv::Mat::zeros(h, w, CV_8U);
    out.edge_mask = cv::Mat::zeros(h, w, CV_8U);
    const int y0 = std::clamp(static_cast<int>(std::lround(opt_.roi_top_fraction * h)), 0, h);
    const int y1 = std::clamp(static_cast<int>(std::lround(opt_.roi_bottom_fraction * h)), y0, h);
    if (y0 >= y1) return out;
    const int rh = y1 - y0;

    const RowScale rs{opt_.horizon_fraction * h, static_cast<double>(y1 - 1)};
    const Paint paint = findPaint(bgr.rowRange(y0, y1), opt_, rs, y0);
    Blobs blobs = measureBlobs(paint, opt_);
    const std::vector<std::vector<Run>> runs = rowRuns(blobs, y0);
    std::vector<MarkingGroup> groups;
    if (opt_.classify_markings)
      groups = classifyBlobs(blobs, runs, rs, y0, w, opt_, dark ? opt_.marking_max_ragged : 0.0);
    const Fitter fitter(y0, rh, opt_.poly_degree, w);
    std::vector<Track> tracks;
    double horizon = std::nan("");  // where the lane lines meet (classify_markings), NaN when unknown
    std::vector<std::vector<cv::Point3d>> small;
    if (opt_.classify_markings && opt_.attach_far_paint) {
      small.resize(blobs.blobs.size());
      for (size_t l = 1; l < blobs.blobs.size(); ++l)
        if (blobs.blobs[l].small && blobs.blobs[l].cls == MarkingClass::kNone)
          for (const Run& r : runs[l]) small[l].emplace_back(r.sum / r.cnt, r.y, r.cnt);
    }
    if (opt_.max_lanes > 0)
      tracks = groupLanes(fitter, blobs, rowCentres(blobs, runs), rh, static_cast<double>(w) * h, opt_,
                          opt_.classify_markings ? &small : nullptr, rs, &horizon);
    for (const Track& t : tracks)
      for (int l : t.labels) blobs.blobs[static_cast<size_t>(l)].cls = MarkingClass::kLaneLine;
    if (opt_.classify_markings) {
      // A marking is paint on the road: it lies below the horizon, and is flat, so that its rows span only
      // part of its distance below the horizon (a car or a kerb stone standing on the road spans about as
      // many rows above its base as its base lies below the horizon).
      const double yh = std::isnan(horizon) ? rs.y_h : horizon;
      for (MarkingGroup& g : groups) {
        int gy0 = 1 << 30, gy1 = -1;
        for (int l : g.labels) {
          const Blob& b = blobs.blobs[static_cast<size_t>(l)];
          if (b.cls != g.cls) continue;
          gy0 = std::min(gy0, y0 + b.miny);
          gy1 = std::max(gy1, y0 + b.maxy);
        }
        if (gy1 < 0) continue;
        const double below = gy1 - yh;
        if (gy0 >= yh + 0.02 * (y1 - 1 - yh) && gy1 - gy0 <= 0.7 * below) continue;
        for (int l : g.labels)
          if (blobs.blobs[static_cast<size_t>(l)].cls == g.cls)
            blobs.blobs[static_cast<size_t>(l)].cls = MarkingClass::kNone;
        g.cls = MarkingClass::kNone;
      }
      groups.erase(std::remove_if(groups.begin(), groups.end(),
                                  [](const MarkingGroup& g) { return g.cls == MarkingClass::kNone; }),
                   groups.end());
      // Far dashes (a few pixels) and lane pieces left out of every lane join the lane they lie on.
      std::vector<double> tw(tracks.size());
      for (size_t t = 0; t < tracks.size(); ++t) tw[t] = trackWidth(tracks[t], rs);
      for (size_t l = 1; l < blobs.blobs.size(); ++l) {
        const Blob& b = blobs.blobs[l];
        const bool piece = b.keep && b.cls == MarkingClass::kNone;
        if (!(piece || (b.small && b.cls == MarkingClass::kNone)) || runs[l].empty()) continue;
        std::vector<cv::Point3d> pts;
        for (const Run& r : runs[l]) pts.emplace_back(r.sum / r.cnt, r.y, r.cnt);
        double best = 1.0;
        int best_t = -1;
        for (size_t t = 0; t < tracks.size(); ++t) {
          const double c = onLineCost(fitter, tracks[t], tw[t], pts, rs);
          if (c <= best) {
            best = c;
            best_t = static_cast<int>(t);
          }
        }
        if (best_t >= 0) {
          Track& t = tracks[static_cast<size_t>(best_t)];
          t.pts.insert(t.pts.end(), pts.begin(), pts.end());
          t.labels.push_back(static_cast<int>(l));
          t.area += b.area;
          t.yellow += b.yellow;
          blobs.blobs[l].cls = MarkingClass::kLaneLine;
        }
      }
      // No refit: a dot far beyond a short line would bend its polynomial (the paint joins the mask only).
      // Pieces on no lane line are dropped: on real frames they are texture, kerbs and parts of cars, and
      // they come and go with the view (measured: test_lanes, a detection warped by a homography).
      if (opt_.far_chains) farChains(fitter, blobs, runs, tracks, horizon, rs, y0, rh, opt_);
    }
    for (const Track& t : tracks) {
      LanePolyline pl = sample(fitter, t, w, y1, opt_);
      pl.extended = opt_.extend_to_bottom && !t.alone;
      // Dashed: paint on few of the rows the line spans (and more than one piece).
      const double span = t.ymax - t.ymin + 1;
      if (t.labels.size() >= 2 && static_cast<double>(rowsWithPaint(t)) < opt_.dashed_max_coverage * span)
        pl.style = "dashed";
      if (pl.points.size() >= 2) out.lanes.push_back(std::move(pl));
    }

    // Filled paint: the lanes' blobs (only those when mask_lanes_only) and the markings; classes beside it.
    std::vector<uchar> lut(blobs.blobs.size(), 0), cls(blobs.blobs.size(), 0);
    for (size_t i = 1; i < lut.size(); ++i) {
      const Blob& b = blobs.blobs[i];
      if (opt_.classify_markings) {
        if (b.cls != MarkingClass::kNone) cls[i] = static_cast<uchar>(b.cls);
      } else if (b.cls == MarkingClass::kLaneLine) {
        cls[i] = static_cast<uchar>(MarkingClass::kLaneLine);
      } else if (!opt_.mask_lanes_only && b.keep) {
        cls[i] = static_cast<uchar>(MarkingClass::kOther);
      }
      lut[i] = cls[i] ? 255 : 0;
    }
    out.class_mask = cv::Mat::zeros(h, w, CV_8U);
    cv::Mat roi_mask = out.marker_mask.rowRange(y0, y1), roi_cls = out.class_mask.rowRange(y0, y1);
    for (int y = 0; y < rh; ++y) {
      const int* L = blobs.labels.ptr<int>(y);
      uchar* M = roi_mask.ptr<uchar>(y);
      uchar* C = roi_cls.ptr<uchar>(y);
      for (int x = 0; x < w; ++x) {
        const auto l = static_cast<size_t>(L[x]);
        M[x] = lut[l];
        C[x] = cls[l];
      }
    }
    for (const MarkingGroup& g : groups) {
      RoadMarking m;
      m.cls = g.cls;
      std::vector<cv::Point> ends;
      long yellow = 0;
      for (int l : g.labels) {
        const Blob& b = blobs.blobs[static_cast<size_t>(l)];
        if (b.cls != g.cls) continue;  // joined a lane after all
        m.area_px += b.area;
        yellow += b.yellow;
        for (const Run& r : runs[static_cast<size_t>(l)]) {
          ends.emplace_back(r.minx, r.y);
          ends.emplace_back(r.maxx, r.y);
        }
      }
      if (ends.empty()) continue;
      m.color = 2 * yellow > m.area_px ? "yellow" : "white";
      m.box = cv::boundingRect(ends);
      cv::convexHull(ends, m.contour);
      out.markings.push_back(std::move(m));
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
