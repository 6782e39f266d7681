#pragma once
// The GPS error as a temporal state (issue 7, fog and mixed weather): where a frame's alignment was measured
// (a database view matched, or the live lanes confirmed an alignment from the poses), the live camera's pose
// that the drawn homography implies (PriorAligner::livePose) minus the GPS pose is a measurement of the GPS
// error. GPS errors are correlated over seconds (multipath, atmosphere), so the next frames' poses are
// corrected by the filtered error before their alignment from the poses is made: it then starts within the
// lane fit's reach instead of a lane or two away.
//
// The state is the error across the road (metres, to the right of the camera's heading) and the heading error
// (degrees), each a first-order Gauss-Markov process: it relaxes to zero with its correlation time and its
// variance grows back to the GPS's own. Along the road nothing is estimated: an alignment's position there
// is ambiguous (dashes repeat; a facade homography hardly tells it), and a 2-D filter fed across-road
// measurements in directions that wobble with the GPS heading turns them into metres along the road. A plain
// value class: one instance per stream, updated by the serial render stage, in frame order.
//
// mode "dead_reckoning" keeps the live camera's own pose as the state instead: the last measured pose, moved
// on by the distance the GPS says the car has travelled (the GPS displacement along the state's heading) and
// turned as the GPS course turned since, not moved across the road with the GPS's position error. The GPS
// error wanders by about 2 m per fix (a 10 s Gauss-Markov error of 5 m), so a correction of the GPS position
// is good for one fix interval; the camera's own line across the road drifts only by the heading's error
// times the distance travelled and by the car's wander in its lane.
#include <deque>
#include <string>

#include "core/geo_pose.h"

namespace sd {

struct GpsOffsetOptions {
  bool enabled = false;  ///< false: poses are used as the GPS gives them (the paper)
  /// "gps_error": the GPS error across the road and of the heading is the state; "dead_reckoning": the live
  /// camera's measured pose is, moved on by the GPS displacement along its heading (see above).
  std::string mode = "gps_error";
  double correlation_s = 10.0;  ///< correlation time of the GPS position error (seconds of media time)
  double sigma_m = 5.0;         ///< its standard deviation across the road when nothing measured it (metres)
  /// Correlation time of the heading error: GPS course comes from the last fixes, so it changes with each.
  double heading_correlation_s = 1.0;
  double sigma_heading_deg = 5.0;  ///< its standard deviation when nothing measured it
  /// Standard deviation of a measurement from an alignment the live lanes confirmed (metres across the road).
  double confirmed_sigma_m = 0.3;
  /// ... from a database view's match drawn without that confirmation (too little live paint to judge).
  double unchecked_sigma_m = 1.0;
  double measured_sigma_heading_deg = 0.5;  ///< standard deviation of a measured heading
  /// A drawn homography whose implied live camera is this far from its height above the road is no
  /// measurement (a fit that squashed the road, not a camera over it).
  double max_height_error_m = 0.3;
  /// While the corrected position's standard deviation is below this, an alignment from the corrected pose
  /// is drawn although the live lanes do not confirm it, as long as they do not contradict it. 0 = never.
  double draw_unconfirmed_below_m = 1.0;
  /// dead_reckoning: the car's wander across its lane, standard deviation growth per square root of a second.
  double lateral_drift_m = 0.3;
  /// dead_reckoning: heading change of the car (the road turning), deg per square root of a second.
  double heading_drift_deg = 1.0;
  /// dead_reckoning: error of the GPS displacement along the road, metres per square root of a second.
  double along_drift_m = 2.0;
  /// dead_reckoning: standard deviation of a measured position along the road (metres).
  double measured_sigma_along_m = 1.5;
  /// dead_reckoning: this long after the last measurement (media seconds) the state is dropped.
  double max_age_s = 5.0;
  /// dead_reckoning: the share of the GPS heading's change since the last measurement the reckoned heading
  /// follows (0: held; 1: turned as the GPS course turned, its noise included).
  double follow_gps_turn = 1.0;
  /// dead_reckoning: a frame's GPS step whose speed differs from the median of the last steps by more than
  /// this (m/s) is a new fix's jump of the GPS error, not motion: the median speed is taken for it. 0 = off.
  double max_speed_jump_mps = 0.0;
  /// dead_reckoning: the reckoned heading turns by the frames' own rotation (observeTurn: the yaw of each
  /// frame-to-frame homography, visual odometry of the heading) where every frame since the last measurement
  /// gave one, instead of by the GPS course's turn (which is the fixes' noise as much as the car's yaw).
  bool visual_turn = false;
  /// visual_turn: up to this many frames in a row whose motion was lost are taken as turning like the frame
  /// before them; one more, and the GPS course's turn is used until the next measurement.
  int visual_turn_max_gap_frames = 0;
  /// visual_turn: a frame's turn is measured only where at least this many of its motion inliers lie in the
  /// upper half of the frame (scenery near the horizon, where the turn is read; fog leaves only the near
  /// road).
  int visual_turn_min_points = 5;
  /// A database view's match with fewer inliers than this is replaced by the alignment from the corrected
  /// pose while that pose is known within draw_unconfirmed_below_m across the road. 0 = never.
  int prefer_reckoned_below_inliers = 0;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("mode", mode);
    v("correlation_s", correlation_s);
    v("sigma_m", sigma_m);
    v("heading_correlation_s", heading_correlation_s);
    v("sigma_heading_deg", sigma_heading_deg);
    v("confirmed_sigma_m", confirmed_sigma_m);
    v("unchecked_sigma_m", unchecked_sigma_m);
    v("measured_sigma_heading_deg", measured_sigma_heading_deg);
    v("max_height_error_m", max_height_error_m);
    v("draw_unconfirmed_below_m", draw_unconfirmed_below_m);
    v("lateral_drift_m", lateral_drift_m);
    v("heading_drift_deg", heading_drift_deg);
    v("along_drift_m", along_drift_m);
    v("measured_sigma_along_m", measured_sigma_along_m);
    v("max_age_s", max_age_s);
    v("follow_gps_turn", follow_gps_turn);
    v("max_speed_jump_mps", max_speed_jump_mps);
    v("visual_turn", visual_turn);
    v("visual_turn_max_gap_frames", visual_turn_max_gap_frames);
    v("visual_turn_min_points", visual_turn_min_points);
    v("prefer_reckoned_below_inliers", prefer_reckoned_below_inliers);
  }
  bool deadReckoning() const { return mode == "dead_reckoning"; }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

class GpsOffset {
 public:
  /// Throws std::invalid_argument with check()'s message for invalid options.
  explicit GpsOffset(GpsOffsetOptions options = {});
  void reset();
  /// A measurement at media time t_s: the GPS pose of that frame and the pose its alignment implies, with the
  /// measurement's standard deviation across the road (metres). Times before the last update count as no
  /// time passed. Never throws.
  void measured(double t_s, const GeoPose& gps, const GeoPose& measured, double sigma_m);
  /// Every frame's GPS pose, in frame order (dead_reckoning: the distance travelled is summed from these
  /// steps, a new fix's jump replaced by the recent speed). Never throws.
  void observe(double t_s, const GeoPose& gps);
  /// Every frame's rotation about the vertical since the previous frame (degrees, to the right), measured
  /// from the images; NaN where it was not (the frame-to-frame motion was lost), which leaves the GPS
  /// course's turn to reckon with until the next measurement. Used with visual_turn. Never throws.
  void observeTurn(double t_s, double yaw_right_deg);
  /// The GPS pose at t_s corrected by the error predicted to t_s (the pose as it is when nothing was
  /// measured). dead_reckoning: the state's pose moved on to t_s, with the GPS pose's height, pitch and roll.
  GeoPose corrected(double t_s, const GeoPose& gps) const;
  /// Standard deviation of the corrected position across the road at t_s (metres; sigma_m when nothing
  /// measured). `gps` is the GPS pose at t_s (dead_reckoning: the distance travelled comes from it).
  double sigmaM(double t_s, const GeoPose& gps) const;
  /// Whether a measurement is held at t_s (dead_reckoning: none after max_age_s).
  bool active(double t_s) const;
  /// The correction at t_s: across the road (metres to the right) and of the heading (degrees), 0 when not
  /// active.
  double lateralM(double t_s, const GeoPose& gps) const;
  double headingDeg(double t_s, const GeoPose& gps) const;
  const GpsOffsetOptions& options() const { return opt_; }

