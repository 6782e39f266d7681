// Empty or unusable input is an error, never an empty success (README, "Commands"): every input that used to
// end with exit 0 and no word of the problem (issue 11) exits non-zero with one line naming the file or flag.
// `safedrive align`'s own bad inputs are in test_align_errors.cpp.
#include <doctest/doctest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>

#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

// The lines of a run's output, without the FFmpeg library's own log lines ("[avi @ 0x...] ..."), which
// the program does not write.
std::vector<std::string> ownLines(const std::string& output) {
  std::vector<std::string> out;
  std::istringstream in(output);
  std::string line;
  while (std::getline(in, line))
    if (!line.empty() && line[0] != '[') out.push_back(line);
  return out;
}

// Exit 1 (an error, not a crash), one line, and that line names `what`.
void checkOneLineError(const RunResult& r, const std::string& what) {
  INFO(r.output);
  CHECK(r.exit_code != 0);
  CHECK(r.exit_code < 128);
  const auto lines = ownLines(r.output);
  REQUIRE(lines.size() == 1);
  CHECK(lines[0].find(what) != std::string::npos);
}

void writeFile(const fs::path& p, const std::string& bytes) {
  std::ofstream out(p, std::ios::binary);
  out << bytes;
}

std::string headerOf(const fs::path& csv) {
  std::ifstream in(csv);
  std::string line;
  std::getline(in, line);
  return line + "\n";
}

std::string q(const fs::path& p) { return shellJoin({p.string()}); }

}  // namespace

TEST_CASE("cli: a config file that parses to nothing, or of garbage bytes, is an error naming the file") {
  const fs::path dir = tempDir("cli-config");
  const std::string img = dataPath("udacity-lanelines/test_images/solidWhiteRight.jpg");
  cv::RNG rng(11);
  std::string garbage(600, '\0');
  for (char& c : garbage) c = static_cast<char>(rng.uniform(0, 256));
  const std::vector<std::pair<std::string, std::string>> files = {
      {"header-only.yaml", "%YAML:1.0\n"},
      {"comments-only.yaml", "%YAML:1.0\n---\n# nothing but a comment\n"},
      // What the garbage file amounted to: a comment sign, then bytes up to the end of the file.
      {"garbage-after-comment.yaml",
       std::string("%YAML:1.0\n---\n#\xf3u\x07g\xc3\xec|\x12g\x1b\xf9\xc1", 24)},
      {"empty-map.yaml", "{}"},
      {"empty.yaml", ""},
      {"random-bytes.yaml", garbage},
  };
  for (const auto& [name, bytes] : files) {
    CAPTURE(name);
    const fs::path f = dir / name;
    writeFile(f, bytes);
    checkOneLineError(runSafedrive("align --live " + q(img) + " --db-image " + q(img) + " --out " +
                                   q(dir / "out") + " --config " + q(f)),
                      f.string() + ": ");
    // The scenario files of `safedrive synth` go through the same reader.
    checkOneLineError(runSafedrive("synth --quiet --scenario " + q(f) + " --out " + q(dir / "synth")),
                      f.string());
    CHECK_FALSE(fs::exists(dir / "synth"));
  }
  // A config with sections is still fine (the real files; the default parses as the built-in one).
  const RunResult ok = runSafedrive("align --live " + q(img) + " --db-image " + q(img) + " --out " +
                                    q(dir / "out") + " --config " + q(configPath("paper")));
  CHECK(ok.exit_code == 0);
  fs::remove_all(dir);
}

TEST_CASE("cli: synth refuses a frame count or seed out of range, naming the flag or key") {
  const fs::path dir = tempDir("cli-synth");
  for (const std::string frames : {"-3", "0", "abc"}) {
    CAPTURE(frames);
    checkOneLineError(
        runSafedrive("synth --quiet --scenario clear --frames " + frames + " --out " + q(dir / "s")),
        "--frames");
    CHECK_FALSE(fs::exists(dir / "s"));  // nothing written: the run did not start
  }
  checkOneLineError(runSafedrive("synth --quiet --scenario clear --set live.frames=-3 --out " + q(dir / "s")),
                    "live: frames must be");
  checkOneLineError(runSafedrive("synth --quiet --scenario clear --seed -1 --out " + q(dir / "s")), "--seed");
  checkOneLineError(runSafedrive("demo --seed -1 --out " + q(dir / "d")), "--seed");
  CHECK_FALSE(fs::exists(dir / "s"));
  fs::remove_all(dir);
}

