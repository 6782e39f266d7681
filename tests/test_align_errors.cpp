// Bad inputs to `safedrive align` each get one clear line naming the cause and a non-zero exit, never a
// crash.
#include <doctest/doctest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct Fixture {
  fs::path dir = test::tempDir("align-errors");
  std::string good = test::dataPath("udacity-lanelines/test_images/solidWhiteRight.jpg");
  Fixture() {
    fs::create_directories(dir / "db");
    fs::copy_file(good, dir / "db" / "a.jpg");
    std::ofstream(dir / "db" / "poses.csv")
        << "file,lat,lon,heading,pitch,fov\na.jpg,44.9745,-93.2705,0,0,60\n";
  }
  ~Fixture() { fs::remove_all(dir); }
  test::RunResult align(const std::string& live, const std::string& rest) const {
    return test::runSafedrive("align --live '" + live + "' " + rest + " --out '" + (dir / "out").string() +
                              "'");
  }
  std::string db() const { return "--db-dir '" + (dir / "db").string() + "'"; }
};

bool isCrash(const test::RunResult& r) { return r.exit_code < 0 || r.exit_code >= 128; }

}  // namespace

TEST_CASE("align: corrupt and truncated JPEG name the file") {
  Fixture f;
  const fs::path bad = f.dir / "corrupt.jpg";
  {
    std::ofstream out(bad, std::ios::binary);
    out << "\xFF\xD8\xFF\xE0 this is not a JPEG body at all";
  }
  auto r = f.align(bad.string(), f.db() + " --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK_FALSE(isCrash(r));
  CHECK(r.output.find("corrupt.jpg") != std::string::npos);

  // A real JPEG cut in half: libjpeg alone would hand back a half-grey picture.
  std::ifstream in(f.good, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const fs::path cut = f.dir / "truncated.jpg";
  std::ofstream(cut, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  r = f.align(cut.string(), f.db() + " --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("truncated.jpg") != std::string::npos);
  CHECK(r.output.find("truncated") != std::string::npos);
}

TEST_CASE("align: a 1x1 image and a missing file are refused with the reason") {
  Fixture f;
  const fs::path tiny = f.dir / "tiny.png";
  cv::imwrite(tiny.string(), cv::Mat(1, 1, CV_8UC3, cv::Scalar(10, 20, 30)));
  auto r = f.align(tiny.string(), f.db() + " --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK_FALSE(isCrash(r));
  CHECK(r.output.find("tiny.png") != std::string::npos);
  CHECK(r.output.find("1x1") != std::string::npos);
  r = f.align((f.dir / "nope.png").string(), f.db() + " --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("nope.png: no such file") != std::string::npos);
}

TEST_CASE("align: a flat grey live frame has no alignment, and says why") {
  Fixture f;
  const fs::path grey = f.dir / "grey.png";
  cv::imwrite(grey.string(), cv::Mat(540, 960, CV_8UC3, cv::Scalar::all(128)));
  auto r = f.align(grey.string(), f.db() + " --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code == 3);
  CHECK(r.output.find("no alignment") != std::string::npos);
  std::ifstream in(f.dir / "out" / "result.json");
  REQUIRE(in.good());
  const auto j = nlohmann::json::parse(in);
  CHECK(j["ok"] == false);
  CHECK(j["H_refined"].is_null());
  CHECK_FALSE(j["reason"].get<std::string>().empty());
  // Against one flat grey database image as well.
  r = f.align(f.good, "--db-image '" + grey.string() + "'");
  CHECK(r.exit_code == 3);
  // ... where the live frame's own lanes are what SafeDrive draws (fusion on), as the pipeline does, so the
  // result is never worse than live-only detection; the paper's config (no fusion) draws nothing.
  CHECK(r.output.find("the live frame's own lanes drawn") != std::string::npos);
  {
    std::ifstream in2(f.dir / "out" / "result.json");
    REQUIRE(in2.good());
    const auto j2 = nlohmann::json::parse(in2);
    CHECK(j2["ok"] == false);
    CHECK(j2["lanes_from"] == "live");
    CHECK(j2["lanes"].size() >= 2);  // solidWhiteRight shows both lines of its lane
    const cv::Mat mask = cv::imread((f.dir / "out" / "lane_mask.png").string(), cv::IMREAD_GRAYSCALE);
    REQUIRE_FALSE(mask.empty());
    CHECK(cv::countNonZero(mask) > 500);
  }
  fs::remove_all(f.dir / "out");
  r = f.align(f.good,
              "--db-image '" + grey.string() + "' --config '" + SAFEDRIVE_SOURCE_DIR + "/config/paper.yaml'");
  CHECK(r.exit_code == 3);
  std::ifstream in3(f.dir / "out" / "result.json");
  REQUIRE(in3.good());
  CHECK(nlohmann::json::parse(in3)["lanes_from"] == "none");
  CHECK_FALSE(fs::exists(f.dir / "out" / "lane_mask.png"));
}

TEST_CASE("align: no database image near the guess") {
  Fixture f;
  auto r = f.align(f.good, f.db() + " --guess 45.5,-93.2705,0,0");
  CHECK(r.exit_code == 3);
  CHECK(r.output.find("no database image within") != std::string::npos);
}

TEST_CASE("align: malformed guesses and folders") {
  Fixture f;
  for (const std::string g : {"nan,-93.2705,0,0", "44.9745,inf,0", "44.9745", "a,b,c", "95,0,0,0"}) {
    CAPTURE(g);
    auto r = f.align(f.good, f.db() + " --guess " + g);
    CHECK(r.exit_code != 0);
    CHECK_FALSE(isCrash(r));
    CHECK(r.output.find("--guess") != std::string::npos);
  }
  fs::create_directories(f.dir / "empty");
  auto r = f.align(f.good, "--db-dir '" + (f.dir / "empty").string() + "' --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("poses.csv") != std::string::npos);
  std::ofstream(f.dir / "empty" / "poses.csv") << "file,lat,lon,heading,pitch,fov\n";
  r = f.align(f.good, "--db-dir '" + (f.dir / "empty").string() + "' --guess 44.9745,-93.2705,0,0");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("lists no image") != std::string::npos);
  r = f.align(f.good, "--db-dir '" + (f.dir / "nowhere").string() + "' --guess 44.9745,-93.2705,0,0");
  CHECK(r.output.find("does not exist") != std::string::npos);
}

TEST_CASE("align: an unknown config key names the file and the key") {
  Fixture f;
  const fs::path cfg = f.dir / "bad.yaml";
  std::ofstream(cfg) << "%YAML:1.0\nmatcher:\n  max_cornerz: 10\n";
  auto r = f.align(f.good, f.db() + " --guess 44.9745,-93.2705,0,0 --config '" + cfg.string() + "'");
  CHECK(r.exit_code != 0);
  CHECK(r.output.find("bad.yaml: unknown key 'matcher.max_cornerz'") != std::string::npos);
}
