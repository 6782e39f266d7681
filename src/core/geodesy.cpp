#include "core/geodesy.h"

#include <GeographicLib/Geocentric.hpp>
#include <GeographicLib/Geodesic.hpp>
#include <GeographicLib/GeodesicLine.hpp>
#include <GeographicLib/LocalCartesian.hpp>
#include <cmath>

namespace sd {

double wrap360(double deg) {
  double r = std::fmod(deg, 360.0);
  if (r < 0) r += 360.0;
  if (r >= 360.0) r -= 360.0;
  return r;
}

double wrap180(double deg) {
  double r = wrap360(deg + 180.0) - 180.0;
  return r;
}

double angleDiffDeg(double a_deg, double b_deg) { return wrap180(b_deg - a_deg); }

LatLon destination(double lat_deg, double lon_deg, double heading_deg, double distance_m) {
  LatLon out;
  GeographicLib::Geodesic::WGS84().Direct(lat_deg, lon_deg, heading_deg, distance_m, out.lat_deg,
                                          out.lon_deg);
  return out;
}

double distanceM(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg) {
  double s12 = 0;
  GeographicLib::Geodesic::WGS84().Inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg, s12);
  return s12;
}

double bearingDeg(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg) {
  double s12 = 0, azi1 = 0, azi2 = 0;
  GeographicLib::Geodesic::WGS84().Inverse(lat1_deg, lon1_deg, lat2_deg, lon2_deg, s12, azi1, azi2);
  return wrap360(azi1);
}

LatLon interpolateGeodesic(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg, double t) {
  const auto& g = GeographicLib::Geodesic::WGS84();
  GeographicLib::GeodesicLine line = g.InverseLine(lat1_deg, lon1_deg, lat2_deg, lon2_deg);
  LatLon out;
  line.Position(t * line.Distance(), out.lat_deg, out.lon_deg);
  return out;
}

LocalEnu::LocalEnu(double lat0_deg, double lon0_deg, double h0_m)
    : lat0_(lat0_deg),
      lon0_(lon0_deg),
      h0_(h0_m),
      lc_(std::make_unique<GeographicLib::LocalCartesian>(lat0_deg, lon0_deg, h0_m)) {}
LocalEnu::~LocalEnu() = default;
LocalEnu::LocalEnu(const LocalEnu& o) : LocalEnu(o.lat0_, o.lon0_, o.h0_) {}
LocalEnu& LocalEnu::operator=(const LocalEnu& o) {
  if (this != &o) {
    lat0_ = o.lat0_;
    lon0_ = o.lon0_;
    h0_ = o.h0_;
    lc_ = std::make_unique<GeographicLib::LocalCartesian>(lat0_, lon0_, h0_);
  }
  return *this;
}

Eigen::Vector3d LocalEnu::toEnu(double lat_deg, double lon_deg, double h_m) const {
  Eigen::Vector3d v;
  lc_->Forward(lat_deg, lon_deg, h_m, v.x(), v.y(), v.z());
  return v;
}

LatLon LocalEnu::toGeo(const Eigen::Vector3d& enu, double* h_m) const {
  LatLon out;
  double h = 0;
  lc_->Reverse(enu.x(), enu.y(), enu.z(), out.lat_deg, out.lon_deg, h);
  if (h_m) *h_m = h;
  return out;
}

LatLon ecefToGeo(const Eigen::Vector3d& ecef, double* h_m) {
  LatLon out;
  double h = 0;
  GeographicLib::Geocentric::WGS84().Reverse(ecef.x(), ecef.y(), ecef.z(), out.lat_deg, out.lon_deg, h);
  if (h_m) *h_m = h;
  return out;
}

Eigen::Vector3d geoToEcef(double lat_deg, double lon_deg, double h_m) {
  Eigen::Vector3d v;
  GeographicLib::Geocentric::WGS84().Forward(lat_deg, lon_deg, h_m, v.x(), v.y(), v.z());
  return v;
}

}  // namespace sd
