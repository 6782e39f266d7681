// LaneFusion: the projected database lanes checked against (and fitted to) the lanes the live frame shows.
// The truth is exact road geometry: lane lines on a flat road seen by a pinhole camera at known positions.
#include <doctest/doctest.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "core/camera.h"
#include "core/homography.h"
#include "pipeline/relocalizer.h"
#include "stages/lane_fusion.h"

using namespace sd;

namespace {

constexpr double kHeight = 1.4;

// Mask of lane lines at the given lateral positions (metres, right positive) on a flat road, seen by a
// level camera (pitch 0) at lateral position cam_x and yawed by yaw_deg (positive: turned right).
cv::Mat roadLines(const CameraIntrinsics& K, const std::vector<double>& lines_x, double cam_x, double yaw_deg,
                  int thickness = 3, std::vector<LanePolyline>* polylines = nullptr, double z_max = 60.0) {
  cv::Mat m = cv::Mat::zeros(K.height, K.width, CV_8U);
  const double c = std::cos(yaw_deg * M_PI / 180), s = std::sin(yaw_deg * M_PI / 180);
  for (double lx : lines_x) {
    std::vector<cv::Point> pts;
    for (double z = 4.0; z <= z_max; z += 0.5) {
      // World: x right, y down, z forward; camera rotated by yaw about y.
      const double X = lx - cam_x, Y = kHeight, Z = z;
      const double xc = c * X - s * Z, zc = s * X + c * Z;
      if (zc <= 0.1) continue;
      pts.emplace_back(static_cast<int>(std::lround(K.fx * xc / zc + K.cx)),
                       static_cast<int>(std::lround(K.fy * Y / zc + K.cy)));
    }
    cv::polylines(m, pts, false, cv::Scalar(255), thickness, cv::LINE_8);
    if (polylines) {
      LanePolyline l;
      for (const cv::Point& p : pts) l.points.emplace_back(p);
      polylines->push_back(l);
    }
  }
  return m;
}

// What the live detector gives for lane lines it sees: their paint and the polylines it fitted to them.
LaneDetection liveLanes(const CameraIntrinsics& K, const std::vector<double>& lines_x, double cam_x,
                        double yaw_deg, int thickness, double z_max = 60.0) {
  LaneDetection d;
  d.marker_mask = roadLines(K, lines_x, cam_x, yaw_deg, thickness, &d.lanes, z_max);
  return d;
}

LaneDetection detection(const cv::Mat& mask) {
  LaneDetection d;
  d.marker_mask = mask;
  return d;
}

// Share of the truth mask's pixels within r px of the warped db mask.
double coverage(const cv::Mat& db_mask, const cv::Matx33d& H, const cv::Mat& truth, double r) {
  cv::Mat warped, dist;
  cv::warpPerspective(db_mask, warped, cv::Mat(H), truth.size(), cv::INTER_NEAREST);
  cv::distanceTransform(warped == 0, dist, cv::DIST_L2, 3);
  long n = 0, ok = 0;
  for (int y = 0; y < truth.rows; ++y)
    for (int x = 0; x < truth.cols; ++x)
      if (truth.at<uchar>(y, x)) {
        ++n;
        ok += dist.at<float>(y, x) <= r;
      }
  return n ? static_cast<double>(ok) / n : 0.0;
}

LaneFusionOptions enabled() {
  LaneFusionOptions o;
  o.enabled = true;
  o.camera_height_m = kHeight;
  return o;
}

}  // namespace

TEST_CASE("LaneFusion fits a lateral offset of the live camera from exact road geometry") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const std::vector<double> lines{-5.25, -1.75, 1.75, 5.25};
  const cv::Mat db = roadLines(K, lines, 0.0, 0.0);
  for (double offset : {-0.6, -0.3, 0.4, 0.7}) {
    CAPTURE(offset);
    const cv::Mat live = roadLines(K, lines, offset, 0.0);
    const LaneFusion f(enabled());
    // The start alignment: identity, i.e. the projection puts the lanes where the database camera saw them.
    const LaneFusionResult r = f.fuse(detection(db), cv::Matx33d::eye(), detection(live), K);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kConfirmed));
    CHECK(r.corrected);
    CHECK(r.agreement_after > 0.9);
    CHECK(r.agreement_after > r.agreement_before);
    // The live camera moved right by `offset`, so the road moved left by the same amount in its axes.
    CHECK(std::abs(r.lateral_m + offset) < 0.06);
    CHECK(std::abs(r.yaw_deg) < 0.2);
    CHECK(coverage(db, r.H, live, 2.0) > 0.95);
  }
}

