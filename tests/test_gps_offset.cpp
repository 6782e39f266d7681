// The GPS error as a temporal state (gps_offset, off by default: no gain on every seed, README "Figures"):
// PriorAligner::livePose (the live pose a road homography implies, the inverse of PriorAligner::align),
// GpsOffset (the filtered error across the road and of the heading), and the two through `safedrive replay`.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/camera.h"
#include "core/geodesy.h"
#include "stages/gps_offset.h"
#include "stages/prior_alignment.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

constexpr double kPi = 3.14159265358979323846;

View databaseView(double lat, double lon, double heading_deg) {
  View db;
  db.pose.lat_deg = lat;
  db.pose.lon_deg = lon;
  db.pose.heading_deg = heading_deg;
  db.pose.pitch_deg = 1.0;
  db.fov_deg = 75;
  db.camera_height_m = 1.6;
  db.image = cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(0));
  return db;
}

/// The pose `right_m` to the right and `ahead_m` ahead of (lat, lon) along heading_deg.
GeoPose beside(double lat, double lon, double heading_deg, double ahead_m, double right_m) {
  const double a = heading_deg * kPi / 180;
  const LatLon p = LocalEnu(lat, lon).toGeo(Eigen::Vector3d(
      ahead_m * std::sin(a) + right_m * std::cos(a), ahead_m * std::cos(a) - right_m * std::sin(a), 0));
  GeoPose g;
  g.lat_deg = p.lat_deg;
  g.lon_deg = p.lon_deg;
  g.heading_deg = heading_deg;
  return g;
}

/// Metres ahead and to the right of `from` (along its heading) to `to`.
void offsetOf(const GeoPose& from, const GeoPose& to, double& ahead_m, double& right_m) {
  const Eigen::Vector3d d = LocalEnu(from.lat_deg, from.lon_deg).toEnu(to.lat_deg, to.lon_deg);
  const double a = from.heading_deg * kPi / 180;
  ahead_m = d.x() * std::sin(a) + d.y() * std::cos(a);
  right_m = d.x() * std::cos(a) - d.y() * std::sin(a);
}

}  // namespace

TEST_CASE("livePose inverts the road homography of the poses: position, heading and camera height") {
  const double lat0 = 60.1699, lon0 = 24.9384;
  const View db = databaseView(lat0, lon0, 30);
  PriorAlignmentOptions o;
  o.enabled = true;
  o.live_camera_height_m = 1.3;
  const PriorAligner aligner(o);
  const CameraIntrinsics K_live = CameraIntrinsics::fromFov(60, 640, 480);
  for (const auto& [ahead, right, turn, pitch, roll] :
       {std::tuple{6.0, 0.8, 3.0, -1.0, 0.5}, std::tuple{-4.0, -2.5, -4.0, 0.5, -1.0},
        std::tuple{0.0, 3.4, 0.0, 0.0, 0.0}}) {
    CAPTURE(ahead);
    CAPTURE(right);
    GeoPose live = beside(lat0, lon0, 30, ahead, right);
    live.heading_deg = 30 + turn;
    live.pitch_deg = pitch;
    live.roll_deg = roll;
    const PriorAlignmentResult r = aligner.align(db, live, K_live);
    REQUIRE_MESSAGE(r.ok, r.reason);
    // H is known only up to scale and sign: the pose must not depend on either.
    for (double scale : {1.0, -2.5}) {
      const LivePoseFromH p = aligner.livePose(db, r.H * scale, K_live);
      REQUIRE_MESSAGE(p.ok, p.reason);
      double da = 0, dr = 0;
      offsetOf(live, p.pose, da, dr);
      CHECK(std::hypot(da, dr) < 0.01);
      CHECK(angleDiffDeg(p.pose.heading_deg, live.heading_deg) == doctest::Approx(0.0).epsilon(1e-3));
      CHECK(p.pose.pitch_deg == doctest::Approx(pitch).epsilon(1e-3));
      CHECK(p.pose.roll_deg == doctest::Approx(roll).epsilon(1e-3));
      CHECK(p.height_m == doctest::Approx(1.3).epsilon(1e-4));
      CHECK(p.lateral_m == doctest::Approx(r.lateral_m).epsilon(1e-3));
    }
  }
}

