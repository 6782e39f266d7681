// Issue 7, deliverable 2: matching that survives appearance change. Photometric normalisation (gamma for dark
// frames, CLAHE), the detection mask (road trapezoid, bonnet strip), the robust second tier (RootSIFT) and
// the tier fields of MatchResult / result.json; acceptance on synthetic night, fog, snow and mixed drives
// against their clear database, scored against the simulator's exact truth, and on Oxford graf img1 -> img3.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/homography.h"
#include "io/folder_view_source.h"
#include "io/pose_log.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/truth.h"
#include "stages/feature_matcher.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

using test::configPath;

const cv::Mat& graf(int k) {
  static const cv::Mat img[4] = {cv::Mat(), cv::imread(test::dataPath("oxford-graf/img1.ppm")),
                                 cv::imread(test::dataPath("oxford-graf/img2.ppm")),
                                 cv::imread(test::dataPath("oxford-graf/img3.ppm"))};
  REQUIRE_MESSAGE(!img[k].empty(), "cannot read oxford-graf/img" << k << ".ppm");
  return img[k];
}

/// Mean distance of the four image corners mapped by H and by the truth.
double cornerError(const cv::Matx33d& H, const cv::Matx33d& truth, cv::Size s) {
  const cv::Point2d c[4] = {{0, 0}, {s.width - 1.0, 0}, {s.width - 1.0, s.height - 1.0}, {0, s.height - 1.0}};
  double e = 0;
  for (const auto& p : c) {
    const cv::Point2d a = applyH(H, p), b = applyH(truth, p);
    e += std::hypot(a.x - b.x, a.y - b.y);
  }
  return e / 4;
}

struct SimScore {
  int frames = 0, aligned = 0;
  double f1_3 = 0, f1_5 = 0;
  std::map<std::string, int> tiers;
};

/// Synthesizes `scenario` (12 live frames, a database drive covering them) with `seed` into a temp folder.
fs::path synthDrive(const std::string& scenario, int seed) {
  return test::synthAlignDrive("robust-" + scenario + "-" + std::to_string(seed), scenario, 12,
                               static_cast<std::uint64_t>(seed), 60, 40);
}

/// Every live frame relocalized against the database folder from its noisy GPS fix (what `safedrive align
/// --db-dir --guess` does), lane mask scored against the exact truth (no alignment: no lanes).
SimScore alignDrive(const fs::path& drive, const std::string& config, int every = 1) {
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  PoseInterpolator gps(PoseInterpolatorOptions{}, readPoseLog((drive / "live" / "gps.csv").string()));
  const SafeDriveConfig cfg = loadConfig(configPath(config));
  const Relocalizer reloc(cfg);
  FolderViewSource source((drive / "db").string(), cfg.folder);
  DirectViewProvider provider(source, reloc.matcher());
  SimScore s;
  for (const auto& f : truth.live()) {
    if (f.frame % every != 0) continue;
    const PoseLookup p = gps.at(f.t_s);
    if (!p.ok()) continue;  // a GPS outage (mixed weather): no guess to search around
    const cv::Mat live = cv::imread(truth.path(f.image), cv::IMREAD_COLOR);
    REQUIRE_MESSAGE(!live.empty(), "cannot read " << truth.path(f.image));
    ViewRequest shape;
    shape.fov_deg = f.fov_deg;
    shape.width = live.cols;
    shape.height = live.rows;
    const AlignOutput out = reloc.alignSearch(live, *p.pose, shape, provider);
    ++s.frames;
    if (out.ok) {
      ++s.aligned;
      ++s.tiers[out.match.tier];
    }
    const sim::LaneScore sc =
        truth.scoreLive(f.frame, out.ok ? out.lanes.marker_mask : cv::Mat::zeros(live.size(), CV_8U));
    s.f1_3 += sc.at3.f1;
    s.f1_5 += sc.at5.f1;
  }
  s.f1_3 /= s.frames;
  s.f1_5 /= s.frames;
  return s;
}

