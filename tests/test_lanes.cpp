// Lane-marker detection on real dashcam frames (../shared/data/udacity-*), and the options of the lane
// stages.
#include <doctest/doctest.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/config.h"
#include "core/lane_metrics.h"
#include "core/rotation.h"
#include "pipeline/config_loader.h"
#include "stages/lane_detector.h"
#include "stages/lane_projector.h"
#include "stages/overlay_renderer.h"
#include "test_support.h"

using namespace sd;

namespace {

const std::vector<std::string> kLaneLines = {"solidWhiteCurve.jpg",  "solidWhiteRight.jpg",
                                             "solidYellowCurve.jpg", "solidYellowCurve2.jpg",
                                             "solidYellowLeft.jpg",  "whiteCarLaneSwitch.jpg"};
const std::vector<std::string> kAdvanced = {
    "straight_lines1.jpg", "straight_lines2.jpg", "test1.jpg", "test2.jpg",
    "test3.jpg",           "test4.jpg",           "test5.jpg", "test6.jpg"};

// The default detector: config/default.yaml's lanes section (the classifying detector of issue 7).
LaneDetectorOptions defaultLanes() { return test::projectConfig("default").lanes; }

cv::Mat load(const std::string& relative) {
  const std::string path = test::dataPath(relative);
  cv::Mat im = cv::imread(path, cv::IMREAD_COLOR);
  REQUIRE_MESSAGE(!im.empty(), "cannot decode " << path);
  return im;
}

// A 640x480 road of one grey level with the camera's noise (seeded: the same image every run).
cv::Mat noisyRoad(int grey, double sigma, std::uint64_t seed) {
  cv::Mat im(480, 640, CV_8UC3, cv::Scalar::all(grey));
  cv::Mat noise(im.size(), CV_8UC3);
  cv::theRNG().state = seed;
  cv::randn(noise, cv::Scalar::all(0), cv::Scalar::all(sigma));
  im += noise;
  return im;
}

// A lane line on the left of the ego lane runs from the bottom left up to the right; one on the right mirrors
// it.
struct LaneSides {
  bool left = false, right = false, all_in_road = true;
};

LaneSides sides(const LaneDetection& d, cv::Size size) {
  LaneSides s;
  for (const LanePolyline& l : d.lanes) {
    const cv::Point2f bottom = l.points.front(), top = l.points.back();
    for (const auto& p : l.points) s.all_in_road = s.all_in_road && p.y >= 0.5f * size.height - 1e-3f;
    if (top.y >= bottom.y - 0.1f * size.height) continue;  // too short to have a direction
    if (bottom.x < 0.5f * size.width && top.x > bottom.x) s.left = true;
    if (bottom.x > 0.5f * size.width && top.x < bottom.x) s.right = true;
  }
  return s;
}

}  // namespace

TEST_CASE("lanes: every udacity-lanelines test image gives a left and a right lane line") {
  LaneDetector det{defaultLanes()};
  // Measured with OpenCV 4.6 and the default options: paint pixels per image, in kLaneLines order.
  const std::vector<int> measured_paint = {3020, 2808, 2763, 4278, 3544, 3842};
  for (size_t i = 0; i < kLaneLines.size(); ++i) {
    const cv::Mat im = load("udacity-lanelines/test_images/" + kLaneLines[i]);
    const LaneDetection d = det.detect(im);
    const LaneSides s = sides(d, im.size());
    const int paint = cv::countNonZero(d.marker_mask);
    MESSAGE(kLaneLines[i] << ": lanes " << d.lanes.size() << ", paint px " << paint << ", outline px "
                          << cv::countNonZero(d.edge_mask));
    CHECK_MESSAGE(s.left, kLaneLines[i]);
    CHECK_MESSAGE(s.right, kLaneLines[i]);
    CHECK_MESSAGE(s.all_in_road, kLaneLines[i]);
    CHECK(d.lanes.size() <= 4);
    CHECK(paint >= 0.9 * measured_paint[i]);
    // Paint and outlines only in the road region (bottom half), and outlines only beside paint.
    CHECK(cv::countNonZero(d.marker_mask.rowRange(0, im.rows / 2)) == 0);
    cv::Mat near;
    cv::dilate(d.marker_mask, near, cv::Mat::ones(7, 7, CV_8U));
    CHECK(cv::countNonZero(d.edge_mask & ~near) == 0);
    CHECK(cv::countNonZero(d.edge_mask) > 0);
    for (const LanePolyline& l : d.lanes) {
      CHECK((l.color == "white" || l.color == "yellow"));
      for (size_t k = 1; k < l.points.size(); ++k)
        CHECK(l.points[k].y < l.points[k - 1].y);  // bottom upwards
    }
  }
}

