// `safedrive run` (app/cmd_run.h): a video file as the camera and a real gpsd fed by gpsfake as the GPS. The
// recording is checked against what was fed (the NMEA log the test writes) and read back with the replay
// readers; gpsd is killed and started again mid-run. No sleeps: the test waits on the recording's files
// (inotify) and on the run's exit.
#include <doctest/doctest.h>

#include <fstream>
#include <opencv2/imgproc.hpp>

#include "gpsfake.h"
#include "io/chessboard_calibration.h"
#include "io/image_io.h"
#include "io/poses/registry.h"
#include "io/undistort_source.h"
#include "io/video_frame_source.h"
#include "io/video_writer.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

/// A small street-like clip (`frames` at 15 fps, 160x120) and a one-view database folder.
void writeClipAndDb(const fs::path& dir, int frames) {
  {
    VideoWriter w((dir / "clip.mp4").string(), 15, cv::Size(160, 120));
    for (int i = 0; i < frames; ++i) {
      cv::Mat img(120, 160, CV_8UC3, cv::Scalar(90, 90, 90));
      cv::line(img, {40 - i % 10, 119}, {75, 60}, cv::Scalar(250, 250, 250), 3);
      cv::line(img, {120 + i % 10, 119}, {85, 60}, cv::Scalar(250, 250, 250), 3);
      REQUIRE(w.write(img));
    }
  }
  fs::create_directories(dir / "db");
  cv::Mat view(120, 160, CV_8UC3, cv::Scalar(90, 90, 90));
  cv::line(view, {40, 119}, {75, 60}, cv::Scalar(250, 250, 250), 3);
  writeImageOrThrow((dir / "db" / "000000.jpg").string(), view);
  std::ofstream(dir / "db" / "poses.csv") << "file,lat,lon,heading,pitch,fov,alt,roll\n"
                                             "000000.jpg,10.0,20.0,90.0,0.0,60.0,1.4,0.0\n";
}

std::vector<std::string> runArgs(const fs::path& dir, int port) {
  return {"run",
          "--camera",
          (dir / "clip.mp4").string(),
          "--gps",
          "gpsd://127.0.0.1:" + std::to_string(port),
          "--gps-wait",
          "10",
          "--db",
          (dir / "db").string(),
          "--record",
          (dir / "rec").string(),
          "--out",
          (dir / "out").string(),
          "--fov",
          "60",
          "--no-progress"};
}

std::vector<NmeaEpoch> withLeadIn(int first_second, std::vector<NmeaEpoch> fixes) {
  std::vector<NmeaEpoch> v;
  for (int s = first_second; s < first_second + 20; ++s) v.push_back({s, false});
  v.insert(v.end(), fixes.begin(), fixes.end());
  return v;
}

}  // namespace

