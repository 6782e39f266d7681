#include "io/imu_input.h"

#include <algorithm>
#include <cmath>
#include <deque>
#include <numbers>

#include "core/units.h"
#include "io/csv.h"

namespace sd {

namespace {

bool has(const std::vector<std::string>& h, const char* name) {
  return std::find(h.begin(), h.end(), name) != h.end();
}

void checkTime(const CsvReader& csv, int col, double t, std::optional<double>& last) {
  if (last && !(t > *last))
    throw CsvError(csv.where(col) + ": t_s " + csv.text(col) + " does not increase (previous " +
                   std::to_string(*last) + ")");
  last = t;
}
}  // namespace

std::string imuLayout(const std::vector<std::string>& h) {
  if (!has(h, "t_s")) return {};
  if (has(h, "pitch_deg") && has(h, "roll_deg")) return "attitude";
  if (has(h, "qw") && has(h, "qx") && has(h, "qy") && has(h, "qz")) return "quaternion";
  if (has(h, "ax") && has(h, "ay") && has(h, "az")) return "accelerometer";
  return {};
}

void quaternionPitchRoll(double qw, double qx, double qy, double qz, double& pitch_deg, double& roll_deg) {
  // R = R_ned_body; its third row (the down axis in body coordinates) gives pitch and roll
  const double r20 = 2 * (qx * qz - qw * qy);
  const double r21 = 2 * (qy * qz + qw * qx);
  const double r22 = 1 - 2 * (qx * qx + qy * qy);
  pitch_deg = std::asin(std::clamp(-r20, -1.0, 1.0)) / kDegToRad;
  roll_deg = std::atan2(r21, r22) / kDegToRad;
}

void gravityPitchRoll(double ax, double ay, double az, double& pitch_deg, double& roll_deg) {
  pitch_deg = std::atan2(ax, std::hypot(ay, az)) / kDegToRad;
  roll_deg = std::atan2(-ay, -az) / kDegToRad;
}

ImuLog readImuInput(const std::string& path, const ImuInputOptions& options) {
  CsvReader csv(path);
  const std::string layout = imuLayout(csv.header());
  if (layout.empty()) {
    std::string cols;
    for (const auto& c : csv.header()) cols += (cols.empty() ? "" : ",") + c;
    throw CsvError(path + ":1: not an IMU log (columns: " + cols +
                   "); expected t_s,pitch_deg,roll_deg or t_s,qw,qx,qy,qz or t_s,ax,ay,az");
  }
  if (layout == "attitude") return readImuLog(path);
  ImuLog log;
  log.source = path;
  const int c_t = csv.column("t_s");
  std::optional<double> last;
  if (layout == "quaternion") {
    const int cw = csv.column("qw"), cx = csv.column("qx"), cy = csv.column("qy"), cz = csv.column("qz");
    while (csv.next()) {
      ImuSample s;
      s.t_s = csv.number(c_t);
      checkTime(csv, c_t, s.t_s, last);
      const double w = csv.number(cw), x = csv.number(cx), y = csv.number(cy), z = csv.number(cz);
      const double n = std::sqrt(w * w + x * x + y * y + z * z);
      if (std::abs(n - 1) > 0.01)
        throw CsvError(csv.where(cw) + ": the quaternion's length is " + std::to_string(n) + ", not 1");
      quaternionPitchRoll(w / n, x / n, y / n, z / n, s.pitch_deg, s.roll_deg);
      log.samples.push_back(s);
    }
  } else {
    if (!(options.accel_window_s >= 0))
      throw std::invalid_argument(path + ": accel_window_s must not be negative");
    const int cx = csv.column("ax"), cy = csv.column("ay"), cz = csv.column("az");
    struct Row {
      double t, x, y, z;
    };
    std::deque<Row> window;  // the trailing window
    double sx = 0, sy = 0, sz = 0;
    // the vehicle's acceleration along x from the speed log, causal: the speed change over the trailing
    // window
    std::vector<std::pair<double, double>> speeds;
    if (options.speed_log)
      for (const auto& p : options.speed_log->samples)
        if (p.speed_mps) speeds.emplace_back(p.t_s, *p.speed_mps);
    auto speedAt = [&](double t) -> std::optional<double> {
      auto it = std::upper_bound(speeds.begin(), speeds.end(), t,
                                 [](double v, const std::pair<double, double>& s) { return v < s.first; });
      if (it == speeds.begin()) return std::nullopt;
      return (it - 1)->second;
    };
    auto timeOf = [&](double t) -> std::optional<double> {
      auto it = std::upper_bound(speeds.begin(), speeds.end(), t,
                                 [](double v, const std::pair<double, double>& s) { return v < s.first; });
      if (it == speeds.begin()) return std::nullopt;
      return (it - 1)->first;
    };
    while (csv.next()) {
      Row r{csv.number(c_t), csv.number(cx), csv.number(cy), csv.number(cz)};
      checkTime(csv, c_t, r.t, last);
      if (std::hypot(r.x, r.y, r.z) < 1.0)
        throw CsvError(csv.whereLine() + ": specific force of " + std::to_string(std::hypot(r.x, r.y, r.z)) +
                       " m/s^2: not an accelerometer in m/s^2 (1 g is 9.81)");
      window.push_back(r);
      sx += r.x;
      sy += r.y;
      sz += r.z;
      while (window.front().t < r.t - options.accel_window_s) {
        sx -= window.front().x;
        sy -= window.front().y;
        sz -= window.front().z;
        window.pop_front();
      }
      const double n = static_cast<double>(window.size());
      double ax = sx / n;
      if (!speeds.empty()) {  // speed change over the trailing window, between the fixes at its two ends
        const auto v1 = speedAt(r.t), v0 = speedAt(r.t - std::max(options.accel_window_s, 1.0));
        const auto t1 = timeOf(r.t), t0 = timeOf(r.t - std::max(options.accel_window_s, 1.0));
        if (v1 && v0 && t1 && t0 && *t1 > *t0) ax -= (*v1 - *v0) / (*t1 - *t0);
      }
      ImuSample s;
      s.t_s = r.t;
      gravityPitchRoll(ax, sy / n, sz / n, s.pitch_deg, s.roll_deg);
      log.samples.push_back(s);
    }
  }
  if (log.samples.empty()) throw CsvError(path + ": no IMU rows after the header");
  return log;
}

}  // namespace sd