TEST_CASE("lanes: every frame of the solidWhiteRight video has both lane lines, and they hold still") {
  const std::string path = test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4");
  cv::VideoCapture cap(path);
  REQUIRE_MESSAGE(cap.isOpened(), "cannot open " << path);
  LaneDetector det{defaultLanes()};
  cv::Mat frame;
  int frames = 0, both = 0;
  double prev_left = -1, prev_right = -1, jump_left = 0, jump_right = 0;
  while (cap.read(frame)) {
    const LaneDetection d = det.detect(frame);
    double left = -1, right = -1;  // where each lane line meets the bottom row
    for (const LanePolyline& l : d.lanes) {
      const cv::Point2f b = l.points.front(), t = l.points.back();
      if (t.y > b.y - 0.1f * frame.rows) continue;
      // A line of the next lane leaves the image at a side before the bottom row: it has no bottom-row x.
      if (b.y < frame.rows - 1.5f) continue;
      // The ego lane's lines: the nearest to the centre on each side (lines of the next lanes are found too).
      if (b.x < 0.5f * frame.cols && t.x > b.x && (left < 0 || b.x > left)) left = b.x;
      if (b.x > 0.5f * frame.cols && t.x < b.x && (right < 0 || b.x < right)) right = b.x;
    }
    ++frames;
    both += left >= 0 && right >= 0;
    if (left >= 0 && prev_left >= 0) jump_left = std::max(jump_left, std::abs(left - prev_left));
    if (right >= 0 && prev_right >= 0) jump_right = std::max(jump_right, std::abs(right - prev_right));
    prev_left = left;
    prev_right = right;
  }
  MESSAGE("solidWhiteRight.mp4: " << both << " of " << frames
                                  << " frames with both lane lines; largest frame-to-frame "
                                  << "jump at the bottom row: left " << jump_left << " px, right "
                                  << jump_right << " px");
  CHECK(frames == 221);
  CHECK(both >= 218);  // measured 221
  // At 25 fps the lines move a few pixels between frames; the dashed left line jumps most (measured 15.5 px).
  CHECK(jump_left < 25);
  CHECK(jump_right < 25);
}

TEST_CASE("lanes: yellow and white paint are told apart on udacity-lanelines") {
  LaneDetector det{defaultLanes()};
  for (const std::string name : {"solidYellowCurve.jpg", "solidYellowLeft.jpg", "solidWhiteRight.jpg"}) {
    const LaneDetection d = det.detect(load("udacity-lanelines/test_images/" + name));
    bool yellow_left = false, white_right = false;
    for (const LanePolyline& l : d.lanes) {
      const bool left = l.points.front().x < 480;
      yellow_left = yellow_left || (left && l.color == "yellow");
      white_right = white_right || (!left && l.color == "white");
    }
    CHECK_MESSAGE(white_right, name);
    CHECK_MESSAGE(yellow_left == (name.find("Yellow") != std::string::npos), name);
  }
}

TEST_CASE("lanes: udacity-advanced test images (shadows, concrete, curves)") {
  LaneDetector det{defaultLanes()};
  int both = 0;
  for (const std::string& name : kAdvanced) {
    const cv::Mat im = load("udacity-advanced/test_images/" + name);
    const LaneDetection d = det.detect(im);
    const LaneSides s = sides(d, im.size());
    MESSAGE(name << ": lanes " << d.lanes.size() << " left " << s.left << " right " << s.right
                 << ", paint px " << cv::countNonZero(d.marker_mask));
    CHECK_MESSAGE(s.left, name);  // the yellow line on the left is found on all eight
    CHECK(s.all_in_road);
    both += s.left && s.right;
  }
  MESSAGE("advanced images with both lane lines: " << both << " of " << kAdvanced.size());
  CHECK(both >= 8);  // measured 8 of 8 (7 before issue 7: test4's right dashes are faint on concrete)
}

