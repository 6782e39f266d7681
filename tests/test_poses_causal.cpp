// Causal poses: only fixes at or before a frame are used (a future fix cannot change a frame's pose), the
// prediction along speed and turn rate past the newest fix, the horizon; the comma2k19 check (the u-blox
// 10 Hz fixes, causal and smooth, against the segment's fused per-frame poses); `safedrive poses` round trip.
#include <doctest/doctest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>

#include "core/geodesy.h"
#include "io/pose_log.h"
#include "io/poses/generic_csv.h"
#include "io/poses/nmea.h"
#include "io/poses/registry.h"
#include "pipeline/config_loader.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

using namespace sd;

namespace {

PoseInterpolatorOptions mode(const char* m) {
  PoseInterpolatorOptions o;
  o.mode = m;
  return o;
}

double percentile(std::vector<double> v, double p) {
  REQUIRE(!v.empty());
  std::sort(v.begin(), v.end());
  const double idx = p / 100.0 * static_cast<double>(v.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(idx)), hi = static_cast<std::size_t>(std::ceil(idx));
  return v[lo] + (idx - static_cast<double>(lo)) * (v[hi] - v[lo]);
}

// Fixes at 1 Hz on a circle of radius r (m) driven clockwise at speed v, logged course = the tangent.
PoseLog circle(double r, double v, int n, const LocalEnu& enu) {
  PoseLog log;
  log.source = "circle";
  for (int i = 0; i < n; ++i) {
    const double a = v * i / r;  // angle travelled, clockwise from north of the centre
    PoseSample s;
    s.t_s = i;
    const LatLon ll = enu.toGeo(Eigen::Vector3d(r * std::sin(a), r * std::cos(a), 0));
    s.lat_deg = ll.lat_deg;
    s.lon_deg = ll.lon_deg;
    s.heading_deg = wrap360(90.0 + a * 180 / M_PI);
    s.speed_mps = v;
    log.samples.push_back(s);
  }
  return log;
}

}  // namespace

TEST_CASE("causal: a fix after the frame never changes the frame's pose, a smooth one would") {
  // Northwards at 10 m/s, a fix a second; then the fix at 3 s is moved 50 m east (a future the frame at
  // 2.5 s cannot know).
  const LocalEnu enu(45, -93);
  PoseLog log;
  for (int i = 0; i < 5; ++i) {
    PoseSample s;
    s.t_s = i;
    const LatLon ll = enu.toGeo(Eigen::Vector3d(0, 10.0 * i, 0));
    s.lat_deg = ll.lat_deg;
    s.lon_deg = ll.lon_deg;
    s.speed_mps = 10;
    log.samples.push_back(s);  // no course: the heading comes from motion (the bearing between fixes)
  }
  PoseLog future = log;
  const LatLon moved = enu.toGeo(Eigen::Vector3d(50, 30, 0));
  future.samples[3].lat_deg = moved.lat_deg;
  future.samples[3].lon_deg = moved.lon_deg;
  future.samples[3].speed_mps = 40;
  future.samples[3].heading_deg = 90;

  PoseInterpolatorOptions c1 = mode("causal");
  c1.extrapolation_horizon_s = 1.0;  // fixes a second apart
  for (double t : {0.0, 0.5, 1.0, 1.7, 2.0, 2.5, 2.999}) {
    CAPTURE(t);
    const PoseLookup a = PoseInterpolator(c1, log).at(t);
    const PoseLookup b = PoseInterpolator(c1, future).at(t);
    if (t < 1.0) {  // only the first fix: no motion yet, hence no heading (the next fix is not looked at)
      CHECK(a.code == "heading_unknown");
      CHECK(b.code == "heading_unknown");
      continue;
    }
    INFO(a.reason);
    REQUIRE(a.ok());
    REQUIRE(b.ok());
    CHECK(a.pose->lat_deg == b.pose->lat_deg);
    CHECK(a.pose->lon_deg == b.pose->lon_deg);
    CHECK(a.pose->heading_deg == b.pose->heading_deg);
    CHECK(a.speed_mps == b.speed_mps);
    const Eigen::Vector3d p = enu.toEnu(a.pose->lat_deg, a.pose->lon_deg);
    CHECK(std::abs(p.x()) < 1e-6);
    CHECK(p.y() == doctest::Approx(10.0 * t).epsilon(1e-6));
  }
  // The same question in smooth mode sees the moved fix (so the comparison above can fail).
  const PoseLookup s = PoseInterpolator(mode("smooth"), future).at(2.5);
  REQUIRE(s.ok());
  CHECK(enu.toEnu(s.pose->lat_deg, s.pose->lon_deg).x() > 20.0);

  // Live: appending the future fix changes nothing already answered, and the horizon ends the prediction.
  PoseInterpolatorOptions o = mode("causal");
  o.extrapolation_horizon_s = 0.5;
  PoseInterpolator live(o);
  for (int i = 0; i < 3; ++i) REQUIRE(live.add(log.samples[static_cast<std::size_t>(i)]) == "");
  const PoseLookup before = live.at(2.4);
  CHECK(live.at(2.6).code == "beyond_horizon");
  REQUIRE(live.add(future.samples[3]) == "");
  const PoseLookup after = live.at(2.4);
  REQUIRE(before.ok());
  REQUIRE(after.ok());
  CHECK(before.pose->lat_deg == after.pose->lat_deg);
  CHECK(before.pose->lon_deg == after.pose->lon_deg);
}

