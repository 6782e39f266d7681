// RoadPlaneRefiner: the road plane's homography recovered from a far-content start, against exact geometry
// of the synthetic street; the gate that keeps the start when the live road shows nothing; options.
#include <doctest/doctest.h>

#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/config.h"
#include "core/homography.h"
#include "core/lane_metrics.h"
#include "core/rotation.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/renderer.h"
#include "sim/scene.h"
#include "sim/world.h"
#include "stages/lane_detector.h"
#include "stages/lane_projector.h"
#include "stages/road_plane_refiner.h"
#include "test_support.h"

using namespace sd;
using namespace sd::sim;

namespace {

std::shared_ptr<const World> world() {
  static auto w = std::make_shared<const World>(WorldOptions{}, 1);
  return w;
}

RoadPlaneOptions enabledOptions() {
  RoadPlaneOptions o;
  o.enabled = true;
  return o;
}

/// The exact road-plane homography db -> live: many road points projected into both cameras.
cv::Matx33d trueRoadH(const GeoPose& db, const GeoPose& live, const CameraIntrinsics& K, double s0) {
  std::vector<cv::Point2f> a, b;
  const RoadGeometry& road = world()->road();
  for (double s = s0 + 4; s <= s0 + 24; s += 2)
    for (double d = -3; d <= 6; d += 1.5) {
      const Eigen::Vector2d p = road.pointAt(s, d);
      cv::Point2d pa, pb;
      if (Renderer::project(*world(), db, K, Eigen::Vector3d(p.x(), p.y(), 0), pa) &&
          Renderer::project(*world(), live, K, Eigen::Vector3d(p.x(), p.y(), 0), pb)) {
        a.emplace_back(pa);
        b.emplace_back(pb);
      }
    }
  REQUIRE(a.size() >= 8);
  const cv::Mat H = cv::findHomography(a, b, 0);
  REQUIRE_FALSE(H.empty());
  return cv::Matx33d(H);
}

/// Mean distance between two homographies' images of the road region's pixels (every 8th).
double roadError(const cv::Matx33d& A, const cv::Matx33d& B, const cv::Mat& mask) {
  double sum = 0;
  long n = 0;
  for (int y = 0; y < mask.rows; y += 8)
    for (int x = 0; x < mask.cols; x += 8)
      if (mask.at<uchar>(y, x)) {
        const cv::Point2d a = applyH(A, {double(x), double(y)}), b = applyH(B, {double(x), double(y)});
        sum += std::hypot(a.x - b.x, a.y - b.y);
        ++n;
      }
  REQUIRE(n > 0);
  return sum / n;
}

struct Pair {
  GeoPose db, live;
  CameraIntrinsics K;
  cv::Mat db_img, live_img;
  RoadPlaneGeometry geometry;
};

/// A database frame and a worn-paint live frame beside it (lateral, longitudinal and heading offsets).
Pair renderPair(double s, double lateral_m, double ahead_m, double heading_deg) {
  Pair p;
  p.K = CameraIntrinsics::fromFov(75, 640, 480);
  p.db = world()->poseOnRoad(s, 1.75, 1.4, 0.0, 0.0, 0.0);
  p.live = world()->poseOnRoad(s + ahead_m, 1.75 + lateral_m, 1.4, heading_deg, 0.0, 0.0);
  const Scene db_scene(world(), 101), live_scene(world(), 202);  // other parked cars on each drive
  ConditionOptions worn;
  worn.wear = 0.95;
  worn.exposure = 0.92;
  worn.noise_sigma = 2.0;
  p.db_img = Renderer(db_scene).render(p.db, p.K, ConditionOptions{}, 1).image;
  p.live_img = Renderer(live_scene).render(p.live, p.K, worn, 2).image;
  p.geometry.db_camera = p.K;
  p.geometry.live_camera = p.K;
  p.geometry.camera_height_m = 1.4;
  return p;
}

/// What a far-content (facade-dominated) homography tends to: the pure rotation between the two cameras.
cv::Matx33d farH(const Pair& p) {
  return rotationHomography(p.K, p.db.heading_deg, p.db.pitch_deg, p.db.roll_deg, p.K, p.live.heading_deg,
                            p.live.pitch_deg, p.live.roll_deg);
}

}  // namespace

TEST_CASE(
    "road plane: a lateral and longitudinal offset is recovered from a far-content start on worn paint") {
  const RoadPlaneRefiner rp(enabledOptions());
  for (const auto& [s, lat, ahead, head] : {std::tuple{40.0, 0.8, 0.6, 0.5}, std::tuple{20.0, 0.5, -0.5, 0.8},
                                            std::tuple{130.0, 1.0, 0.9, 0.0}}) {
    CAPTURE(s);
    CAPTURE(lat);
    const Pair p = renderPair(s, lat, ahead, head);
    const cv::Matx33d H_true = trueRoadH(p.db, p.live, p.K, s);
    const cv::Mat mask = rp.roadMask(p.geometry);
    REQUIRE(cv::countNonZero(mask) > 0.1 * mask.total());
    const cv::Matx33d H0 = farH(p);
    const RoadPlaneResult r = rp.refine(p.db_img, p.live_img, H0, p.geometry);
    const double before = roadError(H0, H_true, mask), after = roadError(r.H, H_true, mask);
    MESSAGE("road error " << before << " px -> " << after << " px; ZNCC " << r.ncc_start << " -> "
                          << r.ncc_final << ", t = (" << r.t_m[0] << ", " << r.t_m[1] << ", " << r.t_m[2]
                          << ") m; " << r.reason);
    CHECK(before > 20.0);
    REQUIRE(r.refined);
    CHECK(after < 1.0);  // measured 0.38, 0.26, 0.44 px (start 85, 41, 118 px)
    CHECK(r.ncc_final > r.ncc_start);
  }
}

