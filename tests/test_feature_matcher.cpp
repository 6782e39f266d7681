// FeatureMatcher: options, robustness to bad images, full-size coordinates, the fused 2-NN against
// cv::BFMatcher, degenerate homographies, "no match" reasons and concurrent use. Real images:
// ../shared/data/oxford-graf.
#include <doctest/doctest.h>
#include <oneapi/tbb/parallel_for.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "core/homography.h"
#include "stages/feature_matcher.h"
#include "test_support.h"

using namespace sd;

namespace {

const cv::Mat& grafImage(int k) {
  static const cv::Mat img[4] = {cv::Mat(), cv::imread(test::dataPath("oxford-graf/img1.ppm")),
                                 cv::imread(test::dataPath("oxford-graf/img2.ppm")),
                                 cv::imread(test::dataPath("oxford-graf/img3.ppm"))};
  REQUIRE_MESSAGE(!img[k].empty(), "cannot read oxford-graf/img" << k << ".ppm");
  return img[k];
}

const cv::Matx33d& grafH(int k) {
  static const cv::Matx33d H12 = loadHomographyText(test::dataPath("oxford-graf/H1to2p"));
  static const cv::Matx33d H13 = loadHomographyText(test::dataPath("oxford-graf/H1to3p"));
  return k == 2 ? H12 : H13;
}

FeatureMatcherOptions oriented() {
  FeatureMatcherOptions o;
  o.oriented = true;
  return o;
}

bool consistent(const Features& f) { return static_cast<int>(f.points.size()) == f.descriptors.rows; }

/// Features with the same descriptors as `f` and points moved by `move`.
template <class F>
Features moved(const Features& f, F move) {
  Features g = f;
  for (auto& p : g.points) p = move(p);
  return g;
}

}  // namespace

TEST_CASE("FeatureMatcherOptions: defaults are valid and each bad value names its key") {
  CHECK(FeatureMatcherOptions{}.check().empty());
  struct Bad {
    const char* key;
    void (*set)(FeatureMatcherOptions&);
  };
  const Bad bad[] = {
      {"detector", [](FeatureMatcherOptions& o) { o.detector = "sift"; }},
      {"fast_threshold", [](FeatureMatcherOptions& o) { o.fast_threshold = 0; }},
      {"max_corners", [](FeatureMatcherOptions& o) { o.max_corners = 3; }},
      {"quality_level", [](FeatureMatcherOptions& o) { o.quality_level = 0; }},
      {"quality_level", [](FeatureMatcherOptions& o) { o.quality_level = 1; }},
      {"min_distance_px", [](FeatureMatcherOptions& o) { o.min_distance_px = -1; }},
      {"blur_ksize", [](FeatureMatcherOptions& o) { o.blur_ksize = 4; }},
      {"blur_ksize", [](FeatureMatcherOptions& o) { o.blur_ksize = -3; }},
      {"working_scale", [](FeatureMatcherOptions& o) { o.working_scale = 0; }},
      {"working_scale", [](FeatureMatcherOptions& o) { o.working_scale = 2; }},
      {"ratio", [](FeatureMatcherOptions& o) { o.ratio = 0; }},
      {"ratio", [](FeatureMatcherOptions& o) { o.ratio = 1.2; }},
      {"ransac_threshold_px", [](FeatureMatcherOptions& o) { o.ransac_threshold_px = 0; }},
      {"ransac_max_iters", [](FeatureMatcherOptions& o) { o.ransac_max_iters = 0; }},
      {"ransac_confidence", [](FeatureMatcherOptions& o) { o.ransac_confidence = 1; }},
      {"guided_radius_px", [](FeatureMatcherOptions& o) { o.guided_radius_px = -1; }},
      {"guided_max_distance", [](FeatureMatcherOptions& o) { o.guided_max_distance = 300; }},
      {"min_matches", [](FeatureMatcherOptions& o) { o.min_matches = 3; }},
      {"grid_cells", [](FeatureMatcherOptions& o) { o.grid_cells = -1; }},
      {"grid_max_per_cell", [](FeatureMatcherOptions& o) { o.grid_max_per_cell = 0; }},
      {"max_scale_change", [](FeatureMatcherOptions& o) { o.max_scale_change = 0.5; }},
  };
  for (const auto& b : bad) {
    FeatureMatcherOptions o;
    b.set(o);
    const std::string err = o.check();
    INFO("key " << b.key << ": '" << err << "'");
    CHECK(err.find(std::string("'") + b.key + "'") != std::string::npos);
    CHECK_THROWS_AS(FeatureMatcher{o}, std::invalid_argument);
  }
}

