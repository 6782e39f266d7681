// CandidateSearch (src/stages/candidate_search.*) on its own, against a provider whose scores are known: the
// grid laid out in metres (square cells of the same size at any latitude, across the antimeridian), the
// bracket searches' order (both ends, then midpoints, heading first, pitch from the best heading), each view
// fetched and scored once however many requests resolve to it, and the same result in parallel and serially.
//
// The provider hands out views whose features are the first N of the live frame's (random points with random
// ORB descriptors), so the real FeatureMatcher finds exactly N inliers: N is the score, chosen by the test
// from the distance of the requested pose to a "true" pose, independently of the search's own code.
#include <doctest/doctest.h>

#include <cmath>
#include <map>
#include <mutex>
#include <opencv2/core.hpp>
#include <set>

#include "core/geodesy.h"
#include "stages/candidate_search.h"

using namespace sd;

namespace {

constexpr int kLivePoints = 900;

Features randomLiveFeatures(std::uint64_t seed) {
  cv::RNG rng(seed);
  Features f;
  f.image_size = cv::Size(640, 480);
  f.descriptors.create(kLivePoints, 32, CV_8U);
  rng.fill(f.descriptors, cv::RNG::UNIFORM, 0, 256);
  for (int i = 0; i < kLivePoints; ++i)
    f.points.emplace_back(static_cast<float>(rng.uniform(5.0, 635.0)),
                          static_cast<float>(rng.uniform(5.0, 475.0)));
  return f;
}

// The first n of `live`'s features, as a database view's.
Features firstOf(const Features& live, int n) {
  Features f;
  f.image_size = live.image_size;
  f.points.assign(live.points.begin(), live.points.begin() + n);
  f.descriptors = live.descriptors.rowRange(0, n).clone();
  return f;
}

struct Truth {
  double lat_deg, lon_deg, heading_deg, pitch_deg;
};

// Inliers a view at (lat, lon, heading, pitch) gets: the closer to the truth, the more. Position counts 30
// per metre, heading and pitch 60 per degree: every bracket step below changes the score.
int scoreOf(const Truth& t, double lat, double lon, double heading, double pitch) {
  const double d_m = distanceM(lat, lon, t.lat_deg, t.lon_deg);
  const double d_h = std::abs(angleDiffDeg(heading, t.heading_deg));
  const double d_p = std::abs(pitch - t.pitch_deg);
  const int n = static_cast<int>(std::lround(kLivePoints - 50 - 30 * d_m - 60 * d_h - 60 * d_p));
  return std::max(n, 0);
}

// Views on a lattice of stored positions `lattice_m` apart (east/north of an origin; 0 = exactly where asked)
// and headings/pitches rounded to `angle_quantum_deg`: requests that round to the same stored view share its
// key. Counts the fetches of every key.
class KnownScoreProvider : public PreparedViewProvider {
 public:
  KnownScoreProvider(const Features& live, Truth truth, double lattice_m, double angle_quantum_deg)
      : live_(live),
        truth_(truth),
        enu_(truth.lat_deg, truth.lon_deg),
        lattice_m_(lattice_m),
        quantum_(angle_quantum_deg) {}

  struct Snapped {
    double lat, lon, heading, pitch;
  };
  Snapped snap(const ViewRequest& r) const {
    Snapped s{r.lat_deg, r.lon_deg, wrap360(r.heading_deg), r.pitch_deg};
    if (lattice_m_ > 0) {
      const Eigen::Vector3d e = enu_.toEnu(r.lat_deg, r.lon_deg);
      const LatLon ll = enu_.toGeo(Eigen::Vector3d(std::round(e.x() / lattice_m_) * lattice_m_,
                                                   std::round(e.y() / lattice_m_) * lattice_m_, 0.0));
      s.lat = ll.lat_deg;
      s.lon = ll.lon_deg;
    }
    s.heading = wrap360(std::round(s.heading / quantum_) * quantum_);
    s.pitch = std::round(s.pitch / quantum_) * quantum_;
    return s;
  }
  std::string key(const ViewRequest& r) const override {
    const Snapped s = snap(r);
    char buf[160];
    std::snprintf(buf, sizeof buf, "%.9f,%.9f,%.6f,%.6f", s.lat, s.lon, s.heading, s.pitch);
    return buf;
  }
  PreparedViewPtr get(const ViewRequest& r, std::string* /*why*/) const override {
    const Snapped s = snap(r);
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++fetches_[key(r)];
    }
    auto pv = std::make_shared<PreparedView>();
    pv->view.key = key(r);
    pv->view.pose.lat_deg = s.lat;
    pv->view.pose.lon_deg = s.lon;
    pv->view.pose.heading_deg = s.heading;
    pv->view.pose.pitch_deg = s.pitch;
    pv->features = firstOf(live_, scoreOf(truth_, s.lat, s.lon, s.heading, s.pitch));
    return pv;
  }
  std::map<std::string, int> fetches() const {
    std::lock_guard<std::mutex> lock(mu_);
    return fetches_;
  }
  int expectedScore(const ViewRequest& r) const {
    const Snapped s = snap(r);
    return scoreOf(truth_, s.lat, s.lon, s.heading, s.pitch);
  }

