// The pose-log readers (src/io/poses): each format on small inputs written here (good, bad line with the
// file/line/field in the message under "stop", counted under "skip", empty file = error), content detection,
// and the real files in ../shared/data.
#include <doctest/doctest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "core/geodesy.h"
#include "io/poses/comma2k19.h"
#include "io/poses/drivedata.h"
#include "io/poses/generic_csv.h"
#include "io/poses/gopro.h"
#include "io/poses/gpsd_json.h"
#include "io/poses/gpx.h"
#include "io/poses/kitti_oxts.h"
#include "io/poses/nmea.h"
#include "io/poses/registry.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

using test::errorOf;

bool contains(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

PoseReadOptions skip() {
  PoseReadOptions o;
  o.bad_lines = BadLinePolicy::kSkip;
  return o;
}

std::string nmea(const std::string& body) {
  char cs[8];
  std::snprintf(cs, sizeof cs, "*%02X", nmeaChecksum(body));
  return "$" + body + cs + "\r\n";
}

fs::path tempDir(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("sd_poses_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream o(p, std::ios::binary);
  o << text;
}

}  // namespace

TEST_CASE("poses: generic CSV, the documented header, policy and messages") {
  const std::string good = "t_s,lat,lon,heading_deg,speed_mps\n0,45,-93,370,5\n1,45.0001,-93,,5\n";
  const PoseReadResult r = readGenericCsvText(good, "g.csv");
  REQUIRE(r.poses.samples.size() == 2);
  CHECK(r.format == "csv");
  CHECK(*r.poses.samples[0].heading_deg == doctest::Approx(10));  // wrapped into [0, 360)
  CHECK_FALSE(r.poses.samples[1].heading_deg);
  const std::string bad = "t_s,lat,lon\n0,45,-93\n1,x,-93\n2,45,-93\n";
  CHECK(errorOf([&] { readGenericCsvText(bad, "g.csv"); }) == "g.csv:3:2 (lat): 'x' is not a number");
  const PoseReadResult s = readGenericCsvText(bad, "g.csv", skip());
  CHECK(s.poses.samples.size() == 2);
  CHECK(s.bad_lines == 1);
  REQUIRE(s.bad_messages.size() == 1);
  CHECK(s.bad_messages[0] == "g.csv:3:2 (lat): 'x' is not a number");
  CHECK(contains(errorOf([&] { readGenericCsvText("", "e.csv"); }), "e.csv: empty"));
  CHECK(contains(errorOf([&] { readGenericCsvText("t_s,lat,lon\n", "h.csv"); }), "h.csv: no pose rows"));
  // Every line bad under "skip": still an error, with the count and the first message.
  const std::string all_bad = errorOf([&] { readGenericCsvText("t_s,lat,lon\n0,95,0\n", "b.csv", skip()); });
  CHECK(contains(all_bad, "b.csv: no usable fix"));
  CHECK(contains(all_bad, "1 bad lines skipped"));
  CHECK(contains(all_bad, "b.csv:2:2 (lat): latitude 95 outside [-90, 90]"));
}

TEST_CASE("poses: NMEA RMC/GGA/VTG, talkers, checksums, epochs, no fix") {
  std::string text;
  text += nmea("GPGGA,123519.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,");
  text += nmea("GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W");
  text += nmea("GPGSV,3,1,11,03,03,111,00,04,15,270,00,06,01,010,00,13,06,292,00");  // ignored
  text += nmea("GNGGA,123520.00,4807.040,N,01131.010,E,1,08,0.9,546.0,M,46.9,M,,");
  text += nmea("GNVTG,090.0,T,,M,020.0,N,037.0,K,A");
  text += nmea("GLRMC,123521.00,V,,,,,,,230394,,");  // no fix
  text += nmea("GARMC,123522.00,A,4807.050,S,01131.020,W,010.0,,230394,,");
  const PoseReadResult r = readNmeaText(text, "n.nmea");
  REQUIRE(r.poses.samples.size() == 3);
  CHECK(r.no_fix == 1);
  const PoseSample& a = r.poses.samples[0];
  // 1994-03-23 12:35:19 UTC
  CHECK(a.t_s == doctest::Approx(764426119.0));
  CHECK(a.lat_deg == doctest::Approx(48.1173));
  CHECK(a.lon_deg == doctest::Approx(11.516666667));
  CHECK(*a.alt_m == doctest::Approx(545.4));
  CHECK(*a.speed_mps == doctest::Approx(22.4 * 1852.0 / 3600.0));
  CHECK(*a.heading_deg == doctest::Approx(84.4));
  const PoseSample& b = r.poses.samples[1];  // GGA + VTG, dated by the RMC epoch before it
  CHECK(b.t_s == doctest::Approx(764426120.0));
  CHECK(*b.heading_deg == doctest::Approx(90.0));
  CHECK(*b.speed_mps == doctest::Approx(37.0 / 3.6));
  const PoseSample& c = r.poses.samples[2];
  CHECK(c.lat_deg < 0);
  CHECK(c.lon_deg < 0);
  CHECK_FALSE(c.heading_deg);

  // A wrong checksum stops with file:line (checksum), or is skipped and counted.
  std::string bad = text;
  const std::string second = nmea("GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W");
  std::string broken = second;
  broken[broken.size() - 3] = broken[broken.size() - 3] == '0' ? '1' : '0';
  bad.replace(bad.find(second), second.size(), broken);
  CHECK(contains(errorOf([&] { readNmeaText(bad, "n.nmea"); }), "n.nmea:2 (checksum): checksum "));
  const PoseReadResult s = readNmeaText(bad, "n.nmea", skip());
  CHECK(s.bad_lines == 1);
  CHECK(s.poses.samples.size() == 3);
  // A bad field names the sentence and the field.
  const std::string field = nmea("GPRMC,123519.00,A,48x7.038,N,01131.000,E,022.4,084.4,230394,003.1,W");
  CHECK(errorOf([&] { readNmeaText(field, "f.nmea"); }) == "f.nmea:1 (RMC lat): '48x7.038' is not ddmm.mmmm");
  const std::string hemi = nmea("GPGGA,123519.00,4807.038,X,01131.000,E,1,08,0.9,545.4,M,46.9,M,,");
  CHECK(contains(errorOf([&] { readNmeaText(hemi, "h.nmea"); }), "h.nmea:1 (GGA lat): hemisphere 'X'"));
  CHECK(contains(errorOf([&] { readNmeaText("$GPRMC,1,A\n", "c.nmea"); }), "c.nmea:1 (checksum): no '*HH'"));
  CHECK(contains(errorOf([&] { readNmeaText("", "e.nmea"); }), "e.nmea: no NMEA sentence"));
  // Only "no fix" epochs: an error, not an empty log.
  CHECK(contains(errorOf([&] { readNmeaText(nmea("GPRMC,123521.00,V,,,,,,,230394,,"), "v.nmea"); }),
                 "1 without a fix"));
  // Without any RMC date: seconds of the day, a day added past midnight.
  const std::string night = nmea("GPGGA,235959.00,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,") +
                            nmea("GPGGA,000000.50,4807.039,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,");
  const PoseReadResult n = readNmeaText(night, "m.nmea");
  REQUIRE(n.poses.samples.size() == 2);
  CHECK(n.poses.samples[1].t_s - n.poses.samples[0].t_s == doctest::Approx(1.5));
}

TEST_CASE("poses: GPX 1.1 with and without time, extensions") {
  const std::string timed = R"(<?xml version="1.0"?>
<gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1"
     xmlns:gpxtpx="http://www.garmin.com/xmlschemas/TrackPointExtension/v2">
 <trk><trkseg>
  <trkpt lat="44.9745" lon="-93.2705"><ele>250.5</ele><time>2009-10-17T18:37:26Z</time></trkpt>
  <trkpt lat='44.9746' lon="-93.2705"><ele>251</ele><time>2009-10-17T18:37:27.5Z</time>
   <extensions><gpxtpx:TrackPointExtension><gpxtpx:speed>11.1</gpxtpx:speed><gpxtpx:course>2.5</gpxtpx:course></gpxtpx:TrackPointExtension></extensions></trkpt>
 </trkseg></trk></gpx>
)";
  const PoseReadResult r = readGpxText(timed, "t.gpx");
  REQUIRE(r.poses.samples.size() == 2);
  CHECK(r.poses.samples[0].t_s == doctest::Approx(1255804646.0));
  CHECK(r.poses.samples[1].t_s - r.poses.samples[0].t_s == doctest::Approx(1.5));
  CHECK(*r.poses.samples[0].alt_m == doctest::Approx(250.5));
  CHECK_FALSE(r.poses.samples[0].heading_deg);
  CHECK(*r.poses.samples[1].heading_deg == doctest::Approx(2.5));
  CHECK(*r.poses.samples[1].speed_mps == doctest::Approx(11.1));

  const std::string untimed =
      "<gpx version=\"1.1\"><trk><trkseg>\n<trkpt lat=\"1\" lon=\"2\"/>\n<trkpt lat=\"1.001\" "
      "lon=\"2\"></trkpt>\n"
      "</trkseg></trk></gpx>\n";
  const PoseReadResult u = readGpxText(untimed, "u.gpx");
  REQUIRE(u.poses.samples.size() == 2);
  CHECK(u.poses.samples[1].t_s == 1.0);  // the stand-in clock: the point's index

  std::string bad = timed;
  bad.replace(bad.find("44.9746"), 7, "north");
  CHECK(errorOf([&] { readGpxText(bad, "b.gpx"); }) == "b.gpx:6 (lat): 'north' is not a number");
  const PoseReadResult s = readGpxText(bad, "b.gpx", skip());
  CHECK(s.bad_lines == 1);
  CHECK(s.poses.samples.size() == 1);
  std::string mixed = timed;
  mixed.replace(mixed.find("<time>2009-10-17T18:37:26Z</time>"), 33, "");
  CHECK(errorOf([&] { readGpxText(mixed, "m.gpx"); }) == "m.gpx:5 (time): missing in a track with times");
  CHECK(contains(errorOf([&] { readGpxText("", "e.gpx"); }), "e.gpx: empty"));
  CHECK(contains(errorOf([&] { readGpxText("<gpx></gpx>", "n.gpx"); }), "n.gpx: no usable fix"));
}

