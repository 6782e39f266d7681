#include "stages/pose_interpolator.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "core/geodesy.h"

namespace sd {

namespace {

std::string fmt(const char* f, double a, double b = 0, double c = 0) {
  char buf[200];
  std::snprintf(buf, sizeof buf, f, a, b, c);
  return buf;
}

PoseLookup noPose(const char* code, std::string reason) {
  PoseLookup r;
  r.code = code;
  r.reason = std::move(reason);
  return r;
}

double lerp(double a, double b, double f) { return a + f * (b - a); }

}  // namespace

std::string PoseInterpolatorOptions::check() const {
  if (mode != "causal" && mode != "smooth") return "mode must be causal or smooth (got '" + mode + "')";
  if (!(max_heading_rate_deg_s > 0)) return "max_heading_rate_deg_s must be > 0";
  if (!(turn_rate_window_s >= 0)) return "turn_rate_window_s must be >= 0";
  if (!(max_gap_s > 0)) return "max_gap_s must be > 0 (got " + std::to_string(max_gap_s) + ")";
  if (!(extrapolation_horizon_s >= 0)) return "extrapolation_horizon_s must be >= 0";
  if (!(turn_horizon_s >= 0)) return "turn_horizon_s must be >= 0";
  if (!(min_speed_for_heading_mps >= 0)) return "min_speed_for_heading_mps must be >= 0";
  if (!(heading_hold_s >= 0)) return "heading_hold_s must be >= 0";
  if (!(max_imu_gap_s > 0)) return "max_imu_gap_s must be > 0";
  if (!(std::abs(default_pitch_deg) <= 90)) return "default_pitch_deg must be within [-90, 90]";
  if (!(std::abs(default_roll_deg) <= 180)) return "default_roll_deg must be within [-180, 180]";
  return {};
}

PoseInterpolator::PoseInterpolator(PoseInterpolatorOptions options, PoseLog poses, ImuLog imu)
    : opt_(options), poses_(std::move(poses)), imu_(std::move(imu)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("pose interpolator: " + err);
  for (std::size_t i = 1; i < poses_.samples.size(); ++i) {
    if (!(poses_.samples[i].t_s > poses_.samples[i - 1].t_s)) {
      throw std::invalid_argument(poses_.source + ": pose sample " + std::to_string(i) +
                                  " does not increase in time");
    }
  }
  for (std::size_t i = 1; i < imu_.samples.size(); ++i) {
    if (!(imu_.samples[i].t_s > imu_.samples[i - 1].t_s)) {
      throw std::invalid_argument(imu_.source + ": IMU sample " + std::to_string(i) +
                                  " does not increase in time");
    }
  }
}

std::string PoseInterpolator::add(const PoseSample& s) {
  if (!poses_.samples.empty() && !(s.t_s > poses_.samples.back().t_s)) {
    return fmt("pose sample at %.6f s does not follow the newest one at %.6f s", s.t_s,
               poses_.samples.back().t_s);
  }
  if (!(std::abs(s.lat_deg) <= 90) || !(std::abs(s.lon_deg) <= 180))
    return "pose sample outside lat/lon range";
  poses_.samples.push_back(s);
  if (poses_.samples.back().heading_deg) poses_.samples.back().heading_deg = wrap360(*s.heading_deg);
  return {};
}

std::string PoseInterpolator::addImu(const ImuSample& s) {
  if (!imu_.samples.empty() && !(s.t_s > imu_.samples.back().t_s)) {
    return fmt("IMU sample at %.6f s does not follow the newest one at %.6f s", s.t_s,
               imu_.samples.back().t_s);
  }
  imu_.samples.push_back(s);
  return {};
}

std::optional<double> PoseInterpolator::segmentSpeed(std::size_t a, std::size_t b) const {
  const PoseSample& sa = poses_.samples[a];
  const PoseSample& sb = poses_.samples[b];
  const double dt = sb.t_s - sa.t_s;
  if (!(dt > 0) || dt > opt_.max_gap_s) return std::nullopt;
  return distanceM(sa.lat_deg, sa.lon_deg, sb.lat_deg, sb.lon_deg) / dt;
}

std::optional<double> PoseInterpolator::sampleSpeed(std::size_t i, bool causal) const {
  const PoseSample& s = poses_.samples[i];
  if (s.speed_mps) return s.speed_mps;
  const std::size_t n = poses_.samples.size();
  std::optional<double> before = i > 0 ? segmentSpeed(i - 1, i) : std::nullopt;
  std::optional<double> after = !causal && i + 1 < n ? segmentSpeed(i, i + 1) : std::nullopt;
  if (before && after) return 0.5 * (*before + *after);
  return before ? before : after;
}

std::optional<double> PoseInterpolator::motionHeading(std::size_t i, bool causal) const {
  const std::size_t n = poses_.samples.size();
  const double t = poses_.samples[i].t_s;
  std::size_t j = i, k = i;
  if (i > 0 && t - poses_.samples[i - 1].t_s <= opt_.max_gap_s) j = i - 1;
  if (!causal && i + 1 < n && poses_.samples[i + 1].t_s - t <= opt_.max_gap_s) k = i + 1;
  if (j == k) return std::nullopt;
  const PoseSample& a = poses_.samples[j];
  const PoseSample& b = poses_.samples[k];
  const double d = distanceM(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
  // Also at speed 0 a bearing needs some distance: below a millimetre it is numerical noise.
  if (d < 1e-3 || d / (b.t_s - a.t_s) < opt_.min_speed_for_heading_mps) return std::nullopt;
  return bearingDeg(a.lat_deg, a.lon_deg, b.lat_deg, b.lon_deg);
}

std::optional<double> PoseInterpolator::sampleHeading(std::size_t i, bool* from_motion) const {
  return headingAt(i, opt_.causal(), from_motion);
}

std::optional<double> PoseInterpolator::headingAt(std::size_t i, bool causal, bool* from_motion) const {
  if (from_motion) *from_motion = false;
  if (i >= poses_.samples.size()) return std::nullopt;
  // The heading of sample j without a hold: the logged course while moving, else the bearing of motion.
  auto direct = [&](std::size_t j, bool& motion) -> std::optional<double> {
    const PoseSample& s = poses_.samples[j];
    const std::optional<double> v = s.speed_mps;
    const bool slow = v && *v < opt_.min_speed_for_heading_mps;
    if (s.heading_deg && !slow) return s.heading_deg;
    if (slow) return std::nullopt;
    motion = true;
    return motionHeading(j, causal);
  };
  bool motion = false;
  if (auto h = direct(i, motion)) {
    if (from_motion) *from_motion = motion;
    return h;
  }
  const double t = poses_.samples[i].t_s;
  for (std::size_t j = i; j-- > 0 && t - poses_.samples[j].t_s <= opt_.heading_hold_s;) {
    bool m = false;
    if (auto h = direct(j, m)) {
      if (from_motion) *from_motion = true;
      return h;
    }
  }
  return std::nullopt;
}

bool PoseInterpolator::imuAttitude(double t, double& pitch, double& roll) const {
  const auto& s = imu_.samples;
  if (s.empty()) return false;
  if (t <= s.front().t_s) {
    if (s.front().t_s - t > opt_.max_imu_gap_s) return false;
    pitch = s.front().pitch_deg;
    roll = s.front().roll_deg;
    return true;
  }
  if (t >= s.back().t_s) {
    if (t - s.back().t_s > opt_.max_imu_gap_s) return false;
    pitch = s.back().pitch_deg;
    roll = s.back().roll_deg;
    return true;
  }
  const auto it =
      std::upper_bound(s.begin(), s.end(), t, [](double v, const ImuSample& x) { return v < x.t_s; });
  const ImuSample& b = *it;
  const ImuSample& a = *(it - 1);
  if (b.t_s - a.t_s > opt_.max_imu_gap_s) return false;
  const double f = (t - a.t_s) / (b.t_s - a.t_s);
  pitch = lerp(a.pitch_deg, b.pitch_deg, f);
  roll = a.roll_deg + f * angleDiffDeg(a.roll_deg, b.roll_deg);
  return true;
}

bool PoseInterpolator::imuAttitudeCausal(double t, double& pitch, double& roll) const {
  const auto& s = imu_.samples;
  const auto it =
      std::upper_bound(s.begin(), s.end(), t, [](double v, const ImuSample& x) { return v < x.t_s; });
  if (it == s.begin()) return false;  // no IMU sample at or before t
  const ImuSample& a = *(it - 1);
  if (t - a.t_s > opt_.max_imu_gap_s) return false;
  pitch = a.pitch_deg;
  roll = a.roll_deg;
  return true;
}

void PoseInterpolator::attitude(double t, const PoseSample& a, const PoseSample* b, double f, GeoPose& out,
                                PoseLookup& r) const {
  double imu_pitch = 0, imu_roll = 0;
  const bool have_imu =
      opt_.causal() ? imuAttitudeCausal(t, imu_pitch, imu_roll) : imuAttitude(t, imu_pitch, imu_roll);
  if (a.pitch_deg && (!b || b->pitch_deg)) {
    out.pitch_deg = b ? lerp(*a.pitch_deg, *b->pitch_deg, f) : *a.pitch_deg;
    r.attitude = AttitudeSource::kPoseLog;
  } else if (have_imu) {
    out.pitch_deg = imu_pitch;
    r.attitude = AttitudeSource::kImu;
  } else {
    out.pitch_deg = opt_.default_pitch_deg;
    r.attitude = AttitudeSource::kDefault;
  }
  if (a.roll_deg && (!b || b->roll_deg)) {
    out.roll_deg = b ? *a.roll_deg + f * angleDiffDeg(*a.roll_deg, *b->roll_deg) : *a.roll_deg;
  } else {
    out.roll_deg = have_imu ? imu_roll : opt_.default_roll_deg;
  }
}

bool PoseInterpolator::canExtrapolate(double t, std::size_t last, bool causal, PoseLookup& r,
                                      std::optional<double>& h, std::optional<double>& v) const {
  const PoseSample& L = poses_.samples[last];
  const double dt = t - L.t_s;
  if (dt > opt_.extrapolation_horizon_s) {
    r = noPose("beyond_horizon",
               fmt(causal ? "t = %.6f s is %.3f s after the newest fix before it (horizon %.3f s)"
                          : "t = %.6f s is %.3f s after the newest pose sample (horizon %.3f s)",
                   t, dt, opt_.extrapolation_horizon_s));
    return false;
  }
  h = headingAt(last, causal, &r.heading_from_motion);
  if (!h) {
    r = noPose("heading_unknown", fmt("no heading at the newest pose sample (t = %.6f s)", L.t_s));
    return false;
  }
  v = sampleSpeed(last, causal);
  if (!v && dt > 0) {
    r = noPose("speed_unknown", fmt(causal ? "cannot predict %.3f s ahead: no speed at the newest pose sample"
                                           : "cannot extrapolate %.3f s: no speed at the newest pose sample",
                                    dt));
    return false;
  }
  return true;
}

PoseLookup PoseInterpolator::extrapolated(double t, const PoseSample& from, GeoPose p,
                                          std::optional<double> v, PoseLookup r) const {
  const double dt = t - from.t_s;
  p.alt_m = from.alt_m.value_or(0.0);
  attitude(t, from, nullptr, 0.0, p, r);
  r.pose = p;
  r.speed_mps = v.value_or(0.0);
  r.extrapolated = dt > 0;
  r.age_s = dt;
  return r;
}

PoseLookup PoseInterpolator::atCausal(double t) const {
  const auto& s = poses_.samples;
  // The newest fix at or before t; nothing after it is looked at.
  const auto it =
      std::upper_bound(s.begin(), s.end(), t, [](double v, const PoseSample& x) { return v < x.t_s; });
  if (it == s.begin()) {
    return noPose("before_log",
                  fmt("t = %.6f s is %.3f s before the first pose sample", t, s.front().t_s - t));
  }
  const auto last = static_cast<std::size_t>(it - s.begin()) - 1;
  const PoseSample& L = s[last];
  const double dt = t - L.t_s;
  PoseLookup r;
  std::optional<double> h, v;
  if (!canExtrapolate(t, last, true, r, h, v)) return r;
  // Heading rate of the newest two fixes (both causal headings), for a constant-turn prediction.
  double rate_deg_s = 0;
  if (opt_.predict_turn && last > 0 && v && *v >= opt_.min_speed_for_heading_mps) {
    // Over the fixes up to turn_rate_window_s back (at least the previous one), none farther than max_gap_s
    // from the next: a longer baseline averages the course's noise.
    std::size_t k = last - 1;
    while (k > 0 && L.t_s - s[k - 1].t_s <= opt_.turn_rate_window_s &&
           s[k].t_s - s[k - 1].t_s <= opt_.max_gap_s)
      --k;
    const double seg = L.t_s - s[k].t_s;
    if (seg > 0 && s[k + 1].t_s - s[k].t_s <= opt_.max_gap_s) {
      if (const std::optional<double> hp = headingAt(k, true, nullptr)) {
        rate_deg_s = std::clamp(angleDiffDeg(*hp, *h) / seg, -opt_.max_heading_rate_deg_s,
                                opt_.max_heading_rate_deg_s);
      }
    }
  }
  GeoPose p;
  LatLon ll{L.lat_deg, L.lon_deg};
  // The turn lasts turn_horizon_s at most; straight on after it.
  const double turn_dt = std::min(dt, opt_.turn_horizon_s);
  const double turn_deg = rate_deg_s * turn_dt;
  if (dt > 0 && *v > 0) {
    const double turn_rad = turn_deg * M_PI / 180.0;
    // Chord of the circular arc of length v*turn_dt turning by turn_rad, along the mean heading.
    const double arc = *v * turn_dt;
    const double chord = std::abs(turn_rad) > 1e-9 ? arc * std::sin(turn_rad / 2) / (turn_rad / 2) : arc;
    if (chord > 0) ll = destination(L.lat_deg, L.lon_deg, wrap360(*h + turn_deg / 2), chord);
    if (dt > turn_dt) ll = destination(ll.lat_deg, ll.lon_deg, wrap360(*h + turn_deg), *v * (dt - turn_dt));
  }
  p.lat_deg = ll.lat_deg;
  p.lon_deg = ll.lon_deg;
  p.heading_deg = wrap360(*h + turn_deg);
  return extrapolated(t, L, p, v, r);
}

PoseLookup PoseInterpolator::at(double t) const {
  const auto& s = poses_.samples;
  if (s.empty()) return noPose("empty_log", "the pose log is empty");
  if (!std::isfinite(t)) return noPose("before_log", "frame time is not a number");
  if (opt_.causal()) return atCausal(t);
  if (t < s.front().t_s) {
    return noPose("before_log",
                  fmt("t = %.6f s is %.3f s before the first pose sample", t, s.front().t_s - t));
  }
  const auto it =
      std::upper_bound(s.begin(), s.end(), t, [](double v, const PoseSample& x) { return v < x.t_s; });
  const auto b = static_cast<std::size_t>(it - s.begin());

  if (b == s.size()) {  // at or after the newest sample: extrapolate
    const std::size_t last = s.size() - 1;
    const PoseSample& L = s[last];
    const double dt = t - L.t_s;
    PoseLookup r;
    std::optional<double> h, v;
    if (!canExtrapolate(t, last, false, r, h, v)) return r;
    GeoPose p;
    const LatLon ll = dt > 0 ? destination(L.lat_deg, L.lon_deg, *h, *v * dt) : LatLon{L.lat_deg, L.lon_deg};
    p.lat_deg = ll.lat_deg;
    p.lon_deg = ll.lon_deg;
    p.heading_deg = *h;
    return extrapolated(t, L, p, v, r);
  }

  const std::size_t a = b - 1;
  const PoseSample& A = s[a];
  const PoseSample& B = s[b];
  const double span = B.t_s - A.t_s;
  if (span > opt_.max_gap_s) {
    return noPose("gap", fmt("t = %.6f s falls in a gap of %.3f s between pose samples (max_gap_s %.3f)", t,
                             span, opt_.max_gap_s));
  }
  PoseLookup r;
  bool motion_a = false, motion_b = false;
  const std::optional<double> ha = sampleHeading(a, &motion_a);
  const std::optional<double> hb = sampleHeading(b, &motion_b);
  if (!ha || !hb) {
    return noPose("heading_unknown", fmt("no heading at the pose sample at %.6f s (stationary or no course)",
                                         !ha ? A.t_s : B.t_s));
  }
  const double f = (t - A.t_s) / span;
  GeoPose p;
  const LatLon ll = interpolateGeodesic(A.lat_deg, A.lon_deg, B.lat_deg, B.lon_deg, f);
  p.lat_deg = ll.lat_deg;
  p.lon_deg = ll.lon_deg;
  if (A.alt_m && B.alt_m) {
    p.alt_m = lerp(*A.alt_m, *B.alt_m, f);
  } else {
    p.alt_m = A.alt_m ? *A.alt_m : B.alt_m.value_or(0.0);
  }
  p.heading_deg = wrap360(*ha + f * angleDiffDeg(*ha, *hb));
  attitude(t, A, &B, f, p, r);
  if (A.speed_mps && B.speed_mps) {
    r.speed_mps = lerp(*A.speed_mps, *B.speed_mps, f);
  } else {
    r.speed_mps = segmentSpeed(a, b).value_or(0.0);
  }
  r.pose = p;
  r.heading_from_motion = motion_a || motion_b;
  r.age_s = std::min(t - A.t_s, B.t_s - t);
  return r;
}

}  // namespace sd
