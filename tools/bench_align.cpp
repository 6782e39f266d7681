// Benchmark: the full relocalization of one 640x480 frame (live features, every candidate, ECC) with
// config/default.yaml against config/paper.yaml, on one core, with the accuracy of both on the same frames.
//   bench_align [--data DIR] [--repeat N] [--set section.key=value (default config only)] [--verbose]
//               [--only default|paper (one config: no speed-up line, for profiling)]
// Each config runs warm (the pipeline's frame path: the database views' features and lanes prepared ahead,
// as the prefetcher does, through the same CachedViewProvider) and cold (DirectViewProvider: every request
// fetches its view and extracts its features on the frame path). Prints per-config medians and each step's,
// the speed ratios and the accuracy checks; exits 1 when a target is missed: default warm median <= 100 ms
// (issue 7) and <= 30 ms (issue 8), >= 10x and >= 40x faster than paper (warm), accuracy equal or better on
// graf and Udacity.
#include <tbb/global_control.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/homography.h"
#include "core/lane_metrics.h"
#include "core/time.h"
#include "io/folder_view_source.h"
#include "pipeline/cached_views.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/conditions.h"

namespace fs = std::filesystem;
using namespace sd;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct Figures {
  std::vector<double> ms;                                 // per relocalization, views prepared ahead
  std::map<std::string, std::vector<double>> steps;       // per step (AlignOutput::timings_ms), where it ran
  std::vector<double> cold_ms;                            // per relocalization, views prepared per request
  std::map<std::string, std::vector<double>> cold_steps;  // per step, cold
  double graf_worst_px = 0;                               // worst mean corner error over graf 1->2, 1->3
  double udacity_worst_dev = 0;  // worst deviation of H_refined from identity (evaluation 1)
  double udacity_min_f1 = 1;     // worst lane F1 at 1 px (evaluation 1)
  int failures = 0;
};

}  // namespace

