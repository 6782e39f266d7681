// The synthetic street: geometry, truth consistency, conditions, determinism, logs and configuration.
#include <doctest/doctest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <opencv2/imgproc.hpp>

#include "core/camera.h"
#include "core/geodesy.h"
#include "core/rotation.h"
#include "sim/panorama.h"
#include "sim/renderer.h"
#include "sim/scene.h"
#include "sim/synth.h"
#include "sim/trajectory.h"
#include "sim/truth.h"
#include "sim/world.h"
#include "stages/lane_detector.h"
#include "test_support.h"

using namespace sd;
using namespace sd::sim;
namespace fs = std::filesystem;

namespace {

std::shared_ptr<const World> defaultWorld() {
  static auto w = std::make_shared<const World>(WorldOptions{}, 1);
  return w;
}

double meanAbsDiff(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  const cv::Scalar m = cv::mean(d);
  return (m[0] + m[1] + m[2]) / 3.0;
}

// Share of the pixels selected by `where` that the detector's paper thresholds call white or yellow paint.
double shareInPaintRange(const cv::Mat& bgr, const cv::Mat& where) {
  const LaneDetectorOptions o;
  cv::Mat w, y;
  cv::inRange(bgr, cv::Scalar(o.white_lo[0], o.white_lo[1], o.white_lo[2]),
              cv::Scalar(o.white_hi[0], o.white_hi[1], o.white_hi[2]), w);
  cv::inRange(bgr, cv::Scalar(o.yellow_lo[0], o.yellow_lo[1], o.yellow_lo[2]),
              cv::Scalar(o.yellow_hi[0], o.yellow_hi[1], o.yellow_hi[2]), y);
  const cv::Mat paint = (w | y) & where;
  const int n = cv::countNonZero(where);
  return n ? static_cast<double>(cv::countNonZero(paint)) / n : 0.0;
}

std::string readAll(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

}  // namespace

TEST_CASE("sim road: station and offset survive a round trip through ENU on every section") {
  const RoadGeometry& road = defaultWorld()->road();
  for (double s : {5.0, 60.0, 149.0, 170.0, 200.0, 260.0, 350.0})
    for (double d : {-9.0, -1.75, 0.0, 3.5, 8.0}) {
      const Eigen::Vector2d p = road.pointAt(s, d);
      const GroundInfo g = road.ground(p.x(), p.y());
      CHECK(g.s == doctest::Approx(s).epsilon(1e-9));
      CHECK(g.d == doctest::Approx(d).scale(1.0).epsilon(1e-9));
    }
  // The curve turns right by curve_angle_deg between the straights.
  CHECK(wrap360(road.headingDegAt(300) - road.headingDegAt(50)) == doctest::Approx(35.0));
}

TEST_CASE(
    "sim truth: one pose under two conditions has the same truth mask and a measurable photometric change") {
  const Scene scene(defaultWorld(), 11);
  const Renderer r(scene);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 320, 240);
  const GeoPose pose = defaultWorld()->poseOnRoad(95, 1.9, 1.4, 1.0, -1.0, 0.3);
  ConditionOptions clear, snow_night;
  snow_night.snow = 0.9;
  snow_night.night = 0.7;
  snow_night.noise_sigma = 4;
  ConditionOptions worn;
  worn.wear = 1.0;
  const RenderOutput a = r.render(pose, K, clear, 1), b = r.render(pose, K, snow_night, 1),
                     c = r.render(pose, K, worn, 1);
  CHECK(cv::countNonZero(a.marker) > 500);
  CHECK(cv::countNonZero(a.marker != b.marker) == 0);
  CHECK(cv::countNonZero(a.marker != c.marker) == 0);
  CHECK(cv::countNonZero(a.depth != b.depth) == 0);
  const double change = meanAbsDiff(a.image, b.image);
  MESSAGE("mean |clear - snow+night| = " << change << " grey levels; clear - worn on paint pixels: "
                                         << meanAbsDiff(a.image, c.image));
  CHECK(change > 30.0);  // measured 79.8
  CHECK(meanAbsDiff(a.image, c.image) > 0.5);
}

