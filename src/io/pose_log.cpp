#include "io/pose_log.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/rotation.h"
#include "core/units.h"
#include "io/csv.h"
#include "io/poses/comma2k19.h"
#include "io/poses/generic_csv.h"
#include "io/poses/gopro.h"

namespace sd {

namespace {

void checkIncreasing(const CsvReader& csv, int col, double t, const std::vector<double>& times) {
  if (!times.empty() && !(t > times.back())) {
    char buf[120];
    std::snprintf(buf, sizeof buf, ": time %.6f does not increase (previous row %.6f)", t, times.back());
    throw CsvError(csv.where(col) + buf);
  }
}

// Empty or unusable input is an error, never an empty success: a log with a header and no rows would
// replay a whole drive with no pose (or no IMU) and say nothing.
template <class Log>
Log requireRows(Log log, const std::string& what) {
  if (log.samples.empty()) throw CsvError(log.source + ": " + what);
  return log;
}

std::string cell(const std::optional<double>& v, const char* fmt) {
  if (!v) return {};
  char buf[64];
  std::snprintf(buf, sizeof buf, fmt, *v);
  return buf;
}

std::ofstream openOut(const std::string& path) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  return out;
}

// Centred moving average of y(t) over a window of w seconds; t increasing.
std::vector<double> movingAverage(const std::vector<double>& t, const std::vector<double>& y, double w) {
  std::vector<double> out(y.size());
  std::size_t lo = 0, hi = 0;
  double sum = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    while (hi < y.size() && t[hi] <= t[i] + w / 2) sum += y[hi++];
    while (lo < hi && t[lo] < t[i] - w / 2) sum -= y[lo++];
    out[i] = sum / static_cast<double>(hi - lo);
  }
  return out;
}

// Linear interpolation of y(t) at tq, held at the ends.
double interp(const std::vector<double>& t, const std::vector<double>& y, double tq) {
  if (tq <= t.front()) return y.front();
  if (tq >= t.back()) return y.back();
  const auto it = std::upper_bound(t.begin(), t.end(), tq);
  const auto b = static_cast<std::size_t>(it - t.begin());
  const std::size_t a = b - 1;
  const double f = (tq - t[a]) / (t[b] - t[a]);
  return y[a] + f * (y[b] - y[a]);
}

}  // namespace

PoseLog readPoseLog(const std::string& path) {
  return readGenericCsvFile(path).poses;  // the generic CSV reader, stopping at the first bad line
}

ImuLog readImuLog(const std::string& path) {
  CsvReader csv(path);
  const int c_t = csv.column("t_s"), c_pitch = csv.column("pitch_deg"), c_roll = csv.column("roll_deg");
  ImuLog log;
  log.source = path;
  std::vector<double> times;
  while (csv.next()) {
    ImuSample s;
    s.t_s = csv.number(c_t);
    checkIncreasing(csv, c_t, s.t_s, times);
    s.pitch_deg = csv.number(c_pitch);
    s.roll_deg = csv.number(c_roll);
    if (std::abs(s.pitch_deg) > 90.0) {
      throw CsvError(csv.where(c_pitch) + ": pitch " + csv.text(c_pitch) + " outside [-90, 90]");
    }
    times.push_back(s.t_s);
    log.samples.push_back(s);
  }
  return requireRows(std::move(log), "no IMU rows after the header");
}

void writePoseLog(const std::string& path, const PoseLog& log) {
  std::ofstream out = openOut(path);
  out << "t_s,lat,lon,alt_m,heading_deg,pitch_deg,roll_deg,speed_mps,accuracy_m\n";
  char buf[128];
  for (const auto& s : log.samples) {
    std::snprintf(buf, sizeof buf, "%.9f,%.9f,%.9f", s.t_s, s.lat_deg, s.lon_deg);
    out << buf << ',' << cell(s.alt_m, "%.4f") << ',' << cell(s.heading_deg, "%.6f") << ','
        << cell(s.pitch_deg, "%.6f") << ',' << cell(s.roll_deg, "%.6f") << ',' << cell(s.speed_mps, "%.6f")
        << ',' << cell(s.accuracy_m, "%.4f") << '\n';
  }
  if (!out.flush()) throw std::runtime_error(path + ": write failed");
}

void writeImuLog(const std::string& path, const ImuLog& log) {
  std::ofstream out = openOut(path);
  out << "t_s,pitch_deg,roll_deg\n";
  char buf[128];
  for (const auto& s : log.samples) {
    std::snprintf(buf, sizeof buf, "%.9f,%.6f,%.6f\n", s.t_s, s.pitch_deg, s.roll_deg);
    out << buf;
  }
  if (!out.flush()) throw std::runtime_error(path + ": write failed");
}

PoseLog poseLogFromComma2k19Gnss(const std::string& gnss_csv) {
  return readComma2k19GnssFile(gnss_csv).poses;
}

