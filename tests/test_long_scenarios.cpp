// Issue 7's acceptance on the synthetic scenarios, as tools/eval_scenarios.sh measures it: 60-frame drives of
// seeds 1-3 synthesized, replayed losslessly with the default config and scored against the simulator's
// exact truth. Each scenario's floor is the lowest seed's F1 @3px measured on 2026-12-24 (with
// lanes.white_strong_lo; fog: 2026-12-25, with gps_offset's dead reckoning and odometer; mixed: 2026-12-25,
// with its visual turn and prefer_reckoned_below_inliers) less 0.02, or the issue's own floor where that is
// higher and reached (worn 0.85, night 0.80, snow 0.70, fog 0.80 and mixed 0.50 are reached on these seeds,
// and mixed on held-out seeds 4 and 5 too, README "Figures"), and SafeDrive is never below the live frame's
// own detector on the same drive. Label "long" (about 5 minutes on 2 cores): run on purpose, `ctest -L long`.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct Figures {
  double system = 0, live_only = 0;
};

Figures runScenario(const std::string& scenario, int seed) {
  const fs::path dir = test::tempDir("scenario-" + scenario + "-" + std::to_string(seed));
  const std::string d = "'" + (dir / "drive").string() + "'";
  const test::RunResult s =
      test::runSafedrive("synth --scenario " + scenario + " --seed " + std::to_string(seed) +
                         " --frames 60 --out " + d + " --set panoramas.enabled=false --quiet");
  INFO(s.output);
  REQUIRE(s.exit_code == 0);
  const std::string run = "'" + (dir / "run").string() + "'";
  const test::RunResult r = test::runSafedrive(
      "replay --video " + d + "/live/video.mp4 --frames-csv " + d + "/live/frame_times.csv --poses " + d +
      "/live/gps.csv --imu " + d + "/live/imu.csv --db-dir " + d + "/db --fov 75 --no-progress --out " + run);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const test::RunResult e = test::runSafedrive("eval --truth " + d + " --run " + run);
  INFO(e.output);
  REQUIRE(e.exit_code == 0);
  std::ifstream mf(dir / "run" / "metrics.json");
  REQUIRE_MESSAGE(mf.good(), "no metrics.json in " << (dir / "run").string());
  const nlohmann::json m = nlohmann::json::parse(mf)["summary"];
  Figures f;
  f.system = m["system"]["f1_3px"].get<double>();
  f.live_only = m["baseline"]["f1_3px"].get<double>();
  fs::remove_all(dir);
  return f;
}

void acceptance(const std::string& scenario, double floor) {
  for (int seed : {1, 2, 3}) {
    const Figures f = runScenario(scenario, seed);
    MESSAGE(scenario << " seed " << seed << ": F1 @3px " << f.system << " (live only " << f.live_only
                     << "), floor " << floor);
    if (!test::kAssertStatistics) continue;
    CHECK(f.system >= floor);
    CHECK(f.system >= f.live_only);
  }
}

}  // namespace

TEST_CASE("scenarios: worn, 60 frames, seeds 1-3 (issue 7: 0.85)") { acceptance("worn", 0.929); }
TEST_CASE("scenarios: night, 60 frames, seeds 1-3 (issue 7: 0.80)") { acceptance("night", 0.878); }
TEST_CASE("scenarios: snow, 60 frames, seeds 1-3 (issue 7: 0.70)") { acceptance("snow", 0.745); }
TEST_CASE("scenarios: fog, 60 frames, seeds 1-3 (issue 7: 0.80)") { acceptance("fog", 0.824); }
TEST_CASE("scenarios: mixed, 60 frames, seeds 1-3 (issue 7: 0.50)") { acceptance("mixed", 0.558); }