 private:
  const Features& live_;
  Truth truth_;
  LocalEnu enu_;
  double lattice_m_;
  double quantum_;
  mutable std::mutex mu_;
  mutable std::map<std::string, int> fetches_;
};

GeoPose poseAt(double lat, double lon, double heading = 0, double pitch = 0) {
  GeoPose g;
  g.lat_deg = lat;
  g.lon_deg = lon;
  g.heading_deg = heading;
  g.pitch_deg = pitch;
  return g;
}

CandidateSearchOptions metresGrid(double step_m) {
  CandidateSearchOptions o;
  o.grid_step_m = step_m;
  o.grid_step_deg = 0;
  return o;
}

// The 3x3 grid's requests by row (south to north) and column (west to east).
const ViewRequest& cell(const std::vector<ViewRequest>& g, int row, int col) {
  return g.at(static_cast<std::size_t>(row * 3 + col));
}

}  // namespace

TEST_CASE("candidate search: the grid is square cells of grid_step_m metres at any latitude") {
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  const CandidateSearch search(metresGrid(10.0), matcher);
  for (const double lat : {0.0, 44.9745, 60.0, -60.0, 80.0}) {
    CAPTURE(lat);
    const auto g = search.gridRequests(poseAt(lat, 12.5, 33), ViewRequest{});
    REQUIRE(g.size() == 9);
    CHECK(cell(g, 1, 1).lat_deg == doctest::Approx(lat).epsilon(1e-12));
    CHECK(cell(g, 1, 1).lon_deg == doctest::Approx(12.5).epsilon(1e-12));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        CAPTURE(r);
        CAPTURE(c);
        const ViewRequest& q = cell(g, r, c);
        CHECK(q.heading_deg == doctest::Approx(33.0));
        // Distance from the centre: 10 m along a row or column, 10 sqrt(2) m on a diagonal, to a centimetre.
        const double want = 10.0 * std::hypot(r - 1, c - 1);
        CHECK(std::abs(distanceM(lat, 12.5, q.lat_deg, q.lon_deg) - want) < 0.01);
        if (c < 2) {  // the east neighbour: 10 m due east
          const ViewRequest& e = cell(g, r, c + 1);
          CHECK(distanceM(q.lat_deg, q.lon_deg, e.lat_deg, e.lon_deg) == doctest::Approx(10.0).epsilon(1e-3));
          CHECK(std::abs(angleDiffDeg(bearingDeg(q.lat_deg, q.lon_deg, e.lat_deg, e.lon_deg), 90.0)) < 0.01);
        }
        if (r < 2) {  // the north neighbour: 10 m due north
          const ViewRequest& n = cell(g, r + 1, c);
          CHECK(distanceM(q.lat_deg, q.lon_deg, n.lat_deg, n.lon_deg) == doctest::Approx(10.0).epsilon(1e-3));
          CHECK(std::abs(angleDiffDeg(bearingDeg(q.lat_deg, q.lon_deg, n.lat_deg, n.lon_deg), 0.0)) < 0.01);
        }
      }
  }
}

TEST_CASE("candidate search: the paper's grid in degrees is kept as it was (config/paper.yaml)") {
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  CandidateSearchOptions o;
  o.grid_step_m = 0;
  o.grid_step_deg = 0.0001;
  const CandidateSearch search(o, matcher);
  const auto g = search.gridRequests(poseAt(44.9745, -93.2705, 218.36), ViewRequest{});
  REQUIRE(g.size() == 9);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      CHECK(cell(g, r, c).lat_deg == 44.9745 + (r - 1) * 0.0001);
      CHECK(cell(g, r, c).lon_deg == -93.2705 + (c - 1) * 0.0001);
    }
  // Both units at once, or neither, is refused naming the keys.
  o.grid_step_m = 10;
  CHECK(o.check().find("grid_step_m") != std::string::npos);
  o.grid_step_m = 0;
  o.grid_step_deg = 0;
  CHECK(o.check().find("grid_step_deg") != std::string::npos);
}

