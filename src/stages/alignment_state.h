#pragma once
// The temporal state of the drawn alignment (issue 8): how much it can still be trusted.
//
// A measurement (a relocalization, or tracking on the frame) sets the confidence to its quality; while
// nothing measures the alignment (it is only predicted by the frame-to-frame motion) the confidence decays
// with a half-life in media time. The overlay is drawn at full opacity down to fade_below, fades linearly to
// nothing at lost_below, and below that the alignment is lost: it is dropped rather than drawn wrong.
// A plain value class: one instance per stream, updated by the serial render stage, in frame order.
#include <cstdint>
#include <string>

namespace sd {

struct AlignmentStateOptions {
  double half_life_s = 0.5;  ///< the confidence halves every this many seconds while nothing measures it
  double fade_below = 0.5;   ///< below this confidence the overlay fades (opacity 1 at it, 0 at lost_below)
  double lost_below = 0.2;   ///< below this the alignment is lost (not drawn, a relocalization is needed)

  template <class V>
  void visit(V& v) {
    v("half_life_s", half_life_s);
    v("fade_below", fade_below);
    v("lost_below", lost_below);
  }
  std::string check() const;
};

class AlignmentState {
 public:
  explicit AlignmentState(AlignmentStateOptions options = {});
  /// No alignment (start, a lost track, an alignment the live lanes reject).
  void reset();
  /// Measured at media time t_s with quality in [0, 1] (clamped): the confidence becomes the quality.
  void measured(double t_s, double quality);
  /// Not measured at t_s (predicted by motion only): the confidence decays from the last measurement.
  /// Returns the new confidence. Times before the last update count as no time passed.
  double predicted(double t_s);
  bool active() const { return active_; }
  /// 0 when there is no alignment.
  double confidence() const { return active_ ? confidence_ : 0.0; }
  /// Active and at or above lost_below.
  bool usable() const { return active_ && confidence_ >= opt_.lost_below; }
  /// Overlay opacity in [0, 1]: 1 from fade_below up, linear down to 0 at lost_below, 0 when not usable.
  double opacity() const;
  /// Seconds from the last measurement to t_s (0 when not active).
  double sinceMeasured(double t_s) const {
    return active_ && t_s > measured_t_s_ ? t_s - measured_t_s_ : 0.0;
  }
  const AlignmentStateOptions& options() const { return opt_; }

 private:
  AlignmentStateOptions opt_;
  bool active_ = false;
  double confidence_ = 0;     // the last measurement decayed to the last predicted() time
  double measured_t_s_ = 0;   // last measurement
  double measured_conf_ = 0;  // its quality
};

}  // namespace sd
