// prior.keep_carried_margin (off by default) on a fog drive, through `safedrive replay` and `safedrive eval`
// (lossless): where fog hides every facade, each frame's alignment comes from the poses alone, fitted to the
// near lane lines the live frame still shows. With the option, the confirmed alignment carried by the
// frame-to-frame motion is kept unless the frame's own agrees with the live lanes better by the margin. The
// test checks the mechanism (frames carried with it, none without) and reports both F1 against the exact
// truth; 60-frame drives, seeds 1-3, F1@3px 0.756/0.793/0.832 -> 0.788/0.803/0.810: not a gain on every
// seed, so it stays off.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct Scored {
  double f1_3 = 0;
  int propagated = 0;
};

Scored replayAndScore(const fs::path& drive, const fs::path& out, const std::string& margin) {
  const std::string d = "'" + drive.string() + "'";
  const test::RunResult r = test::runSafedrive(
      "replay --video " + d + "/live/video.mp4 --frames-csv " + d + "/live/frame_times.csv --poses " + d +
      "/live/gps.csv --imu " + d + "/live/imu.csv --db-dir " + d + "/db --fov 75 --no-progress --out '" +
      out.string() + "' --set prior.keep_carried_margin=" + margin);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const test::RunResult e = test::runSafedrive("eval --truth " + d + " --run '" + out.string() + "'");
  INFO(e.output);
  REQUIRE(e.exit_code == 0);
  std::ifstream mf(out / "metrics.json");
  const nlohmann::json m = nlohmann::json::parse(mf);
  Scored s;
  s.f1_3 = m["summary"]["system"]["f1_3px"].get<double>();
  s.propagated = m["summary"]["sources"].value("propagated", 0);
  return s;
}

}  // namespace

TEST_CASE("prior.keep_carried_margin: on a fog drive the confirmed alignment from the poses is carried") {
  const fs::path dir = test::tempDir("prior-carry");
  const int frames = test::fullOr(30, 8);
  const test::RunResult s =
      test::runSafedrive("synth --scenario fog --seed 1 --frames " + std::to_string(frames) + " --out '" +
                         (dir / "drive").string() + "' --set panoramas.enabled=false --quiet");
  INFO(s.output);
  REQUIRE(s.exit_code == 0);
  const Scored off = replayAndScore(dir / "drive", dir / "off", "-1");
  const Scored on = replayAndScore(dir / "drive", dir / "on", "0.05");
  MESSAGE("fog seed 1, " << frames << " frames, F1 @3px: every fix's own " << off.f1_3 << ", carried "
                         << on.f1_3 << " (" << on.propagated << " frames carried)");
  fs::remove_all(dir);
  CHECK(off.propagated == 0);  // without it, fog frames are only ever aligned by their own poses
  CHECK(on.propagated > 0);
}