TEST_CASE("candidate search: the grid wraps across the antimeridian") {
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  for (const double lon : {179.99995, -179.99995}) {
    CAPTURE(lon);
    for (const bool metres : {true, false}) {
      CAPTURE(metres);
      CandidateSearchOptions o = metresGrid(10.0);
      if (!metres) {
        o.grid_step_m = 0;
        o.grid_step_deg = 0.0001;
      }
      const CandidateSearch search(o, matcher);
      const auto g = search.gridRequests(poseAt(10.0, lon, 90), ViewRequest{});
      REQUIRE(g.size() == 9);
      const double step = metres ? 10.0 : distanceM(10.0, 0.0, 10.0, 0.0001);
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) {
          const ViewRequest& q = cell(g, r, c);
          CHECK(q.lon_deg >= -180.0);
          CHECK(q.lon_deg < 180.0);
        }
        // West to east along each row: one step each, across the line.
        for (int c = 0; c < 2; ++c) {
          const ViewRequest& a = cell(g, r, c);
          const ViewRequest& b = cell(g, r, c + 1);
          CHECK(distanceM(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg) == doctest::Approx(step).epsilon(1e-3));
          CHECK(std::abs(angleDiffDeg(bearingDeg(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg), 90.0)) < 0.01);
        }
      }
      // The cells east of 179.99995 lie at negative longitudes, those west of -179.99995 at positive ones.
      if (lon > 0)
        CHECK(cell(g, 1, 2).lon_deg < -179.9);
      else
        CHECK(cell(g, 1, 0).lon_deg > 179.9);
    }
  }
}

TEST_CASE(
    "candidate search: the provider's views score what the test chose (the premise of the cases below)") {
  const Features live = randomLiveFeatures(7);
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  for (const int n : {850, 700, 401, 40}) {
    const MatchResult m = matcher.matchFastTier(firstOf(live, n), live);
    REQUIRE(m.ok);
    CHECK(m.inliers == n);
  }
}

TEST_CASE(
    "candidate search: grid, then heading bracket from the best cell, then pitch bracket from the best "
    "heading, each bracket scores both ends, then the midpoint, moving the worse end") {
  const Features live = randomLiveFeatures(11);
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  const GeoPose guess = poseAt(60.0, 24.9, 100.0, 2.0);
  // The truth: 10 m north of the guess (the north grid cell), heading +2 deg and pitch -1 deg from the guess.
  const LatLon north = destination(guess.lat_deg, guess.lon_deg, 0.0, 10.0);
  const Truth truth{north.lat_deg, north.lon_deg, 102.0, 1.0};
  KnownScoreProvider views(live, truth, 0.0, 1.0 / 64);
  CandidateSearchOptions o = metresGrid(10.0);
  o.angle_search = "bisection";
  o.heading_range_deg = 5;
  o.heading_steps = 5;
  o.pitch_range_deg = 5;
  o.pitch_steps = 5;
  const CandidateSearch search(o, matcher);
  const SearchResult r = search.search(live, guess, ViewRequest{}, views);
  REQUIRE(r.ok);
  REQUIRE(r.log.size() == 9 + 7 + 7);
  for (std::size_t i = 0; i < r.log.size(); ++i) {
    CAPTURE(i);
    CHECK(r.log[i].phase == (i < 9 ? "grid" : i < 16 ? "heading" : "pitch"));
    CHECK(r.log[i].inliers == views.expectedScore(r.log[i].request));
  }
  // Worked by hand from the paper's rule (score guess -+ 5, then 5 midpoints, the worse end moves), with the
  // score falling with the distance to the truth:
  //   heading (truth +2):  -5 +5 | 0 (lo) 2.5 (hi) 1.25 (lo) 1.875 (lo) 2.1875   -> best +1.875
  //   pitch   (truth -1):  -5 +5 | 0 (hi) -2.5 (lo) -1.25 (lo) -0.625 (hi) -0.9375 -> best -0.9375
  const std::vector<double> heading_offsets = {-5, 5, 0, 2.5, 1.25, 1.875, 2.1875};
  const std::vector<double> pitch_offsets = {-5, 5, 0, -2.5, -1.25, -0.625, -0.9375};
  for (std::size_t k = 0; k < 7; ++k) {
    CAPTURE(k);
    const ViewRequest& h = r.log[9 + k].request;
    CHECK(h.heading_deg == doctest::Approx(guess.heading_deg + heading_offsets[k]));
    CHECK(h.pitch_deg == doctest::Approx(guess.pitch_deg));
    CHECK(h.lat_deg == doctest::Approx(north.lat_deg).epsilon(1e-10));  // from the best grid cell
    CHECK(h.lon_deg == doctest::Approx(north.lon_deg).epsilon(1e-10));
    const ViewRequest& p = r.log[16 + k].request;
    CHECK(p.heading_deg == doctest::Approx(guess.heading_deg + 1.875));  // from the best heading
    CHECK(p.pitch_deg == doctest::Approx(guess.pitch_deg + pitch_offsets[k]));
    CHECK(p.lat_deg == doctest::Approx(north.lat_deg).epsilon(1e-10));
  }
  // The best ever scored wins.
  CHECK(r.best_request.heading_deg == doctest::Approx(101.875));
  CHECK(r.best_request.pitch_deg == doctest::Approx(1.0625));
  int best_logged = 0;
  for (const auto& c : r.log) best_logged = std::max(best_logged, c.inliers);
  CHECK(r.match.inliers == best_logged);
}