TEST_CASE("sim truth: a lane marker's world point projects where the truth mask has it (<= 0.5 px)") {
  const auto world = defaultWorld();
  const Scene scene(world, 3);
  const Renderer r(scene);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(70, 640, 480);
  const GeoPose pose = world->poseOnRoad(20, 1.6, 1.4, 2.0, -2.0, 0.0);
  const RenderOutput out = r.render(pose, K, ConditionOptions{}, 0);
  const RoadGeometry& road = world->road();
  int checked = 0;
  double worst = 0;
  for (const auto& [line_id, marker] :
       {std::pair<std::string, int>{"edge_right", kWhiteSolid}, {"yellow_left", kYellowSolid}}) {
    double d = 0;
    for (const LaneLine& l : road.laneLines())
      if (l.id == line_id) d = l.d;
    for (double s : {33.0, 40.0, 52.0}) {
      const Eigen::Vector2d p0 = road.pointAt(s, d), p1 = road.pointAt(s + 0.5, d);
      cv::Point2d a, b;
      double z = 0;
      REQUIRE(Renderer::project(*world, pose, K, Eigen::Vector3d(p0.x(), p0.y(), 0), a, &z));
      REQUIRE(Renderer::project(*world, pose, K, Eigen::Vector3d(p1.x(), p1.y(), 0), b));
      // The line's image is straight: its centre on the pixel row nearest to a.
      const int row = static_cast<int>(std::lround(a.y));
      const double xc = a.x + (row - a.y) * (b.x - a.x) / (b.y - a.y);
      REQUIRE(xc > 1);
      REQUIRE(xc < K.width - 2);
      const uchar* m = out.marker.ptr<uchar>(row);
      int lo = static_cast<int>(std::lround(xc)), hi = lo;
      REQUIRE(m[lo] == marker);
      while (lo > 0 && m[lo - 1] == marker) --lo;
      while (hi + 1 < K.width && m[hi + 1] == marker) ++hi;
      const double centre = 0.5 * (lo + hi);
      INFO(line_id << " s=" << s << " projected x " << xc << " truth run " << lo << ".." << hi);
      CHECK(std::abs(centre - xc) <= 0.5);
      worst = std::max(worst, std::abs(centre - xc));
      // z-depth of the road under that pixel, from the camera ray and the road plane.
      const int col = static_cast<int>(std::lround(xc));
      const Eigen::Matrix3d R = cameraToEnu(pose.heading_deg, pose.pitch_deg, pose.roll_deg);
      const Eigen::Vector3d ray = R * Eigen::Vector3d((col - K.cx) / K.fx, (row - K.cy) / K.fy, 1.0);
      CHECK(out.depth.at<float>(row, col) == doctest::Approx(pose.alt_m / -ray.z()).epsilon(1e-4));
      CHECK(z > 5.0);
      ++checked;
    }
  }
  MESSAGE("largest |truth-mask centre - projection| = " << worst << " px");
  CHECK(checked == 6);
}

TEST_CASE(
    "sim colours: clear paint is inside the detector's BGR ranges, the scenery is not, worn paint is gone") {
  const Scene scene(defaultWorld(), 5);
  const Renderer r(scene);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  double paint_in = 0, other_in = 0, worn_in = 0;
  int n = 0;
  for (double s : {10.0, 55.0, 100.0, 150.0, 210.0, 280.0}) {
    const GeoPose pose = defaultWorld()->poseOnRoad(s, 1.75, 1.4, 0, -1, 0);
    ConditionOptions clear, worn;
    worn.wear = 1.0;
    const RenderOutput a = r.render(pose, K, clear, 0), w = r.render(pose, K, worn, 0);
    cv::Mat lower = cv::Mat::zeros(K.height, K.width, CV_8U);
    lower.rowRange(K.height / 2, K.height).setTo(255);
    paint_in += shareInPaintRange(a.image, a.marker != 0);
    other_in += shareInPaintRange(a.image, (a.marker == 0) & lower);
    worn_in += shareInPaintRange(w.image, w.marker != 0);
    ++n;
  }
  paint_in /= n;
  other_in /= n;
  worn_in /= n;
  MESSAGE("truth paint in range " << paint_in << ", other lower-half pixels in range " << other_in
                                  << ", worn paint in range " << worn_in);
  CHECK(paint_in > 0.97);
  CHECK(other_in < 0.002);
  CHECK(worn_in < 0.01);
}