TEST_CASE(
    "livePose: a rotation about the database camera leaves the camera there, a stretched image is none") {
  const View db = databaseView(45.0, 7.0, 200);
  PriorAlignmentOptions o;
  o.enabled = true;
  const PriorAligner aligner(o);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  // The same camera turned 2 deg right: H = K R K^-1, a homography of distant scenery.
  const double a = 2 * kPi / 180;
  const cv::Matx33d R(std::cos(a), 0, -std::sin(a), 0, 1, 0, std::sin(a), 0, std::cos(a));
  const LivePoseFromH p = aligner.livePose(db, K.K() * R * K.K().inv(), K);
  REQUIRE_MESSAGE(p.ok, p.reason);
  double da = 0, dr = 0;
  offsetOf(db.pose, p.pose, da, dr);
  CHECK(std::hypot(da, dr) < 0.01);
  CHECK(p.height_m == doctest::Approx(1.6).epsilon(1e-4));
  CHECK(std::abs(angleDiffDeg(p.pose.heading_deg, 202.0)) < 0.01);
  // A fit that squashed the image to half its height about the centre (as a wrong photometric road fit can)
  // leaves the road's directions alone: it is a camera over the road, at another height (the pipeline
  // refuses it by gps_offset.max_height_error_m).
  const cv::Matx33d squash(1, 0, 0, 0, 0.5, 120, 0, 0, 1);
  const LivePoseFromH q = aligner.livePose(db, squash, K);
  REQUIRE_MESSAGE(q.ok, q.reason);
  CHECK(std::abs(q.height_m - 1.6) > 0.5);
  // One that stretches the image sideways maps the road's axes to unequal lengths: no camera over the road.
  const cv::Matx33d stretch(1.5, 0, -160, 0, 1, 0, 0, 0, 1);
  const LivePoseFromH w = aligner.livePose(db, stretch, K);
  CHECK_FALSE(w.ok);
  CHECK(w.reason.find("not the road homography") != std::string::npos);
}

TEST_CASE("GpsOffset: a measured error across the road corrects the next poses, and fades as time passes") {
  GpsOffsetOptions o;
  o.enabled = true;
  o.correlation_s = 10;
  o.sigma_m = 5;
  const double lat0 = 44.97, lon0 = -93.27, heading = 218;
  GpsOffset f(o);
  const GeoPose gps = beside(lat0, lon0, heading, 0, 0);
  CHECK_FALSE(f.active(0));
  CHECK(f.sigmaM(0, gps) == doctest::Approx(5.0));
  double da = 0, dr = 0;
  offsetOf(gps, f.corrected(0, gps), da, dr);
  CHECK(std::hypot(da, dr) < 1e-6);  // nothing measured: the pose as it is
  // The alignment puts the camera 3 m to the right and 4 m ahead of its GPS fix, turned 2 deg right: only
  // the error across the road (as the measured camera looks) and of the heading is taken.
  const double turn = 2 * kPi / 180;
  GeoPose m = beside(lat0, lon0, heading, 4, 3);
  m.heading_deg = heading + 2;
  f.measured(1.0, gps, m, 0.1);
  REQUIRE(f.active(1.0));
  const double across = 3.0 * std::cos(turn) - 4.0 * std::sin(turn);
  CHECK(f.lateralM(1.0, gps) == doctest::Approx(across).epsilon(0.01));
  CHECK(f.headingDeg(1.0, gps) == doctest::Approx(2.0).epsilon(0.02));
  CHECK(f.sigmaM(1.0, gps) < 0.11);
  // The next frame's fix, 7 m further on: corrected by the same error, across the corrected heading, and
  // nothing along the road.
  const GeoPose next = beside(lat0, lon0, heading, 7, 0);
  const GeoPose c = f.corrected(1.1, next);
  offsetOf(next, c, da, dr);
  CHECK(dr == doctest::Approx(across * std::cos(turn)).epsilon(0.02));
  CHECK(da == doctest::Approx(-across * std::sin(turn)).epsilon(0.1));
  // (the heading error decorrelates within heading_correlation_s, 1 s by default)
  CHECK(angleDiffDeg(heading, c.heading_deg) == doctest::Approx(2.0 * std::exp(-0.1)).epsilon(0.03));
  // With no further measurement the correction relaxes (correlation time 10 s) and its uncertainty grows
  // back towards the GPS's own.
  CHECK(f.lateralM(11.0, gps) == doctest::Approx(f.lateralM(1.0, gps) * std::exp(-1.0)).epsilon(0.01));
  CHECK(f.sigmaM(3.0, gps) > f.sigmaM(1.5, gps));
  CHECK(f.sigmaM(100.0, gps) == doctest::Approx(5.0).epsilon(0.01));
  // A second measurement is weighed against the prediction: with equal uncertainties, halfway.
  GpsOffset g(o);
  g.measured(0.0, gps, beside(lat0, lon0, heading, 0, 1.0), 1.0);
  const double prior_var = std::pow(g.sigmaM(0.0, gps), 2);
  g.measured(0.0, gps, beside(lat0, lon0, heading, 0, 2.0), std::sqrt(prior_var));
  CHECK(g.lateralM(0.0, gps) == doctest::Approx(1.0 + 0.5 * (2.0 - 1.0) * 1.0).epsilon(0.05));
  g.reset();
  CHECK_FALSE(g.active(0));
}

