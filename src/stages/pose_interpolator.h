#pragma once
// Pose of the camera at a frame's media time, from a GPS pose log (and an IMU log for pitch and roll).
//
// Two modes (PoseInterpolatorOptions::mode):
//
// "causal" (the default; what a live system can do): only fixes at or before the frame's time are used. The
// pose is the newest fix predicted forward to the frame time: along its heading at its speed, turning at the
// heading rate over the newest fixes (turn_rate_window_s; a circular arc; the rate capped at
// max_heading_rate_deg_s, none when predict_turn is off or the vehicle is slower than
// min_speed_for_heading_mps; for turn_horizon_s past the fix, straight on from there), up to
// extrapolation_horizon_s past the fix. A fix's heading is the logged
// course while moving, else the bearing from the fix before it, else the last such heading up to
// heading_hold_s back; its speed is the logged one, else the distance from the fix before it over the time.
// Pitch and roll come from the newest fix if it has them, else from the newest IMU sample at or before the
// frame (no older than max_imu_gap_s), else from the defaults. Replay in this mode measures the system a
// vehicle would run.
//
// "smooth" (look-ahead, for offline work): between two log samples: position along the geodesic
// (sd::interpolateGeodesic), heading along the shorter arc (359 -> 1 passes through 0), altitude, pitch, roll
// and speed linearly. A sample's heading is the logged one when the vehicle moves (speed unknown or >=
// min_speed_for_heading_mps); otherwise it comes from motion: the bearing from the previous to the next
// sample when they are close enough in time and far enough apart in space; while (nearly) stationary the last
// heading from motion is held up to heading_hold_s. Pitch and roll come from the pose log when both
// bracketing samples have them, else from the IMU log (interpolated), else from the defaults. After the
// newest sample the pose is extrapolated along its heading at its speed up to extrapolation_horizon_s. Inside
// a gap longer than max_gap_s there is no pose.
//
// In both modes: before the first sample, or beyond the horizon, there is no pose, with a code and a reason.
//
// A plain stage: no threads; add() appends samples as they arrive in a live run (the caller serialises
// calls).
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/geo_pose.h"
#include "core/time.h"
#include "io/pose_log.h"

namespace sd {

struct PoseInterpolatorOptions {
  /// "causal": only fixes at or before the frame, predicted forward (live, and replay by default);
  /// "smooth": interpolated between the fixes around the frame (looks ahead: offline only)
  std::string mode = "causal";
  double max_gap_s = 1.0;  ///< smooth: samples farther apart do not bracket a frame; causal: the previous fix
                           ///< farther back than this gives no speed, heading or turn rate to the newest
  double extrapolation_horizon_s = 1.5;  ///< how far past the newest sample the pose is extrapolated (causal:
                                         ///< at least a fix period: 1 Hz phone GPS and its jitter)
  bool predict_turn = true;              ///< causal: predict along the arc of the newest fixes' heading rate
  /// causal: the heading rate is predicted for at most this long past the fix, straight on after it (a turn
  /// rate measured over a second of GPS course noise, held through a several-second outage, leaves the road)
  double turn_horizon_s = 1.5;
  double max_heading_rate_deg_s =
      45.0;                         ///< causal: a faster heading rate is capped at this (GPS course noise)
  double turn_rate_window_s = 1.0;  ///< causal: the heading rate is measured over the fixes this far back
                                    ///< (at least the previous fix; 0 = the newest two only)
  double min_speed_for_heading_mps =
      1.0;                         ///< below this speed neither the logged course nor motion give a heading
  double heading_hold_s = 30.0;    ///< how long a heading is held while below that speed
  double max_imu_gap_s = 0.5;      ///< IMU samples farther apart (or older at the ends) give no pitch/roll
  double default_pitch_deg = 0.0;  ///< pitch when neither the pose log nor the IMU log has one
  double default_roll_deg = 0.0;   ///< roll when neither the pose log nor the IMU log has one

