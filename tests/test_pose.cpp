// CSV reader, pose/IMU logs and the pose interpolator: synthetic logs with known answers, then the real
// comma2k19 segment (10 Hz GNSS against the 20 fps fused poses) and the GoPro walk.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>

#include "core/config.h"
#include "core/geodesy.h"
#include "io/csv.h"
#include "io/pose_log.h"
#include "io/video_frame_source.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

// These tests pin the look-ahead ("smooth") interpolation; the causal mode has its own
// (test_poses_causal.cpp).
PoseInterpolatorOptions smooth() {
  PoseInterpolatorOptions o;
  o.mode = "smooth";
  return o;
}

using test::errorOf;

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream o(p, std::ios::binary);
  o << text;
}

double percentile(std::vector<double> v, double p) {
  REQUIRE(!v.empty());
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size()))) - 1;
  return v[std::min(k, v.size() - 1)];
}

double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

// A straight drive from (lat0, lon0) along `heading` at `speed`, sampled every dt from t0.
PoseLog straightLog(double heading, double speed, double dt, int n, bool with_heading, double t0 = 100.0) {
  PoseLog log;
  log.source = "synthetic";
  for (int i = 0; i < n; ++i) {
    PoseSample s;
    s.t_s = t0 + i * dt;
    const LatLon p = destination(44.9745, -93.2705, heading, speed * i * dt);
    s.lat_deg = p.lat_deg;
    s.lon_deg = p.lon_deg;
    s.alt_m = 250.0;
    s.speed_mps = speed;
    if (with_heading) s.heading_deg = heading;
    log.samples.push_back(s);
  }
  return log;
}

}  // namespace

// ---------------------------------------------------------------------------------------------- CSV reader

TEST_CASE("csv: columns by name, trimming, quotes, empty cells") {
  CsvReader csv =
      CsvReader::fromText("b , a\r,\"c\"\r\n\n 2.5 ,x\r,\"he said \"\"hi\"\", ok\"\n,+7,\n", "mem.csv");
  CHECK(csv.header() == std::vector<std::string>{"b", "a", "c"});
  const int a = csv.column("a"), b = csv.column("b"), c = csv.column("c");
  REQUIRE(csv.next());
  CHECK(csv.number(b) == 2.5);
  CHECK(csv.text(a) == "x");
  CHECK(csv.text(c) == "he said \"hi\", ok");
  CHECK(csv.line() == 3);  // the blank line 2 is skipped
  REQUIRE(csv.next());
  CHECK_FALSE(csv.optionalNumber(b).has_value());
  CHECK(csv.integer(a) == 7);
  CHECK(csv.empty(c));
  CHECK_FALSE(csv.next());
  CHECK(csv.rows() == 2);
}

TEST_CASE("csv: strict errors name file:line:column") {
  auto err = [](const std::string& text, const std::function<void(CsvReader&)>& use) {
    return errorOf([&] {
      CsvReader csv = CsvReader::fromText(text, "t.csv");
      use(csv);
    });
  };
  CHECK(err("a,b\n1,2\n3\n", [](CsvReader& c) {
          while (c.next()) {
          }
        }) == "t.csv:3:2: row has 1 fields, the header has 2");
  CHECK(err("a,b\n1,2\n1,2x\n", [](CsvReader& c) {
          while (c.next()) c.number(1);
        }) == "t.csv:3:2 (b): '2x' is not a number");
  CHECK(err("a,b\n1,\n", [](CsvReader& c) { c.next() && c.number(1); }) ==
        "t.csv:2:2 (b): empty cell where a number is required");
  CHECK(err("a,b\n1,2.5\n", [](CsvReader& c) { c.next() && c.integer(1); }) ==
        "t.csv:2:2 (b): '2.5' is not a whole number");
  CHECK(err("a,b\n1,nan\n", [](CsvReader& c) { c.next() && c.number(1); }) ==
        "t.csv:2:2 (b): 'nan' is not a finite number");
  CHECK(err("a,b\n", [](CsvReader& c) { c.column("z"); }) == "t.csv:1: missing column 'z' (columns: a,b)");
  CHECK(err("a,a\n", [](CsvReader&) {}) == "t.csv:1:2: duplicated column name 'a'");
  CHECK(err("", [](CsvReader&) {}) == "t.csv: empty CSV file (no header row)");
  CHECK(err("a,b\n\"1,2\n", [](CsvReader& c) { c.next(); }) ==
        "t.csv:2:1: unterminated quote (a cell may not span lines)");
  CHECK(errorOf([] { CsvReader c("/nonexistent/x.csv"); }) == "/nonexistent/x.csv: cannot open CSV file");
}