TEST_CASE("causal: an IMU sample after the frame is not used") {
  PoseLog log;
  for (int i = 0; i < 3; ++i) {
    PoseSample p;
    p.t_s = i;
    p.lat_deg = 45.0 + 1e-4 * i;
    p.lon_deg = -93.0;
    p.heading_deg = 0.0;
    log.samples.push_back(p);
  }
  ImuLog imu;
  imu.samples = {{0.9, 1.0, 0.5}, {1.1, 9.0, 4.0}};
  const PoseLookup c = PoseInterpolator(mode("causal"), log, imu).at(1.05);
  REQUIRE(c.ok());
  CHECK(c.attitude == AttitudeSource::kImu);
  CHECK(c.pose->pitch_deg == 1.0);  // the sample at 0.9, not a blend with the one at 1.1
  CHECK(c.pose->roll_deg == 0.5);
  const PoseLookup s = PoseInterpolator(mode("smooth"), log, imu).at(1.05);
  REQUIRE(s.ok());
  CHECK(s.pose->pitch_deg > 1.0);
}

TEST_CASE("causal: prediction along the turn rate of the newest two fixes") {
  // A 50 m circle at 10 m/s (11.5 deg/s), fixes a second apart: the constant-turn prediction lands on the
  // circle; a straight-line prediction leaves it by about v^2 dt^2 / (2 r).
  const LocalEnu enu(37.7, -122.4);
  const double r = 50, v = 10;
  const PoseLog log = circle(r, v, 8, enu);
  PoseInterpolatorOptions o = mode("causal");
  o.extrapolation_horizon_s = 1.0;
  o.turn_rate_window_s = 0;
  PoseInterpolatorOptions straight = o;
  straight.predict_turn = false;
  const PoseInterpolator turn(o, log), line(straight, log);
  for (double t : {3.3, 4.5, 5.9}) {
    CAPTURE(t);
    const double a = v * t / r;
    const Eigen::Vector3d truth(r * std::sin(a), r * std::cos(a), 0);
    const PoseLookup pt = turn.at(t), pl = line.at(t);
    REQUIRE(pt.ok());
    REQUIRE(pl.ok());
    CHECK(pt.extrapolated);
    const double et = (enu.toEnu(pt.pose->lat_deg, pt.pose->lon_deg) - truth).head<2>().norm();
    const double el = (enu.toEnu(pl.pose->lat_deg, pl.pose->lon_deg) - truth).head<2>().norm();
    const double dt = t - std::floor(t);
    CHECK(et < 0.01);
    CHECK(el == doctest::Approx(v * v * dt * dt / (2 * r)).epsilon(0.05));
    CHECK(angleDiffDeg(pt.pose->heading_deg, 90.0 + a * 180 / M_PI) == doctest::Approx(0).epsilon(1e-6));
  }
}