TEST_CASE(
    "GpsOffset dead_reckoning: the measured camera is moved on by the GPS's distance, its line across the "
    "road "
    "held while the GPS error wanders") {
  GpsOffsetOptions o;
  o.enabled = true;
  o.mode = "dead_reckoning";
  const double lat0 = 44.97, lon0 = -93.27, heading = 218;
  GpsOffset f(o);
  // The car drives straight along `heading`, 1.2 m right of the line through (lat0, lon0), at 10 m/s; at
  // t = 0 an alignment measures it there (turned 0.5 deg off the road, as a measurement is).
  GeoPose m = beside(lat0, lon0, heading, 0, 1.2);
  m.heading_deg = heading + 0.5;
  // The GPS error: 4 m to the left and 3 m ahead at t = 0, then 2 m to the right and 5 m behind at 1 s
  // (a new fix: a 10 s Gauss-Markov error of 5 m jumps by about 2 m per fix).
  const GeoPose gps0 = beside(lat0, lon0, heading, 3, 1.2 - 4);
  f.measured(0.0, gps0, m, 0.3);
  REQUIRE(f.active(0.0));
  CHECK(f.sigmaM(0.0, gps0) == doctest::Approx(0.3).epsilon(0.01));
  const GeoPose gps1 = beside(lat0, lon0, heading, 10 - 5, 1.2 + 2);
  const GeoPose c = f.corrected(1.0, gps1);
  // Across the road: where the measured camera's line puts it after the GPS's displacement (2 m along the
  // road, its error there fell by 8 m, and 6 m across) taken along the camera's heading, 0.5 deg off the
  // road; not the GPS's 3.2 m. Along the road the reckoning is only as good as the GPS displacement.
  const double a = 0.5 * kPi / 180, s = 2 * std::cos(a) + 6 * std::sin(a);
  double da = 0, dr = 0;
  offsetOf(beside(lat0, lon0, heading, 0, 0), c, da, dr);
  CHECK(dr == doctest::Approx(1.2 + s * std::sin(a)).epsilon(0.001));
  CHECK(da == doctest::Approx(s * std::cos(a)).epsilon(0.001));
  CHECK(angleDiffDeg(heading, c.heading_deg) == doctest::Approx(0.5).epsilon(0.01));
  // The height, pitch and roll are the GPS/IMU pose's.
  GeoPose imu = gps1;
  imu.pitch_deg = -1.5;
  imu.roll_deg = 0.7;
  imu.alt_m = 1.4;
  const GeoPose ci = f.corrected(1.0, imu);
  CHECK(ci.pitch_deg == -1.5);
  CHECK(ci.roll_deg == 0.7);
  CHECK(ci.alt_m == 1.4);
  // The uncertainty across the road grows with the heading's error times the distance and with the car's
  // wander in its lane, slowly: still below 1 m after 1 s (the GPS error mode's correction is lost by then).
  const double s1 = f.sigmaM(1.0, gps1);
  CHECK(s1 > 0.3);
  CHECK(s1 < 1.0);
  CHECK(f.sigmaM(3.0, beside(lat0, lon0, heading, 30, 0)) > s1);
  // The correction reported across the road and of the heading: from the GPS pose to the reckoned one.
  CHECK(f.lateralM(1.0, gps1) == doctest::Approx(dr - 3.2).epsilon(0.02));
  CHECK(f.headingDeg(1.0, gps1) == doctest::Approx(0.5).epsilon(0.01));
  // A second measurement 1 m to the left of the reckoned pose, as certain as the prediction: halfway.
  const GeoPose gps2 = beside(lat0, lon0, heading, 10, -3);
  const GeoPose c2 = f.corrected(1.0, gps2);
  GeoPose m2 = beside(c2.lat_deg, c2.lon_deg, c2.heading_deg, 0, -1.0);
  m2.heading_deg = c2.heading_deg;
  const double var_pred = std::pow(f.sigmaM(1.0, gps2), 2);
  f.measured(1.0, gps2, m2, std::sqrt(var_pred));
  offsetOf(c2, f.corrected(1.0, gps2), da, dr);
  CHECK(dr == doctest::Approx(-0.5).epsilon(0.01));
  CHECK(f.sigmaM(1.0, gps2) == doctest::Approx(std::sqrt(var_pred / 2)).epsilon(0.01));
  // The GPS course turns 4 deg right over the next 10 m: the reckoned heading turns with it (follow_gps_turn
  // 1, the default), and the 10 m are taken along the mean heading; held (0), it stays.
  {
    GeoPose turned = beside(lat0, lon0, heading, 20, -3);
    turned.heading_deg = heading + 4;
    const GeoPose before = f.corrected(1.0, gps2);
    const GeoPose t1 = f.corrected(1.5, turned);
    CHECK(angleDiffDeg(before.heading_deg, t1.heading_deg) == doctest::Approx(4.0).epsilon(0.001));
    double ta = 0, tr = 0;
    offsetOf(before, t1, ta, tr);
    // The GPS moved 10 m along `heading`; taken along the mean heading (the reckoned one turned 2 deg).
    const double mean = 2 * kPi / 180,
                 s10 = 10 * std::cos(angleDiffDeg(heading, before.heading_deg) * kPi / 180 + mean);
    CHECK(ta == doctest::Approx(s10 * std::cos(mean)).epsilon(0.001));
    CHECK(tr == doctest::Approx(s10 * std::sin(mean)).epsilon(0.001));
    GpsOffsetOptions held = o;
    held.follow_gps_turn = 0;
    GpsOffset h(held);
    h.measured(1.0, gps2, before, 0.3);
    CHECK(angleDiffDeg(before.heading_deg, h.corrected(1.5, turned).heading_deg) ==
          doctest::Approx(0.0).epsilon(1e-6));
  }
  // No measurement for max_age_s: the state is dropped, the GPS pose is used as it is.
  CHECK(f.active(1.0 + o.max_age_s));
  CHECK_FALSE(f.active(1.0 + o.max_age_s + 0.1));
  const GeoPose late = beside(lat0, lon0, heading, 80, -3);
  offsetOf(late, f.corrected(1.0 + o.max_age_s + 0.1, late), da, dr);
  CHECK(std::hypot(da, dr) < 1e-6);
  CHECK(f.sigmaM(1.0 + o.max_age_s + 0.1, late) == doctest::Approx(o.sigma_m));
}