TEST_CASE("csv: real files - comma2k19 stray CRs are read, the GoPro MAGN row overflow is refused") {
  CsvReader gnss(test::dataPath("comma2k19-segment/csv/frames_pose.csv"));
  CHECK(gnss.findColumn("x_m").has_value());  // header "t_boot_s\r,gps_week,gps_tow_s\r,x_m,..."
  int rows = 0;
  while (gnss.next()) ++rows;
  CHECK(rows == 1200);
  const std::string magn = test::dataPath("gopro-max/max-heromode_telemetry_csv/MAGN.csv");
  CHECK(errorOf([&] {
          CsvReader c(magn);
          while (c.next()) {
          }
        }) == magn + ":2:5: row has 5 fields, the header has 4");
}

// ---------------------------------------------------------------------------------------------- logs

TEST_CASE("pose log: write/read round trip and strict errors") {
  const fs::path dir = test::tempDir("pose-log");
  PoseLog log = straightLog(30.0, 12.0, 0.1, 5, true);
  log.samples[2].heading_deg.reset();  // unknown cells stay unknown
  log.samples[3].pitch_deg = -2.5;
  log.samples[4].accuracy_m = 3.0;
  writePoseLog((dir / "p.csv").string(), log);
  const PoseLog back = readPoseLog((dir / "p.csv").string());
  REQUIRE(back.samples.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) {
    CHECK(back.samples[i].t_s == doctest::Approx(log.samples[i].t_s).epsilon(1e-12));
    CHECK(std::abs(back.samples[i].lat_deg - log.samples[i].lat_deg) < 1e-9);
    CHECK(std::abs(back.samples[i].lon_deg - log.samples[i].lon_deg) < 1e-9);
  }
  CHECK_FALSE(back.samples[2].heading_deg.has_value());
  CHECK(back.samples[1].heading_deg == doctest::Approx(30.0));
  CHECK(back.samples[3].pitch_deg == doctest::Approx(-2.5));
  CHECK_FALSE(back.samples[2].pitch_deg.has_value());
  CHECK(back.samples[4].accuracy_m == doctest::Approx(3.0));

  // Minimal layout (three columns), heading wrapped into [0, 360).
  writeText(dir / "min.csv", "lon,lat,t_s,heading_deg\n-93.1,44.9,1.0,-10\n-93.1,44.9,2.0,370\n");
  const PoseLog m = readPoseLog((dir / "min.csv").string());
  CHECK(m.samples[0].heading_deg == doctest::Approx(350.0));
  CHECK(m.samples[1].heading_deg == doctest::Approx(10.0));
  CHECK_FALSE(m.samples[0].alt_m.has_value());

  const std::string f = (dir / "bad.csv").string();
  writeText(f, "t_s,lat,lon\n1.0,44.9,-93.1\n1.0,44.9,-93.1\n");
  CHECK(errorOf([&] { readPoseLog(f); }).find(f + ":3:1 (t_s): time 1.000000 does not increase") == 0);
  writeText(f, "t_s,lat,lon\n1.0,94.9,-93.1\n");
  CHECK(errorOf([&] { readPoseLog(f); }) == f + ":2:2 (lat): latitude 94.9 outside [-90, 90]");
  writeText(f, "t_s,lat,lon,speed_mps\n1.0,44.9,-93.1,-3\n");
  CHECK(errorOf([&] { readPoseLog(f); }) == f + ":2:4 (speed_mps): -3 must not be negative");
  writeText(f, "t_s,lat\n1.0,44.9\n");
  CHECK(errorOf([&] { readPoseLog(f); }).find(f + ":1: missing column 'lon'") == 0);

  ImuLog imu;
  imu.samples = {{0.0, 1.5, -0.5}, {0.01, 1.6, -0.4}};
  writeImuLog((dir / "imu.csv").string(), imu);
  const ImuLog ib = readImuLog((dir / "imu.csv").string());
  REQUIRE(ib.samples.size() == 2);
  CHECK(ib.samples[1].pitch_deg == doctest::Approx(1.6));
  writeText(f, "t_s,pitch_deg,roll_deg\n0.0,x,1\n");
  CHECK(errorOf([&] { readImuLog(f); }) == f + ":2:2 (pitch_deg): 'x' is not a number");
}

