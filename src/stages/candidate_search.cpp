#include "stages/candidate_search.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <optional>
#include <stdexcept>

#include "core/geodesy.h"

namespace sd {

std::string CandidateSearchOptions::check() const {
  if (grid_size < 1 || grid_size % 2 == 0)
    return "grid_size must be a positive odd number, got " + std::to_string(grid_size);
  if (!(grid_step_m >= 0 && grid_step_m <= 1000)) return "grid_step_m must be in [0, 1000]";
  if (!(grid_step_deg >= 0 && grid_step_deg < 0.01)) return "grid_step_deg must be in [0, 0.01)";
  if ((grid_step_m > 0) == (grid_step_deg > 0))
    return "exactly one of grid_step_m (metres) and grid_step_deg (degrees) must be > 0, the other 0";
  if (angle_search != "bisection" && angle_search != "none")
    return "angle_search must be \"bisection\" or \"none\", got \"" + angle_search + "\"";
  if (!(heading_range_deg >= 0 && heading_range_deg <= 90)) return "heading_range_deg must be in [0, 90]";
  if (!(pitch_range_deg >= 0 && pitch_range_deg <= 45)) return "pitch_range_deg must be in [0, 45]";
  if (heading_steps < 0 || heading_steps > 20) return "heading_steps must be in [0, 20]";
  if (pitch_steps < 0 || pitch_steps > 20) return "pitch_steps must be in [0, 20]";
  if (min_inliers < 4) return "min_inliers must be >= 4 (a homography needs 4 points)";
  if (along_steps < 0 || along_steps > 10) return "along_steps must be in [0, 10]";
  if (!(along_step_m > 0 && along_step_m <= 100)) return "along_step_m must be in (0, 100]";
  return {};
}

PreparedViewPtr DirectViewProvider::get(const ViewRequest& req, std::string* why) const {
  ViewResult r = source_.fetch(req);
  if (!r.view) {
    if (why) *why = r.reason;
    return nullptr;
  }
  auto pv = std::make_shared<PreparedView>();
  pv->view = std::move(*r.view);
  pv->features = matcher_.extract(pv->view.image);
  return pv;
}

CandidateSearch::CandidateSearch(CandidateSearchOptions options, const FeatureMatcher& matcher)
    : opt_(std::move(options)), matcher_(matcher) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("search: " + err);
}

namespace {
// A longitude in [-180, 180), left bit for bit as it is when it already lies there.
double wrapLon(double lon_deg) { return lon_deg >= -180.0 && lon_deg < 180.0 ? lon_deg : wrap180(lon_deg); }
}  // namespace

std::vector<ViewRequest> CandidateSearch::gridRequests(const GeoPose& guess, const ViewRequest& shape) const {
  std::vector<ViewRequest> out;
  const int half = opt_.grid_size / 2;
  // Metres: offsets east and north in the plane tangent to the ellipsoid at the guess.
  std::optional<LocalEnu> enu;
  if (opt_.grid_step_m > 0) enu.emplace(guess.lat_deg, guess.lon_deg);
  for (int i = -half; i <= half; ++i)
    for (int j = -half; j <= half; ++j) {
      ViewRequest r = shape;
      if (enu) {
        const LatLon ll = enu->toGeo(Eigen::Vector3d(j * opt_.grid_step_m, i * opt_.grid_step_m, 0.0));
        r.lat_deg = ll.lat_deg;
        r.lon_deg = wrapLon(ll.lon_deg);
      } else {
        r.lat_deg = std::clamp(guess.lat_deg + i * opt_.grid_step_deg, -90.0, 90.0);
        r.lon_deg = wrapLon(guess.lon_deg + j * opt_.grid_step_deg);
      }
      r.heading_deg = wrap360(guess.heading_deg);
      r.pitch_deg = guess.pitch_deg;
      out.push_back(r);
    }
  return out;
}

namespace {

struct Scored {
  PreparedViewPtr view;
  MatchResult match;
  std::string reason;
  ViewRequest request;  ///< the first request that resolved to this view
};

// Scores a round of requests: distinct view keys are fetched and matched once, in parallel when asked.
class Scorer {
 public:
  Scorer(const FeatureMatcher& m, const Features& live, const PreparedViewProvider& views, bool parallel,
         SearchResult& out)
      : m_(m), live_(live), views_(views), parallel_(parallel), out_(out) {}

