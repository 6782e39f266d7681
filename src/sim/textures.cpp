#include "sim/textures.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <string>

#include "sim/rng.h"

namespace sd::sim {

namespace {

cv::Vec3b jitter(Rng& r, cv::Vec3b c, int amp) {
  cv::Vec3b o;
  const int d = r.uniformInt(-amp, amp);
  for (int k = 0; k < 3; ++k) o[k] = cv::saturate_cast<uchar>(c[k] + d + r.uniformInt(-amp / 3, amp / 3));
  return o;
}

void fillRect(cv::Mat& m, double x0, double y0, double x1, double y1, const cv::Scalar& c, double ppm) {
  const cv::Point a(static_cast<int>(std::lround(x0 * ppm)), static_cast<int>(std::lround(y0 * ppm)));
  const cv::Point b(static_cast<int>(std::lround(x1 * ppm)) - 1, static_cast<int>(std::lround(y1 * ppm)) - 1);
  if (b.x >= a.x && b.y >= a.y) cv::rectangle(m, a, b, c, cv::FILLED);
}

cv::Scalar sc(cv::Vec3b c) { return {double(c[0]), double(c[1]), double(c[2])}; }

// Base wall material: brick courses, stone blocks, plaster or concrete panels, per pixel with per-unit
// colour.
void wall(cv::Mat& m, Rng& r, std::uint64_t seed, double ppm) {
  const int style = r.uniformInt(0, 3);
  static const cv::Vec3b bricks[] = {{50, 60, 140}, {45, 70, 120}, {60, 80, 150}, {40, 45, 95}};
  static const cv::Vec3b stones[] = {{140, 150, 160}, {120, 130, 135}, {150, 155, 165}, {105, 115, 130}};
  static const cv::Vec3b plasters[] = {
      {170, 160, 120}, {120, 140, 160}, {100, 150, 110}, {150, 120, 130}, {160, 165, 170}};
  cv::Vec3b base = style == 0   ? bricks[r.uniformInt(0, 3)]
                   : style == 1 ? stones[r.uniformInt(0, 3)]
                   : style == 2 ? plasters[r.uniformInt(0, 4)]
                                : jitter(r, cv::Vec3b(115, 118, 122), 20);
  const double unit_w = style == 0   ? 0.25
                        : style == 1 ? r.uniform(0.5, 0.9)
                        : style == 3 ? r.uniform(1.2, 2.0)
                                     : 1e9;
  const double unit_h = style == 0   ? 0.085
                        : style == 1 ? r.uniform(0.25, 0.45)
                        : style == 3 ? r.uniform(1.0, 1.6)
                                     : 1e9;
  const double joint = style == 0 ? 0.012 : style == 1 ? 0.02 : 0.03;
  const cv::Vec3b mortar =
      style == 0 ? cv::Vec3b(150, 155, 160) : cv::Vec3b(base[0] * 0.7, base[1] * 0.7, base[2] * 0.7);
  const int amp = style == 0 ? 22 : style == 1 ? 14 : 6;
  for (int y = 0; y < m.rows; ++y) {
    auto* row = m.ptr<cv::Vec3b>(y);
    const double ym = (y + 0.5) / ppm;
    const auto course = static_cast<long>(std::floor(ym / unit_h));
    const double in_y = ym - course * unit_h;
    for (int x = 0; x < m.cols; ++x) {
      const double xm = (x + 0.5) / ppm + (course % 2) * unit_w * 0.5;
      const auto unit = static_cast<long>(std::floor(xm / unit_w));
      const double in_x = xm - unit * unit_w;
      cv::Vec3b c = base;
      if (in_x < joint || in_y < joint) {
        c = mortar;
      } else {
        const std::uint64_t h =
            hashCombine(seed, static_cast<std::uint64_t>(unit), static_cast<std::uint64_t>(course));
        const int d = static_cast<int>(unitFromHash(h) * 2 * amp) - amp;
        const int grain = static_cast<int>(unitFromHash(hashCombine(h, x, y)) * 12) - 6;
        const double stain = valueNoise(seed ^ 0x5a5a, xm / 1.7, ym / 1.7) * 24 - 12;
        for (int k = 0; k < 3; ++k) c[k] = cv::saturate_cast<uchar>(base[k] + d + grain + stain);
      }
      row[x] = c;
    }
  }
}

const char* kSignWords[] = {"CAFE",  "BAKERY", "BOOKS",  "PHARMACY", "DELI",  "BAR",    "HOTEL",   "BANK",
                            "SHOES", "PIZZA",  "MARKET", "OPTICS",   "FLORA", "TAILOR", "GALLERY", "NAILS"};

}  // namespace

cv::Vec3b keepOutOfPaintRanges(cv::Vec3b c) {
  if (c[0] >= 165 && c[1] >= 165 && c[2] >= 175) {
    const double s = 160.0 / std::max({c[0], c[1], c[2]});
    for (int k = 0; k < 3; ++k) c[k] = cv::saturate_cast<uchar>(c[k] * s);
  }
  if (c[0] <= 165 && c[1] >= 135 && c[2] >= 155) c[1] = 130;
  return c;
}

FacadeTexture makeFacade(std::uint64_t seed, double width_m, double height_m, int px_per_m) {
  FacadeTexture t;
  const double ppm = px_per_m;
  t.px_per_m = ppm;
  const int W = std::max(8, static_cast<int>(std::lround(width_m * ppm)));
  const int H = std::max(8, static_cast<int>(std::lround(height_m * ppm)));
  t.bgr.create(H, W, CV_8UC3);
  t.lit = cv::Mat::zeros(H, W, CV_8U);
  Rng r(seed);
  wall(t.bgr, r, seed, ppm);

  // Rows are measured from the top; ground floor at the bottom.
  const double ground_h = r.uniform(3.8, 4.6);
  const double floor_h = r.uniform(3.0, 3.6);
  const double bay = r.uniform(2.2, 3.4);
  const int bays = std::max(1, static_cast<int>(width_m / bay));
  const double margin = (width_m - bays * bay) / 2;
  const double win_w = bay * r.uniform(0.4, 0.65), win_h = floor_h * r.uniform(0.42, 0.6);
  const cv::Vec3b frame =
      keepOutOfPaintRanges(jitter(r, r.chance(0.5) ? cv::Vec3b(150, 150, 150) : cv::Vec3b(40, 50, 60), 20));
  const cv::Vec3b ledge = keepOutOfPaintRanges(jitter(r, cv::Vec3b(130, 140, 150), 25));
  const bool arched = r.chance(0.25);
  // Floor ledges.
  for (double z = ground_h; z < height_m - 1.0; z += floor_h)
    fillRect(t.bgr, 0, height_m - z - 0.12, width_m, height_m - z + 0.05, sc(ledge), ppm);
  fillRect(t.bgr, 0, 0, width_m, 0.45, sc(ledge), ppm);  // parapet
  // Upper-floor windows.
  for (double z = ground_h; z + floor_h <= height_m - 0.3; z += floor_h) {
    for (int b = 0; b < bays; ++b) {
      if (r.chance(0.07)) continue;
      const double x0 = margin + b * bay + (bay - win_w) / 2;
      const double y0 = height_m - z - floor_h + (floor_h - win_h) * 0.55;
      fillRect(t.bgr, x0 - 0.08, y0 - 0.08, x0 + win_w + 0.08, y0 + win_h + 0.08, sc(frame), ppm);
      cv::Vec3b glass = jitter(r, cv::Vec3b(70, 55, 40), 18);
      fillRect(t.bgr, x0, y0, x0 + win_w, y0 + win_h, sc(glass), ppm);
      if (r.chance(0.45)) {  // blinds half down
        const double bh = win_h * r.uniform(0.2, 0.7);
        fillRect(t.bgr, x0, y0, x0 + win_w, y0 + bh,
                 sc(keepOutOfPaintRanges(jitter(r, cv::Vec3b(140, 150, 160), 25))), ppm);
      }
      fillRect(t.bgr, x0 + win_w / 2 - 0.03, y0, x0 + win_w / 2 + 0.03, y0 + win_h, sc(frame),
               ppm);  // mullion
      if (arched)
        cv::ellipse(t.bgr, cv::Point(static_cast<int>((x0 + win_w / 2) * ppm), static_cast<int>(y0 * ppm)),
                    cv::Size(static_cast<int>(win_w / 2 * ppm), static_cast<int>(win_w / 3 * ppm)), 0, 180,
                    360, sc(frame), std::max(1, static_cast<int>(0.1 * ppm)));
      fillRect(t.bgr, x0 - 0.15, y0 + win_h + 0.08, x0 + win_w + 0.15, y0 + win_h + 0.2, sc(ledge),
               ppm);  // sill
      if (r.chance(0.4)) fillRect(t.lit, x0, y0, x0 + win_w, y0 + win_h, cv::Scalar(255), ppm);
    }
  }
  // Ground floor: shop front, door, sign band, maybe an awning.
  const double gy = height_m - ground_h;
  const bool shop = r.chance(0.7);
  const double door_w = 1.1, door_h = 2.3;
  const double door_x =
      std::clamp(r.uniform(0.5, width_m - door_w - 0.5), 0.1, std::max(0.1, width_m - door_w - 0.1));
  if (shop) {
    const cv::Vec3b glass = jitter(r, cv::Vec3b(80, 65, 45), 15);
    for (double x = 0.6; x + 2.0 < width_m - 0.4; x += r.uniform(2.6, 4.0)) {
      if (x + 2.2 > door_x - 0.3 && x < door_x + door_w + 0.3) continue;
      const double ww = r.uniform(1.6, 2.4);
      fillRect(t.bgr, x - 0.1, height_m - 3.0 - 0.1, x + ww + 0.1, height_m - 0.45 + 0.1, sc(frame), ppm);
      fillRect(t.bgr, x, height_m - 3.0, x + ww, height_m - 0.45, sc(glass), ppm);
      fillRect(t.lit, x, height_m - 3.0, x + ww, height_m - 0.45, cv::Scalar(255), ppm);
      // Goods behind the glass: a few coloured boxes.
      for (int k = 0; k < 3; ++k) {
        const double bx = x + r.uniform(0.1, ww - 0.5), by = height_m - r.uniform(0.8, 2.4);
        fillRect(t.bgr, bx, by, bx + r.uniform(0.2, 0.5), by + r.uniform(0.2, 0.5),
                 sc(keepOutOfPaintRanges(
                     cv::Vec3b(r.uniformInt(30, 200), r.uniformInt(30, 200), r.uniformInt(30, 200)))),
                 ppm);
      }
    }
    // Sign band with a name in letters of a contrasting colour.
    const cv::Vec3b band =
        keepOutOfPaintRanges(cv::Vec3b(r.uniformInt(20, 160), r.uniformInt(20, 120), r.uniformInt(20, 160)));
    const double sy0 = gy + 0.35, sy1 = gy + 1.05;
    const double sx0 = r.uniform(0.3, std::max(0.31, width_m * 0.3));
    const double sx1 = std::min(width_m - 0.3, sx0 + r.uniform(3.0, 7.0));
    fillRect(t.bgr, sx0, sy0, sx1, sy1, sc(band), ppm);
    const std::string word = kSignWords[r.uniformInt(0, 15)];
    const double scale = (sy1 - sy0) * ppm / 34.0;
    int base = 0;
    const cv::Size ts = cv::getTextSize(word, cv::FONT_HERSHEY_DUPLEX, scale,
                                        std::max(1, static_cast<int>(scale * 2)), &base);
    const cv::Vec3b ink = keepOutOfPaintRanges(cv::Vec3b(255 - band[0], 255 - band[1], 255 - band[2]));
    cv::putText(t.bgr, word,
                cv::Point(static_cast<int>((sx0 + sx1) / 2 * ppm - ts.width / 2),
                          static_cast<int>(sy1 * ppm - 0.15 * ppm)),
                cv::FONT_HERSHEY_DUPLEX, scale, sc(ink), std::max(1, static_cast<int>(scale * 2)),
                cv::LINE_AA);
    if (r.chance(0.4)) {  // striped awning above the shop windows
      const cv::Vec3b a1 = keepOutOfPaintRanges(
          cv::Vec3b(r.uniformInt(20, 120), r.uniformInt(20, 120), r.uniformInt(80, 200)));
      const cv::Vec3b a2(150, 150, 150);
      for (double x = 0.2, k = 0; x < width_m - 0.2; x += 0.5, ++k)
        fillRect(t.bgr, x, height_m - 3.6, std::min(x + 0.5, width_m - 0.2), height_m - 3.05,
                 sc(static_cast<int>(k) % 2 ? a2 : a1), ppm);
    }
  } else {
    for (int b = 0; b < bays; ++b) {
      const double x0 = margin + b * bay + (bay - win_w) / 2;
      if (x0 + win_w > door_x - 0.3 && x0 < door_x + door_w + 0.3) continue;
      fillRect(t.bgr, x0 - 0.08, gy + 1.0 - 0.08, x0 + win_w + 0.08, gy + 1.0 + win_h + 0.08, sc(frame), ppm);
      fillRect(t.bgr, x0, gy + 1.0, x0 + win_w, gy + 1.0 + win_h, sc(jitter(r, cv::Vec3b(70, 55, 40), 18)),
               ppm);
      if (r.chance(0.3)) fillRect(t.lit, x0, gy + 1.0, x0 + win_w, gy + 1.0 + win_h, cv::Scalar(255), ppm);
    }
  }
  const cv::Vec3b door =
      keepOutOfPaintRanges(jitter(r, r.chance(0.5) ? cv::Vec3b(30, 50, 80) : cv::Vec3b(60, 40, 30), 20));
  fillRect(t.bgr, door_x - 0.12, height_m - door_h - 0.12, door_x + door_w + 0.12, height_m, sc(frame), ppm);
  fillRect(t.bgr, door_x, height_m - door_h, door_x + door_w, height_m, sc(door), ppm);
  fillRect(t.bgr, door_x + 0.2, height_m - door_h + 0.2, door_x + door_w - 0.2, height_m - door_h + 0.9,
           sc(jitter(r, cv::Vec3b(80, 70, 55), 10)), ppm);
  // House number plate beside the door.
  fillRect(t.bgr, door_x + door_w + 0.25, height_m - 2.2, door_x + door_w + 0.65, height_m - 1.9,
           cv::Scalar(40, 90, 30), ppm);

  // Scenery must not look like clear paint to the lane detector.
  t.bgr.forEach<cv::Vec3b>([](cv::Vec3b& p, const int*) { p = keepOutOfPaintRanges(p); });
  return t;
}

cv::Mat makeTree(std::uint64_t seed, double width_m, double height_m, int px_per_m) {
  const double ppm = px_per_m;
  const int W = std::max(8, static_cast<int>(std::lround(width_m * ppm)));
  const int H = std::max(8, static_cast<int>(std::lround(height_m * ppm)));
  cv::Mat t = cv::Mat::zeros(H, W, CV_8UC4);
  Rng r(seed);
  const double trunk_w = r.uniform(0.2, 0.35), crown_base = r.uniform(2.0, 2.8);
  const cv::Vec3b bark(40, 55, 70);
  fillRect(t, width_m / 2 - trunk_w / 2, height_m - crown_base - 0.5, width_m / 2 + trunk_w / 2, height_m,
           cv::Scalar(bark[0], bark[1], bark[2], 255), ppm);
  const int blobs = r.uniformInt(30, 50);
  const cv::Vec3b leaf =
      cv::Vec3b(static_cast<uchar>(r.uniformInt(30, 60)), static_cast<uchar>(r.uniformInt(90, 125)),
                static_cast<uchar>(r.uniformInt(40, 80)));
  const double cy = (height_m - crown_base) / 2, rx = width_m / 2 * 0.9,
               ry = (height_m - crown_base) / 2 * 0.92;
  for (int k = 0; k < blobs; ++k) {
    const double ang = r.uniform(0, 6.2832), rad = std::sqrt(r.uniform());
    const double x = width_m / 2 + std::cos(ang) * rad * rx * 0.8, y = cy + std::sin(ang) * rad * ry * 0.8;
    const double br = r.uniform(0.35, 0.8);
    const int dv = r.uniformInt(-25, 25);
    const cv::Scalar c(cv::saturate_cast<uchar>(leaf[0] + dv / 2), cv::saturate_cast<uchar>(leaf[1] + dv),
                       cv::saturate_cast<uchar>(leaf[2] + dv / 2), 255);
    cv::circle(t, cv::Point(static_cast<int>(x * ppm), static_cast<int>(y * ppm)), static_cast<int>(br * ppm),
               c, cv::FILLED);
  }
  // Leaf-scale speckle so the crown has texture and gaps.
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      auto& p = t.at<cv::Vec4b>(y, x);
      if (p[3] == 0) continue;
      const double n = unitFromHash(hashCombine(seed, x, y));
      if (y < (height_m - crown_base) * ppm && n < 0.06) {
        p[3] = 0;
        continue;
      }
      const int d = static_cast<int>(n * 40) - 20;
      for (int k = 0; k < 3; ++k) p[k] = cv::saturate_cast<uchar>(p[k] + d);
    }
  return t;
}

}  // namespace sd::sim