TEST_CASE("causal: the turn is predicted for turn_horizon_s past the fix, straight on after it") {
  // Fixes on a 50 m circle at 10 m/s up to t = 4 s, then an outage: 2.5 s past the last fix the prediction
  // has turned for turn_horizon_s (1 s) and gone straight for 1.5 s along the heading it reached.
  const LocalEnu enu(37.7, -122.4);
  const double r = 50, v = 10;
  const PoseLog log = circle(r, v, 5, enu);
  PoseInterpolatorOptions o = mode("causal");
  o.extrapolation_horizon_s = 5.0;
  o.turn_rate_window_s = 0;
  o.turn_horizon_s = 1.0;
  PoseInterpolatorOptions unlimited = o;
  unlimited.turn_horizon_s = 10.0;
  const PoseInterpolator capped(o, log), arc(unlimited, log);
  const double t = 6.5;
  const PoseLookup pc = capped.at(t), pa = arc.at(t);
  REQUIRE(pc.ok());
  REQUIRE(pa.ok());
  // On the circle for the first second, then along its tangent there.
  const double a1 = v * 5.0 / r;
  const double h1 = 90.0 + a1 * 180 / M_PI;
  const Eigen::Vector3d at1(r * std::sin(a1), r * std::cos(a1), 0);
  const Eigen::Vector3d tangent(std::sin(h1 * M_PI / 180), std::cos(h1 * M_PI / 180), 0);
  const Eigen::Vector3d expect = at1 + v * 1.5 * tangent;
  CHECK((enu.toEnu(pc.pose->lat_deg, pc.pose->lon_deg) - expect).head<2>().norm() < 0.02);
  CHECK(angleDiffDeg(pc.pose->heading_deg, h1) == doctest::Approx(0).epsilon(1e-6));
  // Without the cap the prediction stays on the circle (here the truth; on a real road a held rate of GPS
  // course noise is not).
  const double a = v * t / r;
  CHECK((enu.toEnu(pa.pose->lat_deg, pa.pose->lon_deg) - Eigen::Vector3d(r * std::sin(a), r * std::cos(a), 0))
            .head<2>()
            .norm() < 0.02);
  // Within the cap both are the same.
  const PoseLookup qc = capped.at(4.6), qa = arc.at(4.6);
  REQUIRE(qc.ok());
  REQUIRE(qa.ok());
  CHECK(qc.pose->lat_deg == doctest::Approx(qa.pose->lat_deg).epsilon(1e-12));
  CHECK(qc.pose->lon_deg == doctest::Approx(qa.pose->lon_deg).epsilon(1e-12));
  o.turn_horizon_s = -1;
  CHECK(o.check().find("turn_horizon_s") == 0);
}

TEST_CASE("causal: configs — replay's default is causal, the paper's is smooth") {
  CHECK(loadConfig("").pose.mode == "causal");  // config/default.yaml as compiled in
  CHECK(test::projectConfig("default").pose.mode == "causal");
  CHECK(test::projectConfig("paper").pose.mode == "smooth");
}

TEST_CASE("comma2k19: u-blox 10 Hz fixes, causal and smooth, against the fused per-frame poses") {
  const PoseReadResult read = readPoses(test::dataPath("comma2k19-segment/csv/gnss_ublox.csv"));
  const auto fused = readComma2k19FramesPose(test::dataPath("comma2k19-segment/csv/frames_pose.csv"));
  REQUIRE(read.poses.samples.size() == 579);
  REQUIRE(fused.size() == 1200);
  const LocalEnu enu(read.poses.samples[0].lat_deg, read.poses.samples[0].lon_deg);
  struct Figures {
    double med, p95, med_deb, p95_deb, head_med, head_p95;
    std::size_t n;
  };
  auto measure = [&](const PoseInterpolatorOptions& o) {
    const PoseInterpolator interp(o, read.poses);
    std::vector<Eigen::Vector2d> diff;
    std::vector<double> err, head;
    for (const auto& f : fused) {
      const PoseLookup r = interp.at(f.t_s);
      if (!r.ok()) {
        CHECK(r.code == "before_log");  // only the frames before the first fix go without a pose
        continue;
      }
      const Eigen::Vector3d a = enu.toEnu(f.pose.lat_deg, f.pose.lon_deg);
      const Eigen::Vector3d b = enu.toEnu(r.pose->lat_deg, r.pose->lon_deg);
      diff.emplace_back(a.x() - b.x(), a.y() - b.y());
      err.push_back(diff.back().norm());
      head.push_back(angleDiffDeg(f.pose.heading_deg, r.pose->heading_deg));
    }
    // The fused position sits a constant offset from the antenna's (lever arm, datum): also reported without
    // it.
    Eigen::Vector2d offset = Eigen::Vector2d::Zero();
    for (const auto& d : diff) offset += d;
    offset /= static_cast<double>(diff.size());
    double head_bias = 0;
    for (double h : head) head_bias += h;
    head_bias /= static_cast<double>(head.size());
    std::vector<double> deb, head_res;
    for (std::size_t i = 0; i < diff.size(); ++i) {
      deb.push_back((diff[i] - offset).norm());
      head_res.push_back(std::abs(head[i] - head_bias));
    }
    return Figures{percentile(err, 50), percentile(err, 95),      percentile(deb, 50),
                   percentile(deb, 95), percentile(head_res, 50), percentile(head_res, 95),
                   diff.size()};
  };
  auto show = [](const char* name, const Figures& f) {
    char buf[300];
    std::snprintf(buf, sizeof buf,
                  "%-40s frames %zu: position median %.3f m, p95 %.3f m; without the constant offset median "
                  "%.3f m, p95 %.3f m; heading residual median %.3f deg, p95 %.3f deg",
                  name, f.n, f.med, f.p95, f.med_deb, f.p95_deb, f.head_med, f.head_p95);
    MESSAGE(buf);
  };
  PoseInterpolatorOptions straight = mode("causal"), pair = mode("causal");
  straight.predict_turn = false;
  pair.turn_rate_window_s = 0;
  const Figures c = measure(mode("causal")), s = measure(mode("smooth"));
  show("causal (turn rate, newest two fixes)", measure(pair));
  show("causal (no turn)", measure(straight));
  show("causal (default: turn rate over 1 s)", c);
  show("smooth (look-ahead)", s);
  CHECK(c.n == 1197);
  CHECK(s.n == 1197);
  // Asserted at what was measured (see the README's pose section for the figures).
  CHECK(s.med < 1.6);
  CHECK(s.p95 < 2.1);
  CHECK(s.med_deb < 0.25);
  CHECK(s.p95_deb < 0.6);
  // Causal measured 1.425 / 1.929 m, 0.197 / 0.539 m without the offset, heading residual p95 0.679 deg;
  // smooth 1.448 / 1.882 m, 0.191 / 0.493 m, 0.550 deg.
  CHECK(c.med < 1.55);
  CHECK(c.p95 < 2.05);
  CHECK(c.med_deb < 0.23);
  CHECK(c.p95_deb < 0.6);
  CHECK(c.head_p95 < 0.75);
  CHECK(s.head_p95 < 0.7);
}

