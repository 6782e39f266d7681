#pragma once
// Geodesy on the WGS84 ellipsoid through GeographicLib, all in double.
#include <Eigen/Core>
#include <memory>

namespace GeographicLib {
class LocalCartesian;
}

namespace sd {

struct LatLon {
  double lat_deg = 0.0;
  double lon_deg = 0.0;
};

/// Wraps an angle into [0, 360).
double wrap360(double deg);
/// Wraps an angle into [-180, 180).
double wrap180(double deg);
/// Signed smallest rotation from a to b in degrees, in [-180, 180) (so 359 -> 1 is +2).
double angleDiffDeg(double a_deg, double b_deg);

/// The point reached from (lat, lon) after distance_m along the geodesic that starts at heading_deg.
LatLon destination(double lat_deg, double lon_deg, double heading_deg, double distance_m);
/// Geodesic distance in metres between two points.
double distanceM(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg);
/// Initial bearing (degrees clockwise from north, [0, 360)) of the geodesic from point 1 to point 2.
double bearingDeg(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg);
/// Point at fraction t in [0, 1] along the geodesic from 1 to 2.
LatLon interpolateGeodesic(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg, double t);

/// A local east-north-up frame (metres) tangent to the ellipsoid at an origin.
class LocalEnu {
 public:
  LocalEnu(double lat0_deg, double lon0_deg, double h0_m = 0.0);
  ~LocalEnu();
  LocalEnu(const LocalEnu& other);
  LocalEnu& operator=(const LocalEnu& other);

  Eigen::Vector3d toEnu(double lat_deg, double lon_deg, double h_m = 0.0) const;
  /// Inverse of toEnu; h_m receives the height when not null.
  LatLon toGeo(const Eigen::Vector3d& enu, double* h_m = nullptr) const;
  double originLat() const { return lat0_; }
  double originLon() const { return lon0_; }
  double originH() const { return h0_; }

 private:
  double lat0_, lon0_, h0_;
  std::unique_ptr<GeographicLib::LocalCartesian> lc_;
};

/// ECEF (metres) to geodetic latitude, longitude, height through GeographicLib::Geocentric.
LatLon ecefToGeo(const Eigen::Vector3d& ecef, double* h_m = nullptr);
Eigen::Vector3d geoToEcef(double lat_deg, double lon_deg, double h_m);

}  // namespace sd
