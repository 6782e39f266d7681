#pragma once
// Database views for scoring, through the prefetcher's cache: prepared ahead of time on the I/O thread
// (decoded, features extracted, lanes detected), or prepared on the spot on a miss and then cached.
//
// A view from an imagery store (a DerivedDataStore, io/store_view_source.h) has its features (keypoints and
// descriptors) and its lane detection (masks, polylines, markings) kept in the store under the view's key and
// the parameters that made them (the matcher's and the lane detector's options, and kDerivedVersion): a
// second run against the same store loads them instead of computing them, and a changed option computes
// them again (and replaces them). derivedCounters() counts both (summary.json "derived").
#include <atomic>
#include <cstdint>
#include <memory>
#include <nlohmann/json_fwd.hpp>
#include <string>

#include "io/provider_view_source.h"
#include "pipeline/config_loader.h"
#include "stages/candidate_search.h"
#include "stages/lane_detector.h"
#include "stages/prefetcher.h"

namespace sd {

using ViewPrefetcher = Prefetcher<PreparedView>;

/// The view source that `--db PATH` names under cfg: a folder or an imagery store (io/store_view_source.h),
/// or, when cfg.provider.service names a network service, the store (created when missing) with that service
/// behind it (io/provider_view_source.h; *filled set to it). Throws naming the path, or the provider's error
/// (a missing key names its environment variable).
std::shared_ptr<ViewSource> openDatabase(const std::string& path, const SafeDriveConfig& cfg,
                                         std::shared_ptr<ProviderViewSource>* filled = nullptr);

/// Bumped when the feature extraction or the lane detection changes what it makes for the same options, so
/// that data cached by an older safedrive is not used.
constexpr int kDerivedVersion = 1;

/// The parameters key of derived data: "KIND vN " + a 64-bit FNV-1a hash of the options' "key=value" lines.
std::string featureParamsKey(const FeatureMatcherOptions& o);
std::string laneParamsKey(const LaneDetectorOptions& o);

/// A lane detection as bytes ("SDL2": the masks as PNG, the polylines and markings) and back; decodeLanes
/// refuses malformed bytes (false, *why set), safe on any input.
std::string encodeLanes(const LaneDetection& d);
bool decodeLanes(const std::string& bytes, LaneDetection* d, std::string* why);

/// What the derived-data cache did in this process.
struct DerivedCounters {
  std::uint64_t features_computed = 0, features_loaded = 0;
  std::uint64_t lanes_computed = 0, lanes_loaded = 0;
  std::uint64_t saved = 0, save_failures = 0;
  double compute_ms = 0, load_ms = 0;  ///< time spent computing, and loading (both kinds)
};
DerivedCounters derivedCounters();
nlohmann::json derivedJson();

/// Features and lanes of a fetched view, with its cost in bytes for the cache. With a source that keeps
/// derived data, loaded from it when made with these options, else computed and saved there.
ViewPrefetcher::Prepared prepareView(View&& view, const FeatureMatcher& matcher, const LaneDetector& lanes,
                                     const ViewSource* source = nullptr);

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