TEST_CASE("LaneFusion fits a yaw error together with a lateral offset") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const std::vector<double> lines{-1.75, 1.75, 5.25};
  const cv::Mat db = roadLines(K, lines, 0.0, 0.0);
  const cv::Mat live = roadLines(K, lines, 0.3, 0.8);
  const LaneFusion f(enabled());
  const LaneFusionResult r = f.fuse(detection(db), cv::Matx33d::eye(), detection(live), K);
  CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kConfirmed));
  CHECK(coverage(db, r.H, live, 2.0) > 0.9);
  CHECK(coverage(db, cv::Matx33d::eye(), live, 2.0) < 0.5);
}

TEST_CASE("LaneFusion rejects a projection that contradicts the live lanes") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const std::vector<double> lines{-1.75, 1.75};
  const cv::Mat db = roadLines(K, lines, 0.0, 0.0);
  // A wrong alignment (another place's view, a degenerate fit): the lanes turned by 40 degrees about the
  // bottom of the image (not about their vanishing point, which a lateral offset would mimic), far beyond
  // what the lateral/yaw/pitch correction may absorb.
  const cv::Mat rot = cv::getRotationMatrix2D(cv::Point2f(320, 470), 40, 1.0);
  cv::Matx33d H = cv::Matx33d::eye();
  for (int r = 0; r < 2; ++r)
    for (int c = 0; c < 3; ++c) H(r, c) = rot.at<double>(r, c);
  const LaneFusion f(enabled());
  SUBCASE("the live frame sees the lines as far as the database view does") {
    const LaneDetection live = liveLanes(K, lines, 0.0, 0.0, 5);  // paint as wide as near lane lines are
    REQUIRE(cv::countNonZero(live.marker_mask) >= LaneFusionOptions{}.reject_min_live_lane_px);
    const LaneFusionResult r = f.fuse(detection(db), H, live, K);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kRejected));
    CHECK(r.agreement_after < 0.2);
    CHECK(r.live_on_lane_px == cv::countNonZero(live.marker_mask));
    // The right alignment of the same lanes is confirmed as it is.
    const LaneFusionResult ok = f.fuse(detection(db), cv::Matx33d::eye(), live, K);
    CHECK(std::string(toString(ok.decision)) == toString(FusionDecision::kConfirmed));
    CHECK_FALSE(ok.corrected);
  }
  SUBCASE(
      "night: the live frame sees only the near lines its headlights light, far less than the projection") {
    // The database view shows the edge lines too, which the live headlights do not reach.
    const cv::Mat db_all = roadLines(K, {-5.25, -1.75, 1.75, 5.25}, 0.0, 0.0, 5);
    const LaneDetection live = liveLanes(K, lines, 0.0, 0.0, 3, 9.0);
    // Another place's view: its lanes shifted 300 px to the side and 30 up (not a lateral offset of the
    // camera, which would turn them about their vanishing point).
    const cv::Matx33d H_wrong(1, 0, 300, 0, 1, -30, 0, 0, 1);
    cv::Mat warped;
    cv::warpPerspective(db_all, warped, cv::Mat(H_wrong), db.size(), cv::INTER_NEAREST);
    REQUIRE(cv::countNonZero(live.marker_mask) >= LaneFusionOptions{}.reject_min_live_lane_px);
    REQUIRE(cv::countNonZero(live.marker_mask) < 0.4 * cv::countNonZero(warped));
    const LaneFusionResult r = f.fuse(detection(db_all), H_wrong, live, K);
    INFO("agreement ", r.agreement_before, " -> ", r.agreement_after, ", on lanes ", r.live_on_lane_px);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kRejected));
    const LaneFusionResult ok = f.fuse(detection(db_all), cv::Matx33d::eye(), live, K);
    CHECK(std::string(toString(ok.decision)) == toString(FusionDecision::kConfirmed));
  }
}

