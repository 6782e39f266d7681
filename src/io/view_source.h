#pragma once
// Where database imagery comes from: a folder of earlier images, Street View, Mapillary, panoramas.
// CandidateSearch asks a ViewSource for the view at (lat, lon, heading, pitch, fov); every source answers
// with the closest view it can make, or says why it has none.
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "core/geo_pose.h"

namespace sd {

struct ViewRequest {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
  double heading_deg = 0.0;
  double pitch_deg = 0.0;
  double fov_deg = 90.0;  ///< horizontal field of view of the wanted view
  int width = 640;        ///< wanted image size (the live camera's)
  int height = 480;
};

struct View {
  std::string key;     ///< identity: two views with the same key have the same pixels
  std::string source;  ///< where the pixels came from (file path, panorama id)
  GeoPose pose;        ///< the pose the view was really taken at, with the requested heading/pitch applied
  double fov_deg = 0;  ///< horizontal field of view of `image`
  /// Height of the camera above the road in metres, its own field: never the GPS altitude (pose.alt_m is
  /// height above the ellipsoid). 0 = unknown: the road-plane step uses its configured height.
  double camera_height_m = 0;
  cv::Mat image;  ///< BGR8 at the requested size
};

struct ViewResult {
  std::optional<View> view;
  std::string reason;  ///< why there is no view (empty when there is one)
};

class ViewSource {
 public:
  virtual ~ViewSource() = default;
  /// Identity of the view fetch(req) would return, without making its pixels; empty when there is none.
  /// Lets a search score identical candidate views once. Thread-safe.
  virtual std::string viewKey(const ViewRequest& req) const = 0;
  /// The view for a request, or the reason there is none. Never throws. Thread-safe.
  virtual ViewResult fetch(const ViewRequest& req) const = 0;
  /// Short human-readable description ("folder /data/db (120 images)").
  virtual std::string describe() const = 0;
};

}  // namespace sd
