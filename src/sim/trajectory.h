#pragma once
// The live drive's trajectory (speed changes, drift within the lane, heading wobble, pitch bumps, roll) as a
// smooth function of time, and the sensor logs a phone would record along it: GPS with correlated noise,
// a rate and outages; IMU pitch/roll with noise and bias.
#include <cstdint>
#include <string>
#include <vector>

#include "core/geo_pose.h"
#include "sim/sim_options.h"
#include "sim/world.h"

namespace sd::sim {

struct TrajectorySample {
  double t_s = 0;
  double station_m = 0;  ///< station along the centreline
  double lateral_m = 0;  ///< offset right of the centreline
  double speed_mps = 0;
  double course_deg = 0;  ///< direction of motion (compass)
  GeoPose pose;           ///< the camera's true pose (alt_m = height above the road)
};

class LiveTrajectory {
 public:
  LiveTrajectory(const World& world, const LiveOptions& opt, std::uint64_t seed);
  TrajectorySample at(double t_s) const;
  double duration() const { return (opt_.frames - 1) / opt_.fps; }

 private:
  const World& world_;
  LiveOptions opt_;
  double ph_speed_, ph_lat_, ph_head_, ph_head2_, ph_pitch_, ph_pitch2_, ph_roll_;
};

struct GpsFix {
  double t_s = 0, lat_deg = 0, lon_deg = 0, alt_m = 0, heading_deg = 0, speed_mps = 0, accuracy_m = 0;
};
struct ImuSample {
  double t_s = 0, pitch_deg = 0, roll_deg = 0;
};

/// GPS fixes at opt.rate_hz over [0, duration]; outages leave rows out.
std::vector<GpsFix> simulateGps(const World& world, const LiveTrajectory& traj, const GpsOptions& opt,
                                std::uint64_t seed);
std::vector<ImuSample> simulateImu(const LiveTrajectory& traj, const ImuOptions& opt, std::uint64_t seed);

/// CSV files in the team's formats (/work/notes/formats.md): pose log and IMU log.
void writeGpsCsv(const std::string& path, const std::vector<GpsFix>& fixes);
void writeImuCsv(const std::string& path, const std::vector<ImuSample>& samples);

}  // namespace sd::sim