TEST_CASE("LaneFusion does not reject an alignment over paint with no lane shape (snow)") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const cv::Mat db = roadLines(K, {-1.75, 1.75}, 0.0, 0.0);
  // Snow: a bright field of wheel tracks and patches the live detector takes for paint, without a lane line.
  cv::Mat live = cv::Mat::zeros(480, 640, CV_8U);
  for (int k = 0; k < 40; ++k)
    cv::rectangle(live, cv::Rect(10 + 15 * k, 300 + 20 * (k % 8), 8, 14), 255, cv::FILLED);
  REQUIRE(cv::countNonZero(live) >= LaneFusionOptions{}.reject_min_live_lane_px);
  const LaneFusion f(enabled());
  const LaneFusionResult r =
      f.fuse(detection(db), cv::Matx33d(1, 0.6, -150, 0, 1, 0, 0, 0, 1), detection(live), K);
  CHECK(r.agreement_after < 0.2);
  CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kUnchecked));
  CHECK(r.live_on_lane_px == 0);
}

TEST_CASE("LaneFusion does not reject an alignment over a few stray live pixels") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const cv::Mat db = roadLines(K, {-1.75, 1.75}, 0.0, 0.0);
  // Snow: wheel tracks and bright patches the live detector takes for paint, nowhere near the lanes.
  cv::Mat live = cv::Mat::zeros(480, 640, CV_8U);
  for (int k = 0; k < 12; ++k)
    cv::rectangle(live, cv::Rect(20 + 50 * k, 300 + 10 * (k % 3), 6, 10), 255, cv::FILLED);
  const int px = cv::countNonZero(live);
  REQUIRE(px >= LaneFusionOptions{}.min_live_lane_px);
  REQUIRE(px < LaneFusionOptions{}.reject_min_live_lane_px);
  const LaneFusion f(enabled());
  const LaneFusionResult r = f.fuse(detection(db), cv::Matx33d::eye(), detection(live), K);
  CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kUnchecked));
  CHECK_FALSE(r.corrected);
  CHECK(cv::norm(cv::Mat(r.H), cv::Mat(cv::Matx33d::eye())) < 1e-12);
}

TEST_CASE(
    "LaneFusion with markings_near_px fits to the live lane lines, not to patches classed as markings") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const std::vector<double> lines{-1.75, 1.75};
  const double offset = 0.5;
  // The live frame: its two lane lines (class lane line), and snow patches between them that the detector
  // classed as stop lines, twice as many pixels as the lines.
  LaneDetection live = liveLanes(K, lines, offset, 0.0, 3);
  live.class_mask = cv::Mat::zeros(live.marker_mask.size(), CV_8U);
  live.class_mask.setTo(static_cast<int>(MarkingClass::kLaneLine), live.marker_mask);
  cv::Mat patches = cv::Mat::zeros(live.marker_mask.size(), CV_8U);
  // Rows 345, 370 and 395, about 20 px or more from the lines where both cameras see them.
  const int cx[3][3] = {{250, 310, 360}, {230, 300, 370}, {200, 280, 360}};
  const int ax[3] = {24, 32, 32};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      cv::ellipse(patches, cv::Point(cx[r][c], 345 + 25 * r), cv::Size(ax[r], 14), 0, 0, 360, 255,
                  cv::FILLED);
  REQUIRE(cv::countNonZero(patches & live.marker_mask) == 0);
  REQUIRE(cv::countNonZero(patches) >= 2 * cv::countNonZero(live.marker_mask));
  // And a stop line across the lane that the clear view has too (across the road: the same rows from both).
  cv::Mat stop = cv::Mat::zeros(live.marker_mask.size(), CV_8U);
  cv::rectangle(stop, cv::Rect(200, 448, 240, 8), 255, cv::FILLED);
  live.class_mask.setTo(static_cast<int>(MarkingClass::kStopLine), patches | stop);
  live.marker_mask |= patches | stop;
  // The database view: the same lines seen from the lane's centre, and that stop line.
  LaneDetection db = detection(roadLines(K, lines, 0.0, 0.0));
  cv::rectangle(db.marker_mask, cv::Rect(200, 448, 240, 8), 255, cv::FILLED);
  const cv::Mat truth = roadLines(K, lines, offset, 0.0);

  LaneFusionOptions o = enabled();
  const LaneFusionResult all = LaneFusion(o).fuse(db, cv::Matx33d::eye(), live, K);
  o.markings_near_px = 20;
  const LaneFusionResult near = LaneFusion(o).fuse(db, cv::Matx33d::eye(), live, K);
  // The patches are left out, the stop line is kept: the projection is confirmed and moved onto the lines.
  const int not_patches = cv::countNonZero(live.marker_mask) - cv::countNonZero(patches);
  CHECK(near.live_lane_px >= not_patches);
  CHECK(near.live_lane_px <= not_patches + cv::countNonZero(patches) / 20);
  CHECK(std::string(toString(near.decision)) == toString(FusionDecision::kConfirmed));
  CHECK(std::abs(near.lateral_m + offset) < 0.06);
  CHECK(coverage(roadLines(K, lines, 0.0, 0.0), near.H, truth, 2.0) > 0.95);
  // With every live pixel, the patches make it look unconfirmed (the premise of the option).
  CHECK(all.live_lane_px == cv::countNonZero(live.marker_mask));
  CHECK(all.agreement_after < near.agreement_after);
  CHECK(std::string(toString(all.decision)) != toString(FusionDecision::kConfirmed));
}

