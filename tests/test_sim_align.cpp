// Issue 3 acceptance: `safedrive align` on worn-paint live frames of the synthetic street, against its
// database folder, with the noisy GPS fix as the guess: lane F1 against the exact truth at 5 px, above
// measured floors.
#include <doctest/doctest.h>

#include <cstdio>
#include <opencv2/imgcodecs.hpp>

#include "io/pose_log.h"
#include "pipeline/config_loader.h"
#include "sim/truth.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct Scores {
  double f1_3 = 0, f1_5 = 0;
  int frames = 0, aligned = 0;
};

Scores alignWorn(const fs::path& drive, const sim::TruthSet& truth, const std::string& config, int every) {
  // The guess as that configuration's pose stage gives it (paper.yaml: the look-ahead interpolation).
  const std::string config_path = std::string(SAFEDRIVE_SOURCE_DIR) + "/config/" + config + ".yaml";
  PoseInterpolator gps(loadConfig(config_path).pose, readPoseLog((drive / "live" / "gps.csv").string()));
  Scores s;
  for (const auto& f : truth.live()) {
    if (f.frame % every != 0) continue;
    const PoseLookup p = gps.at(f.t_s);
    REQUIRE_MESSAGE(p.ok(), "no GPS pose at frame " << f.frame << ": " << p.reason);
    char guess[160];
    std::snprintf(guess, sizeof guess, "%.9f,%.9f,%.4f,%.4f", p.pose->lat_deg, p.pose->lon_deg,
                  p.pose->heading_deg, p.pose->pitch_deg);
    const fs::path out = drive / ("out_" + std::to_string(f.frame));
    char live[64];
    std::snprintf(live, sizeof live, "live/frames/%06d.png", f.frame);
    const auto run = test::runSafedrive("align --live '" + (drive / live).string() + "' --db-dir '" +
                                        (drive / "db").string() + "' --guess " + guess +
                                        " --fov 75 --config '" + std::string(SAFEDRIVE_SOURCE_DIR) +
                                        "/config/" + config + ".yaml' --out '" + out.string() + "'");
    ++s.frames;
    cv::Mat mask = cv::imread((out / "lane_mask.png").string(), cv::IMREAD_GRAYSCALE);
    if (run.exit_code == 0 && !mask.empty()) {
      ++s.aligned;
    } else {
      mask = cv::Mat::zeros(480, 640, CV_8U);  // no alignment: no lanes drawn
    }
    const sim::LaneScore sc = truth.scoreLive(f.frame, mask);
    s.f1_3 += sc.at3.f1;
    s.f1_5 += sc.at5.f1;
  }
  s.f1_3 /= s.frames;
  s.f1_5 /= s.frames;
  return s;
}

}  // namespace

TEST_CASE("sim: align on worn-paint live frames against the database folder, GPS guess") {
  const fs::path drive = test::synthAlignDrive("sim-align", "worn", 40, 1, 80, 50);
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  // Every 5th frame; under a sanitizer every 15th (3 frames, the database from 10 m to 50 m), the floors
  // being the Release build's.
  const int every = test::fullOr(5, 15);
  const Scores ours = alignWorn(drive, truth, "default", every);
  const Scores paper = alignWorn(drive, truth, "paper", every);
  fs::remove_all(drive);
  MESSAGE("worn, default config: lane F1 @3px " << ours.f1_3 << ", @5px " << ours.f1_5 << " (" << ours.aligned
                                                << "/" << ours.frames << " frames aligned)");
  MESSAGE("worn, paper config:   lane F1 @3px " << paper.f1_3 << ", @5px " << paper.f1_5 << " ("
                                                << paper.aligned << "/" << paper.frames
                                                << " frames aligned)");
  CHECK(ours.aligned == ours.frames);
  if (!test::kAssertStatistics) return;
  // Floors just under the figures measured on 2026-12-12: default 0.802, paper 0.193 (README "Figures").
  CHECK(ours.f1_5 >= 0.78);
  CHECK(paper.f1_5 >= 0.17);
  CHECK(ours.f1_5 > paper.f1_5);
}
