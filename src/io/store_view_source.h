#pragma once
// Views from an imagery store (io/imagery_store.h). "The view at (lat, lon, heading, pitch, fov)": the
// nearest stored view within max_distance_m that can make it, a perspective frame looking within
// max_heading_diff_deg of the request (turned by the rotation homography K_req * R * K_stored^-1, as the
// folder source does) or a panorama at any heading (a perspective rendering at the requested angles, so a
// heading/pitch search sees new content). "Views near (lat, lon)": the store's R*Tree query.
//
// The options are the folder source's (same distances, heading tolerance, cache and snapping), so a store
// imported from a folder answers every request with the same view and the same pixels as that folder.
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/geodesy.h"
#include "io/folder_view_source.h"
#include "io/imagery_store.h"
#include "io/view_source.h"

namespace sd {

class StoreViewSource : public ViewSource {
 public:
  /// Opens the store read-only; throws std::runtime_error naming the file (and what is wrong), or when it
  /// holds no view.
  explicit StoreViewSource(const std::string& path, FolderSourceOptions options = {});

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

  /// Decoded images larger than this are refused (a header can claim any size).
  static constexpr std::int64_t kMaxPixels = std::int64_t{64} << 20;

 private:
  std::shared_ptr<const StoredView> nearestUncached(const ViewRequest& req, std::string* why) const;
  cv::Mat decoded(const StoredView& s, std::string* why) const;
  bool snaps(const StoredView& s, const ViewRequest& req) const;

  std::string path_;
  FolderSourceOptions opt_;
  std::unique_ptr<ImageryStore> store_;
  std::int64_t count_ = 0, panoramas_ = 0;
  LocalEnu frame_;  // around the first stored view, as the folder source's frame is around its first image

  // nearest() by request (lat, lon, heading bits): the view (or nullptr) and the reason.
  mutable std::mutex memo_mu_;
  mutable std::unordered_map<std::string, std::pair<std::shared_ptr<const StoredView>, std::string>> memo_;

  mutable std::mutex mu_;
  mutable std::list<std::int64_t> lru_;
  mutable std::unordered_map<std::int64_t, std::pair<cv::Mat, std::list<std::int64_t>::iterator>> cache_;
  mutable size_t cache_bytes_ = 0;
};

/// The view source a `--db` argument names: a store file (`*.sqlite`, or any file that is an SQLite
/// database) or a database folder with poses.csv. Throws naming the path.
std::shared_ptr<ViewSource> openViewSource(const std::string& path, const FolderSourceOptions& options);

}  // namespace sd