  template <class V>
  void visit(V& v) {
    v("mode", mode);
    v("max_gap_s", max_gap_s);
    v("extrapolation_horizon_s", extrapolation_horizon_s);
    v("predict_turn", predict_turn);
    v("turn_horizon_s", turn_horizon_s);
    v("max_heading_rate_deg_s", max_heading_rate_deg_s);
    v("turn_rate_window_s", turn_rate_window_s);
    v("min_speed_for_heading_mps", min_speed_for_heading_mps);
    v("heading_hold_s", heading_hold_s);
    v("max_imu_gap_s", max_imu_gap_s);
    v("default_pitch_deg", default_pitch_deg);
    v("default_roll_deg", default_roll_deg);
  }
  std::string check() const;
  bool causal() const { return mode == "causal"; }
};

enum class AttitudeSource { kPoseLog, kImu, kDefault };

struct PoseLookup {
  std::optional<GeoPose> pose;
  std::string code;    ///< no pose: "empty_log", "before_log", "gap", "beyond_horizon", "heading_unknown",
                       ///< "speed_unknown" (short, for drop counters)
  std::string reason;  ///< no pose: the same in words with the numbers
  double speed_mps = 0.0;
  bool extrapolated = false;         ///< past the newest sample
  bool heading_from_motion = false;  ///< at least one bracketing heading came from motion or a hold
  AttitudeSource attitude = AttitudeSource::kDefault;
  double age_s = 0.0;  ///< time from the nearest pose sample used

  bool ok() const { return pose.has_value(); }
};

class PoseInterpolator {
 public:
  /// Throws std::invalid_argument naming the log when its times do not strictly increase.
  explicit PoseInterpolator(PoseInterpolatorOptions options, PoseLog poses = {}, ImuLog imu = {});

  /// The pose at media time t_s (seconds on the pose log's clock). Never throws.
  PoseLookup at(double t_s) const;
  PoseLookup at(Nanos t_media_ns) const { return at(nsToS(t_media_ns)); }

  /// Appends a sample (live use). Returns what is wrong (empty when accepted): times must increase.
  std::string add(const PoseSample& s);
  std::string addImu(const ImuSample& s);

  const PoseLog& poses() const { return poses_; }
  const ImuLog& imu() const { return imu_; }
  const PoseInterpolatorOptions& options() const { return opt_; }

  /// The heading the interpolator uses at sample i (logged, from motion, or held); nullopt when unknown.
  /// `from_motion` tells whether it came from motion or a hold. Causal mode uses no sample after i.
  std::optional<double> sampleHeading(std::size_t i, bool* from_motion = nullptr) const;

 private:
  PoseLookup atCausal(double t_s) const;
  std::optional<double> headingAt(std::size_t i, bool causal, bool* from_motion) const;
  std::optional<double> motionHeading(std::size_t i, bool causal) const;
  std::optional<double> segmentSpeed(std::size_t a, std::size_t b) const;
  std::optional<double> sampleSpeed(std::size_t i, bool causal) const;
  bool imuAttitude(double t_s, double& pitch_deg, double& roll_deg) const;
  bool imuAttitudeCausal(double t_s, double& pitch_deg, double& roll_deg) const;
  void attitude(double t_s, const PoseSample& a, const PoseSample* b, double f, GeoPose& out,
                PoseLookup& r) const;
  /// Whether t_s (at or after sample `last`, the newest one used) can be extrapolated to, in the causal or
  /// the smooth way: not beyond extrapolation_horizon_s, with a heading at the sample (h) and, past it, a
  /// speed (v). False with `r` a no-pose lookup (code and reason) otherwise; true with r.heading_from_motion
  /// set.
  bool canExtrapolate(double t_s, std::size_t last, bool causal, PoseLookup& r, std::optional<double>& h,
                      std::optional<double>& v) const;
  /// The lookup `r` completed with the pose p (position and heading set) extrapolated from sample `from`:
  /// altitude and attitude from there, the speed v, the age.
  PoseLookup extrapolated(double t_s, const PoseSample& from, GeoPose p, std::optional<double> v,
                          PoseLookup r) const;

  PoseInterpolatorOptions opt_;
  PoseLog poses_;
  ImuLog imu_;
};

}  // namespace sd
