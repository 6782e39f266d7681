#pragma once
// Database views for scoring, through the prefetcher's cache: prepared ahead of time on the I/O thread
// (decoded, features extracted, lanes detected), or prepared on the spot on a miss and then cached.
#include <memory>
#include <string>

#include "stages/candidate_search.h"
#include "stages/lane_detector.h"
#include "stages/prefetcher.h"

namespace sd {

using ViewPrefetcher = Prefetcher<PreparedView>;

/// Features and lanes of a fetched view, with its cost in bytes for the cache.
ViewPrefetcher::Prepared prepareView(View&& view, const FeatureMatcher& matcher, const LaneDetector& lanes);

/// The lanes of a prepared view: computed ahead, or detected now.
std::shared_ptr<const LaneDetection> lanesOf(const PreparedView& view, const LaneDetector& detector);

class CachedViewProvider : public PreparedViewProvider {
 public:
  CachedViewProvider(ViewPrefetcher& prefetcher, const ViewSource& source, const FeatureMatcher& matcher,
                     const LaneDetector& lanes)
      : prefetcher_(prefetcher), source_(source), matcher_(matcher), lanes_(lanes) {}
  std::string key(const ViewRequest& req) const override { return source_.viewKey(req); }
  PreparedViewPtr get(const ViewRequest& req, std::string* why) const override;

 private:
  ViewPrefetcher& prefetcher_;
  const ViewSource& source_;
  const FeatureMatcher& matcher_;
  const LaneDetector& lanes_;
};

}  // namespace sd
