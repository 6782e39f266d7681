#pragma once
// Finds the database view that best matches the live frame (paper, section "Feature-based Matching"):
// a grid of latitude/longitude cells around the pose guess, then a bracket search over heading and then
// pitch, every candidate scored by FeatureMatcher inliers. Candidates are scored in parallel
// (tbb::parallel_for) and a view that several requests resolve to (the same key) is scored once.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/geo_pose.h"
#include "io/view_source.h"
#include "stages/feature_matcher.h"
#include "stages/lane_detector.h"

namespace sd {

struct CandidateSearchOptions {
  int grid_size = 3;  ///< n x n cells around the guess (odd; paper: 3)
  /// > 0: spacing of the cells in metres north and east of the guess (a local tangent plane), so that cells
  /// are square and the same size at any latitude and the grid wraps across the antimeridian. 0: the
  /// original code's grid in raw degrees (grid_step_deg). Exactly one of the two is > 0.
  double grid_step_m = 10.0;
  /// > 0: spacing of the cells in degrees of latitude and longitude (original code: 0.0001, about 11 m
  /// north-south and 8 m east-west at 45 deg N; cells shrink east-west towards the poles)
  double grid_step_deg = 0.0;
  std::string angle_search = "bisection";  ///< "bisection" (paper: heading, then pitch) or "none"
  double heading_range_deg = 5.0;          ///< heading bracket is guess +- this (paper: 5; original code: 10)
  int heading_steps = 5;                   ///< bisection steps for heading (paper: 5)
  double pitch_range_deg = 5.0;            ///< pitch bracket is guess +- this (paper/original code: 5)
  int pitch_steps = 5;                     ///< bisection steps for pitch (paper: 5)
  int min_inliers = 4;  ///< the best candidate needs at least this many inliers, else "no match"
  /// Where no metric pose places the live camera against the chosen view (too few matches to the structure:
  /// night, rain, mixed weather), the views along_step_m, 2 along_step_m, ... up to along_steps steps ahead
  /// of and behind it along its heading are scored too (along()), and a better-matching one replaces it: the
  /// grid's cells are 8-11 m apart, and in mixed weather the chosen view was up to 7 m from the live camera.
  /// 0 = off (paper).
  int along_steps = 0;
  double along_step_m = 2.0;  ///< spacing of those views along the road, metres
  bool parallel = true;       ///< score the candidates of one round with tbb::parallel_for

  template <class V>
  void visit(V& v) {
    v("grid_size", grid_size);
    v("grid_step_m", grid_step_m);
    v("grid_step_deg", grid_step_deg);
    v("angle_search", angle_search);
    v("heading_range_deg", heading_range_deg);
    v("heading_steps", heading_steps);
    v("pitch_range_deg", pitch_range_deg);
    v("pitch_steps", pitch_steps);
    v("min_inliers", min_inliers);
    v("along_steps", along_steps);
    v("along_step_m", along_step_m);
    v("parallel", parallel);
  }
  std::string check() const;
};

/// A database view with its features, ready to be scored. Shared: caches and the prefetcher hold these.
struct PreparedView {
  View view;
  Features features;
  std::shared_ptr<const LaneDetection> lanes;  ///< lanes on the view, when computed ahead (else null)
};
using PreparedViewPtr = std::shared_ptr<const PreparedView>;

/// Gives prepared views for requests: directly from a ViewSource, or through a cache filled ahead of time.
class PreparedViewProvider {
 public:
  virtual ~PreparedViewProvider() = default;
  /// Identity of the view for req (empty: none). Thread-safe.
  virtual std::string key(const ViewRequest& req) const = 0;
  /// The prepared view, or null with *why set. Thread-safe, never throws.
  virtual PreparedViewPtr get(const ViewRequest& req, std::string* why) const = 0;
};

/// Fetches from a ViewSource and extracts features on every call.
class DirectViewProvider : public PreparedViewProvider {
 public:
  DirectViewProvider(const ViewSource& source, const FeatureMatcher& matcher)
      : source_(source), matcher_(matcher) {}
  std::string key(const ViewRequest& req) const override { return source_.viewKey(req); }
  PreparedViewPtr get(const ViewRequest& req, std::string* why) const override;

 private:
  const ViewSource& source_;
  const FeatureMatcher& matcher_;
};

/// One scored candidate, for logs and result files.
struct CandidateScore {
  std::string phase;    ///< "grid", "grid-robust" (the robust tier on the grid), "heading", "pitch", "along"
  ViewRequest request;  ///< what was asked
  std::string key;      ///< the view it resolved to (empty: none)
  int inliers = 0;      ///< score (0 when there was no view or no match)
  std::string reason;   ///< why the score is 0, when it is
};

struct SearchResult {
  bool ok = false;
  std::string reason;               ///< why no candidate matched
  PreparedViewPtr best;             ///< the chosen database view
  ViewRequest best_request;         ///< the request that produced it
  MatchResult match;                ///< its match against the live frame
  int requests = 0;                 ///< candidate requests made
  int views_scored = 0;             ///< distinct views fetched and matched
  std::vector<CandidateScore> log;  ///< every request in order
};

class CandidateSearch {
 public:
  /// Throws std::invalid_argument with check()'s message for invalid options.
  CandidateSearch(CandidateSearchOptions options, const FeatureMatcher& matcher);

  /// Searches around `guess` for the view best matching `live`. `shape` gives the fov and size of the views
  /// to ask for (the live camera's); its position and angles are ignored. Never throws.
  SearchResult search(const Features& live, const GeoPose& guess, const ViewRequest& shape,
                      const PreparedViewProvider& views) const;

  /// The grid requests a search around `guess` starts with (what a prefetcher should fetch ahead), row by
  /// row from south-west to north-east; longitudes wrapped into [-180, 180).
  std::vector<ViewRequest> gridRequests(const GeoPose& guess, const ViewRequest& shape) const;

  /// The views along the road from `best` (along_steps, along_step_m), scored against `live`: ok with the
  /// best of them when it has more inliers than best_inliers (and is another view). Never throws.
  SearchResult along(const Features& live, const PreparedView& best, int best_inliers,
                     const ViewRequest& shape, const PreparedViewProvider& views) const;

  const CandidateSearchOptions& options() const { return opt_; }

 private:
  std::vector<ViewRequest> alongRequests(const View& v0, const ViewRequest& shape) const;
  CandidateSearchOptions opt_;
  const FeatureMatcher& matcher_;
};

}  // namespace sd