int main(int argc, char** argv) {
  std::string data = SAFEDRIVE_DATA_DIR;
  int repeat = 3;
  bool verbose = false;
  std::string only;
  std::vector<std::string> sets;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--verbose") {
      verbose = true;
    } else if (a == "--set" && has_value) {
      sets.push_back(argv[++i]);
    } else if (a == "--data" && has_value) {
      data = argv[++i];
    } else if (a == "--only" && has_value) {
      only = argv[++i];
      if (only != "default" && only != "paper") {
        std::fprintf(stderr, "bench_align: --only takes default or paper, got '%s'\n", only.c_str());
        return 2;
      }
    } else if (a == "--repeat" && has_value) {
      repeat = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "bench_align: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  const fs::path root = fs::path(data);
  const fs::path lanes_dir = root / "udacity-lanelines/test_images",
                 adv_dir = root / "udacity-advanced/test_images", graf_dir = root / "oxford-graf";
  for (const auto& p : {lanes_dir, adv_dir, graf_dir})
    if (!fs::exists(p)) {
      std::fprintf(stderr, "bench_align: missing data folder %s\n", p.string().c_str());
      return 2;
    }
  cv::setNumThreads(1);
  tbb::global_control one_core(tbb::global_control::max_allowed_parallelism, 1);
  const cv::Size size(640, 480);

  // Evaluation-1 frames at 640x480 and a database folder holding all of them, 20 m apart along a street.
  std::vector<fs::path> files;
  for (const auto& d : {lanes_dir, adv_dir})
    for (const auto& e : fs::directory_iterator(d))
      if (e.path().extension() == ".jpg") files.push_back(e.path());
  std::sort(files.begin(), files.end());
  const fs::path tmp = fs::temp_directory_path() / ("bench_align_" + std::to_string(::getpid()));
  fs::create_directories(tmp);
  std::vector<cv::Mat> clean;
  {
    std::ofstream poses(tmp / "poses.csv");
    poses << "file,lat,lon,heading,pitch,fov\n";
    for (size_t i = 0; i < files.size(); ++i) {
      cv::Mat img = cv::imread(files[i].string());
      cv::resize(img, img, size, 0, 0, cv::INTER_AREA);
      clean.push_back(img);
      const std::string name = "f" + std::to_string(i) + ".png";
      cv::imwrite((tmp / name).string(), img);
      char row[200];
      std::snprintf(row, sizeof row, "%s,%.9f,%.9f,0,0,60\n", name.c_str(), 44.9745 + i * 1.8e-4, -93.2705);
      poses << row;
    }
  }
  // Graf pairs at 640x512 with the ground truth rescaled.
  const cv::Mat g1 = cv::imread((graf_dir / "img1.ppm").string());
  const double sx = 640.0 / g1.cols, sy = 512.0 / g1.rows;
  cv::Mat g1s;
  cv::resize(g1, g1s, {640, 512}, 0, 0, cv::INTER_AREA);
  std::vector<std::pair<cv::Mat, cv::Matx33d>> graf;
  for (int k : {2, 3}) {
    cv::Mat gk = cv::imread((graf_dir / ("img" + std::to_string(k) + ".ppm")).string()), gks;
    cv::resize(gk, gks, {640, 512}, 0, 0, cv::INTER_AREA);
    graf.emplace_back(
        gks, rescaleH(loadHomographyText((graf_dir / ("H1to" + std::to_string(k) + "p")).string()), sx, sy));
  }

  std::vector<std::pair<std::string, Figures>> results;
  for (const std::string name : {"paper", "default"}) {
    if (!only.empty() && name != only) continue;
    const std::string cfg_path = std::string(SAFEDRIVE_SOURCE_DIR) + "/config/" + name + ".yaml";
    SafeDriveConfig cfg = loadConfig(cfg_path, name == "default" ? sets : std::vector<std::string>{});
    Relocalizer reloc(cfg);
    FolderViewSource source(tmp.string(), cfg.folder);
    Figures f;
    ViewRequest shape;
    shape.fov_deg = 60;
    shape.width = size.width;
    shape.height = size.height;
    // One pass over the frames through provider; timings into *ms and *steps, accuracy into f when asked.
    auto pass = [&](const PreparedViewProvider& provider, std::vector<double>* ms,
                    std::map<std::string, std::vector<double>>* steps, bool accuracy) {
      for (size_t i = 0; i < clean.size(); ++i) {
        const cv::Mat live = sim::paintRoadBlack(clean[i]);
        GeoPose guess{44.9745 + i * 1.8e-4, -93.2705, 0, 0, 0, 0};
        Stopwatch sw;
        AlignOutput a = reloc.alignSearch(live, guess, shape, provider);
        if (ms) ms->push_back(sw.ms());
        if (steps)
          for (const auto& [step, t] : a.timings_ms) (*steps)[step].push_back(t);
        if (!accuracy) continue;
        if (!a.ok) {
          ++f.failures;
          std::fprintf(stderr, "%s: %s: %s\n", name.c_str(), files[i].filename().c_str(), a.reason.c_str());
          continue;
        }
        f.udacity_worst_dev = std::max(f.udacity_worst_dev, maxDeviationFromIdentity(a.H_refined));
        if (verbose)
          std::printf("  %s %s: |H_feature-I| %.2e |H_refined-I| %.2e ecc %s\n", name.c_str(),
                      files[i].filename().c_str(), maxDeviationFromIdentity(a.H_feature),
                      maxDeviationFromIdentity(a.H_refined),
                      a.ecc.refined ? "refined" : a.ecc.reason.c_str());
        const cv::Mat truth = reloc.laneDetector().detect(clean[i]).marker_mask;
        f.udacity_min_f1 = std::min(f.udacity_min_f1, scoreLanePixels(a.lanes.marker_mask, truth, 1.0).f1);
      }
    };
    // Cold: every request fetches the view and extracts its features (and its lanes) on the frame path.
    // Warm, the pipeline's frame path: the views prepared ahead by the prefetcher (features and lanes, off
    // the frame path), here by one untimed pass whose misses prepare and cache them. Cold and warm passes
    // alternate, so that a change of the machine's speed during the run falls on both alike.
    DirectViewProvider direct(source, reloc.matcher());
    ViewPrefetcher prefetcher(
        cfg.prefetch, source, [&](const GeoPose& g) { return reloc.search().gridRequests(g, shape); },
        [&](const ViewRequest&, View&& v) {
          return prepareView(std::move(v), reloc.matcher(), reloc.laneDetector());
        });
    CachedViewProvider cached(prefetcher, source, reloc.matcher(), reloc.laneDetector());
    pass(cached, nullptr, nullptr, false);
    for (int r = 0; r < repeat; ++r) {
      pass(direct, &f.cold_ms, &f.cold_steps, r == 0);
      pass(cached, &f.ms, &f.steps, false);
    }
    for (size_t k = 0; k < graf.size(); ++k) {
      const auto& [img, H_true] = graf[k];
      AlignOutput a = reloc.alignDirect(img, g1s);
      const double err = a.ok ? meanCornerError(a.H_refined, H_true, g1s.size()) : 1e9;
      f.graf_worst_px = std::max(f.graf_worst_px, err);
      if (verbose)
        std::printf("  %s graf img1->img%zu: corner error features %.3f px, after ECC %.3f px (%s)\n",
                    name.c_str(), k + 2, a.ok ? meanCornerError(a.H_feature, H_true, g1s.size()) : 1e9, err,
                    !a.ok           ? a.reason.c_str()
                    : a.ecc.refined ? "refined"
                                    : a.ecc.reason.c_str());
    }
    auto line = [&](const char* what, const std::vector<double>& ms,
                    const std::map<std::string, std::vector<double>>& steps) {
      std::printf("%-8s %-5s median %8.1f ms  (n=%zu, min %.1f, max %.1f)\n", name.c_str(), what, median(ms),
                  ms.size(), *std::min_element(ms.begin(), ms.end()),
                  *std::max_element(ms.begin(), ms.end()));
      // Where the time goes: each step's median over the relocalizations it ran in.
      std::printf("%-8s %-5s steps:", name.c_str(), what);
      for (const auto& [step, v] : steps)
        std::printf(" %s %.1f ms (n=%zu)", step.c_str(), median(v), v.size());
      std::printf("\n");
    };
    line("warm", f.ms, f.steps);
    line("cold", f.cold_ms, f.cold_steps);
    std::printf(
        "%-8s graf worst corner err %.3f px  udacity: worst |H-I| %.2e, worst lane F1@1px %.4f, failures "
        "%d\n",
        name.c_str(), f.graf_worst_px, f.udacity_worst_dev, f.udacity_min_f1, f.failures);
    results.emplace_back(name, f);
  }
  fs::remove_all(tmp);
  if (!only.empty()) return results.front().second.failures == 0 ? 0 : 1;
  const Figures &paper = results[0].second, &def = results[1].second;
  const double ratio = median(paper.ms) / median(def.ms),
               cold_ratio = median(paper.cold_ms) / median(def.cold_ms);
  std::printf(
      "speed-up default vs paper, warm: %.1fx (medians %.1f ms vs %.1f ms, one core, %d frames x %d)\n",
      ratio, median(def.ms), median(paper.ms), static_cast<int>(clean.size()), repeat);
  std::printf("speed-up default vs paper, cold: %.1fx (medians %.1f ms vs %.1f ms)\n", cold_ratio,
              median(def.cold_ms), median(paper.cold_ms));
  bool ok = true;
  auto target = [&](bool pass, const char* what) {
    std::printf("  [%s] %s\n", pass ? "ok" : "MISSED", what);
    ok = ok && pass;
  };
  target(median(def.ms) <= 100.0, "issue 7: default median <= 100 ms on one core (warm: the frame path)");
  target(ratio >= 10.0, "default >= 10x faster than paper (warm)");
  target(median(def.ms) <= 30.0, "issue 8: default median <= 30 ms on one core (warm)");
  target(ratio >= 40.0, "issue 8: default >= 40x faster than paper (warm)");
  target(def.graf_worst_px <= std::max(paper.graf_worst_px, 2.0),
         "graf accuracy: default within 2 px or no worse than paper");
  target(def.failures <= paper.failures && def.udacity_worst_dev < 1e-3 &&
             def.udacity_min_f1 >= paper.udacity_min_f1 - 1e-9,
         "udacity evaluation 1: default as accurate as paper");
  return ok ? 0 : 1;
}
