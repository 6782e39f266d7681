// EccRefiner: options, mask, bad inputs, synthetic warps, the mask's frame, and the graf acceptance test of
// the whole feature + pixel alignment (Oxford "graf", ../shared/data/oxford-graf, ground truth H1to2p /
// H1to3p).
#include <doctest/doctest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <string>
#include <tuple>
#include <vector>

#include "core/homography.h"
#include "stages/ecc_refiner.h"
#include "stages/feature_matcher.h"
#include "stages/shared_content.h"
#include "test_support.h"

using namespace sd;

namespace {

struct Graf {
  cv::Mat img[4];
  cv::Matx33d H12, H13;
};

const Graf& graf() {
  static const Graf g = [] {
    Graf r;
    for (int k = 1; k <= 3; ++k) {
      const std::string p = test::dataPath("oxford-graf/img" + std::to_string(k) + ".ppm");
      r.img[k] = cv::imread(p, cv::IMREAD_COLOR);
      REQUIRE_MESSAGE(!r.img[k].empty(), "cannot read " << p);
    }
    r.H12 = loadHomographyText(test::dataPath("oxford-graf/H1to2p"));
    r.H13 = loadHomographyText(test::dataPath("oxford-graf/H1to3p"));
    return r;
  }();
  return g;
}

// The faster settings recommended for config/default.yaml (keep in step with tools/bench_matching.cpp).
FeatureMatcherOptions fastMatcher() {
  FeatureMatcherOptions o;
  o.detector = "gftt";
  o.max_corners = 500;
  o.working_scale = 0.5;
  o.blur_ksize = 3;
  o.describe_blurred = true;
  o.oriented = true;
  o.ratio = 0.9;
  o.fused_knn = true;
  o.ransac_threshold_px = 3.0;
  o.ransac_max_iters = 500;
  o.guided_radius_px = 4.0;
  o.guided_max_distance = 96;
  o.min_matches = 10;
  return o;
}
EccRefinerOptions fastEcc() {
  EccRefinerOptions o;
  o.working_scale = 0.5;
  o.pyramid_levels = 2;
  o.max_iterations = 10;
  o.epsilon = 1e-3;
  o.min_correlation = 0.3;
  o.max_corner_shift_px = 30.0;
  return o;
}

// The paper's settings with the two changes ORB needs on graf: oriented descriptors and guided matching.
FeatureMatcherOptions paperMatcherFixed() {
  FeatureMatcherOptions o;
  o.oriented = true;
  o.guided_radius_px = 4.0;
  return o;
}

cv::Mat grey(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  return g;
}

std::vector<cv::Point2f> corners(const cv::Mat& img, int n, const cv::Rect& roi) {
  cv::Mat mask = cv::Mat::zeros(img.size(), CV_8U);
  mask(roi).setTo(255);
  std::vector<cv::Point2f> pts;
  cv::goodFeaturesToTrack(grey(img), pts, n, 0.01, 8, mask);
  return pts;
}

/// H with each image corner of `size` moved by `px` pixels (alternating directions), composed after H.
cv::Matx33d perturbed(const cv::Matx33d& H, cv::Size size, double px) {
  const float w = size.width - 1.f, h = size.height - 1.f;
  const std::vector<cv::Point2f> src = {{0, 0}, {w, 0}, {w, h}, {0, h}};
  std::vector<cv::Point2f> dst;
  const float d = static_cast<float>(px);
  const cv::Point2f off[4] = {{d, -d}, {-d, d}, {d, d}, {-d, -d}};
  for (int i = 0; i < 4; ++i) {
    const cv::Point2d q = applyH(H, src[static_cast<size_t>(i)]);
    dst.emplace_back(static_cast<float>(q.x) + off[i].x, static_cast<float>(q.y) + off[i].y);
  }
  cv::Mat P = cv::getPerspectiveTransform(src, dst);
  return normalizeH(cv::Matx33d(P.ptr<double>()));
}

double meanPointError(const cv::Matx33d& A, const cv::Matx33d& B, const std::vector<cv::Point2f>& pts) {
  double s = 0;
  for (const auto& p : pts) {
    const cv::Point2d a = applyH(A, p), b = applyH(B, p);
    s += std::hypot(a.x - b.x, a.y - b.y);
  }
  return pts.empty() ? 1e9 : s / static_cast<double>(pts.size());
}

struct Alignment {
  MatchResult match;
  EccResult ecc;
  double feature_err = 1e9, ecc_err = 1e9;
};

Alignment align(const FeatureMatcherOptions& fo, const EccRefinerOptions& eo, const cv::Mat& db,
                const cv::Mat& live, const cv::Matx33d& H_true) {
  const FeatureMatcher fm(fo);
  const EccRefiner ecc(eo);
  Alignment a;
  a.match = fm.match(fm.extract(db), fm.extract(live));
  if (!a.match.ok) return a;
  a.feature_err = meanCornerError(a.match.H, H_true, db.size());
  a.ecc = ecc.refine(db, live, a.match.H, a.match.db_points);
  if (a.ecc.refined) a.ecc_err = meanCornerError(a.ecc.H, H_true, db.size());
  return a;
}

void checkAcceptance(const char* name, const FeatureMatcherOptions& fo, const EccRefinerOptions& eo,
                     double scale) {
  const Graf& g = graf();
  cv::Mat im[4];
  for (int k = 1; k <= 3; ++k) {
    im[k] = g.img[k];
    if (scale != 1.0) cv::resize(g.img[k], im[k], cv::Size(), scale, scale, cv::INTER_AREA);
  }
  const cv::Matx33d H12 = scale != 1.0 ? rescaleH(g.H12, scale, scale) : g.H12;
  const cv::Matx33d H13 = scale != 1.0 ? rescaleH(g.H13, scale, scale) : g.H13;
  for (int k : {2, 3}) {
    const Alignment a = align(fo, eo, im[1], im[k], k == 2 ? H12 : H13);
    INFO(std::string(name) << " " << im[1].cols << "x" << im[1].rows << " img1->img" << k << ": matches "
                           << a.match.matches << ", inliers " << a.match.inliers << ", feature error "
                           << a.feature_err << " px, ECC error " << a.ecc_err << " px (rho "
                           << a.ecc.correlation << ") " << a.match.reason << a.ecc.reason);
    REQUIRE(a.match.ok);
    REQUIRE(a.ecc.refined);
    CHECK(a.ecc_err < 2.0);
    CHECK(a.ecc_err <= a.feature_err);
    MESSAGE(std::string(name) << " " << im[1].cols << "x" << im[1].rows << " img1->img" << k << ": inliers "
                              << a.match.inliers << ", feature " << a.feature_err << " px, ECC " << a.ecc_err
                              << " px");
  }
}

}  // namespace

