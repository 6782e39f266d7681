#include <doctest/doctest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/camera.h"
#include "core/geodesy.h"
#include "core/homography.h"
#include "core/rotation.h"
#include "io/folder_view_source.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {
fs::path makeDb(const std::string& rows) {
  const fs::path dir = test::tempDir("views");
  cv::Mat img(240, 320, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(img, img, {5, 5}, 0);
  for (const char* name : {"a.png", "b.png", "c.png"}) cv::imwrite((dir / name).string(), img);
  std::ofstream(dir / "poses.csv") << "file,lat,lon,heading,pitch,fov\n" << rows;
  return dir;
}
ViewRequest req(double lat, double lon, double heading, double pitch = 0, double fov = 60) {
  ViewRequest r;
  r.lat_deg = lat;
  r.lon_deg = lon;
  r.heading_deg = heading;
  r.pitch_deg = pitch;
  r.fov_deg = fov;
  r.width = 320;
  r.height = 240;
  return r;
}
}  // namespace

TEST_CASE("folder source: nearest image, heading filter, distance limit") {
  const fs::path dir = makeDb(
      "a.png,44.9745,-93.2705,0,0,60\n"
      "b.png,44.97455,-93.2705,0,0,60\n"
      "c.png,44.97455,-93.2705,180,0,60\n");
  FolderViewSource src(dir.string());
  CHECK(src.images().size() == 3);
  std::string why;
  CHECK(src.nearest(req(44.97454, -93.2705, 5), &why) == 1);
  CHECK(src.nearest(req(44.97454, -93.2705, 175), &why) == 2);  // opposite direction of travel
  CHECK(src.nearest(req(44.97448, -93.2705, 0), &why) == 0);
  CHECK(src.nearest(req(44.9800, -93.2705, 0), &why) == -1);
  CHECK(why.find("no database image within 30.0 m") != std::string::npos);
  // Two requests resolving to the same image and angles share a key; other angles do not.
  CHECK(src.viewKey(req(44.97454, -93.2705, 0)) == src.viewKey(req(44.97456, -93.27051, 360)));
  CHECK(src.viewKey(req(44.97454, -93.2705, 0)) != src.viewKey(req(44.97454, -93.2705, 2)));
  fs::remove_all(dir);
}

TEST_CASE("folder source: the stored view is returned untouched, other angles by the rotation homography") {
  const fs::path dir = makeDb("a.png,44.9745,-93.2705,90,0,60\n");
  FolderViewSource src(dir.string());
  const cv::Mat stored = cv::imread((dir / "a.png").string());
  ViewResult same = src.fetch(req(44.9745, -93.2705, 90));
  REQUIRE(same.view);
  CHECK(cv::norm(same.view->image, stored, cv::NORM_INF) == 0);
  CHECK(same.view->pose.lat_deg == 44.9745);
  ViewResult turned = src.fetch(req(44.9745, -93.2705, 95, 2));
  REQUIRE(turned.view);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(60, 320, 240);
  const cv::Matx33d H = rotationHomography(K, 90, 0, 0, K, 95, 2, 0);
  cv::Mat expect;
  cv::warpPerspective(stored, expect, cv::Mat(H), stored.size());
  CHECK(cv::norm(turned.view->image, expect, cv::NORM_INF) == 0);
  CHECK(turned.view->pose.heading_deg == doctest::Approx(95));
  CHECK_FALSE(src.fetch(req(NAN, -93.2705, 90)).view);
  fs::remove_all(dir);
}

TEST_CASE("folder source: bad poses.csv rows name the file and line") {
  auto expectError = [](const std::string& rows, const std::string& needle) {
    const fs::path dir = makeDb(rows);
    CHECK_THROWS_WITH(FolderViewSource(dir.string()), doctest::Contains(needle.c_str()));
    fs::remove_all(dir);
  };
  expectError("a.png,44.9745,-93.2705,0,0,60\nmissing.png,44.9745,-93.2705,0,0,60\n",
              "poses.csv:3: image 'missing.png' does not exist");
  expectError("a.png,abc,-93.2705,0,0,60\n", "poses.csv:2: column 'lat': 'abc' is not a finite number");
  expectError("a.png,44.9745,-93.2705,0,0\n", "poses.csv:2: 5 cells, header has 6");
  expectError("", "lists no image");
}

TEST_CASE("folder source: the camera height is its own column, never the GPS altitude") {
  const fs::path dir = test::tempDir("views-height");
  cv::Mat img(240, 320, CV_8UC3, cv::Scalar(90, 90, 90));
  for (const char* name : {"a.png", "b.png"}) cv::imwrite((dir / name).string(), img);
  {
    std::ofstream(dir / "poses.csv") << "file,lat,lon,heading,pitch,fov,alt,camera_height_m\n"
                                     << "a.png,44.9745,-93.2705,0,0,60,251.5,1.55\n"
                                     << "b.png,44.97455,-93.2705,0,0,60,252.0,\n";
  }
  FolderViewSource src(dir.string());
  const ViewResult a = src.fetch(req(44.9745, -93.2705, 0));
  REQUIRE(a.view);
  CHECK(a.view->camera_height_m == doctest::Approx(1.55));
  CHECK(a.view->pose.alt_m == doctest::Approx(251.5));  // altitude stays altitude
  const ViewResult b = src.fetch(req(44.97455, -93.2705, 0));
  REQUIRE(b.view);
  CHECK(b.view->camera_height_m == 0.0);  // not given: unknown, the configured height is used
  {
    std::ofstream(dir / "poses.csv") << "file,lat,lon,heading,pitch,fov,alt,camera_height_m\n"
                                     << "a.png,44.9745,-93.2705,0,0,60,251.5,251.5\n";
  }
  try {
    FolderViewSource bad(dir.string());
    FAIL("a camera height of 251.5 m was accepted");
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    CHECK(msg.find("poses.csv:2") != std::string::npos);
    CHECK(msg.find("camera_height_m") != std::string::npos);
  }
}