std::string tierText(const SimScore& s) {
  std::string t;
  for (const auto& [k, v] : s.tiers) t += k + ":" + std::to_string(v) + " ";
  return t;
}

struct Floors {
  double aligned_fraction;  ///< default config, every seed
  double f1_3;              ///< default config, mean over the seeds
};

/// Default vs paper on two seeds of a scenario: the default aligns at least `floors.aligned_fraction` of the
/// frames of every seed, reaches `floors.f1_3` on average and is never below the paper's figures. Under a
/// sanitizer: one seed, every third frame, the database from 10 m to 40 m, and the floors are the Release
/// build's to assert.
void scenarioAcceptance(const std::string& scenario, Floors floors) {
  double f1_default = 0, f1_paper = 0;
  int aligned_default = 0, aligned_paper = 0, frames = 0;
  const std::vector<int> seeds = test::kAssertStatistics ? std::vector<int>{3, 4} : std::vector<int>{3};
  for (int seed : seeds) {
    const fs::path drive = synthDrive(scenario, seed);
    const SimScore d = alignDrive(drive, "default", test::fullOr(1, 3));
    const SimScore p = alignDrive(drive, "paper", test::fullOr(1, 3));
    MESSAGE(scenario << " seed " << seed << ": default " << d.aligned << "/" << d.frames
                     << " aligned, F1 @3px " << d.f1_3 << " @5px " << d.f1_5 << " (tiers " << tierText(d)
                     << "); paper " << p.aligned << "/" << p.frames << ", F1 @3px " << p.f1_3 << " @5px "
                     << p.f1_5);
    REQUIRE(d.frames > 0);
    if (test::kAssertStatistics) CHECK(d.aligned >= floors.aligned_fraction * d.frames);
    f1_default += d.f1_3;
    f1_paper += p.f1_3;
    aligned_default += d.aligned;
    aligned_paper += p.aligned;
    frames += d.frames;
    fs::remove_all(drive);
  }
  f1_default /= static_cast<double>(seeds.size());
  f1_paper /= static_cast<double>(seeds.size());
  MESSAGE(scenario << " over " << seeds.size() << " seeds: default " << aligned_default << "/" << frames
                   << " aligned, F1 @3px " << f1_default << "; paper " << aligned_paper << "/" << frames
                   << ", F1 @3px " << f1_paper);
  if (!test::kAssertStatistics) return;
  CHECK(f1_default >= floors.f1_3);
  CHECK(aligned_default >= aligned_paper);
}

FeatureMatcherOptions robustOptions(const std::string& tier) {
  FeatureMatcherOptions o;
  o.oriented = true;
  o.min_matches = 10;
  o.robust_tier = tier;
  o.robust_below_inliers = 10;
  return o;
}

}  // namespace