TEST_CASE(
    "run: a video file as the camera, gpsfake as the GPS -> the recording replays and has the fixes fed") {
  const fs::path dir = tempDir("run_live");
  writeClipAndDb(dir, 75);  // 5 s of camera
  const std::vector<NmeaEpoch> fixes = nmeaDrive(20, 30, 10.0, 20.0);
  const std::vector<NmeaEpoch> log = withLeadIn(0, fixes);
  std::ofstream(dir / "drive.nmea") << nmeaLog(log);
  const int port = freeTcpPort();
  GpsFake fake(dir / "drive.nmea", port, 0.05, dir / "gpsfake.log");  // 5 s: 2 s without a fix, 3 s of fixes
  Child run(runArgs(dir, port), dir / "run.log");
  const int code = run.wait();
  INFO(run.output());
  INFO(fake.output());
  REQUIRE(code == 0);

  const json summary = readJson(dir / "out" / "summary.json");
  CHECK(summary["mode"] == "realtime");
  CHECK(summary["frames_in"] == 75);
  CHECK(summary["gps"]["connects"] == 1);
  CHECK(summary["gps"]["fixes"].get<int>() >= 25);
  CHECK(summary["recorded"]["frames"] == 75);
  // every frame read has its line (processed or dropped as a live camera drops them)
  const auto lines = readJsonl(dir / "out" / "frames.jsonl");
  CHECK(lines.size() == 75);

  // The recording, read by the replay readers: the video with its frame times (the reader checks the counts)
  VideoFrameSource video((dir / "rec" / "video.mp4").string(), (dir / "rec" / "frame_times.csv").string());
  CHECK(video.frameCount() == 75);
  const std::vector<double> times = readFrameTimesCsv((dir / "rec" / "frame_times.csv").string());
  REQUIRE(times.size() == 75);
  // the clip's own frame spacing, on the steady clock; and the run took the clip's length (real time)
  CHECK(times.back() - times.front() == doctest::Approx(74.0 / 15).epsilon(0.01));
  CHECK(summary["wall_s"].get<double>() > 74.0 / 15 - 0.2);
  // ... and the fixes, the log's from the first one the run received on (its process may connect a little
  // after gpsd starts replaying, on a loaded machine: test_gpsd checks that none is lost when connected), in
  // order, to the last, on the frames' clock
  const PoseReadResult poses = readPoses((dir / "rec" / "poses.csv").string());
  CHECK(poses.format == "csv");
  const auto& got = poses.poses.samples;
  REQUIRE(!got.empty());
  std::size_t k = 0;
  while (k < fixes.size() && std::abs(got[0].lon_deg - fixes[k].lon_deg) > 2e-7) ++k;
  REQUIRE_MESSAGE(k < fixes.size(), "the first recorded fix is none of the log's");
  CHECK(got.size() == fixes.size() - k);  // none lost or repeated after the first
  CHECK(got.size() >= 25);
  for (std::size_t i = 0; i < got.size() && k + i < fixes.size(); ++i) {
    const PoseSample& s = got[i];
    const NmeaEpoch& want = fixes[k + i];
    CAPTURE(i);
    CHECK(std::abs(s.lat_deg - want.lat_deg) < 2e-7);
    CHECK(std::abs(s.lon_deg - want.lon_deg) < 2e-7);
    REQUIRE(s.speed_mps.has_value());
    CHECK(std::abs(*s.speed_mps - want.speed_knots * 1852 / 3600) < 0.01);
    if (i > 0) {  // two sentences of 0.05 s an epoch
      CHECK(s.t_s - got[i - 1].t_s > 0.03);
      CHECK(s.t_s - got[i - 1].t_s < 0.5);
    }
  }
  // the run started with the first fix (--gps-wait): the fixes lie inside the frames' span
  CHECK(got.front().t_s >= times.front() - 0.5);
  CHECK(got.back().t_s <= times.back());
  // The live fixes reach the pose stage as they come (causal): frames with fixes before them have a pose,
  // no frame recorded before the first fix has one.
  int with_pose = 0, early_with_pose = 0;
  for (const json& l : lines) {
    if (!l.contains("pose") || !l["pose"].is_object()) continue;
    ++with_pose;
    const int f = l["frame"].get<int>();
    REQUIRE(f >= 0);
    REQUIRE(f < 75);
    if (times[static_cast<std::size_t>(f)] < got.front().t_s) ++early_with_pose;
  }
  MESSAGE(with_pose << " of 75 frames with a pose from the live fixes");
  CHECK(with_pose >= 15);
  CHECK(early_with_pose == 0);
  const PoseReadResult raw = readPoses((dir / "rec" / "gpsd.jsonl").string());
  CHECK(raw.format == "gpsd");
  CHECK(raw.poses.samples.size() == got.size());
  MESSAGE("run: 75 frames, " << got.size() << " of the log's " << fixes.size() << " fixes recorded");
}

