// Projection of detected lanes into a live frame, the overlay and the difference image, on real Udacity
// frames
// (../shared/data/udacity-lanelines): the paper's evaluation 1 (road painted black), a known homography, and
// degraded live frames.
#include <doctest/doctest.h>

#include <cmath>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/lane_metrics.h"
#include "core/rotation.h"
#include "stages/lane_detector.h"
#include "stages/lane_projector.h"
#include "stages/overlay_renderer.h"
#include "test_support.h"

using namespace sd;

namespace {

const std::vector<std::string> kLaneLines = {"solidWhiteCurve.jpg",  "solidWhiteRight.jpg",
                                             "solidYellowCurve.jpg", "solidYellowCurve2.jpg",
                                             "solidYellowLeft.jpg",  "whiteCarLaneSwitch.jpg"};

cv::Mat load(const std::string& name) {
  const std::string path = test::dataPath("udacity-lanelines/test_images/" + name);
  cv::Mat im = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE_MESSAGE(!im.empty(), "cannot decode " << path);
  return im;
}

// The paper's evaluation 1: "parts of road is painted black". The trapezoid covers the lane lines of these
// frames from the bottom row up to just below the horizon.
cv::Mat paintRoadBlack(const cv::Mat& im) {
  cv::Mat out = im.clone();
  const double w = im.cols, h = im.rows;
  const std::vector<cv::Point> poly = {{int(0.04 * w), int(h - 1)},
                                       {int(0.98 * w), int(h - 1)},
                                       {int(0.58 * w), int(0.59 * h)},
                                       {int(0.41 * w), int(0.59 * h)}};
  cv::fillConvexPoly(out, poly, cv::Scalar(0, 0, 0));
  return out;
}

// A view from the same place turned by a few degrees (heading, pitch, roll), as between two drives.
cv::Matx33d turnedView(cv::Size size, double dheading, double dpitch, double droll) {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(60.0, size.width, size.height);
  return rotationHomography(K, 0, 0, 0, K, dheading, dpitch, droll);
}

// 255 where any channel of a and b differs by more than tol.
cv::Mat differs(const cv::Mat& a, const cv::Mat& b, int tol = 0) {
  cv::Mat d, ch[3];
  cv::absdiff(a, b, d);
  cv::split(d, ch);
  return cv::max(ch[0], cv::max(ch[1], ch[2])) > tol;
}

double pointToPolyline(const cv::Point2f& p, const std::vector<cv::Point2f>& line) {
  double best = 1e18;
  for (size_t i = 0; i + 1 < line.size(); ++i) {
    const cv::Point2d a = line[i], b = line[i + 1], d = b - a;
    const double len2 = d.dot(d);
    const double t = len2 > 0 ? std::clamp((cv::Point2d(p) - a).dot(d) / len2, 0.0, 1.0) : 0.0;
    best = std::min(best, cv::norm(cv::Point2d(p) - (a + t * d)));
  }
  return best;
}

// Mean distance of the vertices of `a` (rows that `b` covers) to polyline b.
double meanDistance(const LanePolyline& a, const LanePolyline& b) {
  float ymin = 1e9f, ymax = -1e9f;
  for (const auto& p : b.points) ymin = std::min(ymin, p.y), ymax = std::max(ymax, p.y);
  double sum = 0;
  int n = 0;
  for (const auto& p : a.points)
    if (p.y >= ymin && p.y <= ymax) sum += pointToPolyline(p, b.points), ++n;
  return n >= 3 ? sum / n : 1e9;
}

}  // namespace

TEST_CASE("projector: the identity reproduces the detection exactly") {
  const cv::Mat im = load("solidWhiteCurve.jpg");
  const LaneDetection d = LaneDetector(LaneDetectorOptions{}).detect(im);
  REQUIRE(cv::countNonZero(d.marker_mask) > 0);
  LaneProjectorOptions po;
  const ProjectedLanes p = LaneProjector(po).project(d, cv::Matx33d::eye(), im.size());
  CHECK(cv::countNonZero(p.marker_mask != d.marker_mask) == 0);
  // The paste mask is the marker paint and everything within vicinity_px (square) of it and its outlines.
  cv::Mat expect;
  const int k = 2 * po.vicinity_px + 1;
  cv::dilate(d.marker_mask | d.edge_mask, expect, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(k, k)));
  CHECK(cv::countNonZero(p.paste_mask != expect) == 0);
  REQUIRE(p.lanes.size() == d.lanes.size());
  for (size_t i = 0; i < d.lanes.size(); ++i) {
    REQUIRE(p.lanes[i].points.size() == d.lanes[i].points.size());
    CHECK(p.lanes[i].color == d.lanes[i].color);
    for (size_t j = 0; j < d.lanes[i].points.size(); ++j)
      CHECK(cv::norm(p.lanes[i].points[j] - d.lanes[i].points[j]) < 1e-3);
  }
  // Without the interior, only the outline vicinity is pasted (the original code's behaviour).
  po.paste_interior = false;
  po.vicinity_px = 0;
  const ProjectedLanes q = LaneProjector(po).project(d, cv::Matx33d::eye(), im.size());
  CHECK(cv::countNonZero(q.paste_mask != d.edge_mask) == 0);
}

