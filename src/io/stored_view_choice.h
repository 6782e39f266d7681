#pragma once
// What the two database sources, the folder (io/folder_view_source.h) and the imagery store
// (io/store_view_source.h), share so that a store imported from a folder answers every request with the same
// stored image under the same view key: the choice of the nearest qualifying image and the key's suffix.
// Included by their .cpp files only.
#include <algorithm>
#include <cstddef>
#include <cstdio>
#include <limits>
#include <string>

#include "core/geodesy.h"
#include "io/view_source.h"

namespace sd {

struct NearestStored {
  int index = -1;                                               ///< the nearest that qualifies (-1: none)
  double distance_m = std::numeric_limits<double>::infinity();  ///< its distance
  double nearest_any_m =
      std::numeric_limits<double>::infinity();  ///< the nearest one whether it qualifies or not
};

/// The nearest of n stored images, at distance_m(i) in the request's local frame, among those for which
/// qualifies(i) holds (its heading); the first in order on a tie.
template <class Distance, class Qualifies>
NearestStored nearestStored(std::size_t n, Distance distance_m, Qualifies qualifies) {
  NearestStored r;
  for (std::size_t i = 0; i < n; ++i) {
    const double d = distance_m(i);
    r.nearest_any_m = std::min(r.nearest_any_m, d);
    if (!qualifies(i)) continue;
    if (d < r.distance_m) {
      r.distance_m = d;
      r.index = static_cast<int>(i);
    }
  }
  return r;
}

/// The view key's part after the stored image's name: "|stored|fFOV|WxH" when the request snaps to the stored
/// angles, else "|hHEADING|pPITCH|fFOV|WxH".
inline std::string viewKeySuffix(const ViewRequest& req, bool snapped) {
  char buf[96];
  if (snapped) {
    std::snprintf(buf, sizeof buf, "|stored|f%.2f|%dx%d", req.fov_deg, req.width, req.height);
  } else {
    std::snprintf(buf, sizeof buf, "|h%.2f|p%.2f|f%.2f|%dx%d", wrap360(req.heading_deg), req.pitch_deg,
                  req.fov_deg, req.width, req.height);
  }
  return buf;
}

}  // namespace sd
