#include "stages/gps_offset.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "core/geodesy.h"
#include "core/image_util.h"
#include "core/units.h"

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
  if (mode != "gps_error" && mode != "dead_reckoning")
    return "'mode' must be gps_error or dead_reckoning, got '" + mode + "'";
  if (!(lateral_drift_m >= 0 && lateral_drift_m <= 100))
    return "'lateral_drift_m' must be in [0, 100] m, got " + formatNumber(lateral_drift_m);
  if (!(heading_drift_deg >= 0 && heading_drift_deg <= 90))
    return "'heading_drift_deg' must be in [0, 90], got " + formatNumber(heading_drift_deg);
  if (!(along_drift_m >= 0 && along_drift_m <= 100))
    return "'along_drift_m' must be in [0, 100] m, got " + formatNumber(along_drift_m);
  if (!(measured_sigma_along_m > 0 && measured_sigma_along_m <= 100))
    return "'measured_sigma_along_m' must be in (0, 100] m, got " + formatNumber(measured_sigma_along_m);
  if (!(max_age_s > 0 && max_age_s <= 3600))
    return "'max_age_s' must be in (0, 3600] s, got " + formatNumber(max_age_s);
  if (!(max_speed_jump_mps >= 0 && max_speed_jump_mps <= 100))
    return "'max_speed_jump_mps' must be in [0, 100] m/s, got " + formatNumber(max_speed_jump_mps);
  if (!(visual_turn_max_gap_frames >= 0 && visual_turn_max_gap_frames <= 1000))
    return "'visual_turn_max_gap_frames' must be in [0, 1000], got " +
           std::to_string(visual_turn_max_gap_frames);
  if (!(visual_turn_min_points >= 0 && visual_turn_min_points <= 100000))
    return "'visual_turn_min_points' must be in [0, 100000], got " + std::to_string(visual_turn_min_points);
  if (!(prefer_reckoned_below_inliers >= 0 && prefer_reckoned_below_inliers <= 100000))
    return "'prefer_reckoned_below_inliers' must be in [0, 100000], got " +
           std::to_string(prefer_reckoned_below_inliers);
  if (!(follow_gps_turn >= 0 && follow_gps_turn <= 1))
    return "'follow_gps_turn' must be in [0, 1], got " + formatNumber(follow_gps_turn);
  return {};
}

GpsOffset::GpsOffset(GpsOffsetOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("gps_offset: " + err);
}

void GpsOffset::reset() {
  active_ = false;
  t_s_ = 0;
  lateral_ = heading_ = Axis{};
  state_ = {};
  gps_at_state_ = {};
  observed_ = odometer_at_state_ = false;
  last_obs_ = {};
  last_obs_t_s_ = odometer_m_ = odometer_at_state_m_ = 0;
  speeds_.clear();
  yaw_sum_deg_ = yaw_at_state_deg_ = last_yaw_t_s_ = last_yaw_deg_ = 0;
  yaw_missing_ = kNoYawYet;
  yaw_observed_ = yaw_unbroken_ = false;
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
  const double h = heading_deg * kDegToRad;
  return {std::cos(h), -std::sin(h)};
}
/// The unit vector along a heading, as (east, north).
Eigen::Vector2d aheadOf(double heading_deg) {
  const double h = heading_deg * kDegToRad;
  return {std::sin(h), std::cos(h)};
}
/// (east, north) metres from a to b.
Eigen::Vector2d enuFrom(const GeoPose& a, const GeoPose& b) {
  const Eigen::Vector3d d = LocalEnu(a.lat_deg, a.lon_deg).toEnu(b.lat_deg, b.lon_deg);
  return {d.x(), d.y()};
}
/// `p` moved by (east, north) metres.
GeoPose moved(GeoPose p, const Eigen::Vector2d& d) {
  const LatLon ll = LocalEnu(p.lat_deg, p.lon_deg).toGeo(Eigen::Vector3d(d.x(), d.y(), 0.0));
  p.lat_deg = ll.lat_deg;
  p.lon_deg = ll.lon_deg;
  return p;
}
}  // namespace

