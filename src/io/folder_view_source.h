#pragma once
// A database recorded on an earlier drive: a folder of images plus poses.csv (file, lat, lon, heading, pitch,
// fov). A request is answered with the nearest stored image (within max_distance_m and a heading tolerance),
// turned to the requested heading/pitch/fov/size by the rotation homography K_req * R * K_stored^-1.
#include <string>
#include <vector>

#include "core/geo_pose.h"
#include "core/geodesy.h"
#include "io/view_cache.h"
#include "io/view_source.h"

namespace sd {

struct FolderSourceOptions {
  double max_distance_m = 30.0;        ///< no stored image farther than this from the request is used
  double max_heading_diff_deg = 60.0;  ///< only images looking within this of the requested heading qualify
  double cache_mb = 512.0;             ///< decoded images kept in memory (LRU), megabytes
  double snap_angle_deg = 0.0;  ///< > 0: a request within this of the stored heading and pitch keeps the
                                ///< stored camera's angles (the image itself at the same fov and size):
                                ///< the homography absorbs the small rotation, and the view's key stays
                                ///< the same from frame to frame, so caches and prefetching hit

  template <class V>
  void visit(V& v) {
    v("max_distance_m", max_distance_m);
    v("max_heading_diff_deg", max_heading_diff_deg);
    v("cache_mb", cache_mb);
    v("snap_angle_deg", snap_angle_deg);
  }
  std::string check() const;
  /// cache_mb in bytes, the budget of the decoded-image cache.
  std::size_t cacheBytes() const;
};

struct StoredImage {
  std::string file;  ///< absolute path
  GeoPose pose;      ///< where it was taken and where it looked
  double fov_deg = 0;
  double camera_height_m = 0;  ///< above the road (column camera_height_m); 0 = not given
};

class FolderViewSource : public ViewSource {
 public:
  /// Reads DIR/poses.csv; throws std::runtime_error naming the file (and line) at fault, or when it lists no
  /// image.
  FolderViewSource(const std::string& dir, FolderSourceOptions options = {});

  std::string viewKey(const ViewRequest& req) const override;
  ViewResult fetch(const ViewRequest& req) const override;
  std::string describe() const override;

  const std::vector<StoredImage>& images() const { return images_; }
  /// Index of the stored image that answers req, or -1 with *why set.
  int nearest(const ViewRequest& req, std::string* why) const;

 private:
  cv::Mat decoded(int index, std::string* why) const;
  /// True when req is answered by stored image i as it is (see snap_angle_deg).
  bool snaps(int i, const ViewRequest& req) const;

  std::string dir_;
  FolderSourceOptions opt_;
  std::vector<StoredImage> images_;
  std::vector<Eigen::Vector3d> enu_;  // image positions in a local frame around the first image
  LocalEnu frame_;

  // Decoded images by index, the least recently used dropped beyond cache_mb (thread-safe).
  mutable ViewCache<cv::Mat> decoded_;
};

}  // namespace sd