TEST_CASE("LaneFusion leaves the projection alone when the live frame shows no paint or fusion is off") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const cv::Mat db = roadLines(K, {-1.75, 1.75}, 0.0, 0.0);
  const cv::Matx33d H(1, 0, 3, 0, 1, -2, 0, 0, 1);
  {
    const LaneFusion f(enabled());
    const LaneFusionResult r = f.fuse(detection(db), H, detection(cv::Mat::zeros(480, 640, CV_8U)), K);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kNoLiveLanes));
    CHECK(cv::norm(cv::Mat(r.H), cv::Mat(H)) < 1e-12);
  }
  {
    LaneFusionOptions o;  // the paper: off
    const LaneFusion f(o);
    const LaneFusionResult r = f.fuse(detection(db), H, detection(roadLines(K, {-1.5, 2.0}, 0, 0)), K);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kDisabled));
    CHECK(cv::norm(cv::Mat(r.H), cv::Mat(H)) < 1e-12);
  }
}

TEST_CASE("the relocalizer draws with the road fit's start when the live lanes agree with it, not the fit") {
  SafeDriveConfig cfg = loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml");
  cfg.fusion.camera_height_m = kHeight;
  REQUIRE(cfg.fusion.enabled);
  const Relocalizer reloc(cfg);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const std::vector<double> lines{-1.75, 1.75};
  const LaneDetection db = detection(roadLines(K, lines, 0.0, 0.0));
  const cv::Matx33d H_start = cv::Matx33d::eye();  // the right alignment: live and database at one place
  RoadPlaneResult fit;  // a road fit pulled away (night: the headlights' pool moves with the car)
  fit.refined = true;
  fit.H = cv::Matx33d(1, 0, 300, 0, 1, -30, 0, 0, 1);
  SUBCASE("the live frame shows its lanes: the start is drawn, and the reason says why") {
    const RoadPlaneResult r =
        reloc.checkRoadAgainstLive(fit, H_start, db, liveLanes(K, lines, 0, 0, 5, 15), K);
    CHECK_FALSE(r.refined);
    CHECK(r.H == H_start);
    CHECK(r.reason.find("live lanes agree better") != std::string::npos);
  }
  SUBCASE("the live frame shows no paint (snow, worn): the road fit stays") {
    const RoadPlaneResult r =
        reloc.checkRoadAgainstLive(fit, H_start, db, detection(cv::Mat::zeros(480, 640, CV_8U)), K);
    CHECK(r.refined);
    CHECK(r.H == fit.H);
  }
  SUBCASE("the live lanes agree with the road fit, not with its start: the fit stays") {
    RoadPlaneResult good;  // H = identity: the truth
    good.refined = true;
    const RoadPlaneResult r =
        reloc.checkRoadAgainstLive(good, fit.H, db, liveLanes(K, lines, 0, 0, 5, 15), K);
    CHECK(r.refined);
    CHECK(r.H == cv::Matx33d::eye());
  }
}