TEST_CASE("EccRefinerOptions: defaults are valid and each bad value names its key") {
  CHECK(EccRefinerOptions{}.check().empty());
  CHECK(fastEcc().check().empty());
  struct Bad {
    const char* key;
    void (*set)(EccRefinerOptions&);
  };
  const Bad bad[] = {
      {"max_iterations", [](EccRefinerOptions& o) { o.max_iterations = 0; }},
      {"epsilon", [](EccRefinerOptions& o) { o.epsilon = -1; }},
      {"window_px", [](EccRefinerOptions& o) { o.window_px = 40; }},
      {"window_px", [](EccRefinerOptions& o) { o.window_px = 1; }},
      {"gauss_filt_size", [](EccRefinerOptions& o) { o.gauss_filt_size = 4; }},
      {"gauss_filt_size", [](EccRefinerOptions& o) { o.gauss_filt_size = 0; }},
      {"working_scale", [](EccRefinerOptions& o) { o.working_scale = 1.5; }},
      {"working_scale", [](EccRefinerOptions& o) { o.working_scale = 0; }},
      {"pyramid_levels", [](EccRefinerOptions& o) { o.pyramid_levels = 0; }},
      {"pyramid_levels", [](EccRefinerOptions& o) { o.pyramid_levels = 9; }},
      {"max_corner_shift_px", [](EccRefinerOptions& o) { o.max_corner_shift_px = -1; }},
      {"min_correlation", [](EccRefinerOptions& o) { o.min_correlation = 1.5; }},
  };
  for (const auto& b : bad) {
    EccRefinerOptions o;
    b.set(o);
    const std::string err = o.check();
    INFO("key " << b.key << ": '" << err << "'");
    CHECK(err.find(std::string("'") + b.key + "'") != std::string::npos);
    CHECK_THROWS_AS(EccRefiner{o}, std::invalid_argument);
  }
}