TEST_CASE("lanes: the road region bounds paint and polylines (hood excluded)") {
  const cv::Mat im = load("udacity-advanced/test_images/test3.jpg");  // 1280x720, hood below ~680
  LaneDetectorOptions o = defaultLanes();
  o.roi_top_fraction = 0.55;
  o.roi_bottom_fraction = 0.9;
  const LaneDetection d = LaneDetector(o).detect(im);
  const int y0 = 396, y1 = 648;
  CHECK(cv::countNonZero(d.marker_mask.rowRange(0, y0)) == 0);
  CHECK(cv::countNonZero(d.marker_mask.rowRange(y1, im.rows)) == 0);
  CHECK(cv::countNonZero(d.edge_mask.rowRange(y1, im.rows)) == 0);
  CHECK(cv::countNonZero(d.marker_mask) > 1000);
  const LaneSides s = sides(d, im.size());
  CHECK(s.left);
  CHECK(s.right);
  for (const LanePolyline& l : d.lanes) {
    // Extended down to the bottom row of the road region, or to the image side where a line of the next lane
    // leaves the view first; a line marked not extended (a far chain, drawn where its dots are) ends at its
    // paint, inside the road region too.
    const cv::Point2f f = l.points.front();
    const bool at_side = f.x <= 0.5f || f.x >= im.cols - 1.5f;
    CHECK((f.y == doctest::Approx(y1 - 1) || at_side || !l.extended));
    for (const auto& p : l.points) CHECK((p.y >= y0 && p.y <= y1 - 1));
  }
}

TEST_CASE("lanes: the paper's own settings keep every colour pixel of the road region") {
  // The lanes/projector/overlay sections of config/paper.yaml: original-code.md "Lane markers" is inRange, a
  // 3x3 Gaussian blur (sigma 2) of each mask, Canny(50, 400) on it, and no blob filtering.
  const SafeDriveConfig paper = test::projectConfig("paper");
  const LaneDetectorOptions& o = paper.lanes;
  const LaneProjectorOptions& po = paper.projector;
  const OverlayRendererOptions& ro = paper.overlay;
  const cv::Mat im = load("udacity-lanelines/test_images/solidYellowCurve2.jpg");
  const LaneDetection d = LaneDetector(o).detect(im);
  cv::Mat white, yellow;
  const cv::Mat roi = im.rowRange(im.rows / 2, im.rows);
  cv::inRange(roi, cv::Scalar(180, 180, 190), cv::Scalar(255, 255, 255), white);
  cv::inRange(roi, cv::Scalar(0, 150, 170), cv::Scalar(150, 255, 255), yellow);
  CHECK(cv::countNonZero((white | yellow) != d.marker_mask.rowRange(im.rows / 2, im.rows)) == 0);
  // The outlines are the masks' own boundaries: Canny of the blurred white and yellow masks.
  cv::Mat bw, by, ew, ey;
  cv::GaussianBlur(white, bw, cv::Size(3, 3), 2.0);
  cv::GaussianBlur(yellow, by, cv::Size(3, 3), 2.0);
  cv::Canny(bw, ew, 50, 400, 3);
  cv::Canny(by, ey, 50, 400, 3);
  CHECK(cv::countNonZero((ew | ey) != d.edge_mask.rowRange(im.rows / 2, im.rows)) == 0);
  const LaneDetection ours = LaneDetector(defaultLanes()).detect(im);
  MESSAGE("paper-mode paint px " << cv::countNonZero(d.marker_mask) << " vs default "
                                 << cv::countNonZero(ours.marker_mask));
  CHECK(cv::countNonZero(d.marker_mask) >
        4 * cv::countNonZero(ours.marker_mask));  // grass and verges included
  // The original pasted only around the outlines (a 10x10 box blur reaches 5 px), and drew no lines.
  const ProjectedLanes p = LaneProjector(po).project(d, cv::Matx33d::eye(), im.size());
  cv::Mat expect;
  cv::dilate(d.edge_mask, expect, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(11, 11)));
  CHECK(cv::countNonZero(p.paste_mask != expect) == 0);
  CHECK_FALSE(ro.draw_polylines);
}

