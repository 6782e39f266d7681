#include <doctest/doctest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/camera.h"
#include "core/homography.h"
#include "core/lane_metrics.h"
#include "core/rotation.h"
#include "stages/lane_detector.h"
#include "stages/motion_tracker.h"
#include "stages/visibility_gate.h"
#include "test_support.h"

using namespace sd;

TEST_CASE("motion tracker recovers a known frame-to-frame homography on a real image") {
  const cv::Mat img = cv::imread(test::dataPath("udacity-advanced/test_images/test1.jpg"));
  REQUIRE_FALSE(img.empty());
  MotionTracker tracker({});
  const MotionResult first = tracker.track(img);
  CHECK_FALSE(first.ok);
  CHECK(first.reason == "first frame");
  const cv::Matx33d H_true(1.01, 0.002, 6.0, -0.003, 1.005, -4.0, 1e-6, -2e-6, 1.0);
  cv::Mat moved;
  cv::warpPerspective(img, moved, cv::Mat(H_true), img.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const MotionResult m = tracker.track(moved);
  REQUIRE_MESSAGE(m.ok, m.reason);
  const double err = meanCornerError(m.H, H_true, img.size());
  MESSAGE("corner error of the recovered motion: " << err << " px, " << m.inliers << " inliers");
  CHECK(err < 1.0);
  // The real frame's trees and sky line are above its middle: some inliers are there, not all.
  CHECK(m.inliers_above_middle > 0);
  CHECK(m.inliers_above_middle < m.inliers);
  // The lower half alone (the upper half blanked in both frames): none above the middle.
  MotionTracker road_only({});
  cv::Mat a = img.clone(), b = moved.clone();
  a.rowRange(0, img.rows / 2 + 20).setTo(cv::Scalar(90, 90, 90));
  b.rowRange(0, img.rows / 2 + 20).setTo(cv::Scalar(90, 90, 90));
  road_only.track(a);
  const MotionResult r = road_only.track(b);
  REQUIRE_MESSAGE(r.ok, r.reason);
  CHECK(r.inliers_above_middle == 0);
}

namespace {
cv::Mat paint(const cv::Mat& bgr) {
  cv::Mat m;
  cv::inRange(bgr, cv::Scalar(180, 180, 190), cv::Scalar(255, 255, 255), m);
  m.rowRange(0, bgr.rows * 6 / 10).setTo(0);
  return m;
}

// Mean lane-paint F1 at 2 px between each frame and the previous frame's paint, carried by the tracked motion
// and left where it was. turn_deg_per_frame > 0 turns the camera (the frames are re-rendered by a rotation
// homography), which moves the lanes across the image as a curve or a lane change would.
std::pair<double, double> carriedPaintF1(double turn_deg_per_frame) {
  cv::VideoCapture cap(test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4"), cv::CAP_FFMPEG);
  REQUIRE(cap.isOpened());
  MotionTracker tracker({});
  const CameraIntrinsics K = CameraIntrinsics::fromFov(54, 960, 540);
  cv::Mat prev, raw, cur;
  double f1_motion = 0, f1_static = 0;
  int total = 0;
  for (int i = 0; i < 60 && cap.read(raw); ++i) {
    const cv::Matx33d R = rotationHomography(K, 0, 0, 0, K, turn_deg_per_frame * i, 0, 0);
    cv::warpPerspective(raw, cur, cv::Mat(R), raw.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    const MotionResult m = tracker.track(cur);
    if (i > 0) {
      REQUIRE_MESSAGE(m.ok, "frame " << i << ": " << m.reason);
      cv::Mat warped;
      cv::warpPerspective(paint(prev), warped, cv::Mat(m.H), cur.size(), cv::INTER_NEAREST);
      f1_motion += scoreLanePixels(warped, paint(cur), 2.0).f1;
      f1_static += scoreLanePixels(paint(prev), paint(cur), 2.0).f1;
      ++total;
    }
    prev = cur.clone();
  }
  return {f1_motion / total, f1_static / total};
}
}  // namespace

TEST_CASE("motion tracker on a real drive carries lane paint onto the next frame's paint") {
  const auto [straight_motion, straight_static] = carriedPaintF1(0.0);
  MESSAGE("straight drive: lane paint F1 @2px carried by the motion " << straight_motion << ", left in place "
                                                                      << straight_static);
  // Driving straight the lanes barely move in the image; carrying must not lose them.
  CHECK(straight_motion >= 0.9);
  CHECK(straight_motion >= straight_static - 0.01);
  const auto [turn_motion, turn_static] = carriedPaintF1(0.5);
  MESSAGE("turning 0.5 deg/frame: carried " << turn_motion << ", left in place " << turn_static);
  CHECK(turn_motion >= 0.85);
  CHECK(turn_motion > turn_static + 0.2);
}

TEST_CASE(
    "yawRightDeg: the camera's turn from a frame-to-frame homography, forward motion over the road ignored") {
  const CameraIntrinsics cam = CameraIntrinsics::fromFov(75, 640, 480);
  const cv::Matx33d K = cam.K(), Ki = K.inv();
  for (const double yaw : {3.0, -1.5, 0.0}) {
    CAPTURE(yaw);
    // Turning right by yaw: a point straight ahead appears yaw to the left (OpenCV camera axes, y down).
    const double a = -yaw * 3.14159265358979323846 / 180;
    const cv::Matx33d R(std::cos(a), 0, std::sin(a), 0, 1, 0, -std::sin(a), 0, std::cos(a));
    CHECK(yawRightDeg(K * R * Ki, cam.fx, cam.cx, cam.cy) == doctest::Approx(yaw).epsilon(1e-9));
    // With the camera 1 m forward (c) over a road 1.4 m below (n down; the road's homography
    // K R (I - c n^T / d) K^-1): the principal point lies on the horizon, so the road's parallax does not
    // change the turn.
    const cv::Matx31d c(0, 0, 1.0), n(0, 1, 0);
    const cv::Matx33d H = K * R * (cv::Matx33d::eye() - c * n.t() * (1.0 / 1.4)) * Ki;
    CHECK(yawRightDeg(H, cam.fx, cam.cx, cam.cy) == doctest::Approx(yaw).epsilon(1e-9));
  }
  CHECK(std::isnan(yawRightDeg(cv::Matx33d::zeros(), cam.fx, cam.cx, cam.cy)));
}

TEST_CASE("motion tracker: bad frames are a reason, not a crash") {
  MotionTracker tracker({});
  CHECK_FALSE(tracker.track(cv::Mat()).ok);
  CHECK_FALSE(tracker.track(cv::Mat(4, 4, CV_8UC3, cv::Scalar::all(0))).ok);
  tracker.track(cv::Mat(240, 320, CV_8UC3, cv::Scalar::all(90)));
  const MotionResult flat = tracker.track(cv::Mat(240, 320, CV_8UC3, cv::Scalar::all(90)));
  CHECK_FALSE(flat.ok);
  CHECK_FALSE(flat.reason.empty());
  MotionTrackerOptions bad;
  bad.working_scale = 2;
  CHECK(bad.check().find("working_scale") != std::string::npos);
}

TEST_CASE("visibility gate: a projected lane is 'live' only where the live frame shows its paint") {
  LaneDetection live;
  live.marker_mask = cv::Mat::zeros(240, 320, CV_8U);
  cv::line(live.marker_mask, {100, 239}, {150, 120}, cv::Scalar(255), 5);
  for (int i = 0; i < 3; ++i) cv::line(live.marker_mask, {200 + i, 239}, {200 + i, 120}, cv::Scalar(255), 5);
  LanePolyline seen{{{100, 239}, {150, 120}}, "white"}, unseen{{{280, 239}, {260, 120}}, "yellow"};
  VisibilityGate gate({});
  const VisibilityResult r = gate.assess(live, {seen, unseen}, 0.8);
  REQUIRE(r.lanes.size() == 2);
  CHECK(r.live_lanes_visible);
  CHECK(r.lanes[0].source == "live");
  CHECK(r.lanes[0].confidence > 0.9);
  CHECK(r.lanes[1].source == "database");
  CHECK(r.lanes[1].confidence == doctest::Approx(0.8));
  const VisibilityResult none = gate.assess(LaneDetection{}, {seen}, 0.5);
  CHECK_FALSE(none.live_lanes_visible);
  CHECK(none.lanes[0].source == "database");
}