TEST_CASE(
    "cli: replay refuses pose and IMU logs with a header and no rows or no overlap, a video of no frames, a "
    "bad --fov") {
  const Drive d = makeWornDrive("cli-replay", 6);
  const fs::path dir = d.dir.parent_path();
  const fs::path out = dir / "run";
  auto replay = [&](const std::string& video, const std::string& poses, const std::string& imu,
                    const std::string& extra = "") {
    std::string args = "replay --no-progress --video " + q(video) + " --poses " + q(poses) + " --db-dir " +
                       q(d.dir / "db") + " --out " + q(out) + " " + extra;
    if (!imu.empty()) args += " --imu " + q(imu);
    return runSafedrive(args);
  };
  const fs::path video = d.dir / "live" / "video.mp4";
  const fs::path gps = d.dir / "live" / "gps.csv";
  const fs::path imu = d.dir / "live" / "imu.csv";

  const fs::path no_poses = dir / "no-poses.csv";
  writeFile(no_poses, headerOf(gps));
  checkOneLineError(replay(video.string(), no_poses.string(), ""), no_poses.string() + ": no pose rows");

  const fs::path no_imu = dir / "no-imu.csv";
  writeFile(no_imu, headerOf(imu));
  checkOneLineError(replay(video.string(), gps.string(), no_imu.string()), no_imu.string() + ": no IMU rows");

  // A pose log on another clock: rows, but none of them near the frames' times.
  const fs::path elsewhere = dir / "other-clock.csv";
  {
    std::ifstream in(gps);
    std::ofstream o(elsewhere);
    std::string line;
    std::getline(in, line);
    o << line << "\n";
    while (std::getline(in, line)) {
      const auto comma = line.find(',');
      o << std::stod(line.substr(0, comma)) + 1000.0 << line.substr(comma) << "\n";
    }
  }
  checkOneLineError(replay(video.string(), elsewhere.string(), ""), elsewhere.string() + ": no frame of");

  const fs::path no_times = dir / "no-times.csv";
  writeFile(no_times, headerOf(d.dir / "live" / "frame_times.csv"));
  checkOneLineError(replay(video.string(), gps.string(), "", "--frames-csv " + q(no_times)),
                    no_times.string());

  // A video container that opens but holds no frame (written by OpenCV with no frame added).
  const fs::path empty_video = dir / "no-frames.avi";
  {
    cv::VideoWriter w(empty_video.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 15,
                      cv::Size(320, 240));
    REQUIRE(w.isOpened());
  }
  {
    cv::VideoCapture c(empty_video.string(), cv::CAP_FFMPEG);
    REQUIRE(c.isOpened());  // the premise: it opens, and only reading shows it is empty
  }
  checkOneLineError(replay(empty_video.string(), gps.string(), ""), empty_video.string() + ": no frame");

  for (const std::string fov : {"-5", "0", "200"}) {
    CAPTURE(fov);
    checkOneLineError(replay(video.string(), gps.string(), "", "--fov " + fov), "--fov");
  }
  // The same drive with its real logs runs (the cases above fail for the reason they name).
  const RunResult ok = replay(video.string(), gps.string(), imu.string());
  CHECK(ok.exit_code == 0);
  fs::remove_all(dir);
}

TEST_CASE("cli: replay --imu reads an orientation quaternion log as the attitude log it encodes") {
  // The drive's attitude log (t_s,pitch_deg,roll_deg) written as quaternions body FRD -> NED with yaw 0
  // (io/imu_input.h): both runs must give every frame the same pitch and roll.
  const Drive d = makeWornDrive("cli-imu-quat", 6);
  const fs::path dir = d.dir.parent_path();
  const fs::path quat = dir / "imu-quaternion.csv";
  {
    std::ifstream in(d.dir / "live" / "imu.csv");
    std::ofstream o(quat);
    std::string line;
    std::getline(in, line);
    REQUIRE(line == "t_s,pitch_deg,roll_deg");
    o << "t_s,qw,qx,qy,qz\n";
    o.precision(12);
    while (std::getline(in, line)) {
      double t = 0, p = 0, r = 0;
      REQUIRE(std::sscanf(line.c_str(), "%lf,%lf,%lf", &t, &p, &r) == 3);
      const double hp = 0.5 * p * M_PI / 180.0, hr = 0.5 * r * M_PI / 180.0;
      o << t << "," << std::cos(hp) * std::cos(hr) << "," << std::cos(hp) * std::sin(hr) << ","
        << std::sin(hp) * std::cos(hr) << "," << -std::sin(hp) * std::sin(hr) << "\n";
    }
  }
  auto run = [&](const fs::path& imu, const std::string& name) {
    const fs::path out = dir / name;
    const RunResult r = runSafedrive("replay --no-progress --video " + q(d.dir / "live" / "video.mp4") +
                                     " --poses " + q(d.dir / "live" / "gps.csv") + " --db-dir " +
                                     q(d.dir / "db") + " --imu " + q(imu) + " --out " + q(out));
    REQUIRE_MESSAGE(r.exit_code == 0, r.output);
    return readJsonl(out / "frames.jsonl");
  };
  const std::vector<json> att = run(d.dir / "live" / "imu.csv", "att"), qua = run(quat, "quat");
  REQUIRE(att.size() == qua.size());
  REQUIRE(att.size() >= 6);
  double max_pitch = 0;
  for (size_t i = 0; i < att.size(); ++i) {
    CAPTURE(i);
    const double pa = att[i]["pose"]["pitch_deg"].get<double>(),
                 ra = att[i]["pose"]["roll_deg"].get<double>();
    CHECK(std::abs(qua[i]["pose"]["pitch_deg"].get<double>() - pa) < 1e-3);
    CHECK(std::abs(qua[i]["pose"]["roll_deg"].get<double>() - ra) < 1e-3);
    max_pitch = std::max(max_pitch, std::abs(pa));
  }
  CHECK(max_pitch > 0.1);  // the premise: the log's attitude is not zero, so a reader that ignored it fails
  fs::remove_all(dir);
}

TEST_CASE("cli: eval refuses a run with no frames to score") {
  const Drive d = makeWornDrive("cli-eval", 4);
  const fs::path run = d.dir.parent_path() / "empty-run";
  fs::create_directories(run);
  writeFile(run / "frames.jsonl", "");
  checkOneLineError(runSafedrive("eval --truth " + q(d.dir) + " --run " + q(run)),
                    run.string() + ": no frame");
  fs::remove_all(d.dir.parent_path());
}