TEST_CASE("sim truth: polylines of solid lines run on their mask pixels") {
  const auto world = defaultWorld();
  const Scene scene(world, 9);
  const Renderer r(scene);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(75, 640, 480);
  const GeoPose pose = world->poseOnRoad(170, 1.9, 1.4, -1, -1, 0.5);  // in the curve
  const RenderOutput out = r.render(pose, K, ConditionOptions{}, 0);
  const std::vector<TruthLane> lanes = truthLanes(*world, pose, K, out.depth);
  cv::Mat dist;
  cv::distanceTransform(out.marker == 0, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  long pts = 0, near = 0;
  for (const TruthLane& l : lanes) {
    if (l.style != "solid") continue;
    for (const auto& p : l.points) {
      if (p.y < K.cy + 15) continue;  // farther than ~40 m a 15 cm line is thinner than a pixel and breaks up
      ++pts;
      // 2.5 px: a thin line seen at a grazing angle breaks into pixel-sized pieces (one ray per pixel).
      near += dist.at<float>(static_cast<int>(std::lround(p.y)), static_cast<int>(std::lround(p.x))) <= 2.5f;
    }
  }
  MESSAGE(lanes.size() << " polylines, " << pts << " solid-line points nearer than ~40 m, " << near
                       << " within 2.5 px of paint");
  CHECK(lanes.size() >= 4);
  CHECK(pts > 100);
  CHECK(static_cast<double>(near) / pts > 0.97);
}

TEST_CASE("sim panoramas: a perspective view cut from a panorama matches a direct render") {
  const auto world = defaultWorld();
  const Scene scene(world, 4);
  const Renderer r(scene);
  const GeoPose pose = world->poseOnRoad(120, 1.75, 2.5, 0, 0, 0);
  const RenderOutput pano = r.renderPanorama(pose, 1024, ConditionOptions{}, 0);
  REQUIRE(pano.image.cols == 1024);
  REQUIRE(pano.image.rows == 512);
  for (double turn : {0.0, 60.0, 170.0}) {
    GeoPose view = pose;
    view.heading_deg = wrap360(pose.heading_deg + turn);
    view.pitch_deg = -5;
    const CameraIntrinsics K = CameraIntrinsics::fromFov(60, 240, 180);
    const cv::Mat direct = r.render(view, K, ConditionOptions{}, 0).image;
    const cv::Mat cut =
        perspectiveFromPanorama(pano.image, pose.heading_deg, view.heading_deg, -5, 60, 240, 180);
    const cv::Mat wrong =
        perspectiveFromPanorama(pano.image, pose.heading_deg, view.heading_deg + 8, -5, 60, 240, 180);
    cv::Mat ds, cs, ws;  // compare at the panorama's own resolution
    cv::GaussianBlur(direct, ds, cv::Size(5, 5), 1.2);
    cv::GaussianBlur(cut, cs, cv::Size(5, 5), 1.2);
    cv::GaussianBlur(wrong, ws, cv::Size(5, 5), 1.2);
    const double good = meanAbsDiff(ds, cs), bad = meanAbsDiff(ds, ws);
    MESSAGE("turn " << turn << ": |direct - from panorama| = " << good << ", 8 deg off: " << bad);
    CHECK(good < 6.0);
    CHECK(bad > 1.5 * good);
  }
}

TEST_CASE("sim traversals: parked cars differ between traversals, the rest of the world does not") {
  const auto world = defaultWorld();
  const Scene a(world, 100), b(world, 200), a2(world, 100);
  REQUIRE(a.cars().size() > 10);
  REQUIRE(a.cars().size() == a2.cars().size());
  CHECK(a.cars()[0].c == a2.cars()[0].c);
  bool differ = a.cars().size() != b.cars().size();
  for (std::size_t i = 0; !differ && i < a.cars().size(); ++i)
    differ = (a.cars()[i].c - b.cars()[i].c).norm() > 0.1;
  CHECK(differ);
}

TEST_CASE("sim GPS log: noise sigma, rate and outages as configured") {
  const auto world = defaultWorld();
  LiveOptions lo;
  lo.frames = 3001;
  lo.fps = 10;
  lo.start_m = 0;
  lo.speed_mps = 1.0;
  const LiveTrajectory traj(*world, lo, 1);
  GpsOptions go;
  go.rate_hz = 10;
  go.sigma_m = 3.0;
  go.correlation_s = 0;
  go.dropout_rate = 0;
  const auto fixes = simulateGps(*world, traj, go, 7);
  REQUIRE(fixes.size() == 3001);
  double se = 0, sn = 0;
  for (const GpsFix& f : fixes) {
    const Eigen::Vector3d truth = world->toEnu(traj.at(f.t_s).pose);
    const Eigen::Vector3d meas = world->toEnu(GeoPose{f.lat_deg, f.lon_deg, 0, 0, 0, 0});
    se += std::pow(meas.x() - truth.x(), 2);
    sn += std::pow(meas.y() - truth.y(), 2);
  }
  const double sx = std::sqrt(se / fixes.size()), sy = std::sqrt(sn / fixes.size());
  MESSAGE("GPS error std east " << sx << " m, north " << sy << " m (sigma 3)");
  CHECK(sx == doctest::Approx(3.0).epsilon(0.08));
  CHECK(sy == doctest::Approx(3.0).epsilon(0.08));
  go.dropout_rate = 0.05;
  go.dropout_s = 3;
  const auto gappy = simulateGps(*world, traj, go, 7);
  const double lost = 1.0 - static_cast<double>(gappy.size()) / 3001.0;
  MESSAGE("share of fixes lost to outages: " << lost);
  CHECK(lost > 0.05);
  CHECK(lost < 0.3);
  go.rate_hz = 1;
  go.dropout_rate = 0;
  CHECK(simulateGps(*world, traj, go, 7).size() == 301);
}

TEST_CASE("sim config: an unknown key is an error naming the file and the key") {
  const fs::path dir = test::tempDir("simcfg");
  const fs::path f = dir / "bad.yaml";
  std::ofstream(f) << "%YAML:1.0\n---\nconditions:\n  fgo: 0.5\n";
  try {
    (void)loadScenario(f.string(), {}, 1);
    FAIL("no error for an unknown key");
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    CHECK(msg.find(f.string()) != std::string::npos);
    CHECK(msg.find("conditions.fgo") != std::string::npos);
  }
  CHECK_THROWS_WITH_AS((void)loadScenario("", {"conditions.fog=2"}, 1),
                       doctest::Contains("fog must be in [0, 1]"), ConfigError);
  CHECK_THROWS_AS((void)loadScenario("", {"live.nope=1"}, 1), ConfigError);
  const test::RunResult r =
      test::runSafedrive("synth --out '" + (dir / "x").string() + "' --set conditions.fgo=1");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("conditions.fgo") != std::string::npos);
}