TEST_CASE("EccRefiner::buildMask: window_px squares around the points, clipped at the border") {
  EccRefinerOptions o;
  o.window_px = 41;
  const EccRefiner ecc(o);
  const cv::Mat m = ecc.buildMask(cv::Size(200, 100), {{100.f, 50.f}});
  REQUIRE(m.type() == CV_8U);
  CHECK(m.size() == cv::Size(200, 100));
  CHECK(cv::countNonZero(m) == 41 * 41);
  CHECK(m.at<uchar>(50, 80) == 255);
  CHECK(m.at<uchar>(50, 79) == 0);
  CHECK(m.at<uchar>(30, 100) == 255);
  CHECK(m.at<uchar>(29, 100) == 0);
  // A corner point keeps only the part inside; overlapping windows count once; non-finite points are skipped.
  const cv::Mat c = ecc.buildMask(cv::Size(200, 100), {{0.f, 0.f}, {1.f, 1.f}, {NAN, 5.f}, {500.f, 500.f}});
  CHECK(cv::countNonZero(c) == 22 * 22);
  CHECK(ecc.buildMask(cv::Size(), {{1.f, 1.f}}).empty());
}

TEST_CASE("EccRefiner: bad inputs are not refined, keep the input H and say why") {
  const cv::Mat real = graf().img[1];
  const std::vector<cv::Point2f> pts = corners(real, 200, cv::Rect(50, 50, 700, 540));
  const cv::Matx33d H = perturbed(cv::Matx33d::eye(), real.size(), 2.0);
  const EccRefiner paper{EccRefinerOptions{}};
  auto expectNot = [&](const EccResult& r, const std::string& what, const cv::Matx33d& H_in) {
    INFO(what << ": reason '" << r.reason << "'");
    CHECK_FALSE(r.refined);
    CHECK_FALSE(r.reason.empty());
    if (isUsableH(H_in))
      CHECK(maxDeviationFromIdentity(r.H * H_in.inv()) < 1e-12);
    else
      CHECK(r.H == H_in);
  };
  expectNot(paper.refine(cv::Mat(), real, H, pts), "empty database image", H);
  expectNot(paper.refine(real, cv::Mat(), H, pts), "empty live image", H);
  expectNot(paper.refine(cv::Mat(1, 1, CV_8UC3, cv::Scalar::all(9)), cv::Mat(1, 1, CV_8UC3), H, {{0.f, 0.f}}),
            "1x1 images", H);
  const cv::Mat flat(real.size(), CV_8UC1, cv::Scalar(128));
  expectNot(paper.refine(flat, flat, H, pts), "flat grey images", H);
  expectNot(paper.refine(real, real, H, {}), "no points", H);
  expectNot(paper.refine(real, real, H, {{-100.f, -100.f}}), "points outside the image", H);
  expectNot(paper.refine(real, real, cv::Matx33d::zeros(), pts), "singular homography", cv::Matx33d::zeros());
  expectNot(paper.refine(cv::Mat(real.size(), CV_8UC2, cv::Scalar::all(3)), real, H, pts), "2-channel image",
            H);

  cv::Mat noise(real.size(), CV_8UC3);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  // ECC "converges" on noise at a correlation of a few hundredths (measured 0.03-0.05); with the paper's
  // min_correlation of 0 that warp would be taken, so the default configuration sets a floor of 0.3.
  EccRefinerOptions floor;
  floor.min_correlation = 0.3;
  for (const auto& [db, live, what] :
       {std::tuple<const cv::Mat*, const cv::Mat*, const char*>{&real, &noise, "noise live image"},
        std::tuple<const cv::Mat*, const cv::Mat*, const char*>{&noise, &real, "noise database image"}}) {
    const EccResult r = EccRefiner(floor).refine(*db, *live, H, pts);
    expectNot(r, what, H);
    CHECK(r.correlation < 0.3);
    const EccResult p = paper.refine(*db, *live, H, pts);
    MESSAGE(std::string(what) << ", paper settings: refined " << p.refined << ", correlation "
                              << p.correlation << " " << p.reason);
    CHECK((!p.refined || p.correlation < 0.3));
  }

  EccRefinerOptions off;
  off.enabled = false;
  expectNot(EccRefiner(off).refine(real, real, H, pts), "disabled", H);
}

