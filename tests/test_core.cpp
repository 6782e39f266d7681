#include <doctest/doctest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>

#include "core/camera.h"
#include "core/config.h"
#include "core/geo_pose.h"
#include "core/geodesy.h"
#include "core/homography.h"
#include "core/lane_metrics.h"
#include "core/progress.h"
#include "core/rotation.h"

using namespace sd;

TEST_CASE("geodesy: destination, distance and bearing agree") {
  const double lat = 44.9745, lon = -93.2705;
  const LatLon p = destination(lat, lon, 30.0, 100.0);
  CHECK(distanceM(lat, lon, p.lat_deg, p.lon_deg) == doctest::Approx(100.0).epsilon(1e-9));
  CHECK(bearingDeg(lat, lon, p.lat_deg, p.lon_deg) == doctest::Approx(30.0).epsilon(1e-9));
  // 0.0001 deg of latitude is about 11.1 m at 45 N.
  CHECK(distanceM(lat, lon, lat + 1e-4, lon) == doctest::Approx(11.12).epsilon(0.01));
  const LatLon mid = interpolateGeodesic(lat, lon, p.lat_deg, p.lon_deg, 0.5);
  CHECK(distanceM(lat, lon, mid.lat_deg, mid.lon_deg) == doctest::Approx(50.0).epsilon(1e-9));
}

TEST_CASE("geodesy: local ENU round trip and ECEF") {
  LocalEnu enu(44.9745, -93.2705, 250.0);
  const LatLon north = destination(44.9745, -93.2705, 0.0, 50.0);
  Eigen::Vector3d v = enu.toEnu(north.lat_deg, north.lon_deg, 250.0);
  CHECK(v.x() == doctest::Approx(0.0).epsilon(1e-6));
  CHECK(v.y() == doctest::Approx(50.0).epsilon(1e-4));
  double h = 0;
  LatLon back = enu.toGeo(v, &h);
  CHECK(back.lat_deg == doctest::Approx(north.lat_deg).epsilon(1e-12));
  CHECK(back.lon_deg == doctest::Approx(north.lon_deg).epsilon(1e-12));
  const Eigen::Vector3d e = geoToEcef(37.77, -122.41, 10.0);
  LatLon g = ecefToGeo(e, &h);
  CHECK(g.lat_deg == doctest::Approx(37.77).epsilon(1e-12));
  CHECK(h == doctest::Approx(10.0).epsilon(1e-6));
}

TEST_CASE("angles wrap through north") {
  CHECK(angleDiffDeg(359.0, 1.0) == doctest::Approx(2.0));
  CHECK(angleDiffDeg(1.0, 359.0) == doctest::Approx(-2.0));
  CHECK(wrap360(-10.0) == doctest::Approx(350.0));
  CHECK(wrap360(720.0) == doctest::Approx(0.0));
}

TEST_CASE("coordinates print with at least 7 decimals") {
  CHECK(formatCoord(44.9745647) == "44.974564700");
  GeoPose p{44.9745647, -93.2704977, 0, 218.36, 0, 0};
  CHECK(p.str().find("44.974564700,-93.270497700") == 0);
}

TEST_CASE("camera orientation: heading and pitch") {
  Eigen::Matrix3d R = cameraToEnu(90.0, 0.0);  // looking east
  CHECK(R(0, 2) == doctest::Approx(1.0));
  CHECK(R(2, 1) == doctest::Approx(-1.0));  // image down is world down
  double h, p, r;
  enuToHeadingPitchRoll(cameraToEnu(218.36, -3.0, 2.0), h, p, r);
  CHECK(h == doctest::Approx(218.36));
  CHECK(p == doctest::Approx(-3.0));
  CHECK(r == doctest::Approx(2.0));
}

TEST_CASE("rotation homography: identity and a heading turn") {
  const CameraIntrinsics K = CameraIntrinsics::fromFov(90.0, 640, 480);
  CHECK(maxDeviationFromIdentity(rotationHomography(K, 10, 0, 0, K, 10, 0, 0)) < 1e-12);
  // Turning right by 10 degrees moves the image content left: the old principal point goes to x = cx - f
  // tan 10.
  const cv::Matx33d H = rotationHomography(K, 0, 0, 0, K, 10, 0, 0);
  const cv::Point2d q = applyH(H, {K.cx, K.cy});
  CHECK(q.x == doctest::Approx(K.cx - K.fx * std::tan(10.0 * M_PI / 180.0)));
  CHECK(q.y == doctest::Approx(K.cy));
  CHECK(K.hfovDeg() == doctest::Approx(90.0));
}