TEST_CASE("poses: DriveData LOCATION.log (date line, header, NA, LOCATION NULL)") {
  const std::string text =
      "Thu Jan 01 00:00:00 GMT 1970\n"
      "Timestamp || Latitude || Longitude || Bearing || Altitude || Accuracy || UTC\n"
      "1000 , 44.9745 , -93.2705 , 218.36 , 250.0 , 5.0 , 1466000000000\n"
      "LOCATION NULL2000 , 44.9746 , -93.2706 , NA , NA , NA , 1466000001000\n"
      "3000 , 44.9747 , -93.2707 , 200.0 , 251 , 4 , 1466000002000\n"
      "LOCATION NULL";
  const PoseReadResult r = readDriveDataText(text, "d_LOCATION.log");
  REQUIRE(r.poses.samples.size() == 3);
  CHECK(r.no_fix == 2);
  CHECK(r.poses.samples[0].t_s == doctest::Approx(1.0));  // ms since boot -> s
  CHECK(*r.poses.samples[0].heading_deg == doctest::Approx(218.36));
  CHECK(*r.poses.samples[0].accuracy_m == doctest::Approx(5.0));
  CHECK_FALSE(r.poses.samples[1].heading_deg);
  CHECK_FALSE(r.poses.samples[1].alt_m);
  std::string bad = text;
  bad.replace(bad.find("200.0"), 5, "west");
  CHECK(errorOf([&] { readDriveDataText(bad, "d.log"); }) == "d.log:5 (bearing): 'west' is not a number");
  CHECK(readDriveDataText(bad, "d.log", skip()).bad_lines == 1);
  CHECK(contains(errorOf([&] { readDriveDataText("", "e.log"); }), "e.log: empty"));
}

