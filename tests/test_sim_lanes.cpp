// Truth and the lane detector agree on clear frames, and worn paint is really gone (issue 3 acceptance).
// Uses the real LaneDetector (stages/lane_detector.h) with the paper's settings (config/paper.yaml: every
// paint pixel of the road region, as the truth holds every paint marking) and reports ours beside it
// (config/default.yaml: lane lines and the markings it classifies; paint it cannot classify counts against
// its recall).
#include <doctest/doctest.h>

#include <algorithm>
#include <ctime>
#include <functional>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/camera.h"
#include "pipeline/config_loader.h"
#include "sim/renderer.h"
#include "sim/rng.h"
#include "sim/road.h"
#include "sim/scene.h"
#include "sim/synth.h"
#include "sim/trajectory.h"
#include "sim/truth.h"
#include "sim/world.h"
#include "stages/lane_detector.h"
#include "test_support.h"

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

namespace {
// Scores of the default detector on clear frames: lane-line classes of the truth (1 yellow solid, 2 white
// solid, 3 white dashed) against the detector's lane-line pixels, and all paint against its marker mask.
struct ClearScores {
  double lane_f1 = 0, lane_p = 0, lane_r = 0, all_f1 = 0, all_p = 0, all_r = 0, detect_ms = 0;
  int frames = 0;
  int marking_frames = 0;     // frames with a stop line, crosswalk, arrow or word in view
  double marking_recall = 0;  // of those markings' paint, in marker_mask (3 px)
  std::vector<int> found;     // markings reported per MarkingClass
  void add(const LaneDetection& d, const cv::Mat& labels, double ms) {
    const cv::Mat lane_truth = (labels >= kYellowSolid) & (labels <= kWhiteDashed);
    const cv::Mat lane_pred = d.class_mask == static_cast<int>(MarkingClass::kLaneLine);
    const PixelScore l = scoreLanePixels(lane_pred, lane_truth, 3.0);
    const PixelScore a = scoreLanePixels(d.marker_mask, labels != 0, 3.0);
    lane_f1 += l.f1;
    lane_p += l.precision;
    lane_r += l.recall;
    all_f1 += a.f1;
    all_p += a.precision;
    all_r += a.recall;
    detect_ms += ms;
    ++frames;
    const cv::Mat marks = labels >= kStopLine;
    if (cv::countNonZero(marks) >= 100) {
      marking_recall += scoreLanePixels(d.marker_mask, marks, 3.0).recall;
      ++marking_frames;
    }
    found.resize(7, 0);
    for (const RoadMarking& m : d.markings) ++found[static_cast<size_t>(m.cls)];
  }
  void finish() {
    const double n = std::max(1, frames);
    lane_f1 /= n, lane_p /= n, lane_r /= n, all_f1 /= n, all_p /= n, all_r /= n, detect_ms /= n;
    marking_recall /= std::max(1, marking_frames);
  }
};

// n live frames of a scenario's drive for one seed, spread over its whole length (frame i = k (frames - 1) /
// (n - 1)), rendered as synth renders them; fn gets each one.
void forLiveFrames(const SynthConfig& cfg, const std::shared_ptr<const World>& world, int n,
                   const std::function<void(const RenderOutput&)>& fn) {
  const Scene scene(world, hashCombine(cfg.seed, hashName("live")));
  const Renderer renderer(scene);
  const LiveTrajectory traj(*world, cfg.live, cfg.seed);
  const CameraIntrinsics K = CameraIntrinsics::fromFov(cfg.live.fov_deg, cfg.live.width, cfg.live.height);
  for (int k = 0; k < n; ++k) {
    const int i = k * (cfg.live.frames - 1) / (n - 1);
    fn(renderer.render(traj.at(i / cfg.live.fps).pose, K, cfg.conditions,
                       hashCombine(cfg.seed, hashName("liveframe"), i)));
  }
}

// Live frames of the clear drive spread over its whole length, and database views (clear, JPEG as stored)
// every `db_step_m` along the road, for one seed.
void scoreClearSeed(const LaneDetector& det, std::uint64_t seed, int n_live, double db_step_m,
                    ClearScores& live, ClearScores& db) {
  const SynthConfig cfg =
      loadScenario(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/clear.yaml", {}, seed);
  auto world = std::make_shared<const World>(cfg.world, cfg.seed);
  const Scene db_scene(world, hashCombine(cfg.seed, hashName("db")));
  const Renderer dr(db_scene);
  // CPU time of the calling thread (OpenCV set to one thread): the machine is shared, wall time is not ours.
  auto timed = [&](const cv::Mat& im, double& ms) {
    auto now = [] {
      timespec ts{};
      clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
      return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
    };
    const double t0 = now();
    LaneDetection d = det.detect(im);
    ms = now() - t0;
    return d;
  };
  forLiveFrames(cfg, world, n_live, [&](const RenderOutput& out) {
    double ms = 0;
    const LaneDetection d = timed(out.image, ms);
    live.add(d, out.marker, ms);
  });
  const DatabaseOptions& dbo = cfg.database;
  const CameraIntrinsics Kdb = CameraIntrinsics::fromFov(dbo.fov_deg, dbo.width, dbo.height);
  const double end = world->road().length();
  int i = 0;
  for (double s = dbo.start_m + 3.0 * static_cast<double>(seed); s < end; s += db_step_m, ++i) {
    const GeoPose pose = world->poseOnRoad(s, dbo.lateral_m, dbo.camera_height_m, 0.0, dbo.pitch_deg, 0.0);
    const RenderOutput out =
        dr.render(pose, Kdb, cfg.db_conditions, hashCombine(cfg.seed, hashName("dbframe"), i));
    std::vector<uchar> jpg;
    cv::imencode(".jpg", out.image, jpg, {cv::IMWRITE_JPEG_QUALITY, dbo.jpeg_quality});
    double ms = 0;
    const LaneDetection d = timed(cv::imdecode(jpg, cv::IMREAD_COLOR), ms);
    db.add(d, out.marker, ms);
  }
}

/// The default config's detector (with `overrides`) on the clear frames of seeds 1-3, live frames and
/// database views every 16 m, timed on one core; the figures are printed.
void scoreClearFrames(const std::vector<std::string>& overrides, ClearScores& live, ClearScores& db) {
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);  // the detection time is reported for one core
  const LaneDetector det{
      loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml", overrides).lanes};
  // Under a sanitizer: seed 1, 3 live frames and a database view every 48 m; the floors are the Release
  // build's (seeds 1-3, 8 live frames each, a view every 16 m).
  const std::vector<std::uint64_t> seeds =
      test::kAssertStatistics ? std::vector<std::uint64_t>{1, 2, 3} : std::vector<std::uint64_t>{1};
  for (std::uint64_t seed : seeds)
    scoreClearSeed(det, seed, test::fullOr(8, 3), test::kAssertStatistics ? 16.0 : 48.0, live, db);
  cv::setNumThreads(threads);
  live.finish();
  db.finish();
  for (const auto* c : {&live, &db}) {
    MESSAGE(std::string(c == &live ? "live" : "database")
            << " clear frames (" << c->frames << ", seeds 1-3): lane lines F1 " << c->lane_f1 << " (P "
            << c->lane_p << ", R " << c->lane_r << "); all paint F1 " << c->all_f1 << " (P " << c->all_p
            << ", R " << c->all_r << "); markings' paint recall " << c->marking_recall << " over "
            << c->marking_frames << " frames; reported stop " << c->found[2] << ", crosswalk " << c->found[3]
            << ", arrow " << c->found[4] << ", word " << c->found[5] << "; detect " << c->detect_ms
            << " ms CPU per frame on one core");
  }
}

/// What both detectors' cases ask beyond their lane-line floors: what is drawn is paint, the other markings
/// are found, and detection stays cheap.
void checkPaintMarkingsAndTime(const ClearScores& live, const ClearScores& db) {
  REQUIRE(live.frames > 0);
  REQUIRE(db.frames > 0);
  if (!test::kAssertStatistics) return;
  CHECK(db.all_p >= 0.99);          // what is drawn is paint
  CHECK(db.marking_recall >= 0.8);  // stop lines, crosswalks, arrows and words are drawn, not dropped
  CHECK(db.found[static_cast<size_t>(MarkingClass::kStopLine)] >= 1);
  CHECK(db.found[static_cast<size_t>(MarkingClass::kCrosswalk)] >= 1);
  // Measured 6.1 ms (live) and 6.3 ms (database views) of CPU per 640x480 frame; a generous ceiling, the
  // machine is shared. Release build only, with the floors (43-48 ms under ASan).
  CHECK(live.detect_ms < 40.0);
  CHECK(db.detect_ms < 40.0);
}
}  // namespace

// The default detector (config/default.yaml: the classifying detector of issue 7, with far_chains).
TEST_CASE("sim lanes: the classifying detector finds every lane line on clear frames (issue 7)") {
  ClearScores live, db;
  scoreClearFrames({}, live, db);
  checkPaintMarkingsAndTime(live, db);
  if (!test::kAssertStatistics) return;
  // Issue 7 asks 0.95 for the lane lines. Measured 2026-12-22: live frames over the whole drive (straight,
  // intersection, curve) F1 0.980 (P 0.977, R 0.983), database views every 16 m 0.985 (P 0.989, R 0.986);
  // all paint 0.983 live, 0.997 database. At the intersection the live frames see only the far lines beyond
  // it, thin dotted steps that no long line reaches: far_chains makes lane lines of them (0.87-0.90 there,
  // where crosswalk bars of the side street, seen edge-on, lie on such lines too).
  CHECK(live.lane_f1 >= 0.97);
  CHECK(live.lane_p >= 0.97);
  CHECK(db.lane_f1 >= 0.98);
  CHECK(db.lane_p >= 0.975);
  CHECK(live.all_f1 >= 0.975);
  CHECK(db.all_f1 >= 0.99);
}

// The same detector without far_chains (the default before 2026-12-22).
TEST_CASE(
    "sim lanes: without far_chains the classifying detector misses the far lines beyond an intersection") {
  ClearScores live, db;
  scoreClearFrames({"lanes.far_chains=false"}, live, db);
  checkPaintMarkingsAndTime(live, db);
  if (!test::kAssertStatistics) return;
  // Database views every 16 m measured F1 0.960 (P 0.979); live frames 0.938 (P 0.990): the frames at the
  // intersection see only the far lines beyond it and the crossing street's, of which the thin far white
  // lines are missed (F1 0.62-0.73 there, 0.97-0.99 on the other frames).
  CHECK(live.lane_f1 >= 0.92);
  CHECK(live.lane_p >= 0.97);
  CHECK(db.lane_f1 >= 0.95);
  CHECK(db.lane_p >= 0.96);
  CHECK(live.all_f1 >= 0.95);
  CHECK(db.all_f1 >= 0.97);
}

namespace {
// Stop-line and arrow pixels the detector reports on live frames of `scenario` (seeds 1-3, `n` frames each
// spread over the drive), and how many of them lie off the truth's paint (more than 3 px from any painted
// pixel) or on it; with clear frames also the recall of the truth's markings in the marker mask.
struct MarkingPixels {
  long off_paint = 0, on_paint = 0;
  double marking_recall = 0;
  int marking_frames = 0;
  double paint_f1 = 0;  // the marker mask against all the truth's paint at 3 px, mean over the frames
  int frames = 0;
};
MarkingPixels markingPixels(const LaneDetector& det, const std::string& scenario, int n) {
  MarkingPixels r;
  for (std::uint64_t seed : {1, 2, 3}) {
    const SynthConfig cfg =
        loadScenario(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/" + scenario + ".yaml", {}, seed);
    forLiveFrames(cfg, std::make_shared<const World>(cfg.world, cfg.seed), n, [&](const RenderOutput& out) {
      const LaneDetection d = det.detect(out.image);
      const cv::Mat marks = (d.class_mask == static_cast<int>(MarkingClass::kStopLine)) |
                            (d.class_mask == static_cast<int>(MarkingClass::kArrow));
      cv::Mat near_paint;
      cv::dilate(out.marker != 0, near_paint, cv::getStructuringElement(cv::MORPH_ELLIPSE, {7, 7}));
      const long all = cv::countNonZero(marks);
      const long on = cv::countNonZero(marks & near_paint);
      r.on_paint += on;
      r.off_paint += all - on;
      r.paint_f1 += scoreLanePixels(d.marker_mask, out.marker != 0, 3.0).f1;
      ++r.frames;
      const cv::Mat truth_marks = out.marker >= kStopLine;
      if (cv::countNonZero(truth_marks) >= 100) {
        r.marking_recall += scoreLanePixels(d.marker_mask, truth_marks, 3.0).recall;
        ++r.marking_frames;
      }
    });
  }
  r.marking_recall /= std::max(1, r.marking_frames);
  r.paint_f1 /= std::max(1, r.frames);
  return r;
}
}  // namespace

TEST_CASE(
    "sim lanes: on dark frames ragged stop lines and arrows are snow, not paint: in mixed weather fewer off "
    "the truth's paint and a better paint F1, day frames untouched") {
  SafeDriveConfig cfg = loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml");
  REQUIRE(cfg.lanes.marking_max_ragged > 0);
  const LaneDetector with(cfg.lanes);
  cfg.lanes.marking_max_ragged = 0;
  const LaneDetector without(cfg.lanes);
  const int n = test::fullOr(8, 3);
  const MarkingPixels mixed_off = markingPixels(without, "mixed", n),
                      mixed_on = markingPixels(with, "mixed", n);
  const MarkingPixels clear_off = markingPixels(without, "clear", n),
                      clear_on = markingPixels(with, "clear", n);
  // Measured (seeds 1-3, 8 frames each): off the paint 67999 -> 14222 px, on it 11084 -> 1294 (the real stop
  // lines under snow are ragged too), paint F1 @3px 0.277 -> 0.307.
  MESSAGE("mixed: stop-line and arrow pixels off / on the truth's paint "
          << mixed_off.off_paint << " / " << mixed_off.on_paint << " without the ragged test, "
          << mixed_on.off_paint << " / " << mixed_on.on_paint << " with it; paint F1 @3px "
          << mixed_off.paint_f1 << " -> " << mixed_on.paint_f1 << "; clear frames' marking recall "
          << clear_off.marking_recall << " -> " << clear_on.marking_recall << " (" << clear_on.marking_frames
          << " frames)");
  REQUIRE(mixed_off.off_paint > 0);  // mixed weather does give false markings: the case under test
  CHECK(mixed_on.off_paint <= mixed_off.off_paint / 2);
  CHECK(mixed_on.paint_f1 > mixed_off.paint_f1);
  CHECK(clear_on.marking_recall == clear_off.marking_recall);  // day frames: no test at all
  CHECK(clear_on.paint_f1 == clear_off.paint_f1);
}
