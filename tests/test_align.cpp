// The paper's method on one frame, end to end through `safedrive align`, on real images from ../shared/data.
#include <doctest/doctest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "core/homography.h"
#include "core/lane_metrics.h"
#include "pipeline/config_loader.h"
#include "real_lanes_truth.h"
#include "sim/conditions.h"
#include "stages/lane_detector.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

const std::string kConfigs[] = {"config/paper.yaml", "config/default.yaml"};

std::string configPath(const std::string& rel) { return std::string(SAFEDRIVE_SOURCE_DIR) + "/" + rel; }

nlohmann::json readJson(const fs::path& p) {
  std::ifstream in(p);
  REQUIRE_MESSAGE(in.good(), "missing " << p.string());
  return nlohmann::json::parse(in);
}

void writePoses(const fs::path& dir, const std::vector<std::tuple<std::string, double, double, double>>& rows,
                double fov) {
  std::ofstream out(dir / "poses.csv");
  out << "file,lat,lon,heading,pitch,fov\n";
  out.precision(10);
  for (const auto& [file, lat, lon, heading] : rows)
    out << file << "," << lat << "," << lon << "," << heading << ",0," << fov << "\n";
}

LaneDetector defaultDetector(const std::string& config) {
  return LaneDetector(loadConfig(configPath(config)).lanes);
}

}  // namespace

TEST_CASE("paper evaluation 1: road painted black, the clean frame in the database") {
  const std::string src = test::dataPath("udacity-lanelines/test_images/solidYellowLeft.jpg");
  const std::string others[] = {"solidWhiteRight.jpg", "solidYellowCurve.jpg", "whiteCarLaneSwitch.jpg"};
  for (const auto& config : kConfigs) {
    CAPTURE(config);
    const fs::path dir = test::tempDir("eval1");
    fs::create_directories(dir / "db");
    const cv::Mat clean = cv::imread(src);
    REQUIRE_FALSE(clean.empty());
    cv::imwrite((dir / "db" / "clean.png").string(), clean);
    // Other frames of other places around it, so the search has something to reject.
    std::vector<std::tuple<std::string, double, double, double>> rows = {
        {"clean.png", 44.9745, -93.2704977, 218.36}};
    for (int i = 0; i < 3; ++i) {
      fs::copy_file(test::dataPath("udacity-lanelines/test_images/" + others[i]),
                    dir / "db" / ("other" + std::to_string(i) + ".jpg"));
      rows.emplace_back("other" + std::to_string(i) + ".jpg", 44.9745 + (i + 1) * 1e-4,
                        -93.2704977 + (i % 2) * 1e-4, 218.36);
    }
    writePoses(dir / "db", rows, 60.0);
    cv::imwrite((dir / "live.png").string(), sim::paintRoadBlack(clean));
    const auto run =
        test::runSafedrive("align --live '" + (dir / "live.png").string() + "' --db-dir '" +
                           (dir / "db").string() + "' --guess 44.9745,-93.2704977,218.36,0 --fov 60" +
                           " --config '" + configPath(config) + "' --out '" + (dir / "out").string() + "'");
    INFO(run.output);
    REQUIRE(run.exit_code == 0);
    const auto j = readJson(dir / "out" / "result.json");
    CHECK(j["candidate"]["file"].get<std::string>().find("clean.png") != std::string::npos);
    cv::Matx33d H, Hf;
    for (int i = 0; i < 9; ++i) {
      H.val[i] = j["H_refined"][i].get<double>();
      Hf.val[i] = j["H_feature"][i].get<double>();
    }
    MESSAGE(config << ": |H_feature - I| = " << maxDeviationFromIdentity(Hf)
                   << ", |H_refined - I| = " << maxDeviationFromIdentity(H));
    if (config == std::string("config/paper.yaml")) {
      // The paper's ECC windows straddle the painted-out road and pull it a fraction of a pixel off; the
      // paper's own figure (identity to 1e-13) came from an image without such windows. Measured: ~0.2.
      CHECK(maxDeviationFromIdentity(H) < 1.0);
    } else {
      CHECK(maxDeviationFromIdentity(H) < 1e-3);
    }
    // Projected lane pixels against the lanes detected on the unmodified frame.
    const cv::Mat projected = cv::imread((dir / "out" / "lane_mask.png").string(), cv::IMREAD_GRAYSCALE);
    const cv::Mat truth = defaultDetector(config).detect(clean).marker_mask;
    REQUIRE(cv::countNonZero(truth) > 500);
    const PixelScore s = scoreLanePixels(projected, truth, 1.0);
    CHECK(s.precision >= 0.99);
    CHECK(s.recall >= 0.99);
    for (const char* f : {"overlay.png", "difference.png"}) CHECK(fs::exists(dir / "out" / f));
    fs::remove_all(dir);
  }
}

