#pragma once
// Helpers of the pipeline tests (test_pipeline.cpp, test_pipeline_realtime.cpp): a small worn-paint drive
// made at test time by the project's own synth, `safedrive replay` on it (run to the end, or as a child
// process that the test signals), frames.jsonl and summary.json read back, the lane F1 of a run against the
// truth.
#include <doctest/doctest.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/inotify.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "sim/synth.h"
#include "sim/truth.h"
#include "test_support.h"

extern char** environ;

namespace sd::test {

namespace fs = std::filesystem;
using nlohmann::json;

/// A synthetic recording: OUT of `safedrive synth` plus what replay needs to know about it.
struct Drive {
  fs::path dir;
  int frames = 0;
  double fps = 0;
  double fov_deg = 0;

  double frameIntervalMs() const { return 1000.0 / fps; }

  /// Arguments of `safedrive replay` on this drive with the project's config, writing into `out`.
  std::vector<std::string> replayArgs(const fs::path& out, const std::vector<std::string>& extra = {}) const {
    std::vector<std::string> a = {"replay",
                                  "--video",
                                  (dir / "live" / "video.mp4").string(),
                                  "--frames-csv",
                                  (dir / "live" / "frame_times.csv").string(),
                                  "--poses",
                                  (dir / "live" / "gps.csv").string(),
                                  "--imu",
                                  (dir / "live" / "imu.csv").string(),
                                  "--db-dir",
                                  (dir / "db").string(),
                                  "--fov",
                                  std::to_string(fov_deg),
                                  "--config",
                                  std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml",
                                  "--out",
                                  out.string(),
                                  "--no-progress"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }
};

/// The worn-paint scenario, small enough for a test: `frames` live frames of 320x240 at the scenario's 15
/// frames/s, a database of 320x240 images every 2 m over the stretch the live drive covers (it starts at
/// station 20 m and moves at most 10 m/s), no panoramas.
/// With 1 Hz GPS, the frames after the last fix plus the interpolator's 0.5 s horizon have no pose.
inline Drive makeWornDrive(const std::string& tag, int frames) {
  const fs::path dir = tempDir(tag) / "synth";
  const sim::SynthConfig cfg =
      sim::loadScenario(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/worn.yaml",
                        {"live.frames=" + std::to_string(frames), "live.width=320", "live.height=240",
                         "database.width=320", "database.height=240", "database.start_m=10",
                         "database.end_m=" + std::to_string(35 + frames * 2 / 3), "panoramas.enabled=false"},
                        1);
#if defined(__SANITIZE_THREAD__)
  cv::setNumThreads(0);  // as `safedrive replay` does under TSan (cmd_replay.cpp says why)
#endif
  sim::synthesize(cfg, dir.string());
  return {dir, frames, cfg.live.fps, cfg.live.fov_deg};
}

inline std::string shellJoin(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) {
    std::string q = "'";
    for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    s += q + "' ";
  }
  return s;
}

/// Every line of a JSONL file, parsed; fails the test naming the line that does not parse.
inline std::vector<json> readJsonl(const fs::path& path) {
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "cannot read " << path.string());
  std::vector<json> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    json j = json::parse(line, nullptr, false);
    REQUIRE_MESSAGE(!j.is_discarded(), path.string() << ":" << n << " is not JSON: " << line.substr(0, 200));
    out.push_back(std::move(j));
  }
  return out;
}

inline json readJson(const fs::path& path) {
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "cannot read " << path.string());
  json j = json::parse(in, nullptr, false);
  REQUIRE_MESSAGE(!j.is_discarded(), path.string() << " is not JSON");
  return j;
}

/// A frames.jsonl line without its timings: wall-clock durations and frame ages differ from run to run.
inline json withoutTimings(json j) {
  j.erase("latency_ms");
  j.erase("age_at_start_ms");
  j.erase("aligned_age_at_start_ms");
  return j;
}

/// Lines with "status": "processed", in frame order.
inline std::vector<json> processedByFrame(const std::vector<json>& lines) {
  std::vector<json> out;
  for (const auto& l : lines)
    if (l.value("status", "") == "processed") out.push_back(l);
  std::sort(out.begin(), out.end(),
            [](const json& a, const json& b) { return a["frame"].get<int>() < b["frame"].get<int>(); });
  return out;
}

struct RunF1 {
  double at3 = 0, at5 = 0;
  int frames = 0;
};