namespace {

// A solid line at x = 1.75 m and a dashed one at x = -1.75 m (3 m of paint, 9 m of gap, the period starting
// at world z = 0) on a flat road, seen by a camera at world z = cam_z, pitched up by pitch_deg (unknown to
// the fit, which assumes a level camera). The polylines carry the detector's style.
LaneDetection dashedRoad(const CameraIntrinsics& K, double cam_z, double pitch_deg) {
  LaneDetection d;
  d.marker_mask = cv::Mat::zeros(K.height, K.width, CV_8U);
  const double c = std::cos(pitch_deg * M_PI / 180), s = std::sin(pitch_deg * M_PI / 180);
  auto project = [&](double x, double z) {  // camera: y down; pitched up: the road rises in the image
    const double yc = c * kHeight + s * z, zc = -s * kHeight + c * z;
    return cv::Point2d(K.fx * x / zc + K.cx, K.fy * yc / zc + K.cy);
  };
  for (double lx : {1.75, -1.75}) {
    const bool dashed = lx < 0;
    LanePolyline l;
    l.style = dashed ? "dashed" : "solid";
    std::vector<cv::Point> run;
    auto flush = [&] {
      if (run.size() >= 2) cv::polylines(d.marker_mask, run, false, cv::Scalar(255), 3, cv::LINE_8);
      run.clear();
    };
    for (double z = 4.0; z <= 60.0; z += 0.25) {
      const cv::Point2d p = project(lx, z);
      l.points.emplace_back(static_cast<float>(p.x), static_cast<float>(p.y));
      const double phase = std::fmod(cam_z + z, 12.0);
      if (!dashed || phase < 3.0)
        run.emplace_back(static_cast<int>(std::lround(p.x)), static_cast<int>(std::lround(p.y)));
      else
        flush();
    }
    flush();
    d.lanes.push_back(l);
  }
  return d;
}

}  // namespace

TEST_CASE("LaneFusion shifts the projection along the road until its dashes lie on the live ones") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(60, 640, 480);
  for (double pitch : {0.0, 2.0}) {
    // The database camera 5 m behind the live one; the start alignment is identity (a homography of distant
    // scenery leaves the dashes where the database camera saw them).
    const LaneDetection db = dashedRoad(K, 0.0, pitch), live = dashedRoad(K, 5.0, pitch);
    CAPTURE(pitch);
    LaneFusionOptions o = enabled();
    const LaneFusionResult off = LaneFusion(o).fuse(db, cv::Matx33d::eye(), live, K);
    CHECK(off.along_m == 0.0);
    CHECK(coverage(db.marker_mask, off.H, live.marker_mask, 2.0) < 0.85);  // the premise: dashes in the gaps
    o.along_max_m = 7.0;
    const LaneFusionResult r = LaneFusion(o).fuse(db, cv::Matx33d::eye(), live, K);
    MESSAGE("pitch " << pitch << ": along " << r.along_m << " m, agreement " << r.agreement_before << " -> "
                     << r.agreement_after);
    CHECK(std::string(toString(r.decision)) == toString(FusionDecision::kConfirmed));
    // The road came 5 m nearer; +7 m (a dash period the other way) would leave the near road uncovered.
    CHECK(std::abs(r.along_m + 5.0) < 0.4);
    CHECK(r.agreement_after > r.agreement_before + 0.1);
    CHECK(coverage(db.marker_mask, r.H, live.marker_mask, 2.0) > 0.9);
  }
}

TEST_CASE("LaneFusionOptions::check names the key at fault") {
  LaneFusionOptions o;
  CHECK(o.check().empty());
  o.reject_agreement = 0.9;
  CHECK(o.check().find("reject_agreement") != std::string::npos);
  o = LaneFusionOptions{};
  o.reject_min_on_lane_share = 1.5;
  CHECK(o.check().find("reject_min_on_lane_share") != std::string::npos);
  o = LaneFusionOptions{};
  o.prefer_start_margin = -0.1;
  CHECK(o.check().find("prefer_start_margin") != std::string::npos);
  o = LaneFusionOptions{};
  o.lateral_step_m = 0;
  CHECK(o.check().find("lateral_step_m") != std::string::npos);
  o = LaneFusionOptions{};
  o.along_max_m = -1;
  CHECK(o.check().find("along_max_m") != std::string::npos);
  o = LaneFusionOptions{};
  o.lateral_step_m = 0;
  bool threw = false;
  try {
    const LaneFusion f(o);
  } catch (const std::invalid_argument& e) {
    threw = true;
    CHECK(std::string(e.what()).find("fusion: 'lateral_step_m'") != std::string::npos);
  }
  CHECK(threw);
}