void GpsOffset::observe(double t_s, const GeoPose& gps) {
  if (!opt_.deadReckoning() || !(opt_.max_speed_jump_mps > 0) || !std::isfinite(gps.lat_deg) ||
      !std::isfinite(gps.lon_deg))
    return;
  if (observed_ && t_s > last_obs_t_s_) {
    const double dt_s = t_s - last_obs_t_s_;
    double step = 0;
    try {
      step = aheadOf(gps.heading_deg).dot(enuFrom(last_obs_, gps));
    } catch (const std::exception&) {
      step = std::numeric_limits<double>::quiet_NaN();
    }
    double speed = step / dt_s;
    if (speeds_.size() >= 5) {
      std::vector<double> v(speeds_.begin(), speeds_.end());
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      const double median = v[v.size() / 2];
      if (!std::isfinite(speed) || std::abs(speed - median) > opt_.max_speed_jump_mps) speed = median;
    }
    if (std::isfinite(speed)) {
      odometer_m_ += speed * dt_s;
      speeds_.push_back(speed);
      while (speeds_.size() > 15) speeds_.pop_front();
    }
  }
  if (!observed_ || t_s > last_obs_t_s_) {
    last_obs_ = gps;
    last_obs_t_s_ = t_s;
  }
  observed_ = true;
}

void GpsOffset::observeTurn(double t_s, double yaw_right_deg) {
  if (!opt_.deadReckoning() || !opt_.visual_turn) return;
  if (yaw_observed_ && !(t_s > last_yaw_t_s_)) return;  // one per frame, in frame order
  if (std::isfinite(yaw_right_deg)) {
    yaw_sum_deg_ += yaw_right_deg;
    last_yaw_deg_ = yaw_right_deg;
    yaw_missing_ = 0;
  } else {
    if (yaw_missing_ < kNoYawYet) ++yaw_missing_;
    if (yaw_unbroken_ && yaw_missing_ <= opt_.visual_turn_max_gap_frames)
      yaw_sum_deg_ += last_yaw_deg_;  // a frame whose motion was lost: turned as the last frame measured
    else
      yaw_unbroken_ = false;
  }
  yaw_observed_ = true;
  last_yaw_t_s_ = t_s;
}

GpsOffset::Reckoned GpsOffset::reckon(double t_s, const GeoPose& gps) const {
  Reckoned r = state_;
  const double dt_s = dt(t_s);
  // The odometer's distance since the state, where the steps to this pose were observed.
  const bool odometer = odometer_at_state_ && observed_ && last_obs_t_s_ == t_s;
  try {
    // The turn: the frames' own rotation since the state where every frame since gave one and this frame's
    // was observed, else the share of the GPS course's turn followed. The distance the GPS says the car
    // travelled is taken along the state's heading turned halfway (the mean heading over the distance).
    const bool visual = opt_.visual_turn && yaw_unbroken_ && yaw_observed_ && last_yaw_t_s_ == t_s;
    const double turn = visual
                            ? yaw_sum_deg_ - yaw_at_state_deg_
                            : opt_.follow_gps_turn * angleDiffDeg(gps_at_state_.heading_deg, gps.heading_deg);
    const double h = std::isfinite(turn) ? r.pose.heading_deg + 0.5 * turn : r.pose.heading_deg;
    const Eigen::Vector2d ahead = aheadOf(h);
    const double s = odometer ? odometer_m_ - odometer_at_state_m_ : ahead.dot(enuFrom(gps_at_state_, gps));
    if (std::isfinite(s)) {
      r.pose = moved(r.pose, s * ahead);
      r.var_lateral += s * s * kDegToRad * kDegToRad * r.var_heading;
    }
    if (std::isfinite(turn)) r.pose.heading_deg = wrap360(r.pose.heading_deg + turn);
  } catch (const std::exception&) {
  }
  r.var_lateral += opt_.lateral_drift_m * opt_.lateral_drift_m * dt_s;
  r.var_along += opt_.along_drift_m * opt_.along_drift_m * dt_s;
  r.var_heading += opt_.heading_drift_deg * opt_.heading_drift_deg * dt_s;
  r.pose.alt_m = gps.alt_m;
  r.pose.pitch_deg = gps.pitch_deg;
  r.pose.roll_deg = gps.roll_deg;
  return r;
}

