#pragma once
// Helpers shared by the tests, in one place: paths to ../shared/data, temporary folders, the project's
// configs, running the safedrive binary (to the end, or as a child process that a test signals), and for the
// pipeline tests a small worn-paint drive made at test time by the project's own synth, frames.jsonl and
// summary.json read back, the lane F1 of a run against the truth.
#include <sys/types.h>

#include <csignal>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/config_loader.h"
#include "sim/truth.h"

namespace sd::test {

/// True in a sanitizer build (the asan and tsan presets), where code runs several times slower: the few
/// CPU-time ceilings in the tests are checked in the Release build only (speed is the benchmarks' job,
/// tools/bench_*); the behaviour beside them is checked in every build.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kSanitizerBuild = true;
#else
constexpr bool kSanitizerBuild = false;
#endif

/// The accuracy tests (lane F1 against the truth, aligned fractions, pose errors) assert statistics that
/// mean something only over enough frames; the Release build (tools/test.sh, CI's first stage) runs them on
/// all of them and asserts every floor. Under a sanitizer the same tests run the same code on a few frames,
/// `fullOr(full, few)`, so that CI's asan stage checks every path for memory errors and undefined behaviour
/// within its time, and assert only what holds on any number of frames (it ran, what it produced is
/// well-formed, equalities); `kAssertStatistics` guards the floors.
constexpr int fullOr(int full, int few) { return kSanitizerBuild ? few : full; }
constexpr bool kAssertStatistics = !kSanitizerBuild;

/// The message of the exception f throws, empty when it throws none.
std::string errorOf(const std::function<void()>& f);

/// Absolute path of a file or folder under ../shared/data; fails the current test, naming the path, when
/// absent.
std::string dataPath(const std::string& relative);
/// Path of a project config file: configPath("paper") is config/paper.yaml of the source tree.
std::string configPath(const std::string& name);
/// The project's config/NAME.yaml as the program reads it (tests load the real file, never a copy of it).
SafeDriveConfig projectConfig(const std::string& name);
/// A fresh empty folder under the system temp dir, unique to this process and call.
std::filesystem::path tempDir(const std::string& tag);

struct RunResult {
  int exit_code = -1;
  std::string output;  ///< stdout and stderr together
};
/// Runs the built safedrive binary with the given argument string (shell-quoted by the caller).
RunResult runSafedrive(const std::string& args);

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

Drive makeWornDrive(const std::string& tag, int frames);
/// The same at `fps` live frames/s (the vehicle as fast, the frames further apart), the database covering
/// the longer stretch.
Drive makeWornDrive(const std::string& tag, int frames, double fps);

/// A drive of config/scenarios/SCENARIO.yaml at its own size, for the alignment tests, rendered into
/// tempDir(tag): `frames` live frames (no video), no panoramas, the database drive from 0 m to `full_end_m`;
/// under a sanitizer from 10 m to `few_end_m` only, around the few live frames aligned there (the live drive
/// starts at 20 m). Returns the folder.
fs::path synthAlignDrive(const std::string& tag, const std::string& scenario, int frames, std::uint64_t seed,
                         int full_end_m, int few_end_m);

/// What this machine takes for the small worn drive's stages with this build (Release, or under a
/// sanitizer) and at its present load: medians of a lossless replay of 16 frames, measured once per process.
struct MachinePace {
  double scenario_fps = 0;       ///< the worn scenario's own live frame rate
  double frame_path_ms = 0;      ///< analysis + render of one frame
  double relocalization_ms = 0;  ///< score + ECC of one frame (the default search)
  /// The live frame rate at which the real-time tests' premises hold on this machine: the scenario's own
  /// when a frame interval is at least 3 frame paths and a third of a relocalization, slower when not (a
  /// sanitizer build, a loaded machine). The tests then check what they name, not how fast the machine is.
  double realtimeFps() const;
};
const MachinePace& machinePace();

std::string shellJoin(const std::vector<std::string>& args);

/// Every line of a JSONL file, parsed; fails the test naming the line that does not parse.

std::vector<json> readJsonl(const fs::path& path);

json readJson(const fs::path& path);

/// A frames.jsonl line without its timings: wall-clock durations and frame ages differ from run to run.

json withoutTimings(json j);

/// Lines with "status": "processed", in frame order.

std::vector<json> processedByFrame(const std::vector<json>& lines);

struct RunF1 {
  double at3 = 0, at5 = 0;
  int frames = 0;
};

/// Mean lane-pixel F1 of a run's processed frames against the truth (a frame without a mask scores 0), as

/// `safedrive eval` reports it.

RunF1 meanLaneF1(const sim::TruthSet& truth, const fs::path& run, const std::vector<json>& lines);

/// The overlay never blinks: once a frame has been drawn with an alignment, every later processed frame is

/// "relocalized" or "propagated" (tracking on: "tracked" or "predicted") unless the tracked motion was lost
/// (or, tracking on, the alignment's confidence decayed away), and every "none" says why. Frames

/// without a pose say why too. Returns the number of processed frames drawn with an alignment.

int checkOverlayContinuity(const std::vector<json>& lines);

/// `safedrive` as a child process (stdout and stderr into a log file), for tests that signal it.
class Child {
 public:
  Child(const std::vector<std::string>& args, const fs::path& log);
  ~Child();
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  /// Blocks until `file` holds at least n complete lines, woken by inotify on its folder (no fixed sleeps).
  /// Returns false if the child exits first or nothing arrives for `quiet_s` seconds.
  bool waitForLines(const fs::path& file, int n, double quiet_s);
  void signal(int sig);
  /// Waits for the child; its exit code (-1 when killed by a signal).
  int wait();
  std::string output() const;
  static int countLines(const fs::path& file);

 private:
  bool exited();

  fs::path log_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  int code_ = -1;
};

}  // namespace sd::test
