// PriorAligner: the road-plane homography from the database view's pose and the live pose alone, checked
// against an independent pinhole projection of road points seen by both cameras.
#include <doctest/doctest.h>

#include <cmath>

#include "core/camera.h"
#include "core/geodesy.h"
#include "stages/prior_alignment.h"

using namespace sd;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct LevelCamera {  // level camera (pitch and roll 0) at ENU position (e, n, h), heading in degrees
  double e, n, h, heading_deg;
  CameraIntrinsics K;
  cv::Point2d project(double pe, double pn) const {  // a road point (up = 0)
    const double a = heading_deg * kPi / 180;
    const double dx = pe - e, dy = pn - n, dz = -h;
    const double fwd = dx * std::sin(a) + dy * std::cos(a);
    const double right = dx * std::cos(a) - dy * std::sin(a);
    const double down = -dz;
    return {K.fx * right / fwd + K.cx, K.fy * down / fwd + K.cy};
  }
};

cv::Point2d apply(const cv::Matx33d& H, cv::Point2d p) {
  const cv::Vec3d q = H * cv::Vec3d(p.x, p.y, 1.0);
  return {q[0] / q[2], q[1] / q[2]};
}

}  // namespace

TEST_CASE("PriorAligner maps the road from the database view to the live camera by their poses") {
  const double lat0 = 60.1699, lon0 = 24.9384;  // at 60 deg north: metres, not degrees, count
  const LocalEnu enu(lat0, lon0);
  const CameraIntrinsics K_db = CameraIntrinsics::fromFov(75, 640, 480);
  const CameraIntrinsics K_live = CameraIntrinsics::fromFov(60, 640, 480);
  View db;
  db.pose.lat_deg = lat0;
  db.pose.lon_deg = lon0;
  db.pose.heading_deg = 30;
  db.fov_deg = 75;
  db.camera_height_m = 1.6;
  db.image = cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(0));
  // The live camera 0.8 m to the right and 6 m ahead along the view's heading, turned 3 deg further, lower.
  const double a = 30 * kPi / 180;
  const double fe = std::sin(a), fn = std::cos(a), re = std::cos(a), rn = -std::sin(a);
  const double le = 6 * fe + 0.8 * re, ln = 6 * fn + 0.8 * rn;
  const LatLon p = enu.toGeo(Eigen::Vector3d(le, ln, 0));
  GeoPose live;
  live.lat_deg = p.lat_deg;
  live.lon_deg = p.lon_deg;
  live.heading_deg = 33;
  PriorAlignmentOptions o;
  o.enabled = true;
  o.live_camera_height_m = 1.3;
  const PriorAligner aligner(o);
  const PriorAlignmentResult r = aligner.align(db, live, K_live);
  REQUIRE_MESSAGE(r.ok, r.reason);
  CHECK(r.lateral_m == doctest::Approx(0.8).epsilon(0.01));
  CHECK(r.forward_m == doctest::Approx(6.0).epsilon(0.01));
  CHECK(r.heading_diff_deg == doctest::Approx(3.0));
  const LevelCamera cam_db{0, 0, 1.6, 30, K_db}, cam_live{le, ln, 1.3, 33, K_live};
  double worst = 0;
  for (double along : {10.0, 15.0, 25.0, 40.0})
    for (double side : {-3.5, -1.75, 0.0, 1.75, 3.5}) {
      const double pe = along * fe + side * re, pn = along * fn + side * rn;
      const cv::Point2d in_db = cam_db.project(pe, pn), in_live = cam_live.project(pe, pn);
      worst = std::max(worst, cv::norm(apply(r.H, in_db) - in_live));
    }
  CHECK(worst < 0.05);
}

TEST_CASE("PriorAligner refuses a view too far away or facing elsewhere, and names the key at fault") {
  PriorAlignmentOptions o;
  o.enabled = true;
  const PriorAligner aligner(o);
  View db;
  db.pose.lat_deg = 45.0;
  db.pose.lon_deg = 7.0;
  db.fov_deg = 60;
  db.image = cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(0));
  const CameraIntrinsics K = CameraIntrinsics::fromFov(60, 640, 480);
  GeoPose live = db.pose;
  live.lat_deg += 30.0 / 111000.0;  // 30 m north
  PriorAlignmentResult r = aligner.align(db, live, K);
  CHECK_FALSE(r.ok);
  CHECK(r.reason.find("m from the live position") != std::string::npos);
  live = db.pose;
  live.heading_deg = 300;  // 60 deg to the left
  r = aligner.align(db, live, K);
  CHECK_FALSE(r.ok);
  CHECK(r.reason.find("heading differs") != std::string::npos);
  CHECK_FALSE(PriorAligner(PriorAlignmentOptions{}).align(db, db.pose, K).ok);  // disabled: the paper
  o.fit_max_lateral_m = 5;
  CHECK(o.check().find("fit_max_lateral_m") != std::string::npos);
  CHECK_THROWS_WITH_AS(PriorAligner{o}, doctest::Contains("prior: 'fit_max_lateral_m'"),
                       std::invalid_argument);
}