TEST_CASE("projector: polylines are clipped to the live image, unusable homographies give nothing") {
  LaneDetection d;
  d.marker_mask = cv::Mat::zeros(100, 200, CV_8U);
  d.edge_mask = cv::Mat::zeros(100, 200, CV_8U);
  cv::rectangle(d.marker_mask, cv::Rect(90, 50, 10, 40), cv::Scalar(255), cv::FILLED);
  LanePolyline pl;
  pl.color = "yellow";
  for (int y = 99; y >= 50; y -= 7) pl.points.emplace_back(20.0f + 2.0f * (99 - y), float(y));
  d.lanes.push_back(pl);
  LaneProjector proj{LaneProjectorOptions{}};

  // Shift left by 60 px: the lower part of the line leaves the image through its left edge.
  const cv::Matx33d shift(1, 0, -60, 0, 1, 0, 0, 0, 1);
  const ProjectedLanes p = proj.project(d, shift, cv::Size(200, 100));
  REQUIRE(p.lanes.size() == 1);
  const auto& pts = p.lanes[0].points;
  CHECK(p.lanes[0].color == "yellow");
  for (const auto& q : pts) {
    CHECK(q.x >= 0.0f);
    CHECK(q.x <= 199.0f);
    CHECK(q.y >= 0.0f);
    CHECK(q.y <= 99.0f);
  }
  CHECK(pts.front().x == doctest::Approx(0.0).epsilon(1e-6));  // enters through the left edge
  CHECK(pts.front().y == doctest::Approx(99.0 - 20.0).epsilon(1e-4));
  CHECK(pts.back().y == doctest::Approx(50.0f));
  CHECK(cv::countNonZero(p.marker_mask(cv::Rect(30, 50, 10, 40))) == 400);
  // Entirely outside: no polyline, no paint, still live-size masks.
  const ProjectedLanes out = proj.project(d, cv::Matx33d(1, 0, 500, 0, 1, 0, 0, 0, 1), cv::Size(200, 100));
  CHECK(out.lanes.empty());
  CHECK(out.marker_mask.size() == cv::Size(200, 100));
  CHECK(cv::countNonZero(out.marker_mask) + cv::countNonZero(out.paste_mask) == 0);
  // A live frame of another size.
  const ProjectedLanes half = proj.project(d, cv::Matx33d(0.5, 0, 0, 0, 0.5, 0, 0, 0, 1), cv::Size(100, 50));
  CHECK(half.marker_mask.size() == cv::Size(100, 50));
  CHECK(cv::countNonZero(half.marker_mask) == doctest::Approx(100).epsilon(0.1));
  // Unusable homographies and empty detections: empty masks, no lanes, no exception.
  for (const cv::Matx33d& bad : {cv::Matx33d::zeros(), cv::Matx33d(1, 0, NAN, 0, 1, 0, 0, 0, 1),
                                 cv::Matx33d(1, 1, 0, 1, 1, 0, 0, 0, 1)}) {
    const ProjectedLanes b = proj.project(d, bad, cv::Size(200, 100));
    CHECK(b.lanes.empty());
    CHECK(cv::countNonZero(b.marker_mask) == 0);
    CHECK(cv::countNonZero(b.paste_mask) == 0);
  }
  const ProjectedLanes e = proj.project(LaneDetection{}, cv::Matx33d::eye(), cv::Size(200, 100));
  CHECK(e.marker_mask.size() == cv::Size(200, 100));
  CHECK(proj.project(d, cv::Matx33d::eye(), cv::Size(0, 0)).marker_mask.empty());
  // A strong perspective puts the rows below y = 75 behind the camera (w <= 0): they are dropped, and what
  // remains is finite and inside the image.
  const cv::Matx33d persp(1, 0, 0, 0, 1, 0, 0, -0.016, 1.2);
  const ProjectedLanes pp = proj.project(d, persp, cv::Size(200, 100));
  for (const auto& l : pp.lanes)
    for (const auto& q : l.points) {
      CHECK(std::isfinite(q.x));
      CHECK((q.x >= 0 && q.x <= 199 && q.y >= 0 && q.y <= 99));
    }
}