TEST_CASE("homography helpers") {
  const cv::Matx33d H(1.0, 0.01, 5, 0.02, 1.1, -3, 1e-5, 2e-5, 1);
  CHECK(meanCornerError(H, H, {640, 480}) == doctest::Approx(0.0));
  const cv::Matx33d Hs = rescaleH(rescaleH(H, 0.5, 0.5), 2.0, 2.0);
  CHECK(meanCornerError(Hs, H, {640, 480}) < 1e-9);
  CHECK(isUsableH(H));
  CHECK_FALSE(isUsableH(cv::Matx33d::zeros()));
}

TEST_CASE("lane pixel score with tolerance") {
  cv::Mat truth = cv::Mat::zeros(100, 100, CV_8U), pred = cv::Mat::zeros(100, 100, CV_8U);
  truth.col(50).setTo(255);
  pred.col(52).setTo(255);
  CHECK(scoreLanePixels(pred, truth, 3.0).f1 == doctest::Approx(1.0));
  CHECK(scoreLanePixels(pred, truth, 1.0).f1 == doctest::Approx(0.0));
}

namespace {
struct DemoOptions {
  int count = 3;
  double ratio = 0.7;
  bool flag = false;
  std::string name = "x";
  std::array<int, 3> bgr{1, 2, 3};
  template <class V>
  void visit(V& v) {
    v("count", count);
    v("ratio", ratio);
    v("flag", flag);
    v("name", name);
    v("bgr", bgr);
  }
  std::string check() const {
    return ratio > 0 && ratio <= 1 ? "" : "ratio must be in (0, 1], got " + std::to_string(ratio);
  }
};
}  // namespace

TEST_CASE("config: sections map onto options, unknown keys and bad values are errors") {
  {
    auto r = ConfigReader::fromText(
        "%YAML:1.0\ndemo:\n  count: 7  # seven\n  ratio: 0.5\n  flag: true   # on\n  name: abc  # a name\n  "
        "bgr: [4, 5, 6]\n",
        "test.yaml");
    DemoOptions o;
    r.section("demo", o);
    r.finish();
    CHECK(o.count == 7);
    CHECK(o.ratio == 0.5);
    CHECK(o.flag);
    CHECK(o.name == "abc");
    CHECK(o.bgr[2] == 6);
  }
  {
    auto r = ConfigReader::fromText("%YAML:1.0\ndemo:\n  cuont: 7\n", "test.yaml");
    DemoOptions o;
    CHECK_THROWS_WITH_AS(r.section("demo", o), doctest::Contains("test.yaml: unknown key 'demo.cuont'"),
                         ConfigError);
  }
  {
    auto r = ConfigReader::fromText("%YAML:1.0\ndemo:\n  ratio: 1.5\n", "test.yaml");
    DemoOptions o;
    CHECK_THROWS_WITH_AS(r.section("demo", o), doctest::Contains("ratio must be in (0, 1]"), ConfigError);
  }
  {
    auto r = ConfigReader::fromText("%YAML:1.0\ndemo:\n  count: many\n", "test.yaml");
    DemoOptions o;
    CHECK_THROWS_WITH_AS(r.section("demo", o), doctest::Contains("'demo.count' must be an integer"),
                         ConfigError);
  }
  {
    auto r = ConfigReader::fromText("%YAML:1.0\nother:\n  a: 1\n", "test.yaml");
    DemoOptions o;
    r.section("demo", o);
    CHECK_THROWS_WITH_AS(r.finish(), doctest::Contains("unknown section 'other'"), ConfigError);
  }
  {
    ConfigReader r("");
    r.addOverride("demo.count=11");
    r.addOverride("demo.bgr=[7,8,9]");
    DemoOptions o;
    r.section("demo", o);
    r.finish();
    CHECK(o.count == 11);
    CHECK(o.bgr[0] == 7);
    r.addOverride("demo.nope=1");
    CHECK_THROWS_WITH_AS(r.finish(), doctest::Contains("unknown key 'demo.nope'"), ConfigError);
  }
}

