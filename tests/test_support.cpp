#include "test_support.h"

#include <doctest/doctest.h>
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/inotify.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <opencv2/core/utility.hpp>
#include <opencv2/imgcodecs.hpp>

#include "sim/synth.h"

extern char** environ;

namespace sd::test {

std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return {};
}

std::string dataPath(const std::string& relative) {
  const std::filesystem::path p = std::filesystem::path(SAFEDRIVE_DATA_DIR) / relative;
  if (!std::filesystem::exists(p))
    FAIL("missing test data: " << p.string() << " (expected ../shared/data beside the project)");
  return p.string();
}

std::string configPath(const std::string& name) {
  return (std::filesystem::path(SAFEDRIVE_SOURCE_DIR) / "config" / (name + ".yaml")).string();
}

SafeDriveConfig projectConfig(const std::string& name) { return loadConfig(configPath(name)); }

std::filesystem::path tempDir(const std::string& tag) {
  static std::atomic<int> counter{0};
  const auto p =
      std::filesystem::temp_directory_path() /
      ("safedrive-test-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

RunResult runSafedrive(const std::string& args) {
  RunResult r;
  const std::string cmd = std::string("'") + SAFEDRIVE_BIN + "' " + args + " 2>&1";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  REQUIRE_MESSAGE(pipe != nullptr, "cannot run " << cmd);
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe)) > 0) r.output.append(buf.data(), n);
  const int status = ::pclose(pipe);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

Drive makeWornDrive(const std::string& tag, int frames) { return makeWornDrive(tag, frames, 0); }

Drive makeWornDrive(const std::string& tag, int frames, double fps) {
  const fs::path dir = tempDir(tag) / "synth";
  const std::string scenario = std::string(SAFEDRIVE_SOURCE_DIR) + "/config/scenarios/worn.yaml";
  const double own_fps = sim::loadScenario(scenario, {}, 1).live.fps;
  if (fps <= 0) fps = own_fps;
  // The live drive starts at station 20 m and moves at most 10 m/s; the database runs from 10 m to 15 m
  // past its end.
  const int end_m = 35 + static_cast<int>(std::ceil(frames / fps * 10.0));
  std::vector<std::string> overrides = {"live.frames=" + std::to_string(frames),
                                        "live.width=320",
                                        "live.height=240",
                                        "database.width=320",
                                        "database.height=240",
                                        "database.start_m=10",
                                        "database.end_m=" + std::to_string(end_m),
                                        "panoramas.enabled=false"};
  if (fps != own_fps) overrides.push_back("live.fps=" + std::to_string(fps));
  const sim::SynthConfig cfg = sim::loadScenario(scenario, overrides, 1);
#if defined(__SANITIZE_THREAD__)
  cv::setNumThreads(0);  // as `safedrive replay` does under TSan (cmd_replay.cpp says why)
#endif
  sim::synthesize(cfg, dir.string());
  return {dir, frames, cfg.live.fps, cfg.live.fov_deg};
}

fs::path synthAlignDrive(const std::string& tag, const std::string& scenario, int frames, std::uint64_t seed,
                         int full_end_m, int few_end_m) {
  const fs::path drive = tempDir(tag);
  const sim::SynthConfig cfg =
      sim::loadScenario(configPath("scenarios/" + scenario),
                        {"live.frames=" + std::to_string(frames), "live.video=false",
                         "panoramas.enabled=false", "database.start_m=" + std::to_string(fullOr(0, 10)),
                         "database.end_m=" + std::to_string(fullOr(full_end_m, few_end_m))},
                        seed);
  sim::synthesize(cfg, drive.string());
  return drive;
}

double MachinePace::realtimeFps() const {
  const double interval_ms = std::max(3.0 * frame_path_ms, relocalization_ms / 3.0);
  return interval_ms <= 0 ? scenario_fps : std::min(scenario_fps, 1000.0 / interval_ms);
}