TEST_CASE("paper evaluation 1: lanes come back on a frame whose road was painted black") {
  LaneDetector det{LaneDetectorOptions{}};
  LaneProjector proj{LaneProjectorOptions{}};
  OverlayRendererOptions ro;
  ro.draw_polylines = false;  // judge the pasted pixels alone
  OverlayRenderer paste_only(ro);
  OverlayRenderer full{OverlayRendererOptions{}};
  double min_restored = 1, min_recall_black = 1, max_recall_black = 0;
  for (const std::string& name : kLaneLines) {
    const cv::Mat db = load(name);
    const cv::Mat live = paintRoadBlack(db);
    const LaneDetection ref = det.detect(db);  // "the lanes detected on the undegraded live frame"
    const ProjectedLanes p = proj.project(ref, cv::Matx33d::eye(), live.size());
    // Same place, same camera (the paper found H = identity to 1e-13): projected = detected, pixel for pixel.
    const PixelScore s1 = scoreLanePixels(p.marker_mask, ref.marker_mask, 1.0);
    CHECK(s1.f1 == 1.0);
    CHECK(cv::countNonZero(p.marker_mask != ref.marker_mask) == 0);
    // The live frame alone has lost its markers ...
    const PixelScore black = scoreLanePixels(det.detect(live).marker_mask, ref.marker_mask, 2.0);
    // ... and the overlay gives them back: detection on the rendered frame against the reference.
    const cv::Mat rendered = paste_only.render(live, db, cv::Matx33d::eye(), p);
    const PixelScore restored = scoreLanePixels(det.detect(rendered).marker_mask, ref.marker_mask, 1.0);
    MESSAGE(name << ": recall on the blacked-out frame " << black.recall << "; F1 @1px after the overlay "
                 << restored.f1 << " (P " << restored.precision << ", R " << restored.recall << ")");
    min_restored = std::min(min_restored, restored.f1);
    min_recall_black = std::min(min_recall_black, black.recall);
    max_recall_black = std::max(max_recall_black, black.recall);
    CHECK(black.recall < 0.05);  // measured 0 on all six
    CHECK(restored.f1 >= 0.99);  // measured 1.000 on all six
    // With polylines drawn the frame changes only in the paste mask and along the lines.
    const cv::Mat drawn = full.render(live, db, cv::Matx33d::eye(), p);
    CHECK(drawn.size() == live.size());
  }
  MESSAGE("evaluation 1 over " << kLaneLines.size() << " frames: min F1 @1px restored " << min_restored
                               << ", recall on blacked-out frames " << min_recall_black << ".."
                               << max_recall_black);
}