TEST_CASE("FeatureMatcher::extract: empty, tiny, flat and unsupported images give empty features") {
  for (const FeatureMatcherOptions& o : {FeatureMatcherOptions{}, [] {
                                           FeatureMatcherOptions f;
                                           f.detector = "fast";
                                           f.working_scale = 0.5;
                                           return f;
                                         }()}) {
    const FeatureMatcher fm(o);
    INFO("detector " << o.detector);
    const cv::Mat inputs[] = {cv::Mat(),
                              cv::Mat(1, 1, CV_8UC3, cv::Scalar::all(10)),
                              cv::Mat(50, 50, CV_8UC1, cv::Scalar(200)),
                              cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)),
                              cv::Mat(480, 640, CV_8UC3, cv::Scalar(128, 128, 128)),
                              cv::Mat(480, 640, CV_8UC4, cv::Scalar(128, 128, 128, 255)),
                              cv::Mat(480, 640, CV_8UC2, cv::Scalar::all(128)),
                              cv::Mat(480, 640, CV_16UC1, cv::Scalar(30000)),
                              cv::Mat(480, 640, CV_32FC3, cv::Scalar::all(0.5))};
    for (const cv::Mat& in : inputs) {
      Features f;
      CHECK_NOTHROW(f = fm.extract(in));
      CHECK(f.points.empty());
      CHECK(consistent(f));
    }
    // A real image smaller than ORB's patch border yields nothing, but cleanly.
    const Features crop = fm.extract(grafImage(1)(cv::Rect(100, 100, 40, 40)).clone());
    CHECK(crop.points.empty());
    CHECK(consistent(crop));
  }
}

TEST_CASE("FeatureMatcher::extract: grey, BGR and BGRA versions of one image give the same features") {
  const FeatureMatcher fm{oriented()};
  const cv::Mat& bgr = grafImage(1);
  cv::Mat g, bgra;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  cv::cvtColor(bgr, bgra, cv::COLOR_BGR2BGRA);
  const Features a = fm.extract(g), b = fm.extract(bgr), c = fm.extract(bgra);
  REQUIRE(a.points.size() > 300);
  CHECK(a.image_size == bgr.size());
  CHECK(a.points == b.points);
  CHECK(a.points == c.points);
  CHECK(cv::norm(a.descriptors, b.descriptors, cv::NORM_HAMMING) == 0);
  CHECK(cv::norm(a.descriptors, c.descriptors, cv::NORM_HAMMING) == 0);
}

