#include "core/geo_pose.h"

#include <cstdio>

namespace sd {

std::string formatCoord(double deg) {
  char buf[48];
  std::snprintf(buf, sizeof buf, "%.9f", deg);
  return buf;
}

std::string GeoPose::str() const {
  char buf[200];
  std::snprintf(buf, sizeof buf, "%.9f,%.9f,%.3f,%.4f,%.4f,%.4f", lat_deg, lon_deg, alt_m, heading_deg,
                pitch_deg, roll_deg);
  return buf;
}

}  // namespace sd