TEST_CASE("poses: KITTI oxts directory, orientation axes") {
  const fs::path dir = tempDir("kitti") / "oxts";
  fs::create_directories(dir / "data");
  writeText(dir / "timestamps.txt", "2011-09-26 13:02:25.964389445\n2011-09-26 13:02:26.074343445\n");
  // lat lon alt roll pitch yaw vn ve ... (30 values): yaw 0 = east, pitch 0.1 rad = nose down.
  std::string v1 = "49.015 8.43 116.4 0.02 0.1 0.0 3 4";
  for (int i = 8; i < 30; ++i) v1 += " 0";
  std::string v2 = "49.0151 8.43 116.4 0 0 1.5707963267948966 3 4";
  for (int i = 8; i < 30; ++i) v2 += " 0";
  writeText(dir / "data" / "0000000000.txt", v1 + "\n");
  writeText(dir / "data" / "0000000001.txt", v2 + "\n");
  const PoseReadResult r = readPoses(dir.parent_path().string());  // the drive directory, detected
  CHECK(r.format == "kitti");
  REQUIRE(r.poses.samples.size() == 2);
  const PoseSample& a = r.poses.samples[0];
  CHECK(a.t_s == doctest::Approx(1317042145.964389445));
  CHECK(*a.heading_deg == doctest::Approx(90.0));             // yaw 0 = east
  CHECK(*a.pitch_deg == doctest::Approx(-0.1 * 180 / M_PI));  // nose down = negative in the stream
  CHECK(*a.roll_deg == doctest::Approx(0.02 * 180 / M_PI));
  CHECK(*a.speed_mps == doctest::Approx(5.0));
  CHECK(*r.poses.samples[1].heading_deg == doctest::Approx(0.0).epsilon(1e-9));  // yaw 90 = north

  writeText(dir / "data" / "0000000001.txt", "49.0151 8.43 oops\n");
  const std::string f1 = (dir / "data" / "0000000001.txt").string();
  CHECK(errorOf([&] { readKittiOxtsDir(dir.string()); }) == f1 + ":1 (alt): 'oops' is not a number");
  CHECK(readKittiOxtsDir(dir.string(), skip()).bad_lines == 1);
  fs::remove(dir / "data" / "0000000001.txt");
  CHECK(contains(errorOf([&] { readKittiOxtsDir(dir.string()); }), f1 + ": missing (timestamps.txt line 2)"));
  writeText(dir / "timestamps.txt", "");
  CHECK(contains(errorOf([&] { readKittiOxtsDir(dir.string()); }), "timestamps.txt: empty"));
  fs::remove_all(dir.parent_path());
}