TEST_CASE("candidate search: a view that several requests resolve to is fetched and scored once") {
  const Features live = randomLiveFeatures(13);
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  const Truth truth{44.9745, -93.2705, 219.5, 0.4};
  const LatLon east = destination(truth.lat_deg, truth.lon_deg, 90.0, 5.0);
  const GeoPose guess = poseAt(east.lat_deg, east.lon_deg, 218.36, 0.0);
  // Stored views every 12 m from the truth and every degree: with the guess 5 m east of a stored view, the
  // grid's columns at -5, +5 and +15 m resolve to the views at 0, 0 and +12 m (9 requests, 6 views), and
  // bracket midpoints less than a degree apart to the same view as an earlier request.
  CandidateSearchOptions o = metresGrid(10.0);
  o.angle_search = "bisection";
  for (const bool parallel : {true, false}) {
    CAPTURE(parallel);
    o.parallel = parallel;
    KnownScoreProvider fresh(live, truth, 12.0, 1.0);
    const SearchResult r = CandidateSearch(o, matcher).search(live, guess, ViewRequest{}, fresh);
    REQUIRE(r.ok);
    std::set<std::string> keys;
    for (const auto& c : r.log) {
      keys.insert(c.key);
      CHECK(c.inliers == fresh.expectedScore(c.request));
    }
    CHECK(r.requests == static_cast<int>(r.log.size()));
    CHECK(r.requests > static_cast<int>(keys.size()));  // the premise: requests do share views
    std::set<std::string> grid_keys;
    for (std::size_t i = 0; i < 9; ++i) grid_keys.insert(r.log.at(i).key);
    CHECK(grid_keys.size() == 6);  // ... within the grid round too
    CHECK(r.views_scored == static_cast<int>(keys.size()));
    const auto fetches = fresh.fetches();
    CHECK(fetches.size() == keys.size());
    for (const auto& [k, n] : fetches) {
      CAPTURE(k);
      CHECK(n == 1);
    }
  }
}

TEST_CASE("candidate search: parallel and serial scoring give the same search") {
  const Features live = randomLiveFeatures(17);
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  const GeoPose guess = poseAt(-33.86, 151.2, 359.0, -1.0);
  // The truth across north (heading 1 deg, guess 359 deg) and off the grid's cells.
  const LatLon off = destination(guess.lat_deg, guess.lon_deg, 60.0, 7.0);
  const Truth truth{off.lat_deg, off.lon_deg, 1.0, 0.0};
  CandidateSearchOptions o = metresGrid(5.0);
  o.grid_size = 5;
  o.angle_search = "bisection";
  SearchResult results[2];
  for (const bool parallel : {true, false}) {
    o.parallel = parallel;
    KnownScoreProvider views(live, truth, 0.0, 1.0 / 64);
    results[parallel ? 0 : 1] = CandidateSearch(o, matcher).search(live, guess, ViewRequest{}, views);
  }
  const SearchResult &p = results[0], &s = results[1];
  REQUIRE(p.ok);
  REQUIRE(s.ok);
  CHECK(p.best->view.key == s.best->view.key);
  CHECK(p.match.inliers == s.match.inliers);
  CHECK(p.requests == s.requests);
  CHECK(p.views_scored == s.views_scored);
  REQUIRE(p.log.size() == s.log.size());
  for (std::size_t i = 0; i < p.log.size(); ++i) {
    CAPTURE(i);
    CHECK(p.log[i].phase == s.log[i].phase);
    CHECK(p.log[i].key == s.log[i].key);
    CHECK(p.log[i].inliers == s.log[i].inliers);
  }
  // And the search found the best grid cell (the one nearest the truth) with the heading across north.
  CHECK(std::abs(angleDiffDeg(p.best_request.heading_deg, 1.0)) < 0.5);
}