  // Returns the inlier score of each request.
  std::vector<int> score(const std::vector<ViewRequest>& reqs, const std::string& phase) {
    std::vector<std::string> keys(reqs.size());
    std::vector<std::string> todo;
    for (size_t i = 0; i < reqs.size(); ++i) {
      keys[i] = views_.key(reqs[i]);
      if (!keys[i].empty() && !cache_.count(keys[i]) &&
          std::find(todo.begin(), todo.end(), keys[i]) == todo.end())
        todo.push_back(keys[i]);
    }
    std::vector<size_t> first_req(todo.size());
    for (size_t t = 0; t < todo.size(); ++t)
      for (size_t i = 0; i < reqs.size(); ++i)
        if (keys[i] == todo[t]) {
          first_req[t] = i;
          break;
        }
    std::vector<Scored> results(todo.size());
    auto work = [&](size_t t) {
      Scored s;
      s.request = reqs[first_req[t]];
      s.view = views_.get(reqs[first_req[t]], &s.reason);
      if (s.view) {
        // The fast tier first; the robust tier only once no candidate passed it (upgradeAll).
        s.match = robust_ ? m_.match(s.view->features, live_) : m_.matchFastTier(s.view->features, live_);
        if (!s.match.ok) s.reason = s.match.reason;
      }
      results[t] = std::move(s);
    };
    if (parallel_ && todo.size() > 1) {
      tbb::parallel_for(size_t{0}, todo.size(), work);
    } else {
      for (size_t t = 0; t < todo.size(); ++t) work(t);
    }
    for (size_t t = 0; t < todo.size(); ++t) cache_[todo[t]] = std::move(results[t]);
    out_.views_scored += static_cast<int>(todo.size());

    std::vector<int> scores(reqs.size(), 0);
    for (size_t i = 0; i < reqs.size(); ++i) {
      CandidateScore c;
      c.phase = phase;
      c.request = reqs[i];
      c.key = keys[i];
      if (keys[i].empty()) {
        std::string why;
        views_.get(reqs[i], &why);  // cheap for sources that know there is nothing there
        c.reason = why.empty() ? "no view" : why;
      } else {
        const Scored& s = cache_.at(keys[i]);
        scores[i] = s.match.ok ? s.match.inliers : 0;
        c.reason = s.reason;
        if (s.match.ok && (scores[i] > best_score_ || !best_)) {
          best_score_ = scores[i];
          best_ = &s;
          best_req_ = reqs[i];
        }
      }
      c.inliers = scores[i];
      out_.log.push_back(c);
    }
    out_.requests += static_cast<int>(reqs.size());
    return scores;
  }

  // The robust tier on every view scored so far whose fast-tier match has too few inliers, in parallel; later
  // rounds use both tiers. Logged as `phase`.
  void upgradeAll(const std::string& phase) {
    robust_ = true;
    std::vector<std::string> todo;
    for (const auto& [k, sc] : cache_)
      if (sc.view && m_.wantsRobust(sc.match)) todo.push_back(k);
    std::vector<MatchResult> res(todo.size());
    auto work = [&](size_t t) {
      const Scored& sc = cache_.at(todo[t]);
      res[t] = m_.upgrade(sc.view->features, live_, sc.match);
    };
    if (parallel_ && todo.size() > 1) {
      tbb::parallel_for(size_t{0}, todo.size(), work);
    } else {
      for (size_t t = 0; t < todo.size(); ++t) work(t);
    }
    for (size_t t = 0; t < todo.size(); ++t) {
      Scored& sc = cache_.at(todo[t]);
      sc.match = std::move(res[t]);
      sc.reason = sc.match.ok ? "" : sc.match.reason;
      CandidateScore c;
      c.phase = phase;
      c.request = sc.request;
      c.key = todo[t];
      c.inliers = sc.match.ok ? sc.match.inliers : 0;
      c.reason = sc.reason;
      out_.log.push_back(c);
      if (sc.match.ok && (c.inliers > best_score_ || !best_)) {
        best_score_ = c.inliers;
        best_ = &sc;
        best_req_ = sc.request;
      }
    }
  }

  const Scored* best() const { return best_; }
  const ViewRequest& bestRequest() const { return best_req_; }
  int bestScore() const { return best_score_; }

 private:
  const FeatureMatcher& m_;
  const Features& live_;
  const PreparedViewProvider& views_;
  bool parallel_;
  SearchResult& out_;
  std::map<std::string, Scored> cache_;
  const Scored* best_ = nullptr;
  ViewRequest best_req_;
  int best_score_ = -1;
  bool robust_ = false;  ///< score with both tiers (after upgradeAll)
};

// The paper's bracket ("binary") search over one angle, done in the right order: score both ends, then each
// step scores the midpoint of the current bracket and moves the worse end onto it. The best angle ever scored
// wins, so a score that is not unimodal cannot lose a good candidate already seen.
void bracketSearch(Scorer& scorer, ViewRequest base, double ViewRequest::*angle, double range, int steps,
                   const std::string& phase) {
  if (steps <= 0 || range <= 0) return;
  const double centre = base.*angle;
  ViewRequest lo = base, hi = base;
  lo.*angle = centre - range;
  hi.*angle = centre + range;
  auto ends = scorer.score({lo, hi}, phase);
  int s_lo = ends[0], s_hi = ends[1];
  for (int k = 0; k < steps; ++k) {
    ViewRequest mid = base;
    mid.*angle = 0.5 * (lo.*angle + hi.*angle);
    const int s_mid = scorer.score({mid}, phase)[0];
    if (s_lo < s_hi) {
      lo = mid;
      s_lo = s_mid;
    } else {
      hi = mid;
      s_hi = s_mid;
    }
  }
}

bool finitePose(const GeoPose& g) {
  return std::isfinite(g.lat_deg) && std::isfinite(g.lon_deg) && std::isfinite(g.heading_deg) &&
         std::isfinite(g.pitch_deg) && std::abs(g.lat_deg) <= 90 && std::abs(g.lon_deg) <= 180;
}

}  // namespace