TEST_CASE("GpsOffset dead_reckoning odometer: a new fix's jump of the GPS error is not taken as motion") {
  const double lat0 = 44.97, lon0 = -93.27, heading = 218;
  for (const double max_jump : {3.0, 0.0}) {
    CAPTURE(max_jump);
    GpsOffsetOptions o;
    o.enabled = true;
    o.mode = "dead_reckoning";
    o.max_speed_jump_mps = max_jump;
    GpsOffset f(o);
    // 15 fps at 10 m/s; the measured camera is 2 m right of its GPS pose at frame 9; at frame 12 a new fix
    // moves the GPS pose 5 m further along the road than the car went.
    const auto gpsAt = [&](int k) {
      return beside(lat0, lon0, heading, k * 10.0 / 15 + (k >= 12 ? 5.0 : 0.0), 0);
    };
    for (int k = 0; k <= 9; ++k) f.observe(k / 15.0, gpsAt(k));
    const GeoPose m = beside(lat0, lon0, heading, 9 * 10.0 / 15, 2.0);
    f.measured(9 / 15.0, gpsAt(9), m, 0.3);
    for (int k = 10; k <= 14; ++k) f.observe(k / 15.0, gpsAt(k));
    double da = 0, dr = 0;
    offsetOf(m, f.corrected(14 / 15.0, gpsAt(14)), da, dr);
    // With the odometer: 5 frames at the median speed, 3.33 m; without it the GPS's 8.33 m.
    CHECK(da == doctest::Approx(max_jump > 0 ? 5 * 10.0 / 15 : 5 * 10.0 / 15 + 5.0).epsilon(0.001));
    CHECK(std::abs(dr) < 1e-6);
  }
}

