#pragma once
// Views from an imagery store (io/imagery_store.h). "The view at (lat, lon, heading, pitch, fov)": the
// nearest stored view within max_distance_m that can make it, a perspective frame looking within
// max_heading_diff_deg of the request (turned by the rotation homography K_req * R * K_stored^-1, as the
// folder source does) or a panorama at any heading (a perspective rendering at the requested angles, so a
// heading/pitch search sees new content). "Views near (lat, lon)": the store's R*Tree query.
//
// The options are the folder source's (same distances, heading tolerance, cache and snapping), so a store
// imported from a folder answers every request with the same view and the same pixels as that folder.
#include <atomic>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/geodesy.h"
#include "io/folder_view_source.h"
#include "io/imagery_store.h"
#include "io/view_cache.h"
#include "io/view_source.h"

namespace sd {

/// A source that keeps data derived from its views (keypoints and descriptors, lane masks) in its store,
/// keyed by the view (as viewKey() names it: the stored image and the angles, fov and size it was rendered
/// at) and by the parameters that produced the data, so a second run does not recompute it and a config
/// change does (app/cached_views.h uses it). Thread-safe.
class DerivedDataStore {
 public:
  virtual ~DerivedDataStore() = default;
  /// The data of `kind` made with `params` for the view named view_key; nullopt when absent (or made with
  /// other parameters) or when view_key is none of this source's.
  virtual std::optional<std::string> loadDerived(const std::string& view_key, const std::string& kind,
                                                 const std::string& params) const = 0;
  /// Stores it, replacing what other parameters made; false (never throws) when the store cannot be written
  /// (a read-only file: the run goes on, recomputing).
  virtual bool saveDerived(const std::string& view_key, const std::string& kind, const std::string& params,
                           const std::string& data) const = 0;
};

class StoreViewSource : public ViewSource, public DerivedDataStore {
 public:
  /// Opens the store read-only; throws std::runtime_error naming the file (and what is wrong), or when it
  /// holds no view (unless allow_empty: a store that a network provider fills, io/provider_view_source.h).
  explicit StoreViewSource(const std::string& path, FolderSourceOptions options = {},
                           bool allow_empty = false);

  std::string viewKey(const ViewRequest& req) const override;
  ViewResult fetch(const ViewRequest& req) const override;
  std::string describe() const override;

  /// Views within radius_m of (lat, lon) looking within heading_window_deg of heading_deg (panoramas at any
  /// heading), nearest first, without their bytes.
  std::vector<StoredView> near(double lat_deg, double lon_deg, double radius_m, double heading_deg,
                               double heading_window_deg) const;
  /// The stored view that answers req (without bytes), or nullptr with *why set.
  std::shared_ptr<const StoredView> nearest(const ViewRequest& req, std::string* why) const;
  const ImageryStore& store() const { return *store_; }
  /// Another connection stored views: forget the answers given so far (the memo) and count again.
  void invalidate();

  std::optional<std::string> loadDerived(const std::string& view_key, const std::string& kind,
                                         const std::string& params) const override;
  bool saveDerived(const std::string& view_key, const std::string& kind, const std::string& params,
                   const std::string& data) const override;

  /// Decoded images larger than this are refused (a header can claim any size).
  static constexpr std::int64_t kMaxPixels = std::int64_t{64} << 20;

 private:
  std::shared_ptr<const StoredView> nearestUncached(const ViewRequest& req, std::string* why) const;
  cv::Mat decoded(const StoredView& s, std::string* why) const;
  bool snaps(const StoredView& s, const ViewRequest& req) const;

  std::string path_;
  FolderSourceOptions opt_;
  std::unique_ptr<ImageryStore> store_;
  std::atomic<std::int64_t> count_{0}, panoramas_{0};
  // Around the first stored view, as the folder source's frame is around its first image; set once that
  // view exists (an empty store that a provider fills has none yet).
  mutable std::mutex frame_mu_;
  mutable std::optional<LocalEnu> frame_;

  // nearest() by request (lat, lon, heading bits): the view (or nullptr) and the reason. generation_ counts
  // invalidate() calls: an answer computed across one is not memoized.
  mutable std::mutex memo_mu_;
  std::uint64_t generation_ = 0;
  mutable std::unordered_map<std::string, std::pair<std::shared_ptr<const StoredView>, std::string>> memo_;

  // Derived data is written through a read-write connection opened at the first save (none when the file
  // cannot be written: derived_readonly_).
  bool splitKey(const std::string& view_key, std::int64_t* id, std::string* rest) const;
  mutable std::mutex derived_mu_;
  mutable std::unique_ptr<ImageryStore> derived_writer_;
  mutable bool derived_readonly_ = false;

  // Decoded images by view id, the least recently used dropped beyond cache_mb (thread-safe).
  mutable ViewCache<cv::Mat> decoded_;
};

/// The view source a `--db` argument names: a store file (`*.sqlite`, or any file that is an SQLite
/// database) or a database folder with poses.csv. Throws naming the path.
std::shared_ptr<ViewSource> openViewSource(const std::string& path, const FolderSourceOptions& options);

}  // namespace sd
