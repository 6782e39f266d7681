// Real pairs scored against hand-made truth (issue 7, deliverable 5). The live frame L of solidWhiteRight.mp4
// is degraded (darkness, road blackout, fog, motion blur, each separately), aligned to a clear frame 5, 12 or
// 25 frames earlier of the same drive, and the lanes projected from that clear frame are scored against the
// polylines drawn by hand on frame L (tests/data/real_lanes, never produced by our detector), beside lane
// detection on the degraded live frame alone and the paper's parameters, in the same run.
#include <doctest/doctest.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <set>
#include <sstream>

#include "core/lane_metrics.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "real_lanes_truth.h"
#include "sim/conditions.h"
#include "stages/lane_detector.h"
#include "test_support.h"

using namespace sd;

namespace {

constexpr double kTolPx = 5.0;
constexpr std::array<int, 3> kOffsets = {5, 12, 25};
// solidWhiteRight.mp4 was filmed with a dashcam of about 54 degrees horizontal field of view (as in
// test_align).
constexpr double kVideoFovDeg = 54.0;

enum class Degradation { Dark, Blackout, Fog, Blur };
constexpr std::array<Degradation, 4> kDegradations = {Degradation::Dark, Degradation::Blackout,
                                                      Degradation::Fog, Degradation::Blur};
const char* name(Degradation d) {
  switch (d) {
    case Degradation::Dark:
      return "dark";
    case Degradation::Blackout:
      return "blackout";
    case Degradation::Fog:
      return "fog";
    case Degradation::Blur:
      return "blur";
  }
  return "?";
}

/// The live frame as the camera would see it in each condition. Seeded: the same image every run.
cv::Mat degrade(const cv::Mat& clear, Degradation d, std::uint64_t seed, double horizon_y) {
  cv::Mat out;
  switch (d) {
    case Degradation::Dark: {  // night: a third of the light, and the sensor noise that comes with the gain
      clear.convertTo(out, -1, 0.3, 0.0);
      sim::ConditionOptions c;
      c.noise_sigma = 4.0;
      sim::applyCameraEffects(out, c, seed);
      break;
    }
    case Degradation::Blackout:  // the paper's evaluation 1: the road painted black
      out = sim::paintRoadBlack(clear);
      break;
    case Degradation::Fog: {
      // Koschmieder's law at 100 m visibility: each row blends towards the fog's grey by 1 - exp(-3 d / V), d
      // the distance to the road seen in that row (camera 1.5 m above a flat road), at most 90 % (sky,
      // scenery).
      clear.convertTo(out, CV_32FC3);
      const double f_px = 0.5 * clear.cols / std::tan(0.5 * kVideoFovDeg * CV_PI / 180.0);
      for (int y = 0; y < out.rows; ++y) {
        double a = 0.9;
        if (y > horizon_y) a = std::min(0.9, 1.0 - std::exp(-3.0 * (1.5 * f_px / (y - horizon_y)) / 100.0));
        const auto af = static_cast<float>(a);
        out.row(y) = out.row(y) * (1.0f - af) + cv::Scalar::all(190.0 * af);
      }
      out.convertTo(out, CV_8UC3);
      break;
    }
    case Degradation::Blur: {  // driving forward during the exposure: zoom blur, 16 px at the corners
      out = clear.clone();
      sim::ConditionOptions c;
      c.motion_blur_px = 16.0;
      sim::applyCameraEffects(out, c, seed);
      break;
    }
  }
  return out;
}

SafeDriveConfig videoConfig(const std::string& rel) {
  SafeDriveConfig c = loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/" + rel);
  c.camera.hfov_deg = kVideoFovDeg;
  return c;
}

double median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// The frames of a video with the given indices (decoded in order, as the annotation tool did).
std::map<int, cv::Mat> readFrames(const std::string& path, const std::set<int>& wanted) {
  cv::VideoCapture cap(path, cv::CAP_FFMPEG);
  REQUIRE_MESSAGE(cap.isOpened(), "cannot open video " << path);
  std::map<int, cv::Mat> out;
  cv::Mat f;
  for (int i = 0; !wanted.empty() && i <= *wanted.rbegin() && cap.read(f); ++i)
    if (wanted.count(i)) out[i] = f.clone();
  REQUIRE_MESSAGE(out.size() == wanted.size(), "video " << path << " has fewer frames than the truth names");
  return out;
}

// F1 @5px of every (live frame, offset, degradation), per method.
struct PairScores {
  // [offset index][degradation index] -> one F1 per annotated live frame
  std::array<std::array<std::vector<double>, kDegradations.size()>, kOffsets.size()> f1;
  int no_alignment = 0;
  double ms_per_pair = 0;  ///< alignment and scoring, wall time
  int pairs = 0;