/// Mean lane-pixel F1 of a run's processed frames against the truth (a frame without a mask scores 0), as
/// `safedrive eval` reports it.
inline RunF1 meanLaneF1(const sim::TruthSet& truth, const fs::path& run, const std::vector<json>& lines) {
  RunF1 r;
  for (const auto& l : processedByFrame(lines)) {
    cv::Mat mask;
    if (l["lane_mask"].is_string()) {
      const fs::path p = run / l["lane_mask"].get<std::string>();
      mask = cv::imread(p.string(), cv::IMREAD_GRAYSCALE);
      REQUIRE_MESSAGE(!mask.empty(), "cannot read " << p.string());
    }
    const sim::LaneScore s = truth.scoreLive(l["frame"].get<int>(), mask);
    r.at3 += s.at3.f1;
    r.at5 += s.at5.f1;
    ++r.frames;
  }
  if (r.frames > 0) {
    r.at3 /= r.frames;
    r.at5 /= r.frames;
  }
  return r;
}

/// The overlay never blinks: once a frame has been drawn with an alignment, every later processed frame is
/// "relocalized" or "propagated" unless the tracked motion was lost, and every "none" says why. Frames
/// without a pose say why too. Returns the number of processed frames drawn with an alignment.
inline int checkOverlayContinuity(const std::vector<json>& lines) {
  int drawn = 0;
  bool aligned = false;
  for (const auto& l : processedByFrame(lines)) {
    CAPTURE(l.dump().substr(0, 400));
    if (l["pose"].is_null()) CHECK(!l.value("pose_reason", "").empty());
    const std::string source = l["source"].get<std::string>();
    if (source == "none") {
      const std::string why = l.value("source_reason", "");
      CHECK(!why.empty());
      if (aligned) CHECK(why.rfind("motion lost", 0) == 0);
      aligned = aligned && why.rfind("motion lost", 0) != 0;
      CHECK(l["candidate"].is_null());
    } else {
      CHECK((source == "relocalized" || source == "propagated"));
      CHECK(l["candidate"].is_object());
      CHECK(l["aligned_on_frame"].get<int>() <= l["frame"].get<int>());
      if (source == "relocalized") CHECK(l["aligned_on_frame"].get<int>() == l["frame"].get<int>());
      if (source == "propagated") CHECK(!l.value("source_reason", "").empty());
      aligned = true;
      ++drawn;
    }
  }
  return drawn;
}

/// `safedrive` as a child process (stdout and stderr into a log file), for tests that signal it.
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& log) : log_(log) {
    std::vector<std::string> all = {SAFEDRIVE_BIN};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    const int rc = posix_spawn(&pid_, argv[0], &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    REQUIRE_MESSAGE(rc == 0, "cannot start " << SAFEDRIVE_BIN << ": " << std::strerror(rc));
  }
  ~Child() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  /// Blocks until `file` holds at least n complete lines, woken by inotify on its folder (no fixed sleeps).
  /// Returns false if the child exits first or nothing arrives for `quiet_s` seconds.
  bool waitForLines(const fs::path& file, int n, double quiet_s) {
    const int fd = ::inotify_init1(IN_CLOEXEC | IN_NONBLOCK);
    REQUIRE(fd >= 0);
    fs::create_directories(file.parent_path());
    REQUIRE(::inotify_add_watch(fd, file.parent_path().c_str(), IN_CREATE | IN_MODIFY | IN_CLOSE_WRITE) >= 0);
    auto last_event = std::chrono::steady_clock::now();
    bool ok = false;
    while (true) {
      if (countLines(file) >= n) {
        ok = true;
        break;
      }
      if (exited()) break;
      // The timeout only bounds how long a silent child is waited for (and lets its exit be noticed).
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 1000) > 0) {
        char buf[4096];
        while (::read(fd, buf, sizeof buf) > 0) {
        }
        last_event = std::chrono::steady_clock::now();
      } else if (std::chrono::duration<double>(std::chrono::steady_clock::now() - last_event).count() >
                 quiet_s) {
        break;
      }
    }
    ::close(fd);
    return ok;
  }

  void signal(int sig) { REQUIRE(::kill(pid_, sig) == 0); }

  /// Waits for the child; its exit code (-1 when killed by a signal).
  int wait() {
    if (!reaped_) {
      int status = 0;
      REQUIRE(::waitpid(pid_, &status, 0) == pid_);
      reaped_ = true;
      code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    return code_;
  }

  std::string output() const {
    std::ifstream in(log_, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }

  static int countLines(const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    int n = 0;
    for (char c; in.get(c);) n += c == '\n';
    return n;
  }

 private:
  bool exited() {
    if (reaped_) return true;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    }
    return reaped_;
  }

  fs::path log_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  int code_ = -1;
};

}  // namespace sd::test