TEST_CASE(
    "GpsOffset dead_reckoning visual_turn: the heading turns by the frames' own yaw, not the GPS course's") {
  const double lat0 = 44.97, lon0 = -93.27, heading = 218;
  GpsOffsetOptions o;
  o.enabled = true;
  o.mode = "dead_reckoning";
  o.visual_turn = true;
  GpsOffset f(o);
  // 15 fps at 10 m/s; the GPS course swings 10 deg right over frames 1-5 (its noise) while the camera turns
  // 0.5 deg right per frame, as the frames' motion measured it.
  const auto gpsAt = [&](int k, double course) {
    GeoPose g = beside(lat0, lon0, heading, k * 10.0 / 15, 0);
    g.heading_deg = course;
    return g;
  };
  // The reckoned heading at frame k, when the GPS course there is `course`, as a turn from `from` (degrees).
  const auto turnAt = [&](const GpsOffset& g, double from, int k, double course) {
    return angleDiffDeg(from, g.corrected(k / 15.0, gpsAt(k, course)).heading_deg);
  };
  f.observeTurn(0.0, std::nan(""));  // the first frame has no motion
  const GeoPose m0 = gpsAt(0, heading);
  f.measured(0.0, m0, m0, 0.3);
  for (int k = 1; k <= 5; ++k) f.observeTurn(k / 15.0, 0.5);
  CHECK(turnAt(f, heading, 5, heading + 10) == doctest::Approx(2.5).epsilon(1e-6));
  // Without visual_turn the same frames turn with the GPS course.
  {
    GpsOffsetOptions g = o;
    g.visual_turn = false;
    GpsOffset gps_turn(g);
    gps_turn.measured(0.0, m0, m0, 0.3);
    for (int k = 1; k <= 5; ++k) gps_turn.observeTurn(k / 15.0, 0.5);
    CHECK(turnAt(gps_turn, heading, 5, heading + 10) == doctest::Approx(10.0).epsilon(1e-6));
  }
  // A frame whose motion was lost breaks the chain: the GPS course's turn is used until the next measurement.
  f.observeTurn(6 / 15.0, std::nan(""));
  CHECK(turnAt(f, heading, 6, heading + 7) == doctest::Approx(7.0).epsilon(1e-6));
  f.observeTurn(7 / 15.0, 0.5);
  CHECK(turnAt(f, heading, 7, heading + 6) == doctest::Approx(6.0).epsilon(1e-6));
  // A frame whose turn was not observed at all (no observeTurn for its time) is reckoned with the GPS too.
  CHECK(turnAt(f, heading, 8, heading + 5) == doctest::Approx(5.0).epsilon(1e-6));
  // A measurement restarts the chain from its frame: the next frames' yaw counts again.
  GeoPose m8 = gpsAt(8, heading + 1);
  f.observeTurn(8 / 15.0, 0.5);
  f.measured(8 / 15.0, gpsAt(8, heading + 5), m8, 0.3);
  const double h8 = f.corrected(8 / 15.0, gpsAt(8, heading + 5)).heading_deg;
  f.observeTurn(9 / 15.0, -0.75);
  CHECK(turnAt(f, h8, 9, heading + 12) == doctest::Approx(-0.75).epsilon(1e-6));
  // visual_turn_max_gap_frames: a frame whose motion was lost turns as the frame before it; one frame more
  // than the gap allows breaks the chain.
  {
    GpsOffsetOptions b = o;
    b.visual_turn_max_gap_frames = 1;
    GpsOffset g(b);
    g.observeTurn(0.0, std::nan(""));
    g.measured(0.0, m0, m0, 0.3);
    g.observeTurn(1 / 15.0, 0.5);
    g.observeTurn(2 / 15.0, std::nan(""));
    CHECK(turnAt(g, heading, 2, heading + 9) == doctest::Approx(1.0).epsilon(1e-6));
    g.observeTurn(3 / 15.0, 0.25);
    g.observeTurn(4 / 15.0, std::nan(""));
    CHECK(turnAt(g, heading, 4, heading + 9) == doctest::Approx(1.5).epsilon(1e-6));
    g.observeTurn(5 / 15.0, std::nan(""));
    CHECK(turnAt(g, heading, 5, heading + 9) == doctest::Approx(9.0).epsilon(1e-6));
    // A measurement on a bridged frame: the gap goes on counting from the last frame measured, so the next
    // frame without its own turn is one too many.
    g.observeTurn(6 / 15.0, 0.25);
    g.observeTurn(7 / 15.0, std::nan(""));
    const GeoPose m7 = gpsAt(7, heading);
    g.measured(7 / 15.0, m7, m7, 0.3);
    const double h7 = g.corrected(7 / 15.0, m7).heading_deg;
    g.observeTurn(8 / 15.0, std::nan(""));
    CHECK(turnAt(g, h7, 8, heading + 2) == doctest::Approx(2.0).epsilon(1e-6));
  }
  // reset() forgets the chain as well (and a measurement on a frame whose turn was not observed starts none).
  f.reset();
  f.measured(10 / 15.0, m0, m0, 0.3);
  CHECK(turnAt(f, heading, 11, heading + 3) == doctest::Approx(3.0).epsilon(1e-6));
}