  std::vector<double> offsetAll(size_t oi) const {
    std::vector<double> v;
    for (const auto& d : f1[oi]) v.insert(v.end(), d.begin(), d.end());
    return v;
  }
};

}  // namespace

TEST_CASE(
    "real pairs against hand-made truth: solidWhiteRight, live frame degraded, database 5/12/25 frames "
    "away") {
  const test::RealLaneTruth truth = test::loadRealLaneTruth("solidWhiteRight.json");
  REQUIRE(truth.items.size() >= 14);
  std::set<int> wanted;
  std::map<int, int> db_of;  // (live, offset) packed as live * 100 + offset -> database frame
  for (const auto& [key, t] : truth.items) {
    const int L = std::stoi(key);
    wanted.insert(L);
    for (int k : kOffsets) {
      const int db = L - k >= 0 ? L - k : L + k;  // an earlier clear frame, or a later one at the start
      wanted.insert(db);
      db_of[L * 100 + k] = db;
    }
  }
  const auto frames = readFrames(test::dataPath(truth.source), wanted);

  // The degraded live frames, once.
  std::map<int, std::array<cv::Mat, kDegradations.size()>> live;
  for (const auto& [key, t] : truth.items) {
    const int L = std::stoi(key);
    for (size_t di = 0; di < kDegradations.size(); ++di)
      live[L][di] = degrade(frames.at(L), kDegradations[di], 1000 + L, t.horizon_y);
  }

  // SAFEDRIVE_REAL_PAIRS_DUMP=DIR writes the degraded live frames there, to look at them.
  if (const char* dump = std::getenv("SAFEDRIVE_REAL_PAIRS_DUMP"))
    for (const auto& [L, imgs] : live)
      for (size_t di = 0; di < kDegradations.size(); ++di)
        cv::imwrite(std::string(dump) + "/live" + std::to_string(L) + "_" + name(kDegradations[di]) + ".png",
                    imgs[di]);

  // Live-only: our default detector on the degraded live frame (the same for every offset).
  const LaneDetector live_detector(videoConfig("config/default.yaml").lanes);
  PairScores live_only;
  for (const auto& [key, t] : truth.items)
    for (size_t di = 0; di < kDegradations.size(); ++di) {
      const double f1 =
          scoreAgainstPolylines(live_detector.detect(live[std::stoi(key)][di]).marker_mask, t, kTolPx).f1;
      for (size_t oi = 0; oi < kOffsets.size(); ++oi) live_only.f1[oi][di].push_back(f1);
    }

  // The method, with our settings and with the paper's.
  auto run = [&](const std::string& config, const std::set<int>& only) {
    const Relocalizer reloc(videoConfig(config));
    PairScores s;
    const auto t0 = std::chrono::steady_clock::now();
    int n = 0;
    for (const auto& [key, t] : truth.items) {
      const int L = std::stoi(key);
      if (!only.empty() && !only.count(L)) continue;
      for (size_t oi = 0; oi < kOffsets.size(); ++oi) {
        const cv::Mat& db = frames.at(db_of.at(L * 100 + kOffsets[oi]));
        for (size_t di = 0; di < kDegradations.size(); ++di) {
          const AlignOutput a = reloc.alignDirect(live[L][di], db, "db");
          // What SafeDrive draws: with no alignment, the live frame's own lanes where fusion is on
          // (a.live_only, as the pipeline draws them), nothing with the paper's config (F1 0).
          PixelScore ps;
          const bool drawn = (a.ok || a.live_only) && !a.lanes.marker_mask.empty();
          if (drawn) ps = scoreAgainstPolylines(a.lanes.marker_mask, t, kTolPx);
          if (!a.ok) ++s.no_alignment;
          // SAFEDRIVE_REAL_PAIRS_DUMP=DIR: the projected lanes (green) and the hand-made truth (red) on the
          // degraded live frame, per pair and config, with the scores in the file name.
          if (const char* dump = std::getenv("SAFEDRIVE_REAL_PAIRS_DUMP")) {
            cv::Mat vis = live[L][di].clone();
            if (drawn) vis.setTo(cv::Scalar(0, 255, 0), a.lanes.marker_mask);
            for (const auto& l : t.lines) {
              std::vector<cv::Point> pts;
              for (const auto& q : l.points) pts.emplace_back(cvRound(q.x), cvRound(q.y));
              cv::polylines(vis, pts, false, cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
            }
            char fname[160];
            std::snprintf(fname, sizeof fname, "/pair_%s_L%d_off%d_%s_P%.2f_R%.2f.png",
                          config.find("paper") != std::string::npos ? "paper" : "default", L, kOffsets[oi],
                          name(kDegradations[di]), ps.precision, ps.recall);
            cv::imwrite(std::string(dump) + fname, vis);
          }
          s.f1[oi][di].push_back(ps.f1);
          ++n;
        }
      }
    }
    s.pairs = n;
    s.ms_per_pair =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / n;
    return s;
  };
  // Under a sanitizer (test::kAssertStatistics false) the method runs on one live frame (default and
  // paper): the same code on 12 pairs instead of 168, and the floors below are asserted in the Release build.
  const std::set<int> default_frames = test::kAssertStatistics ? std::set<int>{} : std::set<int>{75};
  // SAFEDRIVE_REAL_PAIRS_CONFIG=FILE (relative to the source folder) measures another config in its place.
  const char* other = std::getenv("SAFEDRIVE_REAL_PAIRS_CONFIG");
  const PairScores def = run(other ? other : "config/default.yaml", default_frames);
  const std::size_t default_n = default_frames.empty() ? truth.items.size() : default_frames.size();
  // The paper's parameters take about 2 s per pair (full-size ECC): two live frames, far apart in the drive,
  // keep this test within its time; SAFEDRIVE_REAL_PAIRS_FULL=1 runs them on every annotated frame.
  const bool full = std::getenv("SAFEDRIVE_REAL_PAIRS_FULL") != nullptr;
  const std::set<int> paper_frames =
      full ? std::set<int>{} : (test::kAssertStatistics ? std::set<int>{75, 180} : std::set<int>{75});
  const PairScores paper = run("config/paper.yaml", paper_frames);

  std::ostringstream table;
  char buf[256];
  table << "median lane F1 @5px against the hand-made truth of the live frame; default / paper / live-only ("
        << default_n << " live frames per cell; paper: "
        << (full ? std::to_string(truth.items.size())
                 : std::string(test::kAssertStatistics ? "frames 75 and 180" : "frame 75"))
        << ")\n";
  table << "offset  ";
  for (auto d : kDegradations) {
    std::snprintf(buf, sizeof buf, "| %-20s ", name(d));
    table << buf;
  }
  table << "| all degradations\n";
  for (size_t oi = 0; oi < kOffsets.size(); ++oi) {
    std::snprintf(buf, sizeof buf, "%2d frm  ", kOffsets[oi]);
    table << buf;
    for (size_t di = 0; di < kDegradations.size(); ++di) {
      std::snprintf(buf, sizeof buf, "| %.3f / %.3f / %.3f ", median(def.f1[oi][di]),
                    median(paper.f1[oi][di]), median(live_only.f1[oi][di]));
      table << buf;
    }
    std::snprintf(buf, sizeof buf, "| %.3f / %.3f / %.3f\n", median(def.offsetAll(oi)),
                  median(paper.offsetAll(oi)), median(live_only.offsetAll(oi)));
    table << buf;
  }
  table << "no alignment: default " << def.no_alignment << " of " << def.pairs << " pairs, paper "
        << paper.no_alignment << " of " << paper.pairs << "; " << def.ms_per_pair << " / "
        << paper.ms_per_pair << " ms per pair\n";
  table << "issue 7 acceptance: median over all degradations >= 0.85 at 5 frames (default: "
        << median(def.offsetAll(0)) << "), >= 0.70 at 25 frames (default: " << median(def.offsetAll(2))
        << ")";
  MESSAGE(table.str());
  std::printf("%s\n", table.str().c_str());

  // Floors just under the figures measured (this table, printed above), so that a regression fails. Both of
  // the issue's targets are reached (0.85 at 5 frames, 0.70 at 25) since the detector finds the faint far
  // dashes of the outer lanes (lanes.white_strong_lo): the clear-frame detector's recall bounds every
  // projected figure. The blacked-out road stays the weakest (0.65 at 5 frames, 0.37 at 25): nothing live
  // places the dashes along the road. A pair with no alignment scores what SafeDrive draws there: the live
  // frame's own lanes (AlignOutput::live_only).
  REQUIRE(def.pairs == static_cast<int>(default_n * kOffsets.size() * kDegradations.size()));
  CHECK(def.no_alignment < def.pairs);  // on any subset, some pairs align and draw lanes
  if (!test::kAssertStatistics) return;
  auto cell = [](const PairScores& s, size_t oi, Degradation d) {
    return median(s.f1[oi][static_cast<size_t>(std::find(kDegradations.begin(), kDegradations.end(), d) -
                                               kDegradations.begin())]);
  };
  // default: over all degradations (measured 2026-12-24, third session, with lanes.white_strong_lo: 0.863,
  // 0.883, 0.875; earlier that day with the shift along the road by the dashes (fusion.along_max_m) and the
  // live lanes scored where no alignment is found: 0.793, 0.845, 0.826; before both, 2026-12-22: 0.706,
  // 0.842, 0.781; 2026-12-17: 0.672, 0.778, 0.635; at the start of issue 7 0.564, 0.660, 0.046). Issue 7
  // asks 0.70 at 25 frames and 0.85 at 5 frames.
  CHECK(median(def.offsetAll(0)) >= 0.85);
  CHECK(median(def.offsetAll(1)) >= 0.86);
  CHECK(median(def.offsetAll(2)) >= 0.85);
  // default, per degradation (measured with white_strong_lo: 5 frames dark 0.835, blackout 0.648, fog 0.878,
  // blur 0.891; 12 frames dark 0.897, blackout 0.823, blur 0.908; 25 frames dark 0.899, fog 0.875, blur
  // 0.910; without it: 0.785, 0.632, 0.875, 0.822; 0.844, 0.779, 0.857; 0.824, 0.880, 0.836)
  CHECK(cell(def, 0, Degradation::Dark) >= 0.81);
  CHECK(cell(def, 0, Degradation::Blackout) >= 0.62);
  CHECK(cell(def, 0, Degradation::Fog) >= 0.85);
  CHECK(cell(def, 0, Degradation::Blur) >= 0.87);
  CHECK(cell(def, 1, Degradation::Dark) >= 0.87);
  CHECK(cell(def, 1, Degradation::Blackout) >= 0.80);
  CHECK(cell(def, 1, Degradation::Blur) >= 0.88);
  CHECK(cell(def, 2, Degradation::Dark) >= 0.87);
  CHECK(cell(def, 2, Degradation::Fog) >= 0.85);
  CHECK(cell(def, 2, Degradation::Blur) >= 0.89);
  CHECK(def.no_alignment <= 16);  // measured 13 of 168 (fog at 25 frames and a few others)
  // live-only detection (measured with white_strong_lo fog 0.866, blur 0.894, dark 0.767, blackout 0.249;
  // without it fog 0.883, blur 0.800, dark 0.638 with lanes.dark_mean (0.000 without: the paint thresholds
  // are absolute), 0.143 on the blacked-out road: far dashes above the black area)
  CHECK(cell(live_only, 0, Degradation::Fog) >= 0.85);
  CHECK(cell(live_only, 0, Degradation::Dark) >= 0.74);
  CHECK(cell(live_only, 0, Degradation::Blur) >= 0.87);
  // the paper's parameters, frames 75 and 180 (measured 0.131 and 0.187 over all degradations at 5 and 12
  // frames)
  if (!full) {
    CHECK(median(paper.offsetAll(0)) >= 0.11);
    CHECK(median(paper.offsetAll(1)) >= 0.16);
  }
}

TEST_CASE("the default lane detector on the clear annotated frames, against the hand-made truth") {
  std::vector<double> f3, f5;
  double min_precision = 1.0;
  std::ostringstream table;
  char buf[256];
  table << "default detector on clear frames: F1 @3px / @5px (P, R @5px); paper's detector F1 @5px\n";
  const LaneDetector det(loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml").lanes);
  const LaneDetector paper_det(loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/paper.yaml").lanes);
  auto score = [&](const std::string& label, const cv::Mat& img, const PolylineTruth& t) {
    REQUIRE_MESSAGE(img.size() == t.size, label << ": image size differs from the truth's");
    const cv::Mat mask = det.detect(img).marker_mask;
    // SAFEDRIVE_REAL_PAIRS_DUMP=DIR: the detection (green) and the hand-made truth (red) on each frame.
    if (const char* dump = std::getenv("SAFEDRIVE_REAL_PAIRS_DUMP")) {
      cv::Mat vis = img.clone();
      vis.setTo(cv::Scalar(0, 255, 0), mask);
      for (const auto& l : t.lines) {
        std::vector<cv::Point> pts;
        for (const auto& q : l.points) pts.emplace_back(cvRound(q.x), cvRound(q.y));
        cv::polylines(vis, pts, false, cv::Scalar(0, 0, 255), 1, cv::LINE_AA);
      }
      std::string f = label;
      std::replace(f.begin(), f.end(), ' ', '_');
      std::replace(f.begin(), f.end(), '#', 'f');
      cv::imwrite(std::string(dump) + "/clear_" + f + ".png", vis);
    }
    const PixelScore s3 = scoreAgainstPolylines(mask, t, 3.0), s5 = scoreAgainstPolylines(mask, t, 5.0);
    const PixelScore p5 = scoreAgainstPolylines(paper_det.detect(img).marker_mask, t, 5.0);
    std::snprintf(buf, sizeof buf, "%-26s %.3f / %.3f  (P %.3f, R %.3f)  paper %.3f\n", label.c_str(), s3.f1,
                  s5.f1, s5.precision, s5.recall, p5.f1);
    table << buf;
    f3.push_back(s3.f1);
    f5.push_back(s5.f1);
    min_precision = std::min(min_precision, s5.precision);
  };
  const test::RealLaneTruth video = test::loadRealLaneTruth("solidWhiteRight.json");
  std::set<int> wanted;
  for (const auto& [key, t] : video.items) wanted.insert(std::stoi(key));
  const auto frames = readFrames(test::dataPath(video.source), wanted);
  for (int L : wanted)
    score("solidWhiteRight #" + std::to_string(L), frames.at(L), video.items.at(std::to_string(L)));
  const test::RealLaneTruth adv = test::loadRealLaneTruth("udacity_advanced_test_images.json");
  for (const auto& [file, t] : adv.items) {
    const cv::Mat img = cv::imread(test::dataPath(adv.source + "/" + file));
    REQUIRE_FALSE(img.empty());
    score(file, img, t);
  }
  REQUIRE(f5.size() >= 20);
  std::snprintf(buf, sizeof buf, "median F1 @3px %.3f, @5px %.3f; worst @5px %.3f over %zu frames",
                median(f3), median(f5), *std::min_element(f5.begin(), f5.end()), f5.size());
  table << buf;
  MESSAGE(table.str());
  std::printf("%s\n", table.str().c_str());
  // Floors just under the figures measured on 2026-12-24 (third session) with white_strong_lo: median F1
  // @3px 0.899, @5px 0.915, worst @5px 0.763 (test5), precision at least 0.959 (test6).
  // On 2026-12-22 with far_chains: median F1 @3px 0.869, @5px 0.884, worst @5px 0.770 (solidWhiteRight #45);
  // precision at least 0.960 everywhere (test6; 0.607 on test4 before a chain had to be thin across its
  // direction and to lie inside a single solid edge line: the top of the barrier and the rails, number plates
  // and wheels). Without far_chains (2026-12-17): 0.791, 0.796, worst 0.662 (test3), precision 0.965; recall
  // about 0.65 (far dashes and far ends of the lines missed).
  CHECK(median(f3) >= 0.88);
  CHECK(median(f5) >= 0.90);
  CHECK(*std::min_element(f5.begin(), f5.end()) >= 0.75);
  CHECK(min_precision >= 0.95);
}