// ----------------------------------------------------------------------------------------------
// interpolation

TEST_CASE("pose interpolator: options check names the key, config mapping") {
  PoseInterpolatorOptions o;
  CHECK(o.check() == "");
  o.max_gap_s = 0;
  CHECK(o.check().find("max_gap_s") == 0);
  o = {};
  o.extrapolation_horizon_s = -1;
  CHECK(o.check().find("extrapolation_horizon_s") == 0);
  o = {};
  o.max_imu_gap_s = 0;
  CHECK(o.check().find("max_imu_gap_s") == 0);
  o = {};
  o.default_pitch_deg = 120;
  CHECK(o.check().find("default_pitch_deg") == 0);
  o = {};
  CHECK(o.mode == "causal");
  o.mode = "ahead";
  CHECK(o.check().find("mode") == 0);
  o = {};
  o.max_heading_rate_deg_s = 0;
  CHECK(o.check().find("max_heading_rate_deg_s") == 0);

  PoseInterpolatorOptions read;
  auto cfg = ConfigReader::fromText("%YAML:1.0\npose:\n  max_gap_s: 0.4\n  heading_hold_s: 5\n", "p.yaml");
  cfg.section("pose", read);
  CHECK(read.max_gap_s == 0.4);
  CHECK(read.heading_hold_s == 5.0);
  auto modes = ConfigReader::fromText("%YAML:1.0\npose:\n  mode: smooth\n  predict_turn: false\n", "p.yaml");
  modes.section("pose", read);
  CHECK(read.mode == "smooth");
  CHECK_FALSE(read.predict_turn);
  auto bad = ConfigReader::fromText("%YAML:1.0\npose:\n  max_gap_s: -2\n", "p.yaml");
  CHECK(errorOf([&] { bad.section("pose", read); }).find("max_gap_s") != std::string::npos);
  CHECK_THROWS(PoseInterpolator(PoseInterpolatorOptions{.max_gap_s = -1}));
}

TEST_CASE("pose interpolator: straight drive, positions on the geodesic, exact at samples") {
  const PoseLog log = straightLog(47.0, 15.0, 0.1, 50, true);
  PoseInterpolator interp(smooth(), log);
  double max_err = 0;
  for (double t = 100.0; t <= 104.9; t += 0.0137) {
    const PoseLookup r = interp.at(t);
    REQUIRE(r.ok());
    const LatLon truth = destination(44.9745, -93.2705, 47.0, 15.0 * (t - 100.0));
    max_err = std::max(max_err, distanceM(r.pose->lat_deg, r.pose->lon_deg, truth.lat_deg, truth.lon_deg));
    CHECK(r.pose->heading_deg == doctest::Approx(47.0));
    CHECK(r.speed_mps == doctest::Approx(15.0));
    CHECK(r.pose->alt_m == doctest::Approx(250.0));
    CHECK_FALSE(r.extrapolated);
  }
  MESSAGE("straight line: max position error " << max_err * 1000 << " mm");
  CHECK(max_err < 1e-3);  // measured 3e-9 m
  const PoseLookup at = interp.at(sToNs(100.5));
  REQUIRE(at.ok());
  CHECK(at.pose->lat_deg == doctest::Approx(log.samples[5].lat_deg).epsilon(1e-12));
  CHECK(at.age_s == doctest::Approx(0.0).epsilon(1e-9));
}