TEST_CASE("camera: intrinsics from a calibration YAML with distortion, errors name the file and key") {
  const auto dir = std::filesystem::temp_directory_path() / ("safedrive-calib-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string good = (dir / "cam.yaml").string();
  {
    cv::FileStorage fs(good, cv::FileStorage::WRITE);
    fs << "image_width" << 1280 << "image_height" << 720;
    fs << "camera_matrix" << cv::Mat(cv::Matx33d(1150.0, 0, 640.5, 0, 1152.0, 360.2, 0, 0, 1));
    fs << "distortion_coefficients" << cv::Mat(cv::Matx<double, 1, 5>(-0.24, 0.05, 0.001, -0.0005, 0.0));
  }
  const CameraIntrinsics c = CameraIntrinsics::loadCalibration(good);
  CHECK(c.width == 1280);
  CHECK(c.fx == doctest::Approx(1150.0));
  CHECK(c.cy == doctest::Approx(360.2));
  REQUIRE(c.dist.size() == 5);
  CHECK(c.dist[0] == doctest::Approx(-0.24));
  CHECK(c.scaled(640, 360).fx == doctest::Approx(575.0));
  const std::string bad = (dir / "bad.yaml").string();
  {
    cv::FileStorage fs(bad, cv::FileStorage::WRITE);
    fs << "image_width" << 1280 << "image_height" << 720;
  }
  CHECK_THROWS_WITH(CameraIntrinsics::loadCalibration(bad),
                    doctest::Contains("bad.yaml: missing key 'camera_matrix'"));
  CHECK_THROWS_WITH(CameraIntrinsics::loadCalibration((dir / "none.yaml").string()),
                    doctest::Contains("none.yaml"));
  std::filesystem::remove_all(dir);
}

namespace {
// What a ProgressBar wrote to a temporary file.
std::string progressText(bool tty, const std::function<void(ProgressBar&)>& use) {
  std::FILE* f = std::tmpfile();
  REQUIRE(f != nullptr);
  {
    ProgressBar bar("db build", true, f, tty ? 1 : 0);
    bar.min_interval_ms = 0;
    use(bar);
  }
  std::string text;
  std::rewind(f);
  for (int c = std::fgetc(f); c != EOF; c = std::fgetc(f)) text += static_cast<char>(c);
  std::fclose(f);
  return text;
}
int countOf(const std::string& text, const std::string& what) {
  int n = 0;
  for (auto p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}
}  // namespace

TEST_CASE("ProgressBar: a log gets a line per tenth, a terminal one line redrawn, off prints nothing") {
  const std::string log = progressText(false, [](ProgressBar& b) {
    for (int i = 1; i <= 200; ++i) b.update(i, 200);
  });
  CHECK(countOf(log, "\n") == 11);  // the start, then 10 %, 20 %, ... 100 %: logs of long runs stay short
  CHECK(log.find("db build: 1/200 (0.5%)") == 0);
  CHECK(log.find("db build: 20/200 (10.0%)") != std::string::npos);
  CHECK(log.find("db build: 200/200 (100.0%)") != std::string::npos);
  CHECK(log.find('\r') == std::string::npos);

  const std::string tty = progressText(true, [](ProgressBar& b) {
    for (int i = 1; i <= 5; ++i) b.update(i, 5, "frames");
  });
  CHECK(countOf(tty, "\r") == 5);
  CHECK(countOf(tty, "\n") == 1);  // the line ends once, at the end
  CHECK(tty.find("[########################################] 100.0% (5/5) frames") != std::string::npos);

  // No total (a camera): a running count on a terminal, a line every untotalled_every items in a log.
  const std::string count = progressText(false, [](ProgressBar& b) {
    b.untotalled_every = 10;
    for (int i = 1; i <= 35; ++i) b.update(i, 0);
  });
  CHECK(countOf(count, "\n") == 3);
  CHECK(count.find("db build: 30") != std::string::npos);

  const std::string fraction = progressText(false, [](ProgressBar& b) {
    b.updateFraction(0.55, "render");
    b.updateFraction(2.0, "done");  // clamped
  });
  CHECK(fraction.find("db build: 55.0% render") != std::string::npos);
  CHECK(fraction.find("db build: 100.0% done") != std::string::npos);

  std::FILE* f = std::tmpfile();
  {
    ProgressBar off("x", false, f, 1);
    off.update(1, 2);
  }
  CHECK(std::ftell(f) == 0);
  std::fclose(f);
}