TEST_CASE("FeatureMatcher::extract: points come back in full-size pixels at any working_scale") {
  cv::Mat g, half;
  cv::cvtColor(grafImage(1), g, cv::COLOR_BGR2GRAY);
  cv::resize(g, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  for (const char* det : {"gftt", "fast"}) {
    FeatureMatcherOptions o = oriented();
    o.detector = det;
    FeatureMatcherOptions o_half = o;
    o_half.working_scale = 0.5;
    const Features small = FeatureMatcher(o).extract(half);   // detected at 400x320, reported there
    const Features full = FeatureMatcher(o_half).extract(g);  // detected at 400x320, reported at 800x640
    INFO("detector " << det);
    REQUIRE(small.points.size() > 100);
    REQUIRE(small.points.size() == full.points.size());
    CHECK(full.image_size == g.size());
    CHECK(cv::norm(small.descriptors, full.descriptors, cv::NORM_HAMMING) == 0);
    double worst = 0;
    for (size_t i = 0; i < small.points.size(); ++i) {
      const cv::Point2f expect((small.points[i].x + 0.5f) * 2.f - 0.5f,
                               (small.points[i].y + 0.5f) * 2.f - 0.5f);
      worst = std::max(worst, cv::norm(full.points[i] - expect));
      CHECK(full.points[i].x >= 31.f);
      CHECK(full.points[i].x < g.cols - 31.f);
    }
    CHECK(worst < 1e-4);
  }
}

TEST_CASE("FeatureMatcher::match: the fused 2-NN finds exactly cv::BFMatcher's matches") {
  FeatureMatcherOptions bf = oriented(), fused = oriented();
  fused.fused_knn = true;
  const FeatureMatcher a(bf), b(fused);
  const Features f1 = a.extract(grafImage(1));
  for (int k : {2, 3}) {
    const Features fk = a.extract(grafImage(k));
    const MatchResult ra = a.match(f1, fk), rb = b.match(f1, fk);
    INFO("img1->img" << k << ": " << ra.matches << " vs " << rb.matches << " matches");
    REQUIRE(ra.ok);
    CHECK(ra.matches == rb.matches);
    CHECK(ra.inliers == rb.inliers);
    CHECK(ra.db_points == rb.db_points);
    CHECK(ra.live_points == rb.live_points);
    CHECK(maxDeviationFromIdentity(ra.H * rb.H.inv()) < 1e-12);
  }
  // And without the cross-check (the forward pass alone).
  bf.cross_check = fused.cross_check = false;
  const Features f2 = a.extract(grafImage(2));
  CHECK(FeatureMatcher(bf).match(f1, f2).matches == FeatureMatcher(fused).match(f1, f2).matches);
}

TEST_CASE(
    "FeatureMatcher::match: oriented descriptors match graf where the paper code's unoriented ones fail") {
  FeatureMatcherOptions paper;
  const FeatureMatcher unoriented(paper), withAngle{oriented()};
  const Features u1 = unoriented.extract(grafImage(1)), u2 = unoriented.extract(grafImage(2));
  const Features o1 = withAngle.extract(grafImage(1)), o2 = withAngle.extract(grafImage(2));
  const MatchResult mu = unoriented.match(u1, u2), mo = withAngle.match(o1, o2);
  MESSAGE("graf img1->img2: unoriented " << mu.matches << " matches, oriented " << mo.matches << " matches, "
                                         << mo.inliers << " inliers");
  CHECK(mu.matches < 20);    // measured 5
  CHECK(mo.matches >= 100);  // measured 140
  REQUIRE(mo.ok);
  CHECK(meanCornerError(mo.H, grafH(2), grafImage(1).size()) < 2.0);
}

TEST_CASE("FeatureMatcher::match: identical images give the identity") {
  const FeatureMatcher fm{oriented()};
  const Features f = fm.extract(grafImage(1));
  const MatchResult m = fm.match(f, f);
  REQUIRE(m.ok);
  CHECK(maxDeviationFromIdentity(m.H) < 1e-6);
  CHECK(m.inliers > 300);
  CHECK(m.db_points == m.live_points);
}

TEST_CASE("FeatureMatcher::match: a known warp of a real image is recovered") {
  const cv::Matx33d H_true(0.9, 0.1, 40.0, -0.08, 0.95, 30.0, 1.2e-4, -0.5e-4, 1.0);
  cv::Mat live;
  cv::warpPerspective(grafImage(1), live, cv::Mat(H_true), grafImage(1).size());
  FeatureMatcherOptions o = oriented();
  o.guided_radius_px = 4;
  const FeatureMatcher fm(o);
  const MatchResult m = fm.match(fm.extract(grafImage(1)), fm.extract(live));
  REQUIRE(m.ok);
  const double err = meanCornerError(m.H, H_true, grafImage(1).size());
  MESSAGE("synthetic warp: " << m.inliers << " inliers, corner error " << err << " px");
  CHECK(err < 1.0);
}

TEST_CASE("FeatureMatcher::match: too few features or matches give the count in the reason") {
  const FeatureMatcher fm{oriented()};
  const Features f = fm.extract(grafImage(1));
  REQUIRE(f.points.size() > 20);

  Features few;
  few.image_size = f.image_size;
  few.points.assign(f.points.begin(), f.points.begin() + 2);
  few.descriptors = f.descriptors.rowRange(0, 2).clone();
  MatchResult r = fm.match(few, f);
  CHECK_FALSE(r.ok);
  CHECK(r.reason == "2 database and " + std::to_string(f.points.size()) + " live features, need 4");

  // Ten database features; the live image holds three of them and seven unrelated descriptors.
  Features db;
  db.image_size = f.image_size;
  db.points.assign(f.points.begin(), f.points.begin() + 10);
  db.descriptors = f.descriptors.rowRange(0, 10).clone();
  Features live = db;
  live.descriptors = db.descriptors.clone();
  cv::RNG rng(11);
  rng.fill(live.descriptors.rowRange(3, 10), cv::RNG::UNIFORM, 0, 256);
  r = fm.match(db, live);
  CHECK_FALSE(r.ok);
  CHECK(r.matches == 3);
  CHECK(r.reason == "3 matches, need 4");
  CHECK(maxDeviationFromIdentity(r.H) == 0);  // never a matrix of ones

  FeatureMatcherOptions strict = oriented();
  strict.min_matches = 12;
  r = FeatureMatcher(strict).match(db, db);
  CHECK(r.reason == "10 database and 10 live features, need 12");

  Features broken = f;
  broken.points.pop_back();
  CHECK(fm.match(broken, f).reason.find("inconsistent") != std::string::npos);
}

TEST_CASE("FeatureMatcher::match: degenerate homographies are rejected with a reason") {
  const FeatureMatcher fm{oriented()};
  const Features f = fm.extract(grafImage(1));
  const float w = static_cast<float>(f.image_size.width);
  auto expect = [&](const Features& live, const std::string& words) {
    const MatchResult r = fm.match(f, live);
    INFO("reason '" << r.reason << "', expected '" << words << "'");
    CHECK_FALSE(r.ok);
    CHECK(r.reason.find(words) != std::string::npos);
    CHECK(maxDeviationFromIdentity(r.H) == 0);
  };
  expect(moved(f, [&](cv::Point2f p) { return cv::Point2f(w - 1 - p.x, p.y); }), "flips");
  expect(moved(f, [](cv::Point2f p) { return p * 10.f; }), "scale");
  expect(moved(f, [](cv::Point2f p) { return p * 0.1f; }), "scale");
  const cv::Matx33d beyond(1, 0, 0, 0, 1, 0, -1.0 / 500.5, 0, 1);  // horizon at x = 500.5, between pixels
  expect(moved(f,
               [&](cv::Point2f p) {
                 const cv::Point2d q = applyH(beyond, p);
                 return cv::Point2f(static_cast<float>(q.x), static_cast<float>(q.y));
               }),
         "horizon");
}

TEST_CASE("FeatureMatcher::match: pure noise against a real image is no match") {
  FeatureMatcherOptions fast;
  fast.working_scale = 0.5;
  fast.blur_ksize = 3;
  fast.describe_blurred = true;
  fast.oriented = true;
  fast.ratio = 0.9;
  fast.fused_knn = true;
  fast.ransac_threshold_px = 3.0;
  fast.ransac_max_iters = 500;
  fast.guided_radius_px = 4.0;
  fast.min_matches = 10;
  const cv::Mat udacity = cv::imread(test::dataPath("udacity-advanced/test_images/test1.jpg"));
  REQUIRE(!udacity.empty());
  for (const FeatureMatcherOptions& o : {FeatureMatcherOptions{}, oriented(), fast}) {
    const FeatureMatcher fm(o);
    for (const cv::Mat* real : {&grafImage(1), &udacity}) {
      const Features fr = fm.extract(*real);
      for (int seed = 1; seed <= 3; ++seed) {
        cv::Mat noise(real->size(), CV_8UC3);
        cv::RNG rng(static_cast<uint64_t>(seed));
        rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
        const Features fn = fm.extract(noise);
        for (const MatchResult& r : {fm.match(fr, fn), fm.match(fn, fr)}) {
          INFO("min_matches " << o.min_matches << " seed " << seed << ": " << r.matches << " matches, "
                              << r.inliers << " inliers, " << r.reason);
          CHECK_FALSE(r.ok);
          CHECK_FALSE(r.reason.empty());
        }
      }
    }
  }
}

TEST_CASE("FeatureMatcher: the grid pass keeps at most grid_max_per_cell inliers per cell") {
  FeatureMatcherOptions o = oriented();
  o.grid_cells = 7;
  o.grid_max_per_cell = 3;
  const FeatureMatcher plain{oriented()}, grid(o);
  const Features f1 = plain.extract(grafImage(1)), f2 = plain.extract(grafImage(2));
  auto maxPerCell = [&](const MatchResult& m) {
    std::vector<int> count(49, 0);
    for (const auto& p : m.db_points) {
      const int cx = std::min(6, static_cast<int>(p.x * 7 / f1.image_size.width));
      const int cy = std::min(6, static_cast<int>(p.y * 7 / f1.image_size.height));
      ++count[static_cast<size_t>(cy * 7 + cx)];
    }
    return *std::max_element(count.begin(), count.end());
  };
  const MatchResult a = plain.match(f1, f2), b = grid.match(f1, f2);
  REQUIRE(a.ok);
  REQUIRE(b.ok);
  CHECK(maxPerCell(a) > 3);  // the cap does bind
  CHECK(maxPerCell(b) <= 3);
  CHECK(b.inliers < a.inliers);
  CHECK(meanCornerError(b.H, grafH(2), f1.image_size) < 3.0);
}

TEST_CASE("FeatureMatcher: concurrent match() calls agree with serial ones") {
  FeatureMatcherOptions o = oriented();
  o.fused_knn = true;
  o.guided_radius_px = 4;
  const FeatureMatcher fm(o);
  const Features f[3] = {fm.extract(grafImage(1)), fm.extract(grafImage(2)), fm.extract(grafImage(3))};
  const std::pair<int, int> pairs[] = {{0, 1}, {0, 2}, {1, 2}, {1, 0}, {2, 0}, {2, 1}};
  std::vector<MatchResult> serial, parallel(24);
  for (int i = 0; i < 24; ++i) serial.push_back(fm.match(f[pairs[i % 6].first], f[pairs[i % 6].second]));
  tbb::parallel_for(0, 24, [&](int i) {
    parallel[static_cast<size_t>(i)] = fm.match(f[pairs[i % 6].first], f[pairs[i % 6].second]);
  });
  for (size_t i = 0; i < 24; ++i) {
    CHECK(serial[i].ok == parallel[i].ok);
    CHECK(serial[i].inliers == parallel[i].inliers);
    CHECK(serial[i].db_points == parallel[i].db_points);
  }
}