TEST_CASE("pose interpolator: heading through north takes the short arc") {
  PoseLog log;
  const double headings[] = {350.0, 356.0, 2.0, 8.0};
  for (int i = 0; i < 4; ++i) {
    PoseSample s;
    s.t_s = i * 0.1;
    const LatLon p = destination(37.0, -122.0, 0.0, 1.5 * i);
    s.lat_deg = p.lat_deg;
    s.lon_deg = p.lon_deg;
    s.speed_mps = 15.0;
    s.heading_deg = headings[i];
    log.samples.push_back(s);
  }
  PoseInterpolator interp(smooth(), log);
  CHECK(interp.at(0.15).pose->heading_deg == doctest::Approx(359.0));
  CHECK(interp.at(0.05).pose->heading_deg == doctest::Approx(353.0));
  CHECK(interp.at(0.25).pose->heading_deg == doctest::Approx(5.0));
  CHECK(interp.at(0.1 + 0.1 * (4.0 / 6.0)).pose->heading_deg == doctest::Approx(0.0).epsilon(1e-9));
  for (double t = 0; t <= 0.3; t += 0.001) {
    const double h = interp.at(t).pose->heading_deg;
    REQUIRE(h >= 0.0);
    REQUIRE(h < 360.0);
    const double from_start = wrap360(h - 350.0);  // 0..18 along the short arc, ~180 on the long one
    REQUIRE(from_start <= 18.0 + 1e-9);
  }
}

TEST_CASE("pose interpolator: gaps, dropouts, coverage and the extrapolation horizon") {
  PoseLog log = straightLog(90.0, 10.0, 0.1, 60, true, 0.0);  // t = 0.0 .. 5.9
  // A short dropout (0.3..0.6 missing: 0.5 s between samples) and a long one (2.0..4.0 missing: 2.2 s).
  log.samples.erase(log.samples.begin() + 20, log.samples.begin() + 41);
  log.samples.erase(log.samples.begin() + 3, log.samples.begin() + 7);
  PoseInterpolatorOptions o = smooth();
  o.max_gap_s = 1.0;
  o.extrapolation_horizon_s = 0.5;
  PoseInterpolator interp(o, log);

  const PoseLookup short_gap = interp.at(0.5);
  REQUIRE(short_gap.ok());
  const LatLon truth = destination(44.9745, -93.2705, 90.0, 5.0);
  CHECK(distanceM(short_gap.pose->lat_deg, short_gap.pose->lon_deg, truth.lat_deg, truth.lon_deg) < 1e-3);
  CHECK(short_gap.age_s == doctest::Approx(0.2));

  const PoseLookup long_gap = interp.at(3.0);
  CHECK_FALSE(long_gap.ok());
  CHECK(long_gap.code == "gap");
  CHECK(long_gap.reason.find("gap of 2.200 s") != std::string::npos);

  const PoseLookup before = interp.at(-0.01);
  CHECK(before.code == "before_log");

  // Past the newest sample (t = 5.9): along the heading at the speed, up to the horizon.
  const PoseLookup ahead = interp.at(5.9 + 0.35);
  REQUIRE(ahead.ok());
  CHECK(ahead.extrapolated);
  CHECK(ahead.age_s == doctest::Approx(0.35));
  const PoseSample& last = log.samples.back();
  CHECK(distanceM(last.lat_deg, last.lon_deg, ahead.pose->lat_deg, ahead.pose->lon_deg) ==
        doctest::Approx(3.5).epsilon(1e-9));
  CHECK(bearingDeg(last.lat_deg, last.lon_deg, ahead.pose->lat_deg, ahead.pose->lon_deg) ==
        doctest::Approx(90.0).epsilon(1e-6));
  CHECK(interp.at(5.9 + 0.499).ok());
  const PoseLookup too_far = interp.at(5.9 + 0.51);
  CHECK(too_far.code == "beyond_horizon");

  // Coverage over a 30 fps frame clock (offset by half a frame so that no frame falls on a sample): exactly
  // the frames outside the long gap and within the horizon.
  int ok = 0, gap = 0, beyond = 0;
  for (int i = 0; i < 30 * 7; ++i) {
    const PoseLookup r = interp.at((i + 0.5) / 30.0);
    ok += r.ok();
    gap += r.code == "gap";
    beyond += r.code == "beyond_horizon";
  }
  // The gap (1.9, 4.1) holds frames 57..122 (66); beyond 5.9 + 0.5 s: frames 192..209 (18).
  CHECK(gap == 66);
  CHECK(beyond == 18);
  CHECK(ok == 210 - 66 - 18);

  // No extrapolation without a speed: a log of one sample that has none.
  PoseLog single;
  single.samples.push_back({1.0, 44.0, -93.0, {}, 10.0, {}, {}, {}, {}});
  PoseInterpolator one(smooth(), single);
  CHECK(one.at(1.0).ok());  // exactly at the sample: no motion needed
  CHECK(one.at(1.1).code == "speed_unknown");
}