TEST_CASE("road plane: a live road with nothing on it keeps the start homography") {
  const RoadPlaneRefiner rp(enabledOptions());
  Pair p = renderPair(60.0, 0.7, 0.0, 0.0);
  const cv::Mat mask = rp.roadMask(p.geometry);
  // Paint the road region of the live frame black, as the paper's evaluation 1 does.
  p.live_img.setTo(cv::Scalar::all(0), mask);
  const cv::Matx33d H0 = farH(p);
  const RoadPlaneResult r = rp.refine(p.db_img, p.live_img, H0, p.geometry);
  MESSAGE(r.reason);
  CHECK_FALSE(r.refined);
  CHECK(maxDeviationFromIdentity(normalizeH(r.H) * normalizeH(H0).inv()) < 1e-12);
}

TEST_CASE("road plane: options are checked by name, disabled and bad input keep the start") {
  RoadPlaneOptions bad;
  bad.max_range_m = -1;
  CHECK(bad.check().find("max_range_m") != std::string::npos);
  bad = RoadPlaneOptions{};
  bad.pyramid_levels = 0;
  CHECK(bad.check().find("pyramid_levels") != std::string::npos);
  CHECK_THROWS_AS(RoadPlaneRefiner{bad}, std::invalid_argument);
  auto reader = ConfigReader::fromText("%YAML:1.0\nroad_plane:\n  min_gain: 0.05\n  nope: 1\n", "t.yaml");
  RoadPlaneOptions o;
  CHECK_THROWS_WITH_AS(reader.section("road_plane", o), doctest::Contains("nope"), ConfigError);

  const cv::Matx33d H0(1, 0.01, 3, 0, 1, -2, 0, 0, 1);
  RoadPlaneGeometry g;
  g.db_camera = g.live_camera = CameraIntrinsics::fromFov(60, 320, 240);
  const cv::Mat img(240, 320, CV_8UC3, cv::Scalar(90, 90, 90));
  const RoadPlaneResult off = RoadPlaneRefiner(RoadPlaneOptions{}).refine(img, img, H0, g);
  CHECK_FALSE(off.refined);
  CHECK(off.H == H0);
  const RoadPlaneRefiner rp(enabledOptions());
  CHECK_FALSE(rp.refine(cv::Mat(), img, H0, g).refined);
  CHECK_FALSE(rp.refine(img, img, cv::Matx33d::zeros(), g).refined);
  const RoadPlaneResult flat = rp.refine(img, img, H0, g);  // no texture at all
  CHECK_FALSE(flat.refined);
  CHECK(flat.H == H0);
  RoadPlaneGeometry sky = g;
  sky.db_pitch_deg = 80;  // looking up: no road in view
  const RoadPlaneResult up = rp.refine(img, img, H0, sky);
  CHECK_FALSE(up.refined);
  CHECK(up.reason.find("road region") != std::string::npos);
}

namespace {
std::vector<cv::Mat> solidWhiteRight(int count) {
  cv::VideoCapture cap(test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4"), cv::CAP_FFMPEG);
  REQUIRE(cap.isOpened());
  std::vector<cv::Mat> frames;
  cv::Mat f;
  while (static_cast<int>(frames.size()) < count && cap.read(f)) frames.push_back(f.clone());
  REQUIRE(static_cast<int>(frames.size()) == count);
  return frames;
}
}  // namespace

TEST_CASE("road plane: real solidWhiteRight pairs get closer lanes, a painted-out live road is left alone") {
  const auto frames = solidWhiteRight(214);
  // The start: the paper's method (config/paper.yaml, which has no road-plane step), as measured.
  const SafeDriveConfig cfg = loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/paper.yaml");

  const Relocalizer reloc(cfg);
  const LaneProjector projector(cfg.projector);
  const LaneDetector det(cfg.lanes);
  const RoadPlaneRefiner rp(enabledOptions());
  double before = 0, after = 0;
  int n = 0;
  for (int idx : {33, 98, 124, 213}) {
    CAPTURE(idx);
    const cv::Mat& db = frames[static_cast<size_t>(idx / 10 * 10)];
    const cv::Mat& live = frames[static_cast<size_t>(idx)];
    const AlignOutput out = reloc.alignDirect(live, db, "db");
    REQUIRE(out.ok);
    RoadPlaneGeometry g;
    g.db_camera = CameraIntrinsics::fromFov(54, db.cols, db.rows);
    g.live_camera = CameraIntrinsics::fromFov(54, live.cols, live.rows);
    const cv::Mat want = det.detect(live).marker_mask;
    const RoadPlaneResult r = rp.refine(db, live, out.H_refined, g);
    const double b = scoreLanePixels(out.lanes.marker_mask, want, 3).f1;
    const double a =
        scoreLanePixels(projector.project(out.db_lanes, r.H, live.size()).marker_mask, want, 3).f1;
    MESSAGE("live " << idx << ": lane F1 @3px " << b << " -> " << a << " ("
                    << (r.refined ? "accepted" : r.reason) << ")");
    before += b;
    after += a;
    ++n;
    // The live road painted black: nothing to align on, the start must stay.
    cv::Mat black = live.clone();
    black.setTo(cv::Scalar::all(0), rp.roadMask(g));
    const RoadPlaneResult k = rp.refine(db, black, out.H_refined, g);
    CHECK_FALSE(k.refined);
    CHECK(k.H == out.H_refined);
  }
  MESSAGE("mean lane F1 @3px " << before / n << " -> " << after / n);
  CHECK(after / n >= 0.80);  // measured 0.504 -> 0.833
}
