// Long (label "long"): the default demo scenario in full, timed. Issue 3: >= 300 live frames at 640x480,
// database frames every <= 2 m, panoramas every 10 m, in under 2 minutes on 2 cores.
#include <doctest/doctest.h>

#include <filesystem>

#include "core/time.h"
#include "sim/synth.h"
#include "sim/truth.h"
#include "test_support.h"

using namespace sd;
using namespace sd::sim;

TEST_CASE("long sim: the default demo scenario generates in under 2 minutes") {
  const auto dir = test::tempDir("longsim");
  const SynthConfig cfg = loadScenario("clear", {}, 1);
  REQUIRE(cfg.live.frames >= 300);
  REQUIRE(cfg.live.width == 640);
  REQUIRE(cfg.live.height == 480);
  REQUIRE(cfg.database.spacing_m <= 2.0);
  REQUIRE(cfg.panoramas.spacing_m == doctest::Approx(10.0));
  Stopwatch sw;
  const SynthSummary s = synthesize(cfg, dir.string());
  const double sec = sw.ms() / 1000.0;
  MESSAGE("demo scenario: " << s.live_frames << " live frames, " << s.db_images << " database images, "
                            << s.panoramas << " panoramas in " << sec << " s");
  CHECK(sec < 120.0);
  const TruthSet t = TruthSet::load(dir.string());
  CHECK(t.live().size() == 300);
  CHECK(std::filesystem::file_size(dir / "live" / "video.mp4") > 100000);
  std::filesystem::remove_all(dir);
}
