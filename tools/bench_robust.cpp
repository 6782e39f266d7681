// Matching under appearance change, measured against the simulator's exact truth: each live frame of one or
// more synthetic drives (`safedrive synth`) is relocalized against its clear database folder from the noisy
// GPS fix (as `safedrive align --db-dir --guess` does), for several configurations side by side. Prints per
// drive and configuration: frames aligned, lane F1 @3/@5 px against the truth, the chosen view's position
// error, the tiers used and the median relocalization time.
//
//   bench_robust --drive DIR [--drive DIR ...] --config NAME=FILE [--config NAME=FILE ...]
//                [--set NAME:section.key=value ...] [--every N] [--one-core] [--oracle] [--verbose]
// --oracle aligns each frame directly with the database image nearest to its exact pose (the matcher alone,
// without the candidate search and the GPS error).
#include <tbb/global_control.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "core/geodesy.h"
#include "core/image_util.h"
#include "core/time.h"
#include "io/folder_view_source.h"
#include "io/pose_log.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/truth.h"
#include "stages/pose_interpolator.h"

namespace fs = std::filesystem;
using namespace sd;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

struct Run {
  std::string name, file;
  std::vector<std::string> sets;
};

struct Tally {
  int frames = 0, aligned = 0;
  double f1_3 = 0, f1_5 = 0;
  std::vector<double> pos_err_m, ms;
  std::map<std::string, int> tiers;
};

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> drives;
  std::vector<Run> runs;
  int every = 1;
  bool verbose = false, one_core = false, oracle = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has = i + 1 < argc;
    if (a == "--drive" && has) {
      drives.push_back(argv[++i]);
    } else if (a == "--config" && has) {
      const std::string v = argv[++i];
      const auto eq = v.find('=');
      if (eq == std::string::npos) {
        std::fprintf(stderr, "bench_robust: --config wants NAME=FILE, got '%s'\n", v.c_str());
        return 2;
      }
      runs.push_back({v.substr(0, eq), v.substr(eq + 1), {}});
    } else if (a == "--set" && has) {
      const std::string v = argv[++i];
      const auto c = v.find(':');
      bool found = false;
      for (auto& r : runs)
        if (c != std::string::npos && r.name == v.substr(0, c)) {
          r.sets.push_back(v.substr(c + 1));
          found = true;
        }
      if (!found) {
        std::fprintf(stderr, "bench_robust: --set wants NAME:key=value for a --config NAME given before\n");
        return 2;
      }
    } else if (a == "--every" && has) {
      every = std::max(1, std::atoi(argv[++i]));
    } else if (a == "--verbose") {
      verbose = true;
    } else if (a == "--oracle") {
      oracle = true;
    } else if (a == "--one-core") {
      one_core = true;
    } else {
      std::fprintf(stderr, "bench_robust: unknown argument '%s'\n", a.c_str());
      return 2;
    }
  }
  if (const char* pair = std::getenv("BENCH_ROBUST_PAIR"); pair && !runs.empty()) {
    // Debugging aid: BENCH_ROBUST_PAIR="DB.jpg LIVE.png OUT.png" draws the inliers of the first config.
    std::stringstream ss(pair);
    std::string dbf, lf, of;
    ss >> dbf >> lf >> of;
    const SafeDriveConfig cfg = loadConfig(runs.front().file, runs.front().sets);
    const FeatureMatcher fm(cfg.matcher);
    const cv::Mat db = cv::imread(dbf), live = cv::imread(lf);
    const Features a = fm.extract(db), b = fm.extract(live);
    {
      std::vector<double> tn, te;
      for (int k = 0; k < 20; ++k) {
        Stopwatch s1;
        const cv::Mat n = fm.normalise(toGrey(live));
        tn.push_back(s1.ms());
        Stopwatch s2;
        const Features e = fm.extract(live);
        te.push_back(s2.ms());
      }
      std::printf("normalise %.2f ms, extract %.2f ms (medians of 20)\n", median(tn), median(te));
    }
    const MatchResult r = fm.match(a, b);
    std::printf("%s: %s, %d inliers (fast %d, robust %d), %zu/%zu fast features, %zu/%zu robust; %s\n",
                r.ok ? "ok" : "no match", r.tier.c_str(), r.inliers, r.fast_inliers, r.robust_inliers,
                a.points.size(), b.points.size(), a.robust ? a.robust->points.size() : 0,
                b.robust ? b.robust->points.size() : 0, r.reason.c_str());
    cv::Mat na, nb, canvas;
    cv::cvtColor(fm.normalise(toGrey(db)), na, cv::COLOR_GRAY2BGR);
    cv::cvtColor(fm.normalise(toGrey(live)), nb, cv::COLOR_GRAY2BGR);
    cv::hconcat(na, nb, canvas);
    const cv::Point2f off(static_cast<float>(db.cols), 0);
    for (const auto& p : a.points) cv::circle(canvas, p, 2, {0, 255, 255}, 1);
    for (const auto& p : b.points) cv::circle(canvas, p + off, 2, {0, 255, 255}, 1);
    if (a.robust)
      for (const auto& p : a.robust->points) cv::circle(canvas, p, 3, {255, 0, 255}, 1);
    if (b.robust)
      for (const auto& p : b.robust->points) cv::circle(canvas, p + off, 3, {255, 0, 255}, 1);
    for (size_t i = 0; i < r.db_points.size(); ++i)
      cv::line(canvas, r.db_points[i], r.live_points[i] + off, {0, 255, 0}, 1);
    cv::imwrite(of, canvas);
    return 0;
  }
  if (drives.empty() || runs.empty()) {
    std::fprintf(stderr, "usage: bench_robust --drive DIR... --config NAME=FILE... [--set NAME:k=v]\n");
    return 2;
  }
  std::unique_ptr<tbb::global_control> gc;
  if (one_core) {
    cv::setNumThreads(1);
    gc = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism, 1);
  }
  std::printf("%-28s %-12s %8s %7s %7s %9s %9s  %s\n", "drive", "config", "aligned", "F1@3", "F1@5",
              "pos err", "ms (med)", "tiers");
  for (const auto& d : drives) {
    const sim::TruthSet truth = sim::TruthSet::load(d);
    PoseInterpolator gps(PoseInterpolatorOptions{}, readPoseLog((fs::path(d) / "live" / "gps.csv").string()));
    for (const auto& run : runs) {
      std::vector<std::string> sets = run.sets;
      if (!truth.live().empty())
        sets.push_back("camera.hfov_deg=" + std::to_string(truth.live().front().fov_deg));
      const SafeDriveConfig cfg = loadConfig(run.file, sets);
      const Relocalizer reloc(cfg);
      FolderViewSource source((fs::path(d) / "db").string(), cfg.folder);
      DirectViewProvider provider(source, reloc.matcher());
      Tally t;
      for (const auto& f : truth.live()) {
        if (f.frame % every != 0) continue;
        const PoseLookup p = gps.at(f.t_s);
        if (!p.ok()) continue;
        const cv::Mat live = cv::imread(truth.path(f.image), cv::IMREAD_COLOR);
        if (live.empty()) continue;
        ViewRequest shape;
        shape.fov_deg = f.fov_deg;
        shape.width = live.cols;
        shape.height = live.rows;
        GeoPose guess = *p.pose;
        Stopwatch sw;
        AlignOutput out;
        if (oracle) {
          // The matcher alone: the database image nearest to the exact pose, no search.
          const sim::TruthFrame* best = nullptr;
          double best_d = 1e18;
          for (const auto& b : truth.db()) {
            const double dd = distanceM(b.pose.lat_deg, b.pose.lon_deg, f.pose.lat_deg, f.pose.lon_deg);
            if (dd < best_d) {
              best_d = dd;
              best = &b;
            }
          }
          const cv::Mat dbimg = best ? cv::imread(truth.path(best->image), cv::IMREAD_COLOR) : cv::Mat();
          out = reloc.alignDirect(live, dbimg, best ? best->image : "");
          if (out.ok) {
            auto pv = std::make_shared<PreparedView>(*out.db);
            pv->view.pose = best->pose;
            out.db = pv;
          }
        } else {
          out = reloc.alignSearch(live, guess, shape, provider);
        }
        t.ms.push_back(sw.ms());
        ++t.frames;
        cv::Mat mask = out.ok ? out.lanes.marker_mask : cv::Mat::zeros(live.size(), CV_8U);
        if (out.ok) {
          ++t.aligned;
          ++t.tiers[out.match.tier];
          t.pos_err_m.push_back(distanceM(out.db->view.pose.lat_deg, out.db->view.pose.lon_deg,
                                          f.pose.lat_deg, f.pose.lon_deg));
        }
        const sim::LaneScore sc = truth.scoreLive(f.frame, mask);
        t.f1_3 += sc.at3.f1;
        t.f1_5 += sc.at5.f1;
        if (verbose)
          std::printf("  %s frame %d: %s %s inliers %d (fast %d, robust %d) F1@3 %.3f %.0f ms %s\n",
                      run.name.c_str(), f.frame, out.ok ? "ok" : "--", out.match.tier.c_str(),
                      out.match.inliers, out.match.fast_inliers, out.match.robust_inliers, sc.at3.f1,
                      t.ms.back(), out.ok ? "" : out.reason.substr(0, 120).c_str());
      }
      std::string tiers;
      for (const auto& [k, v] : t.tiers) tiers += k + ":" + std::to_string(v) + " ";
      const double n = std::max(1, t.frames);
      std::printf("%-28s %-12s %4d/%-3d %7.3f %7.3f %8.2fm %9.1f  %s\n", fs::path(d).filename().c_str(),
                  run.name.c_str(), t.aligned, t.frames, t.f1_3 / n, t.f1_5 / n, median(t.pos_err_m),
                  median(t.ms), tiers.c_str());
      std::fflush(stdout);
    }
  }
  return 0;
}