void GpsOffset::measuredReckoning(double t_s, const GeoPose& gps, const GeoPose& m, double sigma_m) {
  const double var_m = sigma_m * sigma_m;
  const double var_along_m = opt_.measured_sigma_along_m * opt_.measured_sigma_along_m;
  const double var_heading_m = opt_.measured_sigma_heading_deg * opt_.measured_sigma_heading_deg;
  if (!active(t_s)) {
    state_ = {m, var_m, var_along_m, var_heading_m};
  } else {
    Reckoned p = reckon(t_s, gps);
    Eigen::Vector2d z;
    try {
      z = enuFrom(p.pose, m);
    } catch (const std::exception&) {
      return;
    }
    const double dh = angleDiffDeg(p.pose.heading_deg, m.heading_deg);
    if (!z.allFinite() || !std::isfinite(dh)) return;
    const Eigen::Vector2d right = rightOf(p.pose.heading_deg), ahead = aheadOf(p.pose.heading_deg);
    // The corrections across, along and of the heading, each a scalar Kalman update from zero.
    Axis lateral{0, p.var_lateral}, along{0, p.var_along}, heading{0, p.var_heading};
    update(lateral, right.dot(z), var_m);
    update(along, ahead.dot(z), var_along_m);
    update(heading, dh, var_heading_m);
    try {
      p.pose = moved(p.pose, lateral.x * right + along.x * ahead);
    } catch (const std::exception&) {
      return;
    }
    p.pose.heading_deg = wrap360(p.pose.heading_deg + heading.x);
    p.var_lateral = lateral.var;
    p.var_along = along.var;
    p.var_heading = heading.var;
    state_ = p;
  }
  gps_at_state_ = gps;
  odometer_at_state_ = observed_ && last_obs_t_s_ == t_s;
  odometer_at_state_m_ = odometer_m_;
  yaw_at_state_deg_ = yaw_sum_deg_;
  yaw_unbroken_ = yaw_observed_ && last_yaw_t_s_ == t_s;
  active_ = true;
  if (t_s > t_s_) t_s_ = t_s;
}

bool GpsOffset::active(double t_s) const {
  return active_ && (!opt_.deadReckoning() || dt(t_s) <= opt_.max_age_s);
}

void GpsOffset::measured(double t_s, const GeoPose& gps, const GeoPose& m, double sigma_m) {
  if (!(sigma_m > 0) || !std::isfinite(m.lat_deg) || !std::isfinite(m.lon_deg)) return;
  if (opt_.deadReckoning()) {
    measuredReckoning(t_s, gps, m, sigma_m);
    return;
  }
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

double GpsOffset::lateralM(double t_s, const GeoPose& gps) const {
  if (!active(t_s)) return 0.0;
  if (opt_.deadReckoning()) {
    const Reckoned r = reckon(t_s, gps);
    try {
      return rightOf(r.pose.heading_deg).dot(enuFrom(gps, r.pose));
    } catch (const std::exception&) {
      return 0.0;
    }
  }
  return predict(lateral_, dt(t_s), opt_.correlation_s, opt_.sigma_m).x;
}

double GpsOffset::headingDeg(double t_s, const GeoPose& gps) const {
  if (!active(t_s)) return 0.0;
  if (opt_.deadReckoning()) return angleDiffDeg(gps.heading_deg, reckon(t_s, gps).pose.heading_deg);
  return predict(heading_, dt(t_s), opt_.heading_correlation_s, opt_.sigma_heading_deg).x;
}

double GpsOffset::sigmaM(double t_s, const GeoPose& gps) const {
  if (!active(t_s)) return opt_.sigma_m;
  if (opt_.deadReckoning()) return std::sqrt(reckon(t_s, gps).var_lateral);
  return std::sqrt(predict(lateral_, dt(t_s), opt_.correlation_s, opt_.sigma_m).var);
}

GeoPose GpsOffset::corrected(double t_s, const GeoPose& gps) const {
  if (!active(t_s)) return gps;
  if (opt_.deadReckoning()) return reckon(t_s, gps).pose;
  GeoPose p = gps;
  try {
    p.heading_deg = std::fmod(gps.heading_deg + headingDeg(t_s, gps) + 720.0, 360.0);
    const Eigen::Vector2d d = lateralM(t_s, gps) * rightOf(p.heading_deg);
    const LatLon ll = LocalEnu(gps.lat_deg, gps.lon_deg).toGeo(Eigen::Vector3d(d.x(), d.y(), 0.0));
    p.lat_deg = ll.lat_deg;
    p.lon_deg = ll.lon_deg;
  } catch (const std::exception&) {
    return gps;
  }
  return p;
}

}  // namespace sd