TEST_CASE("pose interpolator: heading from motion, held while stopped, logged course ignored when slow") {
  // Round a circle of radius 50 m anticlockwise in the local plane (heading decreasing), 10 m/s, 10 Hz,
  // no heading column; then stand still for 6 s with a garbage course.
  LocalEnu enu(44.97, -93.27);
  const double R = 50.0, w = 10.0 / R;
  PoseLog log;
  for (int i = 0; i <= 30; ++i) {
    const double t = i * 0.1, a = w * t;
    const LatLon p = enu.toGeo(Eigen::Vector3d(R * std::cos(a), R * std::sin(a), 0.0));
    log.samples.push_back({t, p.lat_deg, p.lon_deg, 0.0, {}, {}, {}, 10.0, {}});
  }
  const PoseSample stop = log.samples.back();
  for (int i = 1; i <= 60; ++i) {
    PoseSample s = stop;
    s.t_s = stop.t_s + i * 0.1;
    s.speed_mps = 0.0;
    s.heading_deg = 123.0;  // receivers report a course at standstill; it means nothing
    log.samples.push_back(s);
  }
  PoseInterpolatorOptions o = smooth();
  o.heading_hold_s = 4.0;
  PoseInterpolator interp(o, log);
  double max_err = 0;
  for (std::size_t i = 1; i + 1 <= 30; ++i) {
    bool motion = false;
    const auto h = interp.sampleHeading(i, &motion);
    REQUIRE(h);
    CHECK(motion);
    const double a = w * log.samples[i].t_s;
    // Tangent of an anticlockwise circle: direction (-sin a, cos a) in east/north.
    const double truth = wrap360(std::atan2(-std::sin(a), std::cos(a)) * 180.0 / M_PI);
    max_err = std::max(max_err, std::abs(angleDiffDeg(truth, *h)));
  }
  MESSAGE("circle, heading from motion (chord of neighbours): max error " << max_err << " deg");
  CHECK(max_err < 0.005);  // measured 0.00045 deg

  // Stopped at t = 3.0: the heading of the last moving sample is held for 4 s, then unknown.
  const double held = *interp.sampleHeading(30);  // the last sample with a speed above the threshold
  const PoseLookup r1 = interp.at(3.0 + 2.05);
  REQUIRE(r1.ok());
  CHECK(r1.heading_from_motion);
  CHECK(r1.pose->heading_deg == doctest::Approx(held));
  CHECK(interp.at(3.0 + 3.85).ok());
  const PoseLookup r2 = interp.at(3.0 + 4.25);
  CHECK(r2.code == "heading_unknown");
}