TEST_CASE("safedrive poses: NMEA to the generic CSV and back") {
  const auto dir = test::tempDir("poses_cli");
  std::string text;
  auto put = [&](const std::string& body) {
    char cs[8];
    std::snprintf(cs, sizeof cs, "*%02X", nmeaChecksum(body));
    text += "$" + body + cs + "\n";
  };
  put("GPRMC,101500.00,A,3743.2598,N,12228.3383,W,15.0,010.0,020818,,,A");
  put("GPGGA,101500.00,3743.2598,N,12228.3383,W,1,09,1.0,33.4,M,-29.9,M,,");
  put("GPRMC,101500.10,A,3743.2606,N,12228.3381,W,15.1,010.5,020818,,,A");
  put("GPGGA,101500.10,3743.2606,N,12228.3381,W,1,09,1.0,33.5,M,-29.9,M,,");
  text += "$GPRMC,101500.20,A,3743.2614,N,12228.3379,W,15.1,011.0,020818,,,A*00\n";  // bad checksum
  put("GPRMC,101500.30,A,3743.2622,N,12228.3377,W,15.2,011.5,020818,,,A");
  { std::ofstream(dir / "drive.nmea") << text; }
  const std::string in = (dir / "drive.nmea").string(), out = (dir / "drive.csv").string();
  const auto stop = test::runSafedrive("poses " + in + " --out " + out);
  CHECK(stop.exit_code != 0);
  CHECK(stop.output.find(in + ":5 (checksum)") != std::string::npos);
  const auto ok = test::runSafedrive("poses " + in + " --bad-lines skip --out " + out);
  REQUIRE(ok.exit_code == 0);
  CHECK(ok.output.find("3 fixes (format nmea), 1 bad lines skipped") != std::string::npos);
  PoseReadOptions skip;
  skip.bad_lines = BadLinePolicy::kSkip;
  const PoseReadResult direct = readPoses(in, "nmea", skip);
  const PoseReadResult back = readPoses(out);
  CHECK(back.format == "csv");
  REQUIRE(back.poses.samples.size() == direct.poses.samples.size());
  for (std::size_t i = 0; i < back.poses.samples.size(); ++i) {
    const PoseSample &a = direct.poses.samples[i], &b = back.poses.samples[i];
    CHECK(b.t_s == doctest::Approx(a.t_s).epsilon(1e-12));
    CHECK(std::abs(b.lat_deg - a.lat_deg) < 1e-9);  // 9 decimals in the CSV
    CHECK(std::abs(b.lon_deg - a.lon_deg) < 1e-9);
    CHECK(*b.alt_m == doctest::Approx(*a.alt_m));
    CHECK(*b.heading_deg == doctest::Approx(*a.heading_deg));
    CHECK(*b.speed_mps == doctest::Approx(*a.speed_mps));
  }
  // The GoPro telemetry: the orientation stream fills the CSV's pitch and roll.
  const auto gp = test::runSafedrive("poses " + test::dataPath("gopro-max/max-heromode_telemetry_csv") +
                                     " --out " + (dir / "gopro.csv").string());
  REQUIRE(gp.exit_code == 0);
  const PoseLog g = readPoseLog((dir / "gopro.csv").string());
  REQUIRE(g.samples.size() == 191);
  CHECK(g.samples[0].pitch_deg.has_value());
  CHECK(g.samples[0].roll_deg.has_value());
}