TEST_CASE("GpsOffset options: every bad value names its key") {
  GpsOffsetOptions o;
  CHECK(o.check().empty());
  o.correlation_s = 0;
  CHECK(o.check().find("'correlation_s'") != std::string::npos);
  CHECK_THROWS_WITH_AS(GpsOffset{o}, doctest::Contains("gps_offset: 'correlation_s'"), std::invalid_argument);
  o = {};
  o.prefer_reckoned_below_inliers = -3;
  CHECK(o.check().find("'prefer_reckoned_below_inliers'") != std::string::npos);
  o = {};
  o.visual_turn_max_gap_frames = -1;
  CHECK(o.check().find("'visual_turn_max_gap_frames'") != std::string::npos);
  o = {};
  o.max_height_error_m = -1;
  CHECK(o.check().find("'max_height_error_m'") != std::string::npos);
  o = {};
  o.draw_unconfirmed_below_m = -0.5;
  CHECK(o.check().find("'draw_unconfirmed_below_m'") != std::string::npos);
  o = {};
  o.mode = "kalman";
  CHECK(o.check().find("'mode' must be gps_error or dead_reckoning, got 'kalman'") != std::string::npos);
  o = {};
  o.max_age_s = 0;
  CHECK(o.check().find("'max_age_s'") != std::string::npos);
  o = {};
  o.heading_drift_deg = -1;
  CHECK(o.check().find("'heading_drift_deg'") != std::string::npos);
}

namespace {

/// frames.jsonl of `safedrive replay` of the drive synthesized into dir/drive (75 deg, the project's
/// config), with one `--set` override, written into dir/name.
std::vector<nlohmann::json> replaySim(const fs::path& dir, const std::string& name, const std::string& set) {
  test::Drive drive;
  drive.dir = dir / "drive";
  drive.fov_deg = 75;
  const test::RunResult r = test::runSafedrive(test::shellJoin(drive.replayArgs(dir / name, {"--set", set})));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  return test::readJsonl(dir / name / "frames.jsonl");
}

}  // namespace