TEST_CASE("pose interpolator: pitch and roll from the log, else the IMU, else the defaults") {
  PoseLog log = straightLog(10.0, 8.0, 0.1, 20, true, 0.0);
  ImuLog imu;
  for (int i = 0; i <= 100; ++i) imu.samples.push_back({i * 0.01, -3.0 + 0.02 * i, 1.0});
  imu.samples.erase(imu.samples.begin() + 60, imu.samples.begin() + 100);  // IMU dropout 0.59 .. 1.00
  PoseInterpolatorOptions o = smooth();
  o.default_pitch_deg = -1.5;
  o.max_imu_gap_s = 0.2;
  PoseInterpolator interp(o, log, imu);
  const PoseLookup r = interp.at(0.305);
  CHECK(r.attitude == AttitudeSource::kImu);
  CHECK(r.pose->pitch_deg == doctest::Approx(-3.0 + 0.02 * 30.5));
  CHECK(r.pose->roll_deg == doctest::Approx(1.0));
  const PoseLookup gap = interp.at(0.8);  // IMU samples 0.59 and 1.00 are 0.41 s apart
  CHECK(gap.attitude == AttitudeSource::kDefault);
  CHECK(gap.pose->pitch_deg == doctest::Approx(-1.5));
  const PoseLookup end = interp.at(1.15);  // 0.15 s past the last IMU sample: still within max_imu_gap_s
  CHECK(end.attitude == AttitudeSource::kImu);
  CHECK(interp.at(1.25).attitude == AttitudeSource::kDefault);

  log.samples[5].pitch_deg = 2.0;
  log.samples[6].pitch_deg = 4.0;
  PoseInterpolator with_log(o, log, imu);
  const PoseLookup l = with_log.at(0.525);
  CHECK(l.attitude == AttitudeSource::kPoseLog);
  CHECK(l.pose->pitch_deg == doctest::Approx(2.5));
  CHECK(with_log.at(0.45).attitude == AttitudeSource::kImu);  // sample 4 has no pitch
}

TEST_CASE("pose interpolator: live appends") {
  PoseInterpolator interp(smooth());
  CHECK(interp.at(1.0).code == "empty_log");
  const PoseLog log = straightLog(180.0, 20.0, 0.1, 3, true, 1.0);
  CHECK(interp.add(log.samples[0]) == "");
  CHECK(interp.add(log.samples[1]) == "");
  const PoseLookup ext = interp.at(1.15);  // newest is 1.1: extrapolated
  REQUIRE(ext.ok());
  CHECK(ext.extrapolated);
  CHECK(interp.add(log.samples[0]).find("does not follow") != std::string::npos);
  CHECK(interp.add(log.samples[2]) == "");
  const PoseLookup in = interp.at(1.15);  // now bracketed
  REQUIRE(in.ok());
  CHECK_FALSE(in.extrapolated);
  CHECK(distanceM(ext.pose->lat_deg, ext.pose->lon_deg, in.pose->lat_deg, in.pose->lon_deg) < 1e-3);
  CHECK(interp.addImu({1.0, 0.5, 0.0}) == "");
  CHECK(interp.addImu({0.9, 0.5, 0.0}) != "");
}

// ---------------------------------------------------------------------------------------------- real data