TEST_CASE("lanes: paper settings against ours under a known homography (turned view, F1 at 3 px)") {
  // Detection on the view warped by H against the projection of the detection on the original: how stable
  // the marker mask is under the alignment the pipeline applies. The paper's mask keeps grass and verges,
  // whose threshold speckle does not survive resampling.
  const LaneDetectorOptions paper = test::projectConfig("paper").lanes;
  LaneProjector proj{LaneProjectorOptions{}};
  double f1[2] = {0, 0};
  int n = 0;
  for (const std::string& name : kLaneLines) {
    const cv::Mat db = load("udacity-lanelines/test_images/" + name);
    const CameraIntrinsics K = CameraIntrinsics::fromFov(60.0, db.cols, db.rows);
    const cv::Matx33d H = rotationHomography(K, 0, 0, 0, K, 2.0, -1.0, 0.5);
    cv::Mat live;
    cv::warpPerspective(db, live, cv::Mat(H), db.size());
    for (int m = 0; m < 2; ++m) {
      LaneDetector det(m == 0 ? paper : defaultLanes());
      const ProjectedLanes p = proj.project(det.detect(db), H, live.size());
      f1[m] += scoreLanePixels(p.marker_mask, det.detect(live).marker_mask, 3.0).f1;
    }
    ++n;
  }
  MESSAGE("mean F1 @3px over " << n << " frames: paper settings " << f1[0] / n << ", ours " << f1[1] / n);
  CHECK(f1[0] / n >= 0.95);  // measured 0.955
  CHECK(f1[1] / n >= 0.99);  // measured 0.9988
  CHECK(f1[1] > f1[0]);
}

// A thin far line seen at a grazing angle breaks into short steps of a few pixels each, none a lane piece on
// its own: far_chains makes one lane line of them when they run to the vanishing point; as many dots strewn
// at random make none, and neither does the same line turned away from the vanishing point.
TEST_CASE("lanes: far_chains: a line of dots to the vanishing point is a lane line, strewn dots are not") {
  auto road = [](std::uint64_t seed) { return noisyRoad(80, 6, seed); };
  // Dashes 6 px long every 12 px along the line from the vanishing point (320, 240) to (0, 300).
  auto dashes = [](cv::Mat& im, cv::Point2d from, cv::Point2d to) {
    const cv::Point2d d = (to - from) / cv::norm(to - from);
    for (double s = 10; s + 6 < cv::norm(to - from); s += 12)
      cv::line(im, from + d * s, from + d * (s + 6), cv::Scalar(235, 235, 235), 1, cv::LINE_8);
  };
  LaneDetectorOptions on = defaultLanes(), off = on;  // the default detector with and without far_chains
  on.far_chains = true;
  off.far_chains = false;
  cv::Mat line = road(1);
  dashes(line, {320, 240}, {0, 300});
  const LaneDetection d_on = LaneDetector(on).detect(line), d_off = LaneDetector(off).detect(line);
  CHECK(d_off.lanes.empty());
  REQUIRE(d_on.lanes.size() == 1);
  // On the drawn line (y = 240 + (320 - x) * 60 / 320) within 2 px, over most of its length.
  const auto& pts = d_on.lanes[0].points;
  for (const auto& p : pts) CHECK(std::abs(p.y - (240 + (320 - p.x) * 60.0 / 320)) <= 2.0);
  CHECK(std::abs(pts.front().x - pts.back().x) >= 200);
  const cv::Mat lane = d_on.class_mask == static_cast<int>(MarkingClass::kLaneLine);
  cv::Mat truth = cv::Mat::zeros(line.size(), CV_8U);
  cv::Mat drawn = cv::Mat::zeros(line.size(), CV_8UC3);
  dashes(drawn, {320, 240}, {0, 300});
  cv::extractChannel(drawn, truth, 0);
  truth.rowRange(0, 243).setTo(0);  // paint next to the horizon is not asked for
  CHECK(scoreLanePixels(lane, truth, 1.0).recall >= 0.9);

  // The same number of dots strewn at random below the horizon, in several frames: no lane line.
  for (std::uint64_t seed = 2; seed < 12; ++seed) {
    cv::Mat im = road(seed);
    cv::RNG rng(seed);
    for (int k = 0; k < 27; ++k) {
      const cv::Point a(rng.uniform(0, 640), rng.uniform(245, 480));
      cv::line(im, a, a + cv::Point(rng.uniform(-5, 6), rng.uniform(-1, 2)), cv::Scalar(235, 235, 235));
    }
    CHECK(LaneDetector(on).detect(im).lanes.empty());
  }
  // A line of dashes that does not run to the vanishing point (a line across the road, seen from aside).
  cv::Mat across = road(13);
  dashes(across, {100, 300}, {600, 330});
  CHECK(LaneDetector(on).detect(across).lanes.empty());
}

