#pragma once
// A camera pose on the globe. Angles in degrees: heading clockwise from true north (0 = north, 90 = east),
// pitch positive when the camera looks up, roll positive when the camera turns clockwise as seen from behind.
#include <string>

namespace sd {

struct GeoPose {
  double lat_deg = 0.0;      ///< WGS84 latitude
  double lon_deg = 0.0;      ///< WGS84 longitude
  double alt_m = 0.0;        ///< height above the ellipsoid (or the local road) in metres
  double heading_deg = 0.0;  ///< compass heading of the optical axis, [0, 360)
  double pitch_deg = 0.0;    ///< elevation of the optical axis above the horizon
  double roll_deg = 0.0;     ///< rotation about the optical axis

  /// "lat,lon,alt,heading,pitch,roll" with 7 decimals on the coordinates.
  std::string str() const;
};

/// Prints a coordinate with 7 decimals (about 1 cm); never fewer.
std::string formatCoord(double deg);

}  // namespace sd