TEST_CASE("real: comma2k19 10 Hz GNSS interpolated at the 20 fps fused poses") {
  const PoseLog gnss = poseLogFromComma2k19Gnss(test::dataPath("comma2k19-segment/csv/gnss_ublox.csv"));
  const auto fused = readComma2k19FramesPose(test::dataPath("comma2k19-segment/csv/frames_pose.csv"));
  REQUIRE(gnss.samples.size() == 579);
  REQUIRE(fused.size() == 1200);
  PoseInterpolator interp(smooth(), gnss);
  const LocalEnu enu(gnss.samples[0].lat_deg, gnss.samples[0].lon_deg);

  std::vector<Eigen::Vector2d> diff;  // fused - interpolated, east/north metres
  std::vector<double> head_diff, err_raw;
  int before = 0, extrapolated = 0, other = 0;
  for (const auto& f : fused) {
    const PoseLookup r = interp.at(f.t_s);
    if (!r.ok()) {
      before += r.code == "before_log";
      other += r.code != "before_log";
      continue;
    }
    extrapolated += r.extrapolated;
    const Eigen::Vector3d a = enu.toEnu(f.pose.lat_deg, f.pose.lon_deg);
    const Eigen::Vector3d b = enu.toEnu(r.pose->lat_deg, r.pose->lon_deg);
    diff.emplace_back(a.x() - b.x(), a.y() - b.y());
    err_raw.push_back(distanceM(f.pose.lat_deg, f.pose.lon_deg, r.pose->lat_deg, r.pose->lon_deg));
    head_diff.push_back(angleDiffDeg(f.pose.heading_deg, r.pose->heading_deg));
  }
  CHECK(other == 0);
  Eigen::Vector2d offset = Eigen::Vector2d::Zero();
  for (const auto& d : diff) offset += d;
  offset /= static_cast<double>(diff.size());
  std::vector<double> err_debiased, head_resid;
  const double head_bias = mean(head_diff);
  for (std::size_t i = 0; i < diff.size(); ++i) {
    err_debiased.push_back((diff[i] - offset).norm());
    head_resid.push_back(std::abs(head_diff[i] - head_bias));
  }
  const double med_raw = percentile(err_raw, 50), p95_raw = percentile(err_raw, 95);
  const double med_deb = percentile(err_debiased, 50), p95_deb = percentile(err_debiased, 95);
  MESSAGE("frames with a pose " << diff.size() << " of " << fused.size() << " (before the first fix "
                                << before << ", extrapolated past the last " << extrapolated << ")");
  MESSAGE("position error vs fused: median " << med_raw << " m, p95 " << p95_raw << " m");
  MESSAGE("constant offset fused - GNSS: east " << offset.x() << " m, north " << offset.y() << " m");
  MESSAGE("after removing it: median " << med_deb << " m, p95 " << p95_deb << " m");
  MESSAGE("heading (GNSS course vs fused camera yaw): mean offset " << head_bias << " deg, residual median "
                                                                    << percentile(head_resid, 50) << " p95 "
                                                                    << percentile(head_resid, 95) << " deg");
  CHECK(before == 3);
  CHECK(extrapolated == 3);
  CHECK(diff.size() == 1197);
  // Floors from the measured figures: 1.45/1.88 m raw, 0.19/0.49 m after the offset, heading residual
  // 0.15/0.55 deg after its 0.9 deg offset (the camera's yaw on its mount against the course over ground).
  CHECK(med_raw < 1.6);
  CHECK(p95_raw < 2.1);
  CHECK(med_deb < 0.25);
  CHECK(p95_deb < 0.6);
  CHECK(percentile(head_resid, 95) < 0.7);

  // Most of that offset is time: the GNSS message is stamped on arrival. Scan a clock shift of the GNSS log.
  double best_lag = 0, best_med = 1e9;
  for (int k = -20; k <= 20; ++k) {
    PoseLog shifted = gnss;
    for (auto& s : shifted.samples) s.t_s -= k * 0.01;
    PoseInterpolator si(smooth(), shifted);
    std::vector<double> e;
    for (const auto& f : fused) {
      const PoseLookup r = si.at(f.t_s);
      if (r.ok()) e.push_back(distanceM(f.pose.lat_deg, f.pose.lon_deg, r.pose->lat_deg, r.pose->lon_deg));
    }
    const double m = percentile(e, 50);
    if (m < best_med) {
      best_med = m;
      best_lag = k * 0.01;
    }
  }
  MESSAGE("GNSS stamps late by " << best_lag * 1000 << " ms fit best: median error then " << best_med
                                 << " m");
  CHECK(best_lag > 0.0);
  CHECK(best_med < med_raw);
}

TEST_CASE("real: comma2k19 heading from motion agrees with the receiver's course") {
  PoseLog gnss = poseLogFromComma2k19Gnss(test::dataPath("comma2k19-segment/csv/gnss_ublox.csv"));
  PoseInterpolator logged(smooth(), gnss);
  for (auto& s : gnss.samples) s.heading_deg.reset();
  PoseInterpolator motion(smooth(), gnss);
  std::vector<double> d;
  for (std::size_t i = 0; i < gnss.samples.size(); ++i) {
    const auto a = logged.sampleHeading(i), b = motion.sampleHeading(i);
    REQUIRE(a);
    REQUIRE(b);
    d.push_back(std::abs(angleDiffDeg(*a, *b)));
  }
  MESSAGE("heading from motion vs logged course: median "
          << percentile(d, 50) << " deg, p95 " << percentile(d, 95) << " deg, max " << percentile(d, 100)
          << " deg");
  // Measured: median 0.15 deg, p95 0.50 deg.
  CHECK(percentile(d, 50) < 0.25);
  CHECK(percentile(d, 95) < 0.7);
}

