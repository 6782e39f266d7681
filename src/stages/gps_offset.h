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
#include <string>

#include "core/geo_pose.h"

namespace sd {

struct GpsOffsetOptions {
  bool enabled = false;         ///< false: poses are used as the GPS gives them (the paper)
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

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("correlation_s", correlation_s);
    v("sigma_m", sigma_m);
    v("heading_correlation_s", heading_correlation_s);
    v("sigma_heading_deg", sigma_heading_deg);
    v("confirmed_sigma_m", confirmed_sigma_m);
    v("unchecked_sigma_m", unchecked_sigma_m);
    v("measured_sigma_heading_deg", measured_sigma_heading_deg);
    v("max_height_error_m", max_height_error_m);
    v("draw_unconfirmed_below_m", draw_unconfirmed_below_m);
  }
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
  /// The GPS pose at t_s corrected by the error predicted to t_s (the pose as it is when nothing was
  /// measured).
  GeoPose corrected(double t_s, const GeoPose& gps) const;
  /// Standard deviation of the corrected position across the road at t_s (metres; sigma_m when nothing
  /// measured).
  double sigmaM(double t_s) const;
  bool active() const { return active_; }
  /// The correction at t_s: across the road (metres to the right) and of the heading (degrees), 0 when not
  /// active.
  double lateralM(double t_s) const;
  double headingDeg(double t_s) const;
  const GpsOffsetOptions& options() const { return opt_; }

 private:
  struct Axis {
    double x = 0, var = 0;
  };
  Axis predict(const Axis& a, double dt, double tau, double sigma) const;
  static void update(Axis& a, double z, double var_z);
  double dt(double t_s) const { return t_s > t_s_ ? t_s - t_s_ : 0.0; }

  GpsOffsetOptions opt_;
  bool active_ = false;
  double t_s_ = 0;
  Axis lateral_, heading_;
};

}  // namespace sd