const MachinePace& machinePace() {
  static const MachinePace pace = [] {
    const Drive d = makeWornDrive("pace", 16);
    const fs::path out = d.dir.parent_path() / "run";
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(out)));
    REQUIRE_MESSAGE(r.exit_code == 0, "the lossless replay that measures the machine's pace failed:\n"
                                          << r.output);
    const json s = readJson(out / "summary.json");
    const auto p50 = [&s](const char* stage) {
      return s["stages"].contains(stage) ? s["stages"][stage]["p50_ms"].get<double>() : 0.0;
    };
    MachinePace p;
    p.scenario_fps = d.fps;
    p.frame_path_ms = p50("analyze") + p50("render");
    p.relocalization_ms = p50("score") + p50("ecc");
    REQUIRE_MESSAGE(p.relocalization_ms > 0, "the pace replay relocalized no frame: " << out.string());
    MESSAGE("machine pace: frame path " << p.frame_path_ms << " ms, relocalization " << p.relocalization_ms
                                        << " ms a frame: real-time tests at " << p.realtimeFps()
                                        << " frames/s");
    fs::remove_all(d.dir.parent_path());
    return p;
  }();
  return pace;
}

std::string shellJoin(const std::vector<std::string>& args) {
  std::string s;
  for (const auto& a : args) {
    std::string q = "'";
    for (char c : a) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
    s += q + "' ";
  }
  return s;
}

std::vector<json> readJsonl(const fs::path& path) {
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

json readJson(const fs::path& path) {
  std::ifstream in(path);
  REQUIRE_MESSAGE(in.good(), "cannot read " << path.string());
  json j = json::parse(in, nullptr, false);
  REQUIRE_MESSAGE(!j.is_discarded(), path.string() << " is not JSON");
  return j;
}

json withoutTimings(json j) {
  j.erase("latency_ms");
  j.erase("age_at_start_ms");
  j.erase("aligned_age_at_start_ms");
  return j;
}

std::vector<json> processedByFrame(const std::vector<json>& lines) {
  std::vector<json> out;
  for (const auto& l : lines)
    if (l.value("status", "") == "processed") out.push_back(l);
  std::sort(out.begin(), out.end(),
            [](const json& a, const json& b) { return a["frame"].get<int>() < b["frame"].get<int>(); });
  return out;
}

RunF1 meanLaneF1(const sim::TruthSet& truth, const fs::path& run, const std::vector<json>& lines) {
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

int checkOverlayContinuity(const std::vector<json>& lines) {
  int drawn = 0;
  bool aligned = false;
  for (const auto& l : processedByFrame(lines)) {
    CAPTURE(l.dump().substr(0, 400));
    if (l["pose"].is_null()) CHECK(!l.value("pose_reason", "").empty());
    const std::string source = l["source"].get<std::string>();
    if (source == "none") {
      const std::string why = l.value("source_reason", "");
      CHECK(!why.empty());
      // Lost with the motion, or (tracking on) when its confidence decayed away.
      const bool lost = why.rfind("motion lost", 0) == 0 || why.rfind("tracking lost", 0) == 0;
      if (aligned) CHECK(lost);
      aligned = aligned && !lost;
      CHECK(l["candidate"].is_null());
    } else {
      CHECK((source == "relocalized" || source == "propagated" || source == "tracked" ||
             source == "predicted"));
      CHECK(l["candidate"].is_object());
      CHECK(l["aligned_on_frame"].get<int>() <= l["frame"].get<int>());
      if (source == "relocalized") CHECK(l["aligned_on_frame"].get<int>() == l["frame"].get<int>());
      if (source != "relocalized") CHECK(!l.value("source_reason", "").empty());
      if (source == "tracked") CHECK(l["measured_on_frame"].get<int>() == l["frame"].get<int>());
      if (source == "predicted") CHECK(l["measured_on_frame"].get<int>() < l["frame"].get<int>());
      aligned = true;
      ++drawn;
    }
  }
  return drawn;
}

Child::Child(const std::vector<std::string>& args, const fs::path& log) : log_(log) {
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

Child::~Child() {
  if (pid_ > 0 && !reaped_) {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
}

bool Child::waitForLines(const fs::path& file, int n, double quiet_s) {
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

void Child::signal(int sig) { REQUIRE(::kill(pid_, sig) == 0); }

int Child::wait() {
  if (!reaped_) {
    int status = 0;
    REQUIRE(::waitpid(pid_, &status, 0) == pid_);
    reaped_ = true;
    code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  return code_;
}

std::string Child::output() const {
  std::ifstream in(log_, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

int Child::countLines(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  int n = 0;
  for (char c; in.get(c);) n += c == '\n';
  return n;
}

bool Child::exited() {
  if (reaped_) return true;
  int status = 0;
  if (::waitpid(pid_, &status, WNOHANG) == pid_) {
    reaped_ = true;
    code_ = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  return reaped_;
}

}  // namespace sd::test