TEST_CASE("real: comma2k19 pitch from the accelerometer against the fused camera pitch") {
  const PoseLog gnss = poseLogFromComma2k19Gnss(test::dataPath("comma2k19-segment/csv/gnss_ublox.csv"));
  const auto fused = readComma2k19FramesPose(test::dataPath("comma2k19-segment/csv/frames_pose.csv"));
  const std::string accel = test::dataPath("comma2k19-segment/csv/imu_accelerometer.csv");
  PoseLog no_accel = gnss;  // constant speed: the same gravity estimate without the acceleration correction
  for (auto& s : no_accel.samples) s.speed_mps = 10.0;

  auto residual = [&](const ImuLog& imu, double& offset, double& p95, double& corr) {
    PoseInterpolator interp(smooth(), gnss, imu);
    std::vector<double> d, x, y;
    for (const auto& f : fused) {
      const PoseLookup r = interp.at(f.t_s);
      if (!r.ok()) continue;
      REQUIRE(r.attitude == AttitudeSource::kImu);
      d.push_back(r.pose->pitch_deg - f.pose.pitch_deg);
      x.push_back(r.pose->pitch_deg);
      y.push_back(f.pose.pitch_deg);
    }
    offset = mean(d);
    std::vector<double> a;
    for (double v : d) a.push_back(std::abs(v - offset));
    p95 = percentile(a, 95);
    const double mx = mean(x), my = mean(y);
    double sxy = 0, sxx = 0, syy = 0;
    for (std::size_t i = 0; i < x.size(); ++i) {
      sxy += (x[i] - mx) * (y[i] - my);
      sxx += (x[i] - mx) * (x[i] - mx);
      syy += (y[i] - my) * (y[i] - my);
    }
    corr = sxy / std::sqrt(sxx * syy);
    return percentile(a, 50);
  };
  double off_c, p95_c, corr_c, off_u, p95_u, corr_u;
  const double med_c = residual(imuLogFromComma2k19Accel(accel, gnss, 1.0), off_c, p95_c, corr_c);
  const double med_u = residual(imuLogFromComma2k19Accel(accel, no_accel, 1.0), off_u, p95_u, corr_u);
  MESSAGE("accelerometer pitch, corrected by the GNSS speed derivative: offset "
          << off_c << " deg, residual median " << med_c << " p95 " << p95_c << " deg, correlation "
          << corr_c);
  MESSAGE("uncorrected: offset " << off_u << " deg, residual median " << med_u << " p95 " << p95_u
                                 << " deg, correlation " << corr_u);
  // Measured: p95 1.04 deg and correlation 0.961 corrected; p95 8.97 deg and correlation -0.03 uncorrected.
  CHECK(p95_c < 1.25);
  CHECK(corr_c > 0.94);
  CHECK(p95_c < 0.3 * p95_u);
}

TEST_CASE("real: GoPro GPS5 walk at the clip's frame times") {
  const PoseLog gps = poseLogFromGoProGps5(test::dataPath("gopro-max/max-heromode_telemetry_csv/GPS5.csv"));
  const std::vector<double> times =
      readFrameTimesCsv(test::dataPath("gopro-max/max-heromode.frame_times.csv"));
  REQUIRE(gps.samples.size() == 191);
  PoseInterpolatorOptions o = smooth();
  o.min_speed_for_heading_mps = 0.5;  // walking pace
  PoseInterpolator interp(o, gps);
  int ok = 0, extrapolated = 0, from_motion = 0;
  double path = 0;
  std::optional<GeoPose> prev;
  for (double t : times) {
    const PoseLookup r = interp.at(t);
    if (!r.ok()) continue;
    ++ok;
    extrapolated += r.extrapolated;
    from_motion += r.heading_from_motion;
    if (prev) path += distanceM(prev->lat_deg, prev->lon_deg, r.pose->lat_deg, r.pose->lon_deg);
    prev = r.pose;
  }
  MESSAGE("GoPro: " << ok << " of " << times.size() << " frames with a pose, " << extrapolated
                    << " extrapolated, path " << path << " m over " << times.back() << " s");
  CHECK(ok == static_cast<int>(times.size()));
  CHECK(extrapolated == 1);  // the last frame is 11 ms after the last fix
  CHECK(from_motion == ok);
  // The speed column says about 1.2 m/s; the interpolated track must be of that length.
  CHECK(path / times.back() == doctest::Approx(1.2).epsilon(0.25));
}