std::vector<FusedFramePose> readComma2k19FramesPose(const std::string& frames_pose_csv) {
  CsvReader csv(frames_pose_csv);
  const int c_t = csv.column("t_boot_s");
  const int c_x = csv.column("x_m"), c_y = csv.column("y_m"), c_z = csv.column("z_m");
  const int c_vx = csv.column("vx_mps"), c_vy = csv.column("vy_mps"), c_vz = csv.column("vz_mps");
  const int c_qw = csv.column("qw"), c_qx = csv.column("qx"), c_qy = csv.column("qy"),
            c_qz = csv.column("qz");
  std::vector<FusedFramePose> out;
  std::vector<double> times;
  while (csv.next()) {
    FusedFramePose f;
    f.t_s = csv.number(c_t);
    checkIncreasing(csv, c_t, f.t_s, times);
    times.push_back(f.t_s);
    f.ecef_m = {csv.number(c_x), csv.number(c_y), csv.number(c_z)};
    f.ecef_vel_mps = {csv.number(c_vx), csv.number(c_vy), csv.number(c_vz)};
    f.speed_mps = f.ecef_vel_mps.norm();
    double h = 0;
    const LatLon ll = ecefToGeo(f.ecef_m, &h);
    f.pose.lat_deg = ll.lat_deg;
    f.pose.lon_deg = ll.lon_deg;
    f.pose.alt_m = h;
    const double qw = csv.number(c_qw), qx = csv.number(c_qx), qy = csv.number(c_qy), qz = csv.number(c_qz);
    const double qn = std::sqrt(qw * qw + qx * qx + qy * qy + qz * qz);
    if (std::abs(qn - 1.0) > 1e-3)
      throw CsvError(csv.where(c_qw) + ": orientation quaternion is not of unit length");
    const Eigen::Matrix3d R_ecef_dev = quaternionToMatrix(qw, qx, qy, qz);
    // Rows of the ECEF -> ENU rotation at this point: east, north, up.
    const double la = ll.lat_deg * kDegToRad, lo = ll.lon_deg * kDegToRad;
    Eigen::Matrix3d R_enu_ecef;
    R_enu_ecef << -std::sin(lo), std::cos(lo), 0.0, -std::sin(la) * std::cos(lo),
        -std::sin(la) * std::sin(lo), std::cos(la), std::cos(la) * std::cos(lo), std::cos(la) * std::sin(lo),
        std::sin(la);
    Eigen::Matrix3d
        P_dev_cam;  // camera axes (x right, y down, z forward) in device axes (x fwd, y right, z down)
    P_dev_cam << 0, 0, 1, 1, 0, 0, 0, 1, 0;
    enuToHeadingPitchRoll(R_enu_ecef * R_ecef_dev * P_dev_cam, f.pose.heading_deg, f.pose.pitch_deg,
                          f.pose.roll_deg);
    out.push_back(f);
  }
  return out;
}

ImuLog imuLogFromComma2k19Accel(const std::string& accel_csv, const PoseLog& speed_log, double window_s) {
  if (!(window_s > 0)) throw std::invalid_argument(accel_csv + ": averaging window must be positive");
  CsvReader csv(accel_csv);
  const int c_t = csv.column("t_boot_s"), c_x = csv.column("x"), c_y = csv.column("y"), c_z = csv.column("z");
  std::vector<double> t, fx, fy, fz;
  while (csv.next()) {
    const double ti = csv.number(c_t);
    checkIncreasing(csv, c_t, ti, t);
    t.push_back(ti);
    fx.push_back(csv.number(c_x));
    fy.push_back(csv.number(c_y));
    fz.push_back(csv.number(c_z));
  }
  if (t.empty()) throw CsvError(accel_csv + ": no rows");

  std::vector<double> ts, v;
  for (const auto& s : speed_log.samples) {
    if (s.speed_mps) {
      ts.push_back(s.t_s);
      v.push_back(*s.speed_mps);
    }
  }
  if (ts.size() < 3)
    throw std::invalid_argument(speed_log.source + ": fewer than 3 speeds for the acceleration");
  std::vector<double> dv(ts.size());
  for (std::size_t i = 0; i < ts.size(); ++i) {
    const std::size_t a = i == 0 ? 0 : i - 1, b = i + 1 == ts.size() ? i : i + 1;
    dv[i] = (v[b] - v[a]) / (ts[b] - ts[a]);
  }
  dv = movingAverage(ts, dv, window_s);
  fx = movingAverage(t, fx, window_s);
  fy = movingAverage(t, fy, window_s);
  fz = movingAverage(t, fz, window_s);

  ImuLog log;
  log.source = accel_csv;
  log.samples.reserve(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const double ax = fx[i] - interp(ts, dv, t[i]);
    ImuSample s;
    s.t_s = t[i];
    s.pitch_deg = std::atan2(ax, std::hypot(fy[i], fz[i])) / kDegToRad;
    s.roll_deg = std::atan2(-fy[i], -fz[i]) / kDegToRad;
    log.samples.push_back(s);
  }
  return log;
}

PoseLog poseLogFromGoProGps5(const std::string& gps5_csv) {
  return readGoProGps5Text(poses_detail::readFile(gps5_csv), gps5_csv).poses;
}

}  // namespace sd
