// Truth and the lane detector agree on clear frames, and worn paint is really gone (issue 3 acceptance).
// Uses the real LaneDetector (stages/lane_detector.h) with the paper's settings (config/paper.yaml: every
// paint pixel of the road region, as the truth holds every paint marking) and reports ours beside it
// (config/default.yaml keeps only the paint of lane lines, so stop lines, crosswalks, arrows and words count
// against its recall).
#include <doctest/doctest.h>

#include <memory>

#include "app/config_loader.h"
#include "core/camera.h"
#include "sim/renderer.h"
#include "sim/rng.h"
#include "sim/scene.h"
#include "sim/synth.h"
#include "sim/trajectory.h"
#include "sim/truth.h"
#include "sim/world.h"
#include "stages/lane_detector.h"

using namespace sd;
using namespace sd::sim;

namespace {
// Mean F1 at 3 px of the detector against truth over `n` live frames spread over the scenario's drive.
double meanLiveF1(const std::string& scenario, const std::string& config, int n, double& mean_p,
                  double& mean_r) {
  const SynthConfig cfg =
      loadScenario(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/" + scenario + ".yaml", {}, 1);
  auto world = std::make_shared<const World>(cfg.world, cfg.seed);
  const Scene scene(world, hashCombine(cfg.seed, hashName("live")));
  const Renderer r(scene);
  const LiveTrajectory traj(*world, cfg.live, cfg.seed);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(cfg.live.fov_deg, cfg.live.width, cfg.live.height);
  const LaneDetector det{loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/" + config + ".yaml").lanes};
  double f1 = 0;
  mean_p = mean_r = 0;
  for (int k = 0; k < n; ++k) {
    const int i = k * (cfg.live.frames - 1) / (n - 1);
    const TrajectorySample s = traj.at(i / cfg.live.fps);
    const RenderOutput out =
        r.render(s.pose, K, cfg.conditions, hashCombine(cfg.seed, hashName("liveframe"), i));
    const LaneDetection d = det.detect(out.image);
    const LaneScore sc = scoreLaneMask(d.marker_mask, out.marker != 0, {});
    f1 += sc.at3.f1;
    mean_p += sc.at3.precision;
    mean_r += sc.at3.recall;
  }
  mean_p /= n;
  mean_r /= n;
  return f1 / n;
}
}  // namespace

TEST_CASE("sim lanes: the detector finds the truth paint on clear frames (F1 >= 0.9 at 3 px)") {
  double p = 0, r = 0;
  const double f1 = meanLiveF1("clear", "paper", 8, p, r);
  MESSAGE("clear, paper detector vs truth at 3 px: F1 " << f1 << ", precision " << p << ", recall " << r);
  CHECK(f1 >= 0.9);
  const double f1_default = meanLiveF1("clear", "default", 8, p, r);
  MESSAGE("clear, default detector (lane lines only) vs truth at 3 px: F1 " << f1_default << ", precision "
                                                                            << p << ", recall " << r);
  CHECK(p >= 0.95);  // what it keeps is paint
}

TEST_CASE("sim lanes: on worn frames the detector finds almost nothing (F1 < 0.2 at 3 px)") {
  for (const char* config : {"paper", "default"}) {
    double p = 0, r = 0;
    const double f1 = meanLiveF1("worn", config, 8, p, r);
    MESSAGE("worn, " << config << " detector vs truth at 3 px: F1 " << f1 << ", precision " << p
                     << ", recall " << r);
    CHECK(f1 < 0.2);
  }
}
