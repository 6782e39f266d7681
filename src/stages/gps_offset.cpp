#include "stages/gps_offset.h"

#include <Eigen/Core>
#include <cmath>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/image_util.h"

namespace sd {

std::string GpsOffsetOptions::check() const {
  if (!(correlation_s > 0 && correlation_s <= 3600))
    return "'correlation_s' must be in (0, 3600] s, got " + formatNumber(correlation_s);
  if (!(sigma_m > 0 && sigma_m <= 100))
    return "'sigma_m' must be in (0, 100] m, got " + formatNumber(sigma_m);
  if (!(heading_correlation_s > 0 && heading_correlation_s <= 3600))
    return "'heading_correlation_s' must be in (0, 3600] s, got " + formatNumber(heading_correlation_s);
  if (!(sigma_heading_deg > 0 && sigma_heading_deg <= 90))
    return "'sigma_heading_deg' must be in (0, 90], got " + formatNumber(sigma_heading_deg);
  if (!(confirmed_sigma_m > 0 && confirmed_sigma_m <= 100))
    return "'confirmed_sigma_m' must be in (0, 100] m, got " + formatNumber(confirmed_sigma_m);
  if (!(unchecked_sigma_m > 0 && unchecked_sigma_m <= 100))
    return "'unchecked_sigma_m' must be in (0, 100] m, got " + formatNumber(unchecked_sigma_m);
  if (!(measured_sigma_heading_deg > 0 && measured_sigma_heading_deg <= 90))
    return "'measured_sigma_heading_deg' must be in (0, 90], got " + formatNumber(measured_sigma_heading_deg);
  if (!(max_height_error_m > 0 && max_height_error_m <= 10))
    return "'max_height_error_m' must be in (0, 10] m, got " + formatNumber(max_height_error_m);
  if (!(draw_unconfirmed_below_m >= 0 && draw_unconfirmed_below_m <= 100))
    return "'draw_unconfirmed_below_m' must be in [0, 100] m, got " + formatNumber(draw_unconfirmed_below_m);
  return {};
}

GpsOffset::GpsOffset(GpsOffsetOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("gps_offset: " + err);
}

void GpsOffset::reset() {
  active_ = false;
  t_s_ = 0;
  lateral_ = heading_ = Axis{};
}

GpsOffset::Axis GpsOffset::predict(const Axis& a, double dt, double tau, double sigma) const {
  const double k = std::exp(-dt / tau);
  return {a.x * k, a.var * k * k + sigma * sigma * (1.0 - k * k)};
}

void GpsOffset::update(Axis& a, double z, double var_z) {
  const double gain = a.var / (a.var + var_z);
  a.x += gain * (z - a.x);
  a.var *= 1.0 - gain;
}

namespace {
/// The unit vector to the right of a heading, as (east, north).
Eigen::Vector2d rightOf(double heading_deg) {
  const double h = heading_deg * 3.14159265358979323846 / 180.0;
  return {std::cos(h), -std::sin(h)};
}
}  // namespace

void GpsOffset::measured(double t_s, const GeoPose& gps, const GeoPose& m, double sigma_m) {
  if (!(sigma_m > 0) || !std::isfinite(m.lat_deg) || !std::isfinite(m.lon_deg)) return;
  const Eigen::Vector3d d = LocalEnu(gps.lat_deg, gps.lon_deg).toEnu(m.lat_deg, m.lon_deg);
  const double dh = angleDiffDeg(gps.heading_deg, m.heading_deg);  // measured minus GPS
  // Across the road as the measured camera looks (its heading is the better one, by degrees).
  const double z = rightOf(m.heading_deg).dot(Eigen::Vector2d(d.x(), d.y()));
  if (!std::isfinite(z) || !std::isfinite(dh)) return;
  if (!active_) {
    lateral_ = {0, opt_.sigma_m * opt_.sigma_m};
    heading_ = {0, opt_.sigma_heading_deg * opt_.sigma_heading_deg};
  } else {
    lateral_ = predict(lateral_, dt(t_s), opt_.correlation_s, opt_.sigma_m);
    heading_ = predict(heading_, dt(t_s), opt_.heading_correlation_s, opt_.sigma_heading_deg);
  }
  update(lateral_, z, sigma_m * sigma_m);
  update(heading_, dh, opt_.measured_sigma_heading_deg * opt_.measured_sigma_heading_deg);
  active_ = true;
  if (t_s > t_s_) t_s_ = t_s;
}

double GpsOffset::lateralM(double t_s) const {
  return active_ ? predict(lateral_, dt(t_s), opt_.correlation_s, opt_.sigma_m).x : 0.0;
}

double GpsOffset::headingDeg(double t_s) const {
  return active_ ? predict(heading_, dt(t_s), opt_.heading_correlation_s, opt_.sigma_heading_deg).x : 0.0;
}

double GpsOffset::sigmaM(double t_s) const {
  if (!active_) return opt_.sigma_m;
  return std::sqrt(predict(lateral_, dt(t_s), opt_.correlation_s, opt_.sigma_m).var);
}

GeoPose GpsOffset::corrected(double t_s, const GeoPose& gps) const {
  if (!active_) return gps;
  GeoPose p = gps;
  try {
    p.heading_deg = std::fmod(gps.heading_deg + headingDeg(t_s) + 720.0, 360.0);
    const Eigen::Vector2d d = lateralM(t_s) * rightOf(p.heading_deg);
    const LatLon ll = LocalEnu(gps.lat_deg, gps.lon_deg).toGeo(Eigen::Vector3d(d.x(), d.y(), 0.0));
    p.lat_deg = ll.lat_deg;
    p.lon_deg = ll.lon_deg;
  } catch (const std::exception&) {
    return gps;
  }
  return p;
}

}  // namespace sd