TEST_CASE(
    "run: gpsd killed and started again mid-run -> the run reconnects, records both, the camera goes on") {
  const fs::path dir = tempDir("run_restart");
  writeClipAndDb(dir, 105);  // 7 s of camera
  std::ofstream(dir / "a.nmea") << nmeaLog(withLeadIn(0, nmeaDrive(20, 300, 10.0, 20.0)));
  std::ofstream(dir / "b.nmea") << nmeaLog(withLeadIn(500, nmeaDrive(520, 200, 30.0, 40.0)));
  const int port = freeTcpPort();
  std::optional<GpsFake> first;
  first.emplace(dir / "a.nmea", port, 0.025, dir / "gpsfake_a.log");
  Child run(runArgs(dir, port), dir / "run.log");
  // 40 reports recorded (of them at most 20 without a fix: the lead-in): gpsd goes away
  REQUIRE_MESSAGE(run.waitForLines(dir / "rec" / "gpsd.jsonl", 40, 10.0), run.output());
  first->kill();
  first.reset();
  GpsFake second(dir / "b.nmea", port, 0.02, dir / "gpsfake_b.log");
  const int code = run.wait();
  INFO(run.output());
  REQUIRE(code == 0);
  const json summary = readJson(dir / "out" / "summary.json");
  CHECK(summary["frames_in"] == 105);
  CHECK(summary["gps"]["connects"] == 2);
  CHECK(run.output().find("connected") != std::string::npos);
  CHECK(run.output().find("lost: ") != std::string::npos);
  const PoseReadResult poses = readPoses((dir / "rec" / "poses.csv").string());
  int from_a = 0, from_b = 0;
  for (const PoseSample& s : poses.poses.samples) {
    if (std::abs(s.lat_deg - 10.0) < 1e-6) {
      CHECK(from_b == 0);  // all of a's before b's
      ++from_a;
    }
    if (std::abs(s.lat_deg - 30.0) < 1e-6) ++from_b;
  }
  CHECK(from_a >= 10);
  CHECK(from_b >= 10);
  MESSAGE("gpsd restarted mid-run: " << from_a << " fixes before, " << from_b << " after");
}

TEST_CASE("run: a missing camera device exits non-zero with one line naming it") {
  const fs::path dir = tempDir("run_missing");
  writeClipAndDb(dir, 2);
  const RunResult r = runSafedrive("run --camera /dev/video-safedrive-missing --db " + (dir / "db").string() +
                                   " --out " + (dir / "out").string() + " --no-progress");
  CHECK(r.exit_code != 0);
  CHECK(r.output == "safedrive: /dev/video-safedrive-missing: no such device\n");
  const RunResult f = runSafedrive("run --camera " + (dir / "nothing.mp4").string() + " --db " +
                                   (dir / "db").string() + " --no-progress");
  CHECK(f.exit_code != 0);
  CHECK(f.output.find((dir / "nothing.mp4").string() + ": no such video file or device") !=
        std::string::npos);
}

TEST_CASE("run: with camera.calibration the frames are undistorted before the method (and recorded so)") {
  const fs::path dir = tempDir("run_calib");
  writeClipAndDb(dir, 10);
  CalibrationResult cal;  // a strongly barrel-distorted camera at twice the clip's size (scaled to it)
  cal.intrinsics.width = 320;
  cal.intrinsics.height = 240;
  cal.intrinsics.fx = cal.intrinsics.fy = 280;
  cal.intrinsics.cx = 160;
  cal.intrinsics.cy = 120;
  cal.intrinsics.dist = {-0.35, 0.1, 0, 0, 0};
  writeCalibration((dir / "cal.yaml").string(), cal);
  const RunResult r =
      runSafedrive("run --camera " + (dir / "clip.mp4").string() + " --db " + (dir / "db").string() +
                   " --out " + (dir / "out").string() + " --record " + (dir / "rec").string() +
                   " --set camera.calibration=" + (dir / "cal.yaml").string() + " --no-progress");
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  const json summary = readJson(dir / "out" / "summary.json");
  CHECK(summary["camera"].get<std::string>().find("undistorted by " + (dir / "cal.yaml").string()) !=
        std::string::npos);
  // the recorded frames are the clip's frames through the same undistortion
  VideoFrameSource clip((dir / "clip.mp4").string()), rec((dir / "rec" / "video.mp4").string());
  UndistortSource und(clip, (dir / "cal.yaml").string());
  auto a = und.next(), b = rec.next();
  REQUIRE(a.has_value());
  REQUIRE(b.has_value());
  const double psnr_undistorted = cv::PSNR(a.value()->image, b.value()->image);
  VideoFrameSource clip2((dir / "clip.mp4").string());
  const double psnr_raw = cv::PSNR(clip2.next().value()->image, b.value()->image);
  MESSAGE("recorded frame vs the undistorted clip frame: PSNR " << psnr_undistorted << " dB; vs the raw one "
                                                                << psnr_raw << " dB");
  CHECK(psnr_undistorted > 30);  // the same picture up to the two encodings
  CHECK(psnr_raw < psnr_undistorted - 5);
}