SearchResult CandidateSearch::search(const Features& live, const GeoPose& guess, const ViewRequest& shape,
                                     const PreparedViewProvider& views) const {
  SearchResult out;
  if (!finitePose(guess)) {
    out.reason = "pose guess is not a finite latitude/longitude/heading/pitch";
    return out;
  }
  if (static_cast<int>(live.points.size()) < 4) {
    out.reason = "live frame has " + std::to_string(live.points.size()) + " features, need 4";
    return out;
  }
  Scorer scorer(matcher_, live, views, opt_.parallel, out);
  scorer.score(gridRequests(guess, shape), "grid");
  // No candidate passed the fast tier: the robust tier (when on) on the grid's views. A search whose right
  // view passes the fast tier never pays for it, however many wrong candidates fail.
  if (!scorer.best() || matcher_.wantsRobust(scorer.best()->match)) scorer.upgradeAll("grid-robust");
  if (!scorer.best()) {
    out.reason = "no candidate matched in the grid around " + guess.str();
    for (const auto& c : out.log)
      if (!c.reason.empty()) {
        out.reason += ": " + c.reason;
        break;
      }
    return out;
  }
  if (opt_.angle_search == "bisection") {
    bracketSearch(scorer, scorer.bestRequest(), &ViewRequest::heading_deg, opt_.heading_range_deg,
                  opt_.heading_steps, "heading");
    bracketSearch(scorer, scorer.bestRequest(), &ViewRequest::pitch_deg, opt_.pitch_range_deg,
                  opt_.pitch_steps, "pitch");
  }
  const auto* best = scorer.best();
  if (best->match.inliers < opt_.min_inliers) {
    out.reason = "best candidate has " + std::to_string(best->match.inliers) + " inliers, need " +
                 std::to_string(opt_.min_inliers);
    return out;
  }
  out.ok = true;
  out.best = best->view;
  out.best_request = scorer.bestRequest();
  out.best_request.heading_deg = wrap360(out.best_request.heading_deg);
  out.match = best->match;
  return out;
}

std::vector<ViewRequest> CandidateSearch::alongRequests(const View& v0, const ViewRequest& shape) const {
  std::vector<ViewRequest> reqs;
  if (!(std::isfinite(v0.pose.lat_deg) && std::isfinite(v0.pose.lon_deg) &&
        std::isfinite(v0.pose.heading_deg)))
    return reqs;
  const LocalEnu enu(v0.pose.lat_deg, v0.pose.lon_deg);
  const double hd = v0.pose.heading_deg * 3.14159265358979323846 / 180.0;
  for (int k = 1; k <= opt_.along_steps; ++k)
    for (int sign : {1, -1}) {
      const double along = sign * k * opt_.along_step_m;
      const LatLon ll = enu.toGeo(Eigen::Vector3d(along * std::sin(hd), along * std::cos(hd), 0.0));
      ViewRequest r = shape;
      r.lat_deg = ll.lat_deg;
      r.lon_deg = wrapLon(ll.lon_deg);
      r.heading_deg = wrap360(v0.pose.heading_deg);
      r.pitch_deg = v0.pose.pitch_deg;
      reqs.push_back(r);
    }
  return reqs;
}

SearchResult CandidateSearch::along(const Features& live, const PreparedView& best, int best_inliers,
                                    const ViewRequest& shape, const PreparedViewProvider& views) const {
  SearchResult out;
  out.reason = "no view along the road matches better than " + std::to_string(best_inliers) + " inliers";
  if (opt_.along_steps <= 0) return out;
  // Requests that resolve to `best` itself (views stored far apart) are not matched again.
  std::vector<ViewRequest> reqs;
  for (const ViewRequest& r : alongRequests(best.view, shape))
    if (views.key(r) != best.view.key) reqs.push_back(r);
  if (reqs.empty()) return out;
  Scorer scorer(matcher_, live, views, opt_.parallel, out);
  scorer.score(reqs, "along");
  const auto* b = scorer.best();
  if (!b || !b->view || b->view->view.key == best.view.key || b->match.inliers <= best_inliers) return out;
  out.ok = true;
  out.reason.clear();
  out.best = b->view;
  out.best_request = scorer.bestRequest();
  out.match = b->match;
  return out;
}

}  // namespace sd