TEST_CASE("candidate search: along() scores the views ahead of and behind a view along the road") {
  const Features live = randomLiveFeatures(19);
  const FeatureMatcher matcher{FeatureMatcherOptions{}};
  // Views stored every 2 m. The truth lies 14 m from the guess along the heading: the grid's cell at 10 m is
  // the best cell, and only the view 4 m further along the road is where the live camera is.
  for (const double heading : {0.0, 90.0}) {
    CAPTURE(heading);
    const GeoPose guess = poseAt(44.9745, -93.2705, heading);
    const LatLon at = destination(guess.lat_deg, guess.lon_deg, heading, 14.0);
    const Truth truth{at.lat_deg, at.lon_deg, heading, 0.0};
    CandidateSearchOptions o = metresGrid(10.0);
    o.angle_search = "none";
    o.along_steps = 2;
    o.along_step_m = 2.0;
    KnownScoreProvider views(live, truth, 2.0, 1.0);
    const CandidateSearch search(o, matcher);
    const SearchResult grid = search.search(live, guess, ViewRequest{}, views);
    REQUIRE(grid.ok);
    CHECK(grid.log.size() == 9);  // search() itself is the paper's: the grid only
    const double grid_m =
        distanceM(grid.best->view.pose.lat_deg, grid.best->view.pose.lon_deg, truth.lat_deg, truth.lon_deg);
    CHECK(grid_m == doctest::Approx(4.0).epsilon(0.01));
    const SearchResult on = search.along(live, *grid.best, grid.match.inliers, ViewRequest{}, views);
    REQUIRE(on.ok);
    REQUIRE(on.log.size() == 4);
    // +2, -2, +4, -4 m from the view along its heading, each scored as the test's provider says.
    const double along[4] = {2, -2, 4, -4};
    for (std::size_t k = 0; k < 4; ++k) {
      CAPTURE(k);
      const CandidateScore& c = on.log[k];
      CHECK(c.phase == "along");
      CHECK(c.inliers == views.expectedScore(c.request));
      const double from_guess = distanceM(guess.lat_deg, guess.lon_deg, c.request.lat_deg, c.request.lon_deg);
      CHECK(from_guess == doctest::Approx(10.0 + along[k]).epsilon(0.001));
    }
    CHECK(distanceM(on.best->view.pose.lat_deg, on.best->view.pose.lon_deg, truth.lat_deg, truth.lon_deg) <
          0.01);
    CHECK(on.match.inliers > grid.match.inliers);
    // From the view at the truth, none along the road is better: not ok, nothing replaced.
    const SearchResult again = search.along(live, *on.best, on.match.inliers, ViewRequest{}, views);
    CHECK_FALSE(again.ok);
    // Views stored 12 m apart: every request along the road resolves to the view itself, nothing is scored.
    KnownScoreProvider sparse(live, truth, 12.0, 1.0);
    const SearchResult s12 = search.search(live, guess, ViewRequest{}, sparse);
    REQUIRE(s12.ok);
    const SearchResult none = search.along(live, *s12.best, s12.match.inliers, ViewRequest{}, sparse);
    CHECK_FALSE(none.ok);
    CHECK(none.log.empty());
    // Off (the paper): nothing scored.
    o.along_steps = 0;
    const SearchResult off =
        CandidateSearch(o, matcher).along(live, *grid.best, grid.match.inliers, ViewRequest{}, views);
    CHECK_FALSE(off.ok);
    CHECK(off.log.empty());
  }
  CandidateSearchOptions bad;
  bad.along_steps = -1;
  CHECK(bad.check().find("along_steps") != std::string::npos);
  bad.along_steps = 1;
  bad.along_step_m = 0;
  CHECK(bad.check().find("along_step_m") != std::string::npos);
}
