#include "stages/alignment_state.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace sd {

std::string AlignmentStateOptions::check() const {
  if (!(half_life_s > 0 && std::isfinite(half_life_s))) return "half_life_s must be > 0";
  if (!(lost_below >= 0 && lost_below < 1)) return "lost_below must be in [0, 1)";
  if (!(fade_below >= lost_below && fade_below <= 1)) return "fade_below must be in [lost_below, 1]";
  return {};
}

AlignmentState::AlignmentState(AlignmentStateOptions options) : opt_(std::move(options)) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("track: " + err);
}

void AlignmentState::reset() {
  active_ = false;
  confidence_ = 0;
  measured_conf_ = 0;
}

void AlignmentState::measured(double t_s, double quality) {
  active_ = true;
  measured_t_s_ = t_s;
  measured_conf_ = std::isfinite(quality) ? std::clamp(quality, 0.0, 1.0) : 0.0;
  confidence_ = measured_conf_;
}

double AlignmentState::predicted(double t_s) {
  if (!active_) return 0.0;
  const double dt = std::max(0.0, t_s - measured_t_s_);
  confidence_ = measured_conf_ * std::exp2(-dt / opt_.half_life_s);
  return confidence_;
}

double AlignmentState::opacity() const {
  if (!usable()) return 0.0;
  if (confidence_ >= opt_.fade_below) return 1.0;
  const double span = opt_.fade_below - opt_.lost_below;
  return span > 0 ? std::clamp((confidence_ - opt_.lost_below) / span, 0.0, 1.0) : 1.0;
}

}  // namespace sd