TEST_CASE("poses: gpsd JSON log, TPV only, no-fix counted, repeated epoch refined") {
  const std::string text =
      R"({"class":"VERSION","release":"3.22"})"
      "\n"
      R"({"class":"TPV","mode":1,"time":"2024-05-01T10:00:00.000Z"})"
      "\n"
      R"({"class":"TPV","mode":3,"time":"2024-05-01T10:00:01.000Z","lat":37.5,"lon":-122.25,"altHAE":12.5,"track":91.0,"speed":8.5,"epx":3.0,"epy":4.0})"
      "\n"
      R"({"class":"TPV","mode":3,"time":"2024-05-01T10:00:01.000Z","lat":37.5,"lon":-122.25,"alt":10})"
      "\n"
      R"({"class":"SKY","satellites":[]})"
      "\n"
      R"({"class":"TPV","mode":2,"time":"2024-05-01T10:00:02.000Z","lat":37.50007,"lon":-122.25})"
      "\n";
  const PoseReadResult r = readGpsdJsonText(text, "g.json");
  REQUIRE(r.poses.samples.size() == 2);
  CHECK(r.no_fix == 1);
  const PoseSample& a = r.poses.samples[0];
  CHECK(a.t_s == doctest::Approx(1714557601.0));
  CHECK(*a.heading_deg == doctest::Approx(91.0));
  CHECK(*a.speed_mps == doctest::Approx(8.5));
  CHECK(*a.accuracy_m == doctest::Approx(std::sqrt(12.5)));
  CHECK(*a.alt_m == doctest::Approx(10.0));  // refined by the repeated epoch
  std::string bad = text;
  bad.replace(bad.find("\"speed\":8.5"), 11, "\"speed\":\"x\"");
  CHECK(errorOf([&] { readGpsdJsonText(bad, "g.json"); }) == "g.json:3 (speed): not a number");
  CHECK(contains(errorOf([&] { readGpsdJsonText("{\"class\":\"TPV\",\n", "j.json"); }),
                 "j.json:1 (json): not JSON"));
  CHECK(readGpsdJsonText(bad, "g.json", skip()).bad_lines == 1);
  CHECK(contains(errorOf([&] { readGpsdJsonText("", "e.json"); }), "e.json: empty"));
}