TEST_CASE("FeatureMatcherOptions: the robust-matching keys are checked, naming the key") {
  struct Bad {
    const char* key;
    void (*set)(FeatureMatcherOptions&);
  };
  const Bad bad[] = {
      {"gamma_dark_mean", [](FeatureMatcherOptions& o) { o.gamma_dark_mean = -1; }},
      {"gamma_target_mean", [](FeatureMatcherOptions& o) { o.gamma_target_mean = 0; }},
      {"clahe_clip_limit", [](FeatureMatcherOptions& o) { o.clahe_clip_limit = -0.5; }},
      {"clahe_tiles", [](FeatureMatcherOptions& o) { o.clahe_tiles = 0; }},
      {"road_mask_top", [](FeatureMatcherOptions& o) { o.road_mask_top = 1.5; }},
      {"road_mask_top_width", [](FeatureMatcherOptions& o) { o.road_mask_top_width = -0.1; }},
      {"road_mask_bottom_width", [](FeatureMatcherOptions& o) { o.road_mask_bottom_width = 9; }},
      {"bonnet_fraction", [](FeatureMatcherOptions& o) { o.bonnet_fraction = 0.7; }},
      {"robust_tier", [](FeatureMatcherOptions& o) { o.robust_tier = "surf"; }},
      {"robust_below_inliers", [](FeatureMatcherOptions& o) { o.robust_below_inliers = -1; }},
      {"robust_max_features", [](FeatureMatcherOptions& o) { o.robust_max_features = 2; }},
      {"robust_working_scale", [](FeatureMatcherOptions& o) { o.robust_working_scale = 2; }},
      {"robust_ratio", [](FeatureMatcherOptions& o) { o.robust_ratio = 0; }},
      {"robust_threshold", [](FeatureMatcherOptions& o) { o.robust_threshold = 1; }},
  };
  for (const auto& b : bad) {
    FeatureMatcherOptions o;
    b.set(o);
    CAPTURE(b.key);
    CHECK(o.check().find(std::string("'") + b.key + "'") != std::string::npos);
    CHECK_THROWS_AS(FeatureMatcher{o}, std::invalid_argument);
  }
  // The paper's behaviour is the default: none of it on.
  const FeatureMatcherOptions d;
  CHECK(d.gamma_dark_mean == 0);
  CHECK(d.clahe_clip_limit == 0);
  CHECK_FALSE(d.road_mask);
  CHECK(d.robust_tier == "none");
  // config/paper.yaml keeps it off, config/default.yaml turns it on.
  const SafeDriveConfig paper = loadConfig(configPath("paper"));
  CHECK(paper.matcher.gamma_dark_mean == 0);
  CHECK(paper.matcher.clahe_clip_limit == 0);
  CHECK_FALSE(paper.matcher.road_mask);
  CHECK(paper.matcher.robust_tier == "none");
  const SafeDriveConfig ours = loadConfig(configPath("default"));
  CHECK(ours.matcher.clahe_clip_limit > 0);
  CHECK(ours.matcher.gamma_dark_mean > 0);
  CHECK(ours.matcher.road_mask);
  CHECK(ours.matcher.robust_tier != "none");
}

TEST_CASE("normalise: a dark image is brought to the target mean, a bright one keeps its levels") {
  FeatureMatcherOptions o;
  o.gamma_dark_mean = 70;
  o.gamma_target_mean = 110;
  const FeatureMatcher fm(o);
  cv::Mat grey;
  cv::cvtColor(graf(1), grey, cv::COLOR_BGR2GRAY);
  cv::Mat dark;
  grey.convertTo(dark, CV_8U, 0.25);  // a night exposure of the same scene
  REQUIRE(cv::mean(dark)[0] < 70);
  const cv::Mat lifted = fm.normalise(dark);
  CHECK(std::abs(cv::mean(lifted)[0] - 110) < 15);
  CHECK(cv::mean(dark)[0] < 70);  // input untouched
  // Monotonic: the order of grey levels (what the corners and descriptors see) is kept.
  double lo = 0, hi = 0;
  cv::minMaxLoc(lifted - dark, &lo, &hi);
  CHECK(lo >= 0);
  // A bright image is not touched by the gamma; CLAHE changes it (contrast) but keeps it 8-bit grey.
  CHECK(cv::norm(fm.normalise(grey), grey, cv::NORM_INF) == 0);
  o.clahe_clip_limit = 2.0;
  const cv::Mat eq = FeatureMatcher(o).normalise(grey);
  CHECK(eq.type() == CV_8UC1);
  CHECK(eq.size() == grey.size());
  CHECK(cv::norm(eq, grey, cv::NORM_INF) > 0);
  // Off (the paper): the image itself.
  CHECK(cv::norm(FeatureMatcher(FeatureMatcherOptions{}).normalise(dark), dark, cv::NORM_INF) == 0);
}