// What a chain of dots may not be, also when it runs to the vanishing point: beyond a single solid line that
// is the outermost line on its side (the road's edge: there lie the top of a barrier, rails and the other
// carriageway), or made of blobs thicker across it than paint there (number plates and wheels of the cars
// along a lane). Beyond a double line (a centre line) the other direction's lanes are kept.
TEST_CASE(
    "lanes: far_chains: none beyond a single solid edge line or of thick blobs, lanes beyond a double line") {
  auto road = [] { return noisyRoad(80, 6, 7); };
  const cv::Point2d vp(320, 240);
  // A solid line on the ray from the vanishing point to (x_bottom, 479), from 12 rows below the horizon (the
  // lines do not touch) to the bottom, as wide as it is far: 12 px at the bottom.
  auto solid = [&](cv::Mat& im, double x_bottom) {
    const double x_top = 320 + (x_bottom - 320) * 12 / 239;
    const std::vector<cv::Point> wedge = {cv::Point(cvRound(x_top), 252),
                                          cv::Point(cvRound(x_bottom - 6), 479),
                                          cv::Point(cvRound(x_bottom + 6), 479)};
    cv::fillConvexPoly(im, wedge, cv::Scalar(235, 235, 235), cv::LINE_AA);
  };
  // Far paint along the ray from the vanishing point to (0, 300): dashes 6 px long every 12 px, or blobs 6 px
  // long and 5 px high at the same places.
  auto far = [&](cv::Mat& im, int height) {
    const cv::Point2d to(0, 300), d = (to - vp) / cv::norm(to - vp);
    for (double s = 10; s + 6 < cv::norm(to - vp); s += 12) {
      if (height <= 1) {
        cv::line(im, vp + d * s, vp + d * (s + 6), cv::Scalar(235, 235, 235), 1, cv::LINE_8);
      } else {
        const cv::Point2d c = vp + d * (s + 3);
        cv::rectangle(im, cv::Rect(cvRound(c.x - 3), cvRound(c.y - height / 2.0), 6, height),
                      cv::Scalar(235, 235, 235), cv::FILLED);
      }
    }
  };
  // The chain's polyline: a lane line not extended to the bottom, on the ray to (0, 300).
  auto chains = [](const LaneDetection& d) {
    int n = 0;
    for (const auto& l : d.lanes)
      if (!l.extended && l.points.front().x < 200 && l.points.front().y < 320) ++n;
    return n;
  };
  LaneDetectorOptions o = defaultLanes(), no_edges = o;
  REQUIRE(o.far_chains);
  REQUIRE(o.far_chain_solid_edges);
  no_edges.far_chain_solid_edges = false;

  // The ego lane between two solid lines, far dashes two lanes out beyond the left one.
  cv::Mat edge = road();
  solid(edge, 60);
  solid(edge, 580);
  far(edge, 1);
  const LaneDetection with_edges = LaneDetector(o).detect(edge);
  CHECK(with_edges.lanes.size() == 2);
  CHECK(chains(with_edges) == 0);
  CHECK(chains(LaneDetector(no_edges).detect(edge)) == 1);

  // The left line doubled (a centre line): the dashes beyond it are a lane line of the other direction.
  cv::Mat centre = road();
  solid(centre, 60);
  solid(centre, 84);
  solid(centre, 580);
  far(centre, 1);
  CHECK(chains(LaneDetector(o).detect(centre)) == 1);

  // Blobs 5 px high along the same ray (a dashed line's paint there is 1-2 px thick across it): no chain,
  // also without the edge rule.
  cv::Mat blobs = road();
  solid(blobs, 60);
  solid(blobs, 580);
  far(blobs, 5);
  CHECK(chains(LaneDetector(no_edges).detect(blobs)) == 0);
}