TEST_CASE("poses: comma2k19 and GoPro CSVs, small inputs") {
  const std::string c =
      "t_boot_s,lat_deg,lon_deg,speed_mps,utc_timestamp_ms,alt_m,bearing_deg\n"
      "1.0,37.72,-122.47,7.8,1533226488299.0,33.37,2.1\n"
      "1.1,37.72001,-122.47,-1,1533226488399.0,33.3,2.2\n";
  CHECK(readComma2k19GnssText(c, "g.csv", skip()).bad_lines == 1);
  CHECK(errorOf([&] { readComma2k19GnssText(c, "g.csv"); }) ==
        "g.csv:3:4 (speed_mps): -1 must not be negative");
  const std::string g =
      "t_video_s,lat_deg,lon_deg,alt_m,speed2d_mps,speed3d_mps,gpsu_utc_payload,gps_fix,gps_dop_x100\n"
      "0.0,33.12677,-117.3273436,-22.959,1.046,1.0,191118234514.000,3,154\n"
      "0.05,33.12678,-117.3273436,-22.959,1.046,1.0,191118234514.000,0,154\n"
      "0.1,33.12679,-117.3273436,-22.959,1.046,1.0,191118234514.000,3,154\n";
  const PoseReadResult r = readGoProGps5Text(g, "GPS5.csv");
  CHECK(r.poses.samples.size() == 2);
  CHECK(r.no_fix == 1);
  double p = 0, roll = 0;
  gravityToPitchRoll(0, 1, 0, p, roll);  // upright, level
  CHECK(p == doctest::Approx(0));
  CHECK(roll == doctest::Approx(0));
  gravityToPitchRoll(0, std::cos(0.1), std::sin(0.1), p, roll);  // gravity towards the lens: nose down
  CHECK(p == doctest::Approx(-0.1 * 180 / M_PI));
  gravityToPitchRoll(std::sin(0.2), std::cos(0.2), 0, p, roll);  // right side down
  CHECK(roll == doctest::Approx(0.2 * 180 / M_PI));
}

TEST_CASE("poses: detection by content, and --poses-format names") {
  CHECK(detectPoseFormatText(nmea("GPRMC,123519.00,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W")) ==
        "nmea");
  CHECK(detectPoseFormatText("\n{\"class\":\"VERSION\"}\n") == "gpsd");
  CHECK(detectPoseFormatText("<?xml version=\"1.0\"?>\n<gpx version=\"1.1\">") == "gpx");
  CHECK(detectPoseFormatText("Thu Jan 01 1970\nTimestamp || Latitude || Longitude\n") == "drivedata");
  CHECK(detectPoseFormatText("t_boot_s,lat_deg,lon_deg,speed_mps,utc_timestamp_ms,alt_m,bearing_deg\n") ==
        "comma2k19");
  CHECK(detectPoseFormatText("t_video_s,lat_deg,lon_deg,alt_m,speed2d_mps\n") == "gopro");
  CHECK(detectPoseFormatText("lon,lat,t_s\n") == "csv");
  CHECK(detectPoseFormatText("hello\n") == "");
  const fs::path d = tempDir("detect");
  writeText(d / "x.txt", "t_s,lat,lon\n0,1,2\n");
  CHECK(readPoses((d / "x.txt").string()).format == "csv");  // by content, not by name
  CHECK(contains(errorOf([&] { readPoses((d / "x.txt").string(), "nmea"); }), "x.txt:1 (sentence)"));
  CHECK(contains(errorOf([&] { readPoses((d / "x.txt").string(), "tomtom"); }),
                 "unknown pose format 'tomtom'"));
  writeText(d / "e.txt", "");
  CHECK(contains(errorOf([&] { readPoses((d / "e.txt").string()); }), "e.txt: empty file"));
  CHECK(contains(errorOf([&] { readPoses((d / "none.txt").string()); }), "none.txt: no such file"));
  fs::remove_all(d);
}

