// Micro-benchmark of FeatureMatcher and EccRefiner on one core: per-call times of extract(), match() and
// refine() on 640x512 images (Oxford graf, resized), the time of one frame's relocalization (live features
// once, N candidate views each extracted and matched, one ECC), and the graf corner errors, for the paper
// settings and the fast ones.
//
//   bench_matching [--data DIR] [--reps N] [--candidates N] [--width W] [--set
//   matcher.key=value|ecc.key=value]...
//
// --set overrides apply to the fast settings only (the paper settings are the options' defaults).
#include <oneapi/tbb/global_control.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/homography.h"
#include "stages/ecc_refiner.h"
#include "stages/feature_matcher.h"

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Settings {
  std::string name;
  sd::FeatureMatcherOptions matcher;
  sd::EccRefinerOptions ecc;
};

// Keep in step with config/default.yaml and tests/test_ecc_refiner.cpp (fastSettings()).
Settings fastSettings() {
  Settings s{"fast", {}, {}};
  s.matcher.detector = "gftt";
  s.matcher.max_corners = 500;
  s.matcher.working_scale = 0.5;
  s.matcher.blur_ksize = 3;
  s.matcher.describe_blurred = true;
  s.matcher.oriented = true;
  s.matcher.ratio = 0.9;
  s.matcher.fused_knn = true;
  s.matcher.ransac_threshold_px = 3.0;
  s.matcher.ransac_max_iters = 500;
  s.matcher.guided_radius_px = 4.0;
  s.matcher.guided_max_distance = 96;
  s.matcher.min_matches = 10;
  s.ecc.working_scale = 0.5;
  s.ecc.pyramid_levels = 2;
  s.ecc.max_iterations = 10;
  s.ecc.epsilon = 1e-3;
  s.ecc.min_correlation = 0.3;
  s.ecc.max_corner_shift_px = 30.0;
  return s;
}

struct Pair {
  cv::Mat db, live;
  cv::Matx33d H_true;
  std::string name;
};

// One frame's relocalization: live features once, every candidate view extracted and matched, one ECC on the
// best-scoring candidate (when any candidate matched).
void relocalize(const sd::FeatureMatcher& fm, const sd::EccRefiner& ecc, const char* name,
                const cv::Mat& live, const std::vector<cv::Mat>& candidates, int reps) {
  std::vector<double> total, t_live, t_cands, t_ecc;
  int matched = 0;
  for (int i = 0; i < reps; ++i) {
    const auto t0 = Clock::now();
    const sd::Features fl = fm.extract(live);
    t_live.push_back(msSince(t0));
    const auto t1 = Clock::now();
    sd::MatchResult best;
    const cv::Mat* best_img = nullptr;
    matched = 0;
    for (const auto& c : candidates) {
      sd::MatchResult m = fm.match(fm.extract(c), fl);
      matched += m.ok;
      if (m.ok && m.inliers > best.inliers) {
        best = std::move(m);
        best_img = &c;
      }
    }
    t_cands.push_back(msSince(t1));
    const auto t2 = Clock::now();
    if (best_img) (void)ecc.refine(*best_img, live, best.H, best.db_points);
    t_ecc.push_back(msSince(t2));
    total.push_back(msSince(t0));
  }
  std::printf(
      "relocalization (%s) of one %dx%d frame, %zu candidates (%d matched): median %.2f ms, min %.2f ms "
      "(medians: live extract %.2f, candidates %.2f, ecc %.2f)\n",
      name, live.cols, live.rows, candidates.size(), matched, median(total),
      *std::min_element(total.begin(), total.end()), median(t_live), median(t_cands), median(t_ecc));
}

