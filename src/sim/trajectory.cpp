#include "sim/trajectory.h"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/units.h"
#include "sim/rng.h"

namespace sd::sim {

namespace {
constexpr double kTwoPi = 2 * std::numbers::pi;
}  // namespace

LiveTrajectory::LiveTrajectory(const World& world, const LiveOptions& opt, std::uint64_t seed)
    : world_(world), opt_(opt) {
  Rng r(hashCombine(seed, hashName("trajectory")));
  ph_speed_ = r.uniform(0, kTwoPi);
  ph_lat_ = r.uniform(0, kTwoPi);
  ph_head_ = r.uniform(0, kTwoPi);
  ph_head2_ = r.uniform(0, kTwoPi);
  ph_pitch_ = r.uniform(0, kTwoPi);
  ph_pitch2_ = r.uniform(0, kTwoPi);
  ph_roll_ = r.uniform(0, kTwoPi);
}

TrajectorySample LiveTrajectory::at(double t) const {
  const LiveOptions& o = opt_;
  TrajectorySample s;
  s.t_s = t;
  const double wv = kTwoPi / o.speed_period_s;
  s.speed_mps = o.speed_mps * (1 + o.speed_variation * std::sin(wv * t + ph_speed_));
  s.station_m = o.start_m + o.speed_mps * t -
                o.speed_mps * o.speed_variation / wv * (std::cos(wv * t + ph_speed_) - std::cos(ph_speed_));
  const double wl = kTwoPi / o.lateral_period_s;
  s.lateral_m = o.lateral_m + o.lateral_offset_m + o.lateral_wobble_m * std::sin(wl * t + ph_lat_);
  const double dlat = o.lateral_wobble_m * wl * std::cos(wl * t + ph_lat_);
  const double road_h = world_.road().headingDegAt(s.station_m);
  const double drift = std::atan2(dlat, s.speed_mps) / kDegToRad;
  s.course_deg = wrap360(road_h + drift);
  const double wh = kTwoPi / o.heading_period_s;
  const double wobble =
      o.heading_wobble_deg * (0.75 * std::sin(wh * t + ph_head_) + 0.25 * std::sin(2.7 * wh * t + ph_head2_));
  const double pitch = o.pitch_deg + o.pitch_wobble_deg * (0.6 * std::sin(kTwoPi * t / 1.3 + ph_pitch_) +
                                                           0.4 * std::sin(kTwoPi * t / 0.7 + ph_pitch2_));
  const double roll = o.roll_wobble_deg * std::sin(kTwoPi * t / 3.1 + ph_roll_);
  s.pose = world_.poseOnRoad(s.station_m, s.lateral_m, o.camera_height_m, drift + wobble, pitch, roll);
  return s;
}

std::vector<GpsFix> simulateGps(const World& world, const LiveTrajectory& traj, const GpsOptions& o,
                                std::uint64_t seed) {
  Rng r(hashCombine(seed, hashName("gps")));
  std::vector<GpsFix> out;
  const double dt = 1.0 / o.rate_hz;
  const double rho = o.correlation_s > 0 ? std::exp(-dt / o.correlation_s) : 0.0;
  const double innov = std::sqrt(1 - rho * rho);
  double ee = r.normal() * o.sigma_m, en = r.normal() * o.sigma_m;
  double outage_until = -1;
  const int n = static_cast<int>(std::floor(traj.duration() * o.rate_hz + 1e-9)) + 1;
  for (int k = 0; k < n; ++k) {
    const double t = k * dt;
    if (k > 0) {
      ee = rho * ee + innov * o.sigma_m * r.normal();
      en = rho * en + innov * o.sigma_m * r.normal();
    }
    const double hn = r.normal(), sn = r.normal();
    if (t >= outage_until && r.chance(o.dropout_rate * dt)) outage_until = t + o.dropout_s;
    if (t < outage_until) continue;
    const TrajectorySample s = traj.at(t);
    const Eigen::Vector3d p = world.toEnu(s.pose);
    const LatLon ll = world.toGeo(p.x() + ee, p.y() + en);
    GpsFix f;
    f.t_s = t;
    f.lat_deg = ll.lat_deg;
    f.lon_deg = ll.lon_deg;
    f.alt_m = s.pose.alt_m;
    f.heading_deg = wrap360(s.course_deg + o.heading_sigma_deg * hn);
    f.speed_mps = std::max(0.0, s.speed_mps + 0.1 * sn);
    f.accuracy_m = o.sigma_m;
    out.push_back(f);
  }
  return out;
}

std::vector<ImuSample> simulateImu(const LiveTrajectory& traj, const ImuOptions& o, std::uint64_t seed) {
  Rng r(hashCombine(seed, hashName("imu")));
  std::vector<ImuSample> out;
  const int n = static_cast<int>(std::floor(traj.duration() * o.rate_hz + 1e-9)) + 1;
  for (int k = 0; k < n; ++k) {
    const double t = k / o.rate_hz;
    const TrajectorySample s = traj.at(t);
    ImuSample m;
    m.t_s = t;
    m.pitch_deg = s.pose.pitch_deg + o.bias_deg + o.sigma_deg * r.normal();
    m.roll_deg = s.pose.roll_deg + o.sigma_deg * r.normal();
    out.push_back(m);
  }
  return out;
}

void writeGpsCsv(const std::string& path, const std::vector<GpsFix>& fixes) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error(path + ": cannot write GPS log");
  std::fprintf(f, "t_s,lat,lon,alt_m,heading_deg,speed_mps,accuracy_m\n");
  for (const GpsFix& g : fixes)
    std::fprintf(f, "%.6f,%.9f,%.9f,%.3f,%.4f,%.4f,%.3f\n", g.t_s, g.lat_deg, g.lon_deg, g.alt_m,
                 g.heading_deg, g.speed_mps, g.accuracy_m);
  std::fclose(f);
}

void writeImuCsv(const std::string& path, const std::vector<ImuSample>& samples) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (!f) throw std::runtime_error(path + ": cannot write IMU log");
  std::fprintf(f, "t_s,pitch_deg,roll_deg\n");
  for (const ImuSample& m : samples) std::fprintf(f, "%.6f,%.4f,%.4f\n", m.t_s, m.pitch_deg, m.roll_deg);
  std::fclose(f);
}

}  // namespace sd::sim