// Far thin paint is blurred below white_lo: solidWhiteRight's dashes two lanes out peak at 170-186 on a road
// at 95, and the hand-made truth has them. With white_strong_lo they are lane paint when they stand out of a
// window a few line widths across and are not warm; a patch of bright concrete or a warm (sunlit concrete,
// barrier) line of the same brightness is not.
TEST_CASE("lanes: white_strong_lo: faint far dashes are lane paint, bright concrete and warm lines are not") {
  auto road = [] {
    cv::Mat im = noisyRoad(95, 4, 11);
    // The ego lane's solid lines (bright, as near paint is) show the vanishing point (320, 240).
    for (const double xb : {40.0, 600.0}) {
      const double xt = 320 + (xb - 320) * 12 / 239;
      const std::vector<cv::Point> wedge = {cv::Point(cvRound(xt), 252), cv::Point(cvRound(xb - 6), 479),
                                            cv::Point(cvRound(xb + 6), 479)};
      cv::fillConvexPoly(im, wedge, cv::Scalar(235, 235, 235), cv::LINE_AA);
    }
    return im;
  };
  // Dashes 2 px thick along the ray from the vanishing point to (-500, 440), one lane out on the left: 30 px
  // of paint every 70 px, in the given colour (BGR).
  const cv::Point2d vp(320, 240), to(-500, 440), d = (to - vp) / cv::norm(to - vp);
  auto dashes = [&](cv::Mat& im, const cv::Scalar& bgr) {
    for (double s = 40; s + 30 < cv::norm(to - vp); s += 70)
      cv::line(im, vp + d * s, vp + d * (s + 30), bgr, 2, cv::LINE_AA);
  };
  cv::Mat truth = cv::Mat::zeros(480, 640, CV_8UC3);
  dashes(truth, cv::Scalar::all(255));
  cv::Mat truth1;
  cv::extractChannel(truth, truth1, 0);
  truth1.rowRange(0, 250).setTo(0);  // paint next to the horizon is not asked for

  LaneDetectorOptions on = defaultLanes(), off = on;
  REQUIRE(on.white_strong_lo > 0);
  off.white_strong_lo = 0;
  auto laneMask = [](const LaneDetection& det) {
    return cv::Mat(det.class_mask == static_cast<int>(MarkingClass::kLaneLine));
  };
  auto recall = [&](const LaneDetection& det) { return scoreLanePixels(laneMask(det), truth1, 2.0).recall; };

  // Neutral white at 175, below white_lo (180, 180, 190): found only with the tier.
  cv::Mat faint = road();
  dashes(faint, cv::Scalar(178, 175, 174));
  const double r_on = recall(LaneDetector(on).detect(faint)), r_off = recall(LaneDetector(off).detect(faint));
  MESSAGE("faint dashes: recall " << r_on << " with white_strong_lo, " << r_off << " without");
  CHECK(r_off < 0.2);
  CHECK(r_on >= 0.6);

  // The same dashes warm (red 30 above blue, as sunlit concrete): not paint.
  cv::Mat warm = road();
  dashes(warm, cv::Scalar(160, 175, 190));
  CHECK(recall(LaneDetector(on).detect(warm)) < 0.2);

  // A patch of bright neutral concrete (175) on the left of the road: nothing of it is marker paint.
  cv::Mat patch = road();
  cv::rectangle(patch, cv::Rect(120, 330, 90, 60), cv::Scalar(175, 175, 175), cv::FILLED);
  const LaneDetection dp = LaneDetector(on).detect(patch);
  CHECK(cv::countNonZero(dp.marker_mask(cv::Rect(120, 330, 90, 60))) < 0.02 * 90 * 60);
}