TEST_CASE("sim synth: the same seed and settings give byte-identical files, another seed other files") {
  const fs::path dir = test::tempDir("simdet");
  const std::string small =
      " --frames 6 --quiet --set live.width=192 --set live.height=144 --set database.width=192 --set "
      "database.height=144"
      " --set database.end_m=12 --set panoramas.width=256 --set panoramas.spacing_m=100 --scenario mixed";
  for (const char* run : {"a", "b"}) {
    const test::RunResult r =
        test::runSafedrive("synth --seed 5 --out '" + (dir / run).string() + "'" + small);
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const test::RunResult r = test::runSafedrive("synth --seed 6 --out '" + (dir / "c").string() + "'" + small);
  REQUIRE(r.exit_code == 0);
  int files = 0, differ_c = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir / "a")) {
    if (!e.is_regular_file()) continue;
    const fs::path rel = fs::relative(e.path(), dir / "a");
    INFO(rel.string());
    REQUIRE(fs::exists(dir / "b" / rel));
    CHECK(readAll(e.path()) == readAll(dir / "b" / rel));
    differ_c += readAll(e.path()) != readAll(dir / "c" / rel);
    ++files;
  }
  MESSAGE(files << " files compared, " << differ_c << " differ with another seed");
  CHECK(fs::file_size(dir / "a" / "live" / "video.mp4") > 1000);
  CHECK(files >= 6 * 3 + 3 * 3 + 8);
  CHECK(differ_c > files / 3);
}