void runSettings(const Settings& st, const std::vector<Pair>& pairs, const std::vector<cv::Mat>& candidates,
                 const std::vector<cv::Mat>& dashcam, int reps) {
  const sd::FeatureMatcher fm(st.matcher);
  const sd::EccRefiner ecc(st.ecc);
  std::printf("== %s settings\n", st.name.c_str());
  sd::ConfigDumper dm, de;
  sd::FeatureMatcherOptions mo = st.matcher;
  sd::EccRefinerOptions eo = st.ecc;
  mo.visit(dm);
  eo.visit(de);
  std::printf("matcher:");
  for (const auto& [k, v] : dm.items) std::printf(" %s=%s", k.c_str(), v.c_str());
  std::printf("\necc:");
  for (const auto& [k, v] : de.items) std::printf(" %s=%s", k.c_str(), v.c_str());
  std::printf("\n");

  for (const auto& p : pairs) {
    std::vector<double> t_ext, t_match, t_ecc;
    sd::MatchResult m;
    sd::EccResult e;
    sd::Features fd, fl;
    for (int i = 0; i < reps; ++i) {
      auto t0 = Clock::now();
      fd = fm.extract(p.db);
      t_ext.push_back(msSince(t0));
      t0 = Clock::now();
      fl = fm.extract(p.live);
      t_ext.push_back(msSince(t0));
      t0 = Clock::now();
      m = fm.match(fd, fl);
      t_match.push_back(msSince(t0));
      if (!m.ok) break;
      t0 = Clock::now();
      e = ecc.refine(p.db, p.live, m.H, m.db_points);
      t_ecc.push_back(msSince(t0));
    }
    const double err_f = m.ok ? sd::meanCornerError(m.H, p.H_true, p.db.size()) : -1;
    const double err_e = e.refined ? sd::meanCornerError(e.H, p.H_true, p.db.size()) : -1;
    std::printf(
        "%-14s %dx%d  points %zu/%zu matches %d inliers %d  corner error: feature %.3f px, ecc %.3f px (rho "
        "%.4f%s%s)"
        "  median ms: extract %.2f match %.2f refine %.2f\n",
        p.name.c_str(), p.db.cols, p.db.rows, fd.points.size(), fl.points.size(), m.matches, m.inliers, err_f,
        err_e, e.correlation, e.refined ? "" : ", not refined: ", e.refined ? "" : e.reason.c_str(),
        median(t_ext), median(t_match), median(t_ecc));
    if (!m.ok) std::printf("   match failed: %s\n", m.reason.c_str());
  }

  // Each candidate on its own: views that do not match cost RANSAC its full iteration budget.
  {
    const sd::Features fl = fm.extract(pairs.front().live);
    for (size_t c = 0; c < candidates.size() && c < 4; ++c) {
      std::vector<double> te, tm;
      sd::MatchResult m;
      for (int i = 0; i < reps; ++i) {
        auto t0 = Clock::now();
        const sd::Features fc = fm.extract(candidates[c]);
        te.push_back(msSince(t0));
        t0 = Clock::now();
        m = fm.match(fc, fl);
        tm.push_back(msSince(t0));
      }
      std::printf("candidate %zu: matches %d inliers %d %s  median ms: extract %.2f match %.2f\n", c,
                  m.matches, m.inliers, m.ok ? "ok" : m.reason.c_str(), median(te), median(tm));
    }
  }

  relocalize(fm, ecc, "graf", pairs.front().live, candidates, reps);
  if (!dashcam.empty())
    relocalize(fm, ecc, "dashcam", dashcam.front(), {dashcam.begin() + 1, dashcam.end()}, reps);
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::string data = "../shared/data";
  int reps = 5, n_candidates = 4, width = 640;
  std::vector<std::string> sets;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "%s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--data")
      data = next();
    else if (a == "--reps")
      reps = std::max(1, std::atoi(next().c_str()));
    else if (a == "--candidates")
      n_candidates = std::max(1, std::atoi(next().c_str()));
    else if (a == "--width")
      width = std::max(64, std::atoi(next().c_str()));
    else if (a == "--set")
      sets.push_back(next());
    else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  // One core: OpenCV's own threads off, and TBB (which OpenCV may use as its backend) capped at one thread.
  cv::setNumThreads(1);
  tbb::global_control one_thread(tbb::global_control::max_allowed_parallelism, 1);

  const std::string dir = data + "/oxford-graf/";
  std::vector<cv::Mat> img(4);
  for (int k = 1; k <= 3; ++k) {
    img[k] = cv::imread(dir + "img" + std::to_string(k) + ".ppm", cv::IMREAD_COLOR);
    if (img[k].empty()) {
      std::fprintf(stderr, "%simg%d.ppm: cannot read (pass --data <folder holding oxford-graf>)\n",
                   dir.c_str(), k);
      return 1;
    }
  }
  const cv::Matx33d H12 = sd::loadHomographyText(dir + "H1to2p"),
                    H13 = sd::loadHomographyText(dir + "H1to3p");
  const double s = double(width) / img[1].cols;
  std::vector<cv::Mat> small(4);
  for (int k = 1; k <= 3; ++k) cv::resize(img[k], small[k], cv::Size(), s, s, cv::INTER_AREA);
  std::vector<Pair> pairs = {{small[1], small[2], sd::rescaleH(H12, s, s), "graf 1->2"},
                             {small[1], small[3], sd::rescaleH(H13, s, s), "graf 1->3"},
                             {img[1], img[2], H12, "graf 1->2 full"},
                             {img[1], img[3], H13, "graf 1->3 full"}};
  // Candidate views of one frame: the true one first, then the other graf views and flipped copies (views
  // that match poorly or not at all), as the grid/heading search would fetch.
  std::vector<cv::Mat> cands = {small[1], small[3]};
  cv::Mat flipped;
  cv::flip(small[1], flipped, 1);
  cands.push_back(flipped);
  cv::flip(small[3], flipped, 0);
  cands.push_back(flipped);
  while (static_cast<int>(cands.size()) < n_candidates) cands.push_back(cands[cands.size() % 4]);
  cands.resize(static_cast<size_t>(n_candidates));

  Settings paper{"paper", {}, {}};
  Settings fast = fastSettings();
  try {
    sd::ConfigReader cfg("");
    for (const auto& kv : sets) cfg.addOverride(kv);
    cfg.section("matcher", fast.matcher);
    cfg.section("ecc", fast.ecc);
    cfg.finish();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 2;
  }
  // A dashcam frame against the other Udacity test images (different places: views that do not match, the
  // common case of a search), all resized to 640x480.
  std::vector<cv::Mat> dashcam;
  for (const char* f :
       {"solidWhiteRight", "solidWhiteCurve", "solidYellowCurve", "solidYellowLeft", "whiteCarLaneSwitch"}) {
    const cv::Mat im = cv::imread(data + "/udacity-lanelines/test_images/" + f + ".jpg", cv::IMREAD_COLOR);
    if (im.empty()) {
      std::fprintf(stderr, "%s/udacity-lanelines/test_images/%s.jpg: cannot read, dashcam case skipped\n",
                   data.c_str(), f);
      dashcam.clear();
      break;
    }
    cv::Mat r;
    cv::resize(im, r, cv::Size(640, 480), 0, 0, cv::INTER_AREA);
    dashcam.push_back(r);
  }
  // The paper's settings with the two changes ORB needs to align graf at all (see
  // tests/test_ecc_refiner.cpp): what the paper's pipeline costs when it works.
  Settings paper_fixed{"paper+oriented+guided", {}, {}};
  paper_fixed.matcher.oriented = true;
  paper_fixed.matcher.guided_radius_px = 4.0;
  runSettings(paper, pairs, cands, dashcam, reps);
  runSettings(paper_fixed, pairs, cands, dashcam, reps);
  runSettings(fast, pairs, cands, dashcam, reps);
  return 0;
}