 private:
  struct Axis {
    double x = 0, var = 0;
  };
  Axis predict(const Axis& a, double dt, double tau, double sigma) const;
  static void update(Axis& a, double z, double var_z);
  double dt(double t_s) const { return t_s > t_s_ ? t_s - t_s_ : 0.0; }

  /// dead_reckoning: the camera's pose and the variances of its position across and along its heading and of
  /// its heading, moved on to t_s along the GPS displacement since the last measurement.
  struct Reckoned {
    GeoPose pose;
    double var_lateral = 0, var_along = 0, var_heading = 0;  // m^2, m^2, deg^2
  };
  Reckoned reckon(double t_s, const GeoPose& gps) const;
  void measuredReckoning(double t_s, const GeoPose& gps, const GeoPose& m, double sigma_m);

  GpsOffsetOptions opt_;
  bool active_ = false;
  double t_s_ = 0;
  Axis lateral_, heading_;
  Reckoned state_;  // dead_reckoning, at t_s_
  GeoPose gps_at_state_;
  // The odometer (dead_reckoning with max_speed_jump_mps): distance summed over the observed GPS steps.
  bool observed_ = false;
  GeoPose last_obs_;
  double last_obs_t_s_ = 0, odometer_m_ = 0, odometer_at_state_m_ = 0;
  bool odometer_at_state_ = false;
  std::deque<double> speeds_;
  // The visual turn (dead_reckoning with visual_turn): the frames' yaw summed, and whether every frame since
  // the state gave one.
  double yaw_sum_deg_ = 0, yaw_at_state_deg_ = 0, last_yaw_t_s_ = 0, last_yaw_deg_ = 0;
  static constexpr int kNoYawYet = 1 << 30;
  int yaw_missing_ = kNoYawYet;  // frames in a row without their own yaw since the last one that had it
  bool yaw_observed_ = false, yaw_unbroken_ = false;
};

}  // namespace sd