TEST_CASE("detection mask: no features on the road trapezoid or the bonnet strip") {
  FeatureMatcherOptions o;
  o.road_mask = true;
  o.road_mask_top = 0.55;
  o.road_mask_top_width = 0.3;
  o.road_mask_bottom_width = 1.2;
  o.bonnet_fraction = 0.1;
  o.robust_tier = "sift";
  const FeatureMatcher fm(o);
  const cv::Size size(640, 480);
  const cv::Mat m = fm.detectionMask(size);
  REQUIRE(m.size() == size);
  CHECK(m.at<uchar>(100, 320) == 255);  // above the horizon
  CHECK(m.at<uchar>(300, 320) == 0);    // road ahead
  CHECK(m.at<uchar>(270, 20) == 255);   // beside the road near the horizon (facades, parked cars)
  CHECK(m.at<uchar>(470, 20) == 0);     // bonnet strip
  CHECK(FeatureMatcher(FeatureMatcherOptions{}).detectionMask(size).empty());

  // An image with corners everywhere: every feature of both tiers lies where the mask allows.
  cv::Mat img(size, CV_8UC3);
  cv::randu(img, cv::Scalar::all(0), cv::Scalar::all(255));
  cv::GaussianBlur(img, img, cv::Size(5, 5), 0);
  const Features f = fm.extract(img);
  REQUIRE(f.points.size() > 100);
  for (const auto& p : f.points) CHECK(m.at<uchar>(cvRound(p.y), cvRound(p.x)) == 255);
  // The robust tier's features are computed when a match needs them: match the image against itself with a
  // fast tier that cannot pass (more inliers needed than it has).
  FeatureMatcherOptions strict = o;
  strict.robust_below_inliers = 10000;
  const FeatureMatcher fs_(strict);
  const Features g = fs_.extract(img);
  const MatchResult r = fs_.match(g, g);
  CHECK(r.robust_tried);
  REQUIRE(g.robust);
  REQUIRE(g.robust->points.size() > 50);
  int outside = 0;
  for (const auto& p : g.robust->points)
    if (m.at<uchar>(std::clamp(cvRound(p.y), 0, 479), std::clamp(cvRound(p.x), 0, 639)) == 0) ++outside;
  // SIFT keypoints sit where the mask allows (a sub-pixel refinement can move one across the edge).
  CHECK(outside <= 2);
}

TEST_CASE("robust tier: runs only when the fast tier finds too few inliers, and says so") {
  const FeatureMatcher fm(robustOptions("sift"));
  // The fast tier is enough on graf img1 -> img2: the robust one does not run.
  const MatchResult easy = fm.match(fm.extract(graf(1)), fm.extract(graf(2)));
  REQUIRE(easy.ok);
  CHECK(easy.tier == "fast");
  CHECK_FALSE(easy.robust_tried);
  CHECK(easy.fast_inliers == easy.inliers);
  CHECK(easy.time_ms > 0);
  CHECK(easy.fast_ms > 0);
  const cv::Matx33d H12 = loadHomographyText(test::dataPath("oxford-graf/H1to2p"));
  CHECK(cornerError(easy.H, H12, graf(1).size()) < 3.0);

  // img1 -> img3 (40 degrees of viewpoint change) with a fast tier that cannot pass (more inliers asked of it
  // than it can find): the robust tier runs and its homography is accurate.
  FeatureMatcherOptions strict = robustOptions("sift");
  strict.robust_below_inliers = 10000;
  strict.refit_threshold_px = 1.0;
  const FeatureMatcher fm2(strict);
  const Features db = fm2.extract(graf(1));
  const Features live = fm2.extract(graf(3));
  const MatchResult r = fm2.match(db, live);
  MESSAGE("graf 1->3, robust tier: " << r.tier << ", " << r.inliers << " inliers (fast " << r.fast_inliers
                                     << "), " << r.time_ms << " ms, robust " << r.robust_ms << " ms");
  CHECK(r.robust_tried);
  REQUIRE(r.ok);
  CHECK(r.tier == "sift");
  CHECK(r.inliers == r.robust_inliers);
  CHECK(r.inliers > r.fast_inliers);
  CHECK(r.inliers >= 50);
  CHECK(r.robust_ms > 0);
  CHECK(r.time_ms >= r.robust_ms);
  const cv::Matx33d H13 = loadHomographyText(test::dataPath("oxford-graf/H1to3p"));
  const double e = cornerError(r.H, H13, graf(1).size());
  MESSAGE("graf 1->3, robust tier: mean corner error " << e << " px");
  CHECK(e < 6.0);  // measured 5.66 px (SIFT keypoints pooled with ORB; ECC refines after the match)
  // An unrelated image (noise) gets no match from either tier, and the reason names both.
  cv::Mat noise(graf(1).size(), CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(255));
  const MatchResult none = fm2.match(db, fm2.extract(noise));
  CHECK_FALSE(none.ok);
  CHECK(none.robust_tried);
  CHECK(none.reason.find("fast tier") != std::string::npos);
  CHECK(none.reason.find("sift tier") != std::string::npos);
  // The database view's robust features were computed once and are kept with it.
  REQUIRE(db.robust);
  const size_t n = db.robust->points.size();
  CHECK(n > 0);
  const MatchResult again = fm2.match(db, live);
  CHECK(again.ok);
  CHECK(db.robust->points.size() == n);
}