TEST_CASE("lanes: odd inputs give empty detections, never exceptions") {
  LaneDetector det{defaultLanes()};
  LaneDetection d = det.detect(cv::Mat());
  CHECK(d.marker_mask.empty());
  CHECK(d.lanes.empty());
  d = det.detect(cv::Mat(10, 10, CV_16UC3, cv::Scalar(60000, 60000, 60000)));
  CHECK(d.marker_mask.empty());
  d = det.detect(cv::Mat(1, 1, CV_8UC3, cv::Scalar(255, 255, 255)));
  CHECK(d.marker_mask.size() == cv::Size(1, 1));
  d = det.detect(cv::Mat(48, 64, CV_8UC1, cv::Scalar(255)));  // grey frames are accepted
  CHECK(d.marker_mask.size() == cv::Size(64, 48));
  CHECK(d.lanes.empty());  // a uniform bright frame has no paint standing out of the road
  d = det.detect(cv::Mat(48, 64, CV_8UC4, cv::Scalar(0, 0, 0, 255)));
  CHECK(cv::countNonZero(d.marker_mask) == 0);
}

TEST_CASE("lanes: options check names the key at fault") {
  CHECK(LaneDetectorOptions{}.check().empty());
  CHECK(LaneProjectorOptions{}.check().empty());
  CHECK(OverlayRendererOptions{}.check().empty());
  struct Bad {
    const char* key;
    std::function<void(LaneDetectorOptions&)> set;
  };
  const std::vector<Bad> bad = {
      {"roi_top_fraction", [](auto& o) { o.roi_top_fraction = 1.0; }},
      {"roi_bottom_fraction", [](auto& o) { o.roi_bottom_fraction = 0.4; }},
      {"white_lo",
       [](auto& o) {
         o.white_lo = {200, 0, 0}, o.white_hi = {100, 255, 255};
       }},
      {"yellow_lo",
       [](auto& o) {
         o.yellow_hi = {150, 255, 256};
       }},
      {"blur_ksize", [](auto& o) { o.blur_ksize = 4; }},
      {"blur_sigma", [](auto& o) { o.blur_sigma = -1; }},
      {"canny_low", [](auto& o) { o.canny_low = -5; }},
      {"canny_high", [](auto& o) { o.canny_high = 10; }},
      {"canny_input", [](auto& o) { o.canny_input = "colour"; }},
      {"tophat_width", [](auto& o) { o.tophat_width = 0.9; }},
      {"min_contrast", [](auto& o) { o.min_contrast = 300; }},
      {"far_chain_min_dots", [](auto& o) { o.far_chain_min_dots = 2; }},
      {"white_strong_lo", [](auto& o) { o.white_strong_lo = 300; }},
      {"strong_contrast", [](auto& o) { o.strong_contrast = 0; }},
      {"strong_window_lines", [](auto& o) { o.strong_window_lines = 0.5; }},
      {"strong_max_warmth", [](auto& o) { o.strong_max_warmth = -1; }},
      {"faint_chain_dash_lw", [](auto& o) { o.faint_chain_dash_lw = 30; }},
      {"support_radius_px", [](auto& o) { o.support_radius_px = -1; }},
      {"min_edge_support", [](auto& o) { o.min_edge_support = 1.5; }},
      {"min_component_px", [](auto& o) { o.min_component_px = -1; }},
      {"max_marker_width", [](auto& o) { o.max_marker_width = 2; }},
      {"min_elongation", [](auto& o) { o.min_elongation = -1; }},
      {"max_lane_angle_deg", [](auto& o) { o.max_lane_angle_deg = 120; }},
      {"join_tolerance", [](auto& o) { o.join_tolerance = 0; }},
      {"join_angle_deg", [](auto& o) { o.join_angle_deg = 100; }},
      {"poly_degree", [](auto& o) { o.poly_degree = 3; }},
      {"min_lane_span", [](auto& o) { o.min_lane_span = 2; }},
      {"min_lane_area", [](auto& o) { o.min_lane_area = -0.1; }},
      {"max_lane_blobs", [](auto& o) { o.max_lane_blobs = 0; }},
      {"max_lanes", [](auto& o) { o.max_lanes = -1; }},
      {"polyline_step_px", [](auto& o) { o.polyline_step_px = 0; }},
  };
  for (const Bad& b : bad) {
    LaneDetectorOptions o;
    b.set(o);
    const std::string err = o.check();
    CHECK_MESSAGE(err.find(b.key) != std::string::npos, b.key << " -> '" << err << "'");
    CHECK_THROWS_WITH_AS(LaneDetector{o}, doctest::Contains(b.key), std::invalid_argument);
  }
  LaneProjectorOptions p;
  p.vicinity_px = -1;
  CHECK(p.check().find("vicinity_px") != std::string::npos);
  OverlayRendererOptions r;
  r.line_thickness = 0;
  CHECK(r.check().find("line_thickness") != std::string::npos);
  r = {};
  r.border_px = -2;
  CHECK(r.check().find("border_px") != std::string::npos);

  // Through the YAML mapper: the message names file, section and key.
  auto cfg = ConfigReader::fromText("%YAML:1.0\nlanes:\n  canny_low: 100\n  canny_high: 50\n", "paper.yaml");
  LaneDetectorOptions o;
  CHECK_THROWS_WITH_AS(cfg.section("lanes", o), doctest::Contains("paper.yaml: lanes: canny_high"),
                       ConfigError);
  auto cfg2 = ConfigReader::fromText("%YAML:1.0\nlanes:\n  white_lo: [1, 2]\n", "paper.yaml");
  CHECK_THROWS_WITH_AS(cfg2.section("lanes", o), doctest::Contains("lanes.white_lo"), ConfigError);
  auto cfg3 = ConfigReader::fromText(
      "%YAML:1.0\nlanes:\n  canny_input: mask\n  white_lo: [170, 170, 180]\nprojector:\n  vicinity_px: 7\n"
      "overlay:\n  border_px: 2\n",
      "ok.yaml");
  LaneDetectorOptions lo;
  LaneProjectorOptions po;
  OverlayRendererOptions ro;
  cfg3.section("lanes", lo);
  cfg3.section("projector", po);
  cfg3.section("overlay", ro);
  CHECK_NOTHROW(cfg3.finish());
  CHECK(lo.canny_input == "mask");
  CHECK(lo.white_lo[2] == 180);
  CHECK(po.vicinity_px == 7);
  CHECK(ro.border_px == 2);
}