TEST_CASE("poses: real files in ../shared/data") {
  const PoseReadResult c = readPoses(test::dataPath("comma2k19-segment"));
  CHECK(c.format == "comma2k19");
  CHECK(c.poses.samples.size() == 579);
  CHECK(c.bad_lines == 0);
  const PoseReadResult cf = readPoses(test::dataPath("comma2k19-segment/csv/gnss_ublox.csv"));
  CHECK(cf.format == "comma2k19");
  CHECK(cf.poses.samples.size() == 579);

  const PoseReadResult g = readPoses(test::dataPath("gopro-max/max-heromode_telemetry_csv/GPS5.csv"));
  CHECK(g.format == "gopro");
  CHECK(g.poses.samples.size() == 191);
  REQUIRE(g.imu.samples.size() == 316);  // CORI: one per frame (and one more)

  // CORI with the first gravity sample must predict the GRAV stream (an independent output of the camera):
  // this pins the quaternion's direction and the axes documented in io/poses/gopro.h.
  const std::string dir = test::dataPath("gopro-max/max-heromode_telemetry_csv");
  std::ifstream in(dir + "/GRAV.csv");
  std::stringstream ss;
  ss << in.rdbuf();
  const ImuLog grav = goProGravToImu(ss.str(), dir + "/GRAV.csv");
  REQUIRE(grav.samples.size() > 100);
  double worst = 0, sum = 0, pitch_range_lo = 1e9, pitch_range_hi = -1e9;
  int n = 0;
  for (const ImuSample& s : grav.samples) {
    const auto it = std::min_element(g.imu.samples.begin(), g.imu.samples.end(),
                                     [&](const ImuSample& a, const ImuSample& b) {
                                       return std::abs(a.t_s - s.t_s) < std::abs(b.t_s - s.t_s);
                                     });
    if (std::abs(it->t_s - s.t_s) > 0.005) continue;
    // The angle between the two gravity directions, g = (sin r cos p, cos r cos p, -sin p).
    auto down = [](const ImuSample& x) {
      const double p = x.pitch_deg * M_PI / 180, r = x.roll_deg * M_PI / 180;
      return Eigen::Vector3d(std::sin(r) * std::cos(p), std::cos(r) * std::cos(p), -std::sin(p));
    };
    const double e = std::acos(std::clamp(down(*it).dot(down(s)), -1.0, 1.0)) * 180 / M_PI;
    worst = std::max(worst, e);
    sum += e;
    ++n;
    pitch_range_lo = std::min(pitch_range_lo, s.pitch_deg);
    pitch_range_hi = std::max(pitch_range_hi, s.pitch_deg);
  }
  MESSAGE("GoPro CORI+GRAV(0) vs GRAV: " << n << " samples, mean " << sum / n << " deg, worst " << worst
                                         << " deg; GRAV pitch spans " << pitch_range_lo << " .. "
                                         << pitch_range_hi);
  REQUIRE(n > 100);
  // Measured: 2.16 deg mean, 3.83 deg worst (the quaternion taken the other way round: about 7 and 29 deg).
  CHECK(sum / n < 2.4);
  CHECK(worst < 4.2);
}