// Issue 7's target: 1.5 px. The fast tier's inliers cover only x < 640 of img1's 800 columns (the right
// side is foreshortened in img3), and ECC on their windows alone extrapolated to 2.16 px; with the shared
// grid windows (shared.grid_step_px) ECC weighs the whole overlap: measured 1.317 px.
TEST_CASE("safedrive align, default config, graf img1 -> img3: mean corner error, tier in result.json") {
  const fs::path out = test::tempDir("robust-graf13");
  const auto run =
      test::runSafedrive("align --live '" + test::dataPath("oxford-graf/img3.ppm") + "' --db-image '" +
                         test::dataPath("oxford-graf/img1.ppm") + "' --config '" + configPath("default") +
                         "' --out '" + out.string() + "'");
  REQUIRE_MESSAGE(run.exit_code == 0, run.output);
  std::ifstream in(out / "result.json");
  REQUIRE(in);
  const nlohmann::json j = nlohmann::json::parse(in);
  REQUIRE(j.contains("match"));
  const nlohmann::json& m = j["match"];
  CHECK(m["tier"].is_string());
  CHECK(m["inliers"].get<int>() == j["inliers"].get<int>());
  CHECK(m["time_ms"].get<double>() > 0);
  std::vector<double> h;
  for (const auto& v : j["H_refined"]) h.push_back(v.get<double>());  // row-major, 9 numbers
  REQUIRE(h.size() == 9);
  const cv::Matx33d H(h.data());
  const cv::Matx33d H13 = loadHomographyText(test::dataPath("oxford-graf/H1to3p"));
  const double e = cornerError(H, H13, graf(1).size());
  MESSAGE("graf img1 -> img3, safedrive align, default config: mean corner error "
          << e << " px, tier " << m["tier"].get<std::string>());
  CHECK(e <= 1.4);  // measured 1.317 px (2.16 px without the grid windows); the target is 1.5 px
  fs::remove_all(out);
}

// Floors just under what bench_robust measured on seeds 3 and 4 on 2026-12-15 (default config; the previous
// default and the paper aligned none of the night, fog or mixed frames):
//   night 8/8 and 8/8 aligned, F1 @3px 0.521 / 0.093; snow 8/8, 8/8, 0.699 / 0.254 (the fast tier, as
//   before); mixed 8/8, 7/8, 0.389 / 0.244. Fog (15 m visibility) leaves no facade to match: no config
//   aligns it, and the live-frame detector sees its lanes, so only "no worse than the paper" is asserted
//   there.
TEST_CASE("sim acceptance: night against its clear database") { scenarioAcceptance("night", {0.75, 0.25}); }
TEST_CASE("sim acceptance: fog against its clear database") { scenarioAcceptance("fog", {0.0, 0.0}); }
TEST_CASE("sim acceptance: snow against its clear database") { scenarioAcceptance("snow", {0.9, 0.45}); }
TEST_CASE("sim acceptance: mixed (snow, night, fog) against its clear database") {
  scenarioAcceptance("mixed", {0.75, 0.28});
}