TEST_CASE("EccRefiner: identical images keep the identity within 1e-6") {
  const cv::Mat img = graf().img[1];
  const std::vector<cv::Point2f> pts = corners(img, 300, cv::Rect(40, 40, 720, 560));
  for (const EccRefinerOptions& o : {EccRefinerOptions{}, fastEcc()}) {
    const EccResult r = EccRefiner(o).refine(img, img, cv::Matx33d::eye(), pts);
    INFO("working_scale " << o.working_scale << ": " << r.reason);
    REQUIRE(r.refined);
    CHECK(maxDeviationFromIdentity(r.H) < 1e-6);
    CHECK(r.correlation > 0.999);
  }
}

TEST_CASE("EccRefiner: recovers a known warp of a real image from a start 4 px off") {
  const Graf& g = graf();
  cv::Mat db;
  cv::resize(g.img[1], db, cv::Size(), 0.5, 0.5,
             cv::INTER_AREA);  // 400x320 keeps the paper's 50 iterations quick
  const cv::Matx33d H_true(0.95, 0.08, 12.0, -0.05, 1.02, 6.0, 1.5e-4, -0.8e-4, 1.0);
  cv::Mat live;
  cv::warpPerspective(db, live, cv::Mat(H_true), db.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const std::vector<cv::Point2f> pts = corners(db, 150, cv::Rect(30, 30, db.cols - 60, db.rows - 60));
  REQUIRE(pts.size() > 50);
  const cv::Matx33d start = perturbed(H_true, db.size(), 4.0);
  REQUIRE(meanCornerError(start, H_true, db.size()) > 3.0);
  EccRefinerOptions fine;  // paper settings; the pyramid ones below exercise the rescaling
  EccRefinerOptions pyramid = fastEcc();
  pyramid.working_scale = 1.0;
  pyramid.pyramid_levels = 3;
  pyramid.max_iterations = 30;
  pyramid.epsilon = 1e-6;
  EccRefinerOptions half = fastEcc();
  half.max_iterations = 30;
  half.epsilon = 1e-6;
  for (const EccRefinerOptions& o : {fine, pyramid, half}) {
    const EccResult r = EccRefiner(o).refine(db, live, start, pts);
    const double err = meanCornerError(r.H, H_true, db.size());
    INFO("working_scale " << o.working_scale << " levels " << o.pyramid_levels << ": corner error " << err
                          << " px, " << r.reason);
    REQUIRE(r.refined);
    CHECK(err < 0.5);
    MESSAGE("synthetic warp, working_scale " << o.working_scale << " levels " << o.pyramid_levels << ": "
                                             << err << " px");
  }
}

TEST_CASE("EccRefiner: the mask selects windows of the database image, not of the live image") {
  // The live image is the database image shifted right by ~150 px; only the live pixels that correspond to
  // the database windows are kept, everything else is noise. With the mask on the database image (the input
  // image of findTransformECC) ECC sees clean pixels only; the same windows laid on the live image would
  // cover noise.
  cv::Mat db;
  cv::resize(graf().img[1], db, cv::Size(), 0.5, 0.5, cv::INTER_AREA);  // 400x320
  const cv::Matx33d H_true(1.01, 0.02, 150.0, -0.01, 1.0, 8.0, 0.5e-4, 0.0, 1.0);
  const std::vector<cv::Point2f> pts = corners(db, 60, cv::Rect(30, 30, 60, db.rows - 60));  // x in [30, 90)
  REQUIRE(pts.size() >= 15);
  const EccRefiner ecc{EccRefinerOptions{}};
  const cv::Mat mask_db = ecc.buildMask(db.size(), pts);
  cv::Mat clean, keep;
  cv::warpPerspective(db, clean, cv::Mat(H_true), db.size());
  cv::warpPerspective(mask_db, keep, cv::Mat(H_true), db.size(), cv::INTER_NEAREST);
  cv::dilate(keep, keep, cv::Mat::ones(7, 7, CV_8U));
  cv::Mat live(db.size(), db.type());
  cv::RNG rng(3);
  rng.fill(live, cv::RNG::UNIFORM, 0, 256);
  clean.copyTo(live, keep);
  // The wrong frame's windows (database coordinates read on the live image) lie on noise only.
  cv::Mat overlap;
  cv::bitwise_and(mask_db, keep, overlap);
  REQUIRE(cv::countNonZero(overlap) == 0);

  const cv::Matx33d start = perturbed(H_true, db.size(), 2.0);
  const EccResult r = ecc.refine(db, live, start, pts);
  INFO("reason: " << r.reason);
  REQUIRE(r.refined);
  const double err = meanPointError(r.H, H_true, pts);
  CHECK(err < 0.3);
  CHECK(meanPointError(start, H_true, pts) > 1.0);

  // Control: the original code's call (database image as template, mask passed as the live image's mask)
  // sees only noise and cannot recover the warp, so the check above does depend on the mask's frame.
  double wrong_err = 1e9;
  try {
    cv::Mat W = cv::Mat(cv::Matx33f(start)).clone();
    cv::Mat db_f, live_f;
    grey(db).convertTo(db_f, CV_32F);
    grey(live).convertTo(live_f, CV_32F);
    cv::findTransformECC(db_f, live_f, W, cv::MOTION_HOMOGRAPHY, cv::TermCriteria(3, 50, 1e-10), mask_db, 5);
    cv::Matx33d Wd;
    for (int i = 0; i < 9; ++i) Wd.val[i] = W.at<float>(i / 3, i % 3);
    wrong_err = meanPointError(normalizeH(Wd), H_true, pts);
  } catch (const cv::Exception&) {
    // did not converge: as wrong as it gets
  }
  MESSAGE("mask on the database image: " << err << " px; mask read on the live image: " << wrong_err
                                         << " px");
  CHECK(wrong_err > 2.0);
}

TEST_CASE("EccRefiner: max_corner_shift_px and min_correlation reject a refinement") {
  cv::Mat db;
  cv::resize(graf().img[1], db, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  const cv::Matx33d H_true(1.0, 0.03, 5.0, -0.02, 1.0, 3.0, 0.0, 0.0, 1.0);
  cv::Mat live;
  cv::warpPerspective(db, live, cv::Mat(H_true), db.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  const std::vector<cv::Point2f> pts = corners(db, 150, cv::Rect(30, 30, db.cols - 60, db.rows - 60));
  const cv::Matx33d start = perturbed(H_true, db.size(), 5.0);

  EccRefinerOptions shift = fastEcc();
  shift.max_corner_shift_px = 1.0;
  const EccResult a = EccRefiner(shift).refine(db, live, start, pts);
  CHECK_FALSE(a.refined);
  CHECK(a.reason.find("max_corner_shift_px") != std::string::npos);
  CHECK(maxDeviationFromIdentity(a.H * start.inv()) < 1e-12);
  shift.max_corner_shift_px = 20.0;
  CHECK(EccRefiner(shift).refine(db, live, start, pts).refined);

  EccRefinerOptions corr = fastEcc();
  corr.min_correlation = 0.99999;
  const EccResult b = EccRefiner(corr).refine(db, live, start, pts);
  CHECK_FALSE(b.refined);
  CHECK(b.reason.find("min_correlation") != std::string::npos);
  CHECK(b.correlation > 0.9);
}

TEST_CASE("acceptance: the paper code's unoriented features cannot align graf") {
  // Measured: img1->img2 4-6 matches, img1->img3 fails, so the paper's settings alone do not reach 2 px.
  const Graf& g = graf();
  const FeatureMatcher fm{FeatureMatcherOptions{}};
  const Features f1 = fm.extract(g.img[1]);
  const MatchResult m2 = fm.match(f1, fm.extract(g.img[2]));
  const MatchResult m3 = fm.match(f1, fm.extract(g.img[3]));
  MESSAGE("paper features: img1->img2 " << m2.matches << " matches, img1->img3 " << m3.matches << " matches");
  CHECK(m2.matches < 20);
  CHECK(m3.matches < 20);
  CHECK_FALSE((m2.ok && meanCornerError(m2.H, g.H12, g.img[1].size()) < 2.0));
  CHECK_FALSE((m3.ok && meanCornerError(m3.H, g.H13, g.img[1].size()) < 2.0));
}

TEST_CASE(
    "acceptance: graf img1->img2 and img1->img3 within 2 px, paper settings with oriented, guided ORB") {
  checkAcceptance("paper+oriented+guided", paperMatcherFixed(), EccRefinerOptions{}, 1.0);
  // With the original code's 7x7 / 40 grid pass as well (config/paper.yaml).
  FeatureMatcherOptions grid = paperMatcherFixed();
  grid.grid_cells = 7;
  grid.grid_max_per_cell = 40;
  checkAcceptance("paper+oriented+guided+grid", grid, EccRefinerOptions{}, 1.0);
}

TEST_CASE("acceptance: graf img1->img2 and img1->img3 within 2 px, fast settings") {
  checkAcceptance("fast", fastMatcher(), fastEcc(), 1.0);
  checkAcceptance("fast", fastMatcher(), fastEcc(), 0.8);  // 640x512, the benchmark's size
}

TEST_CASE("SharedContentOptions: grid_step_px is checked") {
  SharedContentOptions o;
  CHECK(o.check().empty());
  o.grid_step_px = -1;
  CHECK(o.check().find("grid_step_px") != std::string::npos);
  CHECK_THROWS_AS(SharedContentFilter{o}, std::invalid_argument);
  // The grid's windows are kept by their NCC: without the test (min_ncc 0) the grid has no meaning.
  o.grid_step_px = 40;
  o.min_ncc = 0.0;
  CHECK(o.check().find("min_ncc") != std::string::npos);
  o.min_ncc = 0.9;
  CHECK(o.check().empty());
}

TEST_CASE("SharedContentFilter: grid windows cover the shared content beyond the inliers, not what differs") {
  // The live frame is graf img1 seen through H1to2p, with its lower right quarter replaced by noise; the
  // inlier points lie in the upper left part only.
  const cv::Mat db = graf().img[1];
  const cv::Matx33d H = graf().H12;
  cv::Mat live;
  cv::warpPerspective(db, live, cv::Mat(H), db.size(), cv::INTER_LINEAR);
  const cv::Rect changed(live.cols / 2, live.rows / 2, live.cols - live.cols / 2, live.rows - live.rows / 2);
  cv::randu(live(changed), cv::Scalar::all(0), cv::Scalar::all(255));
  const std::vector<cv::Point2f> inliers = corners(db, 40, cv::Rect(150, 150, 200, 150));
  REQUIRE(inliers.size() >= 20);

  SharedContentOptions o;
  o.min_ncc = 0.9;
  o.window_px = 41;
  const std::vector<cv::Point2f> only = SharedContentFilter(o).filter(db, live, H, inliers);
  CHECK(only.size() >= inliers.size() * 3 / 4);  // the inliers' own windows are shared

  o.grid_step_px = 40;
  const std::vector<cv::Point2f> all = SharedContentFilter(o).filter(db, live, H, inliers);
  REQUIRE(all.size() > only.size() + 50);
  // The inliers that pass come first, unchanged; then grid points.
  for (size_t i = 0; i < only.size(); ++i) CHECK(all[i] == only[i]);
  float max_x = 0, max_y = 0;
  int in_changed = 0;
  for (size_t i = only.size(); i < all.size(); ++i) {
    const cv::Point2f& p = all[i];
    CHECK(static_cast<int>(p.x) % 40 == 20);
    CHECK(static_cast<int>(p.y) % 40 == 20);
    max_x = std::max(max_x, p.x);
    max_y = std::max(max_y, p.y);
    // The window's centre lands in the live frame, and (with a window's margin) not in the noise.
    const cv::Point2d q = applyH(H, p);
    CHECK(q.x >= 0);
    CHECK(q.y >= 0);
    CHECK(q.x < live.cols);
    CHECK(q.y < live.rows);
    if (q.x > changed.x + 30 && q.y > changed.y + 30) ++in_changed;
  }
  CHECK(in_changed == 0);
  // The support reaches far beyond the inliers' box (x < 350, y < 300).
  CHECK(max_x > 600);
  CHECK(max_y > 450);

  // Flat images show no structure to align: no grid window joins (OpenCV's NCC of two flat windows is 1).
  const cv::Mat flat(db.size(), CV_8UC3, cv::Scalar::all(128));
  CHECK(SharedContentFilter(o).filter(flat, flat, cv::Matx33d::eye(), {{400.f, 300.f}}).size() <= 1);
}

TEST_CASE(
    "ECC with the shared grid on graf: features from one part of the image, the whole overlap refines") {
  // Real features, but only those of the left half of img1 kept, as when matches cluster where the views
  // agree best: ECC on their windows alone extrapolates to the rest of the image; with the grid windows it
  // weighs the whole overlap.
  const Graf& g = graf();
  const FeatureMatcher fm(fastMatcher());
  const EccRefiner ecc(fastEcc());
  const Features f1 = fm.extract(g.img[1]);
  for (int k : {2, 3}) {
    const cv::Matx33d& T = k == 2 ? g.H12 : g.H13;
    const MatchResult m = fm.match(f1, fm.extract(g.img[k]));
    REQUIRE(m.ok);
    std::vector<cv::Point2f> left;
    for (const auto& p : m.db_points)
      if (p.x < g.img[1].cols / 2) left.push_back(p);
    REQUIRE(left.size() >= 20);
    SharedContentOptions so;
    so.min_ncc = 0.9;
    const std::vector<cv::Point2f> pts_only = SharedContentFilter(so).filter(g.img[1], g.img[k], m.H, left);
    so.grid_step_px = 40;
    const std::vector<cv::Point2f> pts_grid = SharedContentFilter(so).filter(g.img[1], g.img[k], m.H, left);
    const EccResult a = ecc.refine(g.img[1], g.img[k], m.H, pts_only);
    const EccResult b = ecc.refine(g.img[1], g.img[k], m.H, pts_grid);
    const double ea = meanCornerError(a.H, T, g.img[1].size()), eb = meanCornerError(b.H, T, g.img[1].size());
    MESSAGE("graf img1->img" << k << ", left-half inliers: feature "
                             << meanCornerError(m.H, T, g.img[1].size()) << " px, ECC on their windows " << ea
                             << " px, with the grid " << eb << " px (" << pts_grid.size() << " windows)");
    REQUIRE(b.refined);
    CHECK(eb < 1.5);  // measured 0.51 (img2) and 0.67 px (img3)
    CHECK(eb < ea);   // measured 1.32 and 2.94 px on the left half's windows alone
  }
}