TEST_CASE(
    "gps_offset through replay: drawn alignments measure the GPS error, the next priors start corrected") {
  // A fog drive: fog hides the facades, so the alignments come from the poses and the lane fit; the truth
  // gives the live camera's exact pose to score the measurements against.
  const fs::path dir = test::tempDir("gps-offset");
  const int frames = test::fullOr(30, 8);
  const test::RunResult s =
      test::runSafedrive("synth --scenario fog --seed 1 --frames " + std::to_string(frames) + " --out '" +
                         (dir / "drive").string() + "' --set panoramas.enabled=false --quiet");
  INFO(s.output);
  REQUIRE(s.exit_code == 0);
  const auto replay = [&](const std::string& name, const std::string& on) {
    return replaySim(dir, name, "gps_offset.enabled=" + on);
  };
  const std::vector<nlohmann::json> truth = test::readJsonl(dir / "drive" / "truth" / "live.jsonl");
  const std::vector<nlohmann::json> off = replay("off", "false");
  for (const nlohmann::json& f : off) {
    CHECK_FALSE(f.contains("gps_offset"));
    CHECK(f.value("aligned_by", "") != "corrected poses");
  }
  const std::vector<nlohmann::json> on = replay("on", "true");
  REQUIRE(on.size() == truth.size());
  std::vector<double> across;  // measured across-road error of the live camera against the truth (m)
  int corrected = 0;
  bool measured_before = false;
  for (std::size_t i = 0; i < on.size(); ++i) {
    const nlohmann::json& f = on[i];
    if (f.value("aligned_by", "") == "corrected poses") {
      CHECK(measured_before);  // only ever from an error measured on an earlier frame
      ++corrected;
    }
    if (!f.contains("gps_offset") || !f["gps_offset"].value("measured", false)) continue;
    const nlohmann::json& m = f["gps_offset"];
    CHECK(m["implied_height_m"].get<double>() == doctest::Approx(1.4).epsilon(0.2));
    const nlohmann::json& t = truth[i]["pose"];
    GeoPose tp;
    tp.lat_deg = t["lat"].get<double>();
    tp.lon_deg = t["lon"].get<double>();
    tp.heading_deg = t["heading_deg"].get<double>();
    GeoPose mp;
    mp.lat_deg = m["implied_pose"]["lat"].get<double>();
    mp.lon_deg = m["implied_pose"]["lon"].get<double>();
    double da = 0, dr = 0;
    offsetOf(tp, mp, da, dr);
    across.push_back(std::abs(dr));
    measured_before = true;
  }
  std::sort(across.begin(), across.end());
  REQUIRE(!across.empty());
  const double median = across[across.size() / 2];
  MESSAGE("fog seed 1, " << frames << " frames: " << across.size() << " frames measured the GPS error, "
                         << corrected << " aligned from corrected poses; measured camera across the road "
                         << median << " m from the truth (median)");
  CHECK(median < 0.5);
  CHECK(corrected > 0);
  fs::remove_all(dir);
}

TEST_CASE("gps_offset through replay: a view matched by too few inliers gives way to the reckoned pose") {
  // Mixed weather, seed 1: from frame 13 on, the database views match by 10-11 inliers, below the 12 of
  // prefer_reckoned_below_inliers, while the reckoned pose is known within 0.4 m across the road.
  const fs::path dir = test::tempDir("gps-offset-weak");
  const test::RunResult s =
      test::runSafedrive("synth --scenario mixed --seed 1 --frames 20 --out '" + (dir / "drive").string() +
                         "' --set panoramas.enabled=false --quiet");
  INFO(s.output);
  REQUIRE(s.exit_code == 0);
  const auto replay = [&](const std::string& name, int below) {
    return replaySim(dir, name, "gps_offset.prefer_reckoned_below_inliers=" + std::to_string(below));
  };
  // A frame drawn with its own weak match while the reckoned pose was known within 1 m across the road.
  const auto weakDrawn = [](const nlohmann::json& f) {
    return f.value("aligned_by", "") == "features" &&
           f.value("aligned_on_frame", -1) == f["frame"].get<int>() && f.value("inliers", 0) < 12 &&
           f.contains("gps_offset") && f["gps_offset"].value("sigma_m", 99.0) < 1.0;
  };
  const auto count = [](const std::vector<nlohmann::json>& fr, auto pred) {
    return static_cast<int>(std::count_if(fr.begin(), fr.end(), pred));
  };
  const auto reckoned = [](const nlohmann::json& f) {
    return f.value("aligned_by", "") == "corrected poses";
  };
  const std::vector<nlohmann::json> off = replay("off", 0), on = replay("on", 12);
  REQUIRE(off.size() == on.size());
  const int weak_off = count(off, weakDrawn);
  MESSAGE("weak matches drawn: " << weak_off << " without the rule, " << count(on, weakDrawn)
                                 << " with it; frames from the reckoned pose " << count(off, reckoned)
                                 << " -> " << count(on, reckoned));
  REQUIRE(weak_off > 0);  // the drive has what the rule is for
  CHECK(count(on, weakDrawn) == 0);
  CHECK(count(on, reckoned) > count(off, reckoned));
  fs::remove_all(dir);
}
