#include "io/poses/gopro.h"

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>

#include "core/rotation.h"
#include "core/units.h"

namespace sd {

using namespace poses_detail;
namespace fs = std::filesystem;

namespace {

void checkIncreasing(const CsvReader& csv, int col, double t, const ImuLog& log) {
  if (!log.samples.empty() && !(t > log.samples.back().t_s))
    throw PoseFormatError(csv.where(col) + ": time does not increase");
}

}  // namespace

void gravityToPitchRoll(double gx, double gy, double gz, double& pitch_deg, double& roll_deg) {
  const double n = std::sqrt(gx * gx + gy * gy + gz * gz);
  pitch_deg = -std::asin(std::clamp(gz / n, -1.0, 1.0)) * kRadToDeg;
  roll_deg = std::atan2(gx, gy) * kRadToDeg;
}

bool looksLikeGoProGps5(const std::string& first_line) {
  try {
    const CsvReader csv = CsvReader::fromText(first_line + "\n", "header");
    return csv.findColumn("t_video_s") && csv.findColumn("lat_deg") && csv.findColumn("lon_deg") &&
           csv.findColumn("speed2d_mps");
  } catch (const CsvError&) {
    return false;
  }
}

PoseReadResult readGoProGps5Text(const std::string& text, const std::string& source,
                                 const PoseReadOptions& options) {
  try {
    CsvReader csv = CsvReader::fromText(text, source);
    Collector out("gopro", source, options);
    const int c_t = csv.column("t_video_s"), c_lat = csv.column("lat_deg"), c_lon = csv.column("lon_deg");
    const int c_alt = csv.column("alt_m"), c_speed = csv.column("speed2d_mps");
    const auto c_fix = csv.findColumn("gps_fix");
    forEachCsvRow(csv, out, [&] {
      if (c_fix && !csv.empty(*c_fix) && csv.integer(*c_fix) < 2) {
        out.noFix();
        return;
      }
      PoseSample s;
      s.t_s = csv.number(c_t);
      s.lat_deg = csv.number(c_lat);
      s.lon_deg = csv.number(c_lon);
      s.alt_m = csv.optionalNumber(c_alt);
      s.speed_mps = optionalNonNegative(csv, c_speed);
      out.add(s, csv.where(c_t), csv.where(c_lat), csv.where(c_lon));
    });
    if (csv.rows() == 0 && out.result().bad_lines == 0)
      throw PoseFormatError(source + ": no GPS5 rows after the header");
    return out.finish();
  } catch (const PoseFormatError&) {
    throw;
  } catch (const CsvError& e) {
    throw PoseFormatError(e.what());
  }
}

ImuLog goProGravToImu(const std::string& grav_text, const std::string& source) {
  try {
    CsvReader csv = CsvReader::fromText(grav_text, source);
    const int c_t = csv.column("t_video_s"), c_x = csv.column("x"), c_y = csv.column("y"),
              c_z = csv.column("z");
    ImuLog log;
    log.source = source;
    while (csv.next()) {
      ImuSample s;
      s.t_s = csv.number(c_t);
      checkIncreasing(csv, c_t, s.t_s, log);
      const double x = csv.number(c_x), y = csv.number(c_y), z = csv.number(c_z);
      const double n = std::sqrt(x * x + y * y + z * z);
      if (!(n > 0.5 && n < 1.5))
        throw PoseFormatError(csv.where(c_x) + ": gravity vector is not of unit length");
      gravityToPitchRoll(x, y, z, s.pitch_deg, s.roll_deg);
      log.samples.push_back(s);
    }
    if (log.samples.empty()) throw PoseFormatError(source + ": no GRAV rows after the header");
    return log;
  } catch (const PoseFormatError&) {
    throw;
  } catch (const CsvError& e) {
    throw PoseFormatError(e.what());
  }
}

ImuLog goProCoriToImu(const std::string& cori_text, const std::string& source, double g0x, double g0y,
                      double g0z) {
  try {
    CsvReader csv = CsvReader::fromText(cori_text, source);
    const int c_t = csv.column("t_video_s"), c_w = csv.column("w"), c_x = csv.column("x"),
              c_y = csv.column("y"), c_z = csv.column("z");
    ImuLog log;
    log.source = source;
    Eigen::Vector3d g_ref = Eigen::Vector3d::Zero();  // gravity in the start axes
    bool first = true;
    while (csv.next()) {
      ImuSample s;
      s.t_s = csv.number(c_t);
      checkIncreasing(csv, c_t, s.t_s, log);
      const double w = csv.number(c_w), x = csv.number(c_x), y = csv.number(c_y), z = csv.number(c_z);
      const double n = std::sqrt(w * w + x * x + y * y + z * z);
      if (std::abs(n - 1.0) > 1e-2)
        throw PoseFormatError(csv.where(c_w) + ": quaternion is not of unit length");
      const Eigen::Matrix3d R = quaternionToMatrix(w / n, x / n, y / n, z / n);
      if (first) {
        g_ref = R.transpose() * Eigen::Vector3d(g0x, g0y, g0z).normalized();
        first = false;
      }
      const Eigen::Vector3d g = R * g_ref;
      gravityToPitchRoll(g.x(), g.y(), g.z(), s.pitch_deg, s.roll_deg);
      log.samples.push_back(s);
    }
    if (log.samples.empty()) throw PoseFormatError(source + ": no CORI rows after the header");
    return log;
  } catch (const PoseFormatError&) {
    throw;
  } catch (const CsvError& e) {
    throw PoseFormatError(e.what());
  }
}

PoseReadResult readGoProFile(const std::string& path, const PoseReadOptions& options) {
  std::error_code ec;
  const fs::path gps5 = fs::is_directory(path, ec) ? fs::path(path) / "GPS5.csv" : fs::path(path);
  if (!fs::is_regular_file(gps5, ec)) throw PoseFormatError(gps5.string() + ": no such file");
  PoseReadResult r = readGoProGps5Text(readFile(gps5.string()), gps5.string(), options);
  const fs::path cori = gps5.parent_path() / "CORI.csv", grav = gps5.parent_path() / "GRAV.csv";
  if (fs::is_regular_file(grav, ec)) {
    ImuLog g = goProGravToImu(readFile(grav.string()), grav.string());
    if (fs::is_regular_file(cori, ec)) {
      // The first gravity vector back in camera axes (pitch/roll of the first GRAV sample).
      CsvReader csv = CsvReader::fromText(readFile(grav.string()), grav.string());
      csv.next();
      const double gx = csv.number(csv.column("x")), gy = csv.number(csv.column("y")),
                   gz = csv.number(csv.column("z"));
      r.imu = goProCoriToImu(readFile(cori.string()), cori.string(), gx, gy, gz);
    } else {
      r.imu = std::move(g);
    }
  }
  return r;
}

}  // namespace sd