namespace {
// Frames of solidWhiteRight.mp4 (a real drive), by index.
std::vector<cv::Mat> readVideoFrames(const std::string& path, int count) {
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  REQUIRE_MESSAGE(cap.isOpened(), "cannot open video " << path);
  std::vector<cv::Mat> frames;
  cv::Mat f;
  while (static_cast<int>(frames.size()) < count && cap.read(f)) frames.push_back(f.clone());
  return frames;
}
}  // namespace

TEST_CASE(
    "a real pair from one drive: solidWhiteRight, live frame 5 frames from a database frame, hand-made "
    "truth") {
  const std::string video = test::dataPath("udacity-lanelines/test_videos/solidWhiteRight.mp4");
  const auto frames = readVideoFrames(video, 221);
  REQUIRE(frames.size() == 221);
  // Scored against the lanes drawn by hand on the live frame (tests/data/real_lanes), not against our own
  // detector on the clean live frame: that measured agreement with ourselves, not accuracy.
  const test::RealLaneTruth truth = test::loadRealLaneTruth("solidWhiteRight.json");
  // The earlier drive: every 10th frame, placed 1 m apart per frame along a road heading north.
  const double lat0 = 44.9745, lon0 = -93.2705, dlat_per_frame = 1.0 / 111132.0;
  const fs::path dir = test::tempDir("pair");
  fs::create_directories(dir / "db");
  std::vector<std::tuple<std::string, double, double, double>> rows;
  for (int i = 0; i < 221; i += 10) {
    const std::string name = "f" + std::to_string(i) + ".png";
    cv::imwrite((dir / "db" / name).string(), frames[i]);
    rows.emplace_back(name, lat0 + i * dlat_per_frame, lon0, 0.0);
  }
  writePoses(dir / "db", rows, 54.0);
  for (const auto& config : kConfigs) {
    CAPTURE(config);
    double sum = 0, worst = 1;
    int n = 0;
    // Annotated live frames 5 frames from the nearest database frames.
    for (int live_idx : {45, 75, 135, 195}) {
      CAPTURE(live_idx);
      cv::imwrite((dir / "live.png").string(), sim::paintRoadBlack(frames[live_idx]));
      char guess[128];
      std::snprintf(guess, sizeof guess, "%.9f,%.9f,0,0", lat0 + live_idx * dlat_per_frame, lon0);
      const fs::path out = dir / ("out" + std::to_string(live_idx));
      const auto run =
          test::runSafedrive("align --live '" + (dir / "live.png").string() + "' --db-dir '" +
                             (dir / "db").string() + "' --guess " + guess + " --fov 54 --config '" +
                             configPath(config) + "' --out '" + out.string() + "'");
      INFO(run.output);
      REQUIRE(run.exit_code == 0);
      const cv::Mat projected = cv::imread((out / "lane_mask.png").string(), cv::IMREAD_GRAYSCALE);
      REQUIRE_FALSE(projected.empty());
      const PixelScore s = scoreAgainstPolylines(projected, truth.items.at(std::to_string(live_idx)), 5.0);
      MESSAGE(config << " live frame " << live_idx << ": lane F1 @5px against the hand-made truth = " << s.f1
                     << " (P " << s.precision << ", R " << s.recall << ")");
      sum += s.f1;
      worst = std::min(worst, s.f1);
      ++n;
    }
    MESSAGE(config << ": mean lane F1 @5px = " << sum / n << ", worst " << worst);
    // Floors just under the figures measured on 2026-12-15 against the hand-made truth: paper mean 0.228,
    // worst 0.124 (its detector paints much besides the lines: precision 0.07-0.29); default mean 0.600,
    // worst 0.538.
    const bool paper = config == std::string("config/paper.yaml");
    CHECK(sum / n >= (paper ? 0.20 : 0.57));
    CHECK(worst >= (paper ? 0.11 : 0.51));
  }
  fs::remove_all(dir);
}