TEST_CASE("lanes: detect, project and render take a few milliseconds at 640x480") {
  const cv::Mat big = load("udacity-lanelines/test_images/solidYellowCurve2.jpg");
  cv::Mat im;
  cv::resize(big, im, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
  LaneDetector det{defaultLanes()};
  LaneProjector proj{LaneProjectorOptions{}};
  OverlayRenderer ren{OverlayRendererOptions{}};
  const cv::Matx33d H(0.98, 0.02, 6, -0.01, 0.99, 4, 1e-5, 0, 1);
  // Wall time is at the mercy of the shared machine; process CPU time (all of OpenCV's threads) measures the
  // work.
  auto cpu_ms = [] {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
  };
  auto median_ms = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
  };
  std::vector<double> td, tp, tr, cd, cp, cr;
  LaneDetection d;
  ProjectedLanes p;
  for (int i = 0; i < 21; ++i) {
    const double c0 = cpu_ms();
    auto t0 = std::chrono::steady_clock::now();
    d = det.detect(im);
    auto t1 = std::chrono::steady_clock::now();
    const double c1 = cpu_ms();
    p = proj.project(d, H, im.size());
    auto t2 = std::chrono::steady_clock::now();
    const double c2 = cpu_ms();
    const cv::Mat out = ren.render(im, im, H, p);
    auto t3 = std::chrono::steady_clock::now();
    const double c3 = cpu_ms();
    cd.push_back(c1 - c0);
    cp.push_back(c2 - c1);
    cr.push_back(c3 - c2);
    td.push_back(std::chrono::duration<double, std::milli>(t1 - t0).count());
    tp.push_back(std::chrono::duration<double, std::milli>(t2 - t1).count());
    tr.push_back(std::chrono::duration<double, std::milli>(t3 - t2).count());
  }
  MESSAGE("640x480 median wall ms: detect " << median_ms(td) << ", project " << median_ms(tp) << ", render "
                                            << median_ms(tr) << "; median CPU ms: detect " << median_ms(cd)
                                            << ", project " << median_ms(cp) << ", render " << median_ms(cr));
  CHECK(d.lanes.size() >= 2);
  // Generous ceilings (the machine is shared); measured medians are a few ms, see the report. Not under a
  // sanitizer (kSanitizerBuild), which makes the same work several times slower.
  if (!test::kSanitizerBuild) {
    CHECK(median_ms(cd) < 40.0);
    CHECK(median_ms(cp) < 40.0);
    CHECK(median_ms(cr) < 40.0);
  }
}