TEST_CASE("projection under a known homography agrees with detection on the warped frame") {
  LaneDetector det{LaneDetectorOptions{}};
  LaneProjector proj{LaneProjectorOptions{}};
  struct View {
    double dh, dp, dr;
  };
  const std::vector<View> views = {{2.0, 0.0, 0.0}, {-3.0, 1.0, 0.0}, {1.5, -1.0, 1.0}};
  double sum_f1 = 0, min_f1 = 1, max_line_px = 0;
  int n = 0;
  for (const std::string& name : kLaneLines) {
    const cv::Mat db = load(name);
    const LaneDetection ref = det.detect(db);
    for (const View& v : views) {
      const cv::Matx33d H = turnedView(db.size(), v.dh, v.dp, v.dr);
      cv::Mat live;
      cv::warpPerspective(db, live, cv::Mat(H), db.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
      const LaneDetection on_live = det.detect(live);
      const ProjectedLanes p = proj.project(ref, H, live.size());
      const PixelScore s = scoreLanePixels(p.marker_mask, on_live.marker_mask, 3.0);
      const double f1_1px = scoreLanePixels(p.marker_mask, on_live.marker_mask, 1.0).f1;
      // Each projected polyline lies on a polyline detected on the warped frame.
      double worst_line = 0;
      for (const LanePolyline& pl : p.lanes) {
        double best = 1e9;
        for (const LanePolyline& q : on_live.lanes) best = std::min(best, meanDistance(pl, q));
        worst_line = std::max(worst_line, best);
      }
      MESSAGE(name << " turned (" << v.dh << ", " << v.dp << ", " << v.dr << ") deg: F1 @3px " << s.f1
                   << " (P " << s.precision << ", R " << s.recall << "), F1 @1px " << f1_1px
                   << ", worst polyline distance " << worst_line << " px");
      CHECK(s.f1 >= 0.99);      // measured 0.998 at worst
      CHECK(worst_line < 2.0);  // measured 0.57 px at worst
      sum_f1 += s.f1;
      min_f1 = std::min(min_f1, s.f1);
      max_line_px = std::max(max_line_px, worst_line);
      ++n;
    }
  }
  MESSAGE("known homography over " << n << " pairs: mean F1 @3px " << sum_f1 / n << ", min " << min_f1
                                   << ", worst polyline distance " << max_line_px << " px");
  CHECK(sum_f1 / n >= 0.995);  // measured 0.9994
}

TEST_CASE("overlay: only the paste mask and the polylines change the live frame") {
  const cv::Mat db = load("solidYellowLeft.jpg");
  const cv::Mat live = paintRoadBlack(load("solidYellowLeft.jpg"));
  const cv::Matx33d H = turnedView(db.size(), 1.0, 0.5, 0.0);
  const ProjectedLanes p = LaneProjector(LaneProjectorOptions{})
                               .project(LaneDetector(LaneDetectorOptions{}).detect(db), H, live.size());
  REQUIRE(p.lanes.size() >= 2);
  OverlayRendererOptions ro;
  const cv::Mat out = OverlayRenderer(ro).render(live, db, H, p);
  REQUIRE(out.size() == live.size());
  REQUIRE(out.type() == CV_8UC3);
  // Where the lines are drawn: thickness plus the border on both sides, plus a pixel of anti-aliasing.
  cv::Mat lines = cv::Mat::zeros(live.size(), CV_8U);
  for (const auto& l : p.lanes) {
    std::vector<cv::Point> pts;
    for (const auto& q : l.points) pts.emplace_back(cvRound(q.x), cvRound(q.y));
    cv::polylines(lines, pts, false, cv::Scalar(255), ro.line_thickness + 2 * ro.border_px + 4);
  }
  const cv::Mat changed = differs(out, live);
  CHECK(cv::countNonZero(changed & ~p.paste_mask & ~lines) == 0);
  CHECK(cv::countNonZero(changed & lines) > 100);  // the lines are drawn
  // Inside the paste mask (away from the lines) the pixels are the warped database image.
  cv::Mat warped;
  cv::warpPerspective(db, warped, cv::Mat(H), live.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  // Warping only the pasted box moves OpenCV's 1/32-pixel sample positions by one step at most, which is at
  // most 8 grey levels on the sharpest edge (255 levels per pixel).
  const int off_by_rounding = cv::countNonZero(differs(out, warped) & p.paste_mask & ~lines);
  MESSAGE("pasted pixels not bit-equal to a full-frame warp: " << off_by_rounding << " of "
                                                               << cv::countNonZero(p.paste_mask & ~lines));
  CHECK(cv::countNonZero(differs(out, warped, 8) & p.paste_mask & ~lines) == 0);
  CHECK(off_by_rounding < 20);
  CHECK(cv::countNonZero(p.paste_mask & ~lines) > 1000);
  // Nothing to paste or draw: the live frame unchanged; an empty live frame: an empty image.
  ro.draw_polylines = false;
  ro.paste_pixels = false;
  CHECK(cv::countNonZero(differs(OverlayRenderer(ro).render(live, db, H, p), live)) == 0);
  CHECK(OverlayRenderer(ro).render(cv::Mat(), db, H, p).empty());
  CHECK(OverlayRenderer{OverlayRendererOptions{}}.render(live, db, cv::Matx33d::zeros(), p).size() ==
        live.size());
}

TEST_CASE("difference image: 128 where the projection matches the live frame") {
  const cv::Mat im = load("whiteCarLaneSwitch.jpg");
  const cv::Mat same = OverlayRenderer::differenceImage(im, im, cv::Matx33d::eye());
  REQUIRE(same.size() == im.size());
  REQUIRE(same.type() == CV_8U);
  CHECK(cv::countNonZero(same != 128) == 0);
  // A turned view projected back by its own homography matches wherever it has content.
  const cv::Matx33d H = turnedView(im.size(), 2.0, 0.0, 0.0);
  cv::Mat live;
  cv::warpPerspective(im, live, cv::Mat(H), im.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const cv::Mat d = OverlayRenderer::differenceImage(live, im, H);
  cv::Mat off;
  cv::absdiff(d, cv::Scalar(128), off);
  CHECK(cv::countNonZero(off > 1) == 0);  // identical up to rounding
  // Shifted right by 100 px: the 100 columns on the left are outside the warped area.
  const cv::Matx33d shift(1, 0, 100, 0, 1, 0, 0, 0, 1);
  const cv::Mat s = OverlayRenderer::differenceImage(im, im, shift);
  CHECK(cv::countNonZero(s.colRange(0, 100) != 128) == 0);
  CHECK(cv::countNonZero(s.colRange(100, s.cols) != 128) > 0.5 * (s.cols - 100) * s.rows);
  // The formula, on one pixel pair: projected 200, live 100 -> 178.
  const cv::Mat a(1, 1, CV_8UC3, cv::Scalar(200, 200, 200)), b(1, 1, CV_8UC3, cv::Scalar(100, 100, 100));
  CHECK(OverlayRenderer::differenceImage(b, a, cv::Matx33d::eye()).at<uchar>(0, 0) == 178);
  CHECK(OverlayRenderer::differenceImage(a, b, cv::Matx33d::eye()).at<uchar>(0, 0) == 78);
  CHECK(OverlayRenderer::differenceImage(cv::Mat(), im, cv::Matx33d::eye()).empty());
  CHECK(OverlayRenderer::differenceImage(im, im, cv::Matx33d::zeros()).empty());
}

TEST_CASE("degraded live frames: detection loses the markers (why SafeDrive exists)") {
  LaneDetector det{LaneDetectorOptions{}};
  struct Level {
    const char* what;
    double amount;  // dark: light kept; fog: transmission to a grey veil of 200; noise: sigma in grey levels
  };
  // Light and heavy version of each degradation; recall = share of the clean frame's paint still detected
  // (2 px tolerance), averaged over the six frames.
  const std::vector<Level> levels = {{"dark", 0.8}, {"dark", 0.6}, {"fog", 0.6},
                                     {"fog", 0.35}, {"noise", 35}, {"noise", 90}};
  std::vector<double> mean(levels.size(), 0.0), worst(levels.size(), 0.0);
  cv::RNG rng(7);
  for (const std::string& name : kLaneLines) {
    const cv::Mat clean = load(name);
    const LaneDetection ref = det.detect(clean);
    CHECK(scoreLanePixels(det.detect(clean).marker_mask, ref.marker_mask, 2.0).recall == 1.0);
    for (size_t i = 0; i < levels.size(); ++i) {
      const std::string what = levels[i].what;
      const double a = levels[i].amount;
      cv::Mat bad;
      if (what == "dark") {
        clean.convertTo(bad, -1, a, 0);
      } else if (what == "fog") {
        cv::addWeighted(clean, a, cv::Mat(clean.size(), CV_8UC3, cv::Scalar::all(200)), 1 - a, 0, bad);
      } else {
        cv::Mat noise(clean.size(), CV_16SC3), c16;
        rng.fill(noise, cv::RNG::NORMAL, 0, a);
        clean.convertTo(c16, CV_16SC3);
        cv::Mat(c16 + noise).convertTo(bad, CV_8UC3);
      }
      const double r = scoreLanePixels(det.detect(bad).marker_mask, ref.marker_mask, 2.0).recall;
      mean[i] += r / static_cast<double>(kLaneLines.size());
      worst[i] = std::max(worst[i], r);
    }
  }
  for (size_t i = 0; i < levels.size(); ++i)
    MESSAGE(std::string(levels[i].what)
            << " " << levels[i].amount << ": mean recall " << mean[i] << ", highest " << worst[i]);
  // Light degradation: the detector still works (so the heavy cases below measure the weather, not a bug).
  CHECK(mean[0] > 0.85);
  CHECK(mean[2] > 0.85);
  CHECK(mean[4] > 0.85);
  // Heavy: dusk at 60 % light defeats the paper's fixed colour ranges entirely; dense fog and a grainy sensor
  // leave about half of the paint (measured: highest 0.000; mean 0.527; mean 0.392).
  CHECK(worst[1] < 0.05);
  CHECK(mean[3] < 0.65);
  CHECK(mean[5] < 0.6);
}
