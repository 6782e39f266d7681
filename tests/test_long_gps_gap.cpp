// Issue 8's acceptance on the demo drive's GPS gap: `safedrive demo` (worn, seed 1, 300 frames, lossless,
// default config) loses its fixes from 13.0 to 17.0 s. Lane F1 @3px over the frames inside the gap must be
// within 0.1 of the F1 over the frames around it (as far before and after it as it is long), both scored by
// `eval` against the simulator's exact truth. Label "long" (about 3 minutes on 2 cores: the drive is
// synthesized into a temporary cache): run on purpose, `ctest -L long`.
#include <doctest/doctest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

TEST_CASE("demo drive: lane F1 @3px over its GPS gap within 0.1 of the frames around it (issue 8)") {
  const fs::path dir = test::tempDir("demo-gps-gap");
  const std::string out = "'" + (dir / "out").string() + "'";
  const std::string cache = "'" + (dir / "cache").string() + "'";
  const test::RunResult r = test::runSafedrive("demo --no-progress --out " + out + " --cache " + cache);
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  std::ifstream mf(dir / "out" / "metrics.json");
  REQUIRE_MESSAGE(mf.good(), "no metrics.json in " << (dir / "out").string());
  const nlohmann::json gaps = nlohmann::json::parse(mf)["summary"]["gps_gaps"];
  // The drive (seed 1's GPS log) has one outage; a drive without one could not test this.
  REQUIRE(gaps.size() == 1);
  const nlohmann::json& g = gaps[0];
  CHECK(g["start_s"].get<double>() == doctest::Approx(13.0));
  CHECK(g["end_s"].get<double>() == doctest::Approx(17.0));
  REQUIRE(g["frames_in"].get<int>() > 30);
  REQUIRE(g["frames_around"].get<int>() > 30);
  const double in = g["system_f1_3px_in"].get<double>();
  const double around = g["system_f1_3px_around"].get<double>();
  MESSAGE("GPS gap 13-17 s: F1 @3px " << in << " over " << g["frames_in"] << " frames inside, " << around
                                      << " over " << g["frames_around"] << " around it");
  if (test::kAssertStatistics) {
    CHECK(in >= around - 0.1);
    CHECK(around >= 0.85);  // issue 7's worn floor: the frames around the gap are aligned at all
  }
  fs::remove_all(dir);
}
