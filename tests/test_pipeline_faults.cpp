// Fault injection (issue 8): a stage that throws on one frame (pipeline.inject_fault_stage/_frame) ends the
// run with that error, naming the frame and the stage, promptly and with no deadlock: lossless (where a lost
// credit used to stall the capture thread for good), real time (where the exception used to end in
// std::terminate) and sequential. Every frame read has its line in frames.jsonl: processed, dropped (with
// the reason) or failed (with the stage and the error). Each run is watched by a watchdog: a run that does
// not end within its limit is killed and fails the test.
// The real-time drive runs at machinePace().realtimeFps() (test_support.h), so that a relocalization reaches
// the faulty frame before the drive ends on a slow build or a loaded machine too.
// Concurrent: runs under ThreadSanitizer too (label "tsan"; the replays are children of this process).
#include <doctest/doctest.h>

#include <chrono>
#include <future>
#include <regex>
#include <set>

#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

struct Outcome {
  bool finished = false;  ///< false: the watchdog killed it
  int code = -1;
  double wall_s = 0;
  std::string log;
};

// Runs safedrive as a child; kills it when it has not ended after `limit_s` (a deadlock).
Outcome runWatched(const std::vector<std::string>& args, const fs::path& log, double limit_s) {
  Child child(args, log);
  const auto t0 = std::chrono::steady_clock::now();
  auto done = std::async(std::launch::async, [&child] { return child.wait(); });
  Outcome o;
  o.finished = done.wait_for(std::chrono::duration<double>(limit_s)) == std::future_status::ready;
  if (!o.finished) child.signal(SIGKILL);
  o.code = done.get();
  o.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  o.log = child.output();
  return o;
}

// A run that ended with the injected fault of `stage`: exit code 1, the error on stderr and in summary.json
// naming the frame (>= first) and the stage; every frame read accounted for. Returns the failed frame.
int checkFailedRun(const Outcome& o, const fs::path& out, const std::string& stage, int first, int frames) {
  INFO(o.log);
  REQUIRE(o.finished);  // no deadlock
  CHECK(o.code == 1);
  const json s = readJson(out / "summary.json");
  const std::string reason = s["end_reason"].get<std::string>();
  CAPTURE(reason);
  std::smatch m;
  const std::regex want("frame ([0-9]+): " + stage + " failed: injected fault");
  REQUIRE(std::regex_search(reason, m, want));
  const int failed = std::stoi(m[1].str());
  CHECK(failed >= first);
  CHECK(o.log.find(m[0].str()) != std::string::npos);  // the error on the console too
  // Ended early, not at the end of the drive.
  const auto frames_in = s["frames_in"].get<int>();
  CHECK(frames_in < frames);
  // One line per frame read: processed, dropped with its reason, or the failed frame's own.
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  std::set<int> seen;
  int failed_lines = 0;
  for (const auto& l : lines) {
    const int f = l["frame"].get<int>();
    CAPTURE(f);
    CHECK(seen.insert(f).second);
    const std::string status = l["status"].get<std::string>();
    if (status == "failed") {
      ++failed_lines;
      CHECK(f == failed);
      CHECK(l["failed_stage"] == stage);
      CHECK(l["error"].get<std::string>().find("injected fault") != std::string::npos);
    } else if (status == "dropped") {
      CHECK(l.contains("drop_reason"));
    } else {
      CHECK(status == "processed");
      // Score and ECC run beside the real-time frame path: the frame may have been drawn before its
      // relocalization failed.
      if (stage != "score" && stage != "ecc") CHECK(f != failed);
    }
  }
  CHECK(static_cast<int>(lines.size()) == frames_in);
  CHECK((seen.empty() || (*seen.begin() == 0 && *seen.rbegin() == frames_in - 1)));
  CHECK(s["frames_failed"].get<int>() == failed_lines);
  if (stage == "capture") {
    CHECK(failed_lines == 0);  // the frame the source threw on was never read
    CHECK(frames_in == failed);
  } else if (stage != "score" && stage != "ecc") {
    CHECK(failed_lines == 1);  // on the frame path: the frame's own line says why
  }
  return failed;
}

std::vector<std::string> faultArgs(const std::string& stage, int frame) {
  return {"--set", "pipeline.inject_fault_stage=" + stage, "--set",
          "pipeline.inject_fault_frame=" + std::to_string(frame)};
}

// Real time: the scorer may be busy or the frame stale from frame 4 on, and a process's first relocalization
// pays its cold costs (under ThreadSanitizer in CI 3.5 s against a 0.3 s median: with 24 frames at the
// machine's pace the drive ended before a second one reached any frame), so the drive outlasts it.
constexpr int kFrames = 40;
constexpr int kLosslessFrames = 16;  // lossless and sequential: frame 4 is reached exactly
constexpr int kFaultFrame = 4;
constexpr double kLimitS = 20;  // a run of this drive takes a few seconds; a deadlock never ends

}  // namespace

TEST_CASE(
    "faults: a stage that throws on one frame ends a lossless run with that error (frame and stage), "
    "promptly and with every frame accounted for") {
  const Drive d = makeWornDrive("fault-lossless", kLosslessFrames);
  for (const std::string stage : {"capture", "pose", "analyze", "score", "ecc", "render"}) {
    CAPTURE(stage);
    const fs::path out = d.dir.parent_path() / ("lossless-" + stage);
    const Outcome o = runWatched(d.replayArgs(out, faultArgs(stage, kFaultFrame)),
                                 d.dir.parent_path() / (stage + ".log"), kLimitS);
    MESSAGE("lossless, " << stage << " throws on frame " << kFaultFrame << ": ended after " << o.wall_s
                         << " s, exit code " << o.code);
    const int failed = checkFailedRun(o, out, stage, kFaultFrame, kLosslessFrames);
    CHECK(failed == kFaultFrame);  // lossless: every frame reaches every stage, in order
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "faults: a stage that throws on one frame ends a real-time run with that error, with no std::terminate") {
  const Drive d = makeWornDrive("fault-realtime", kFrames, machinePace().realtimeFps());
  // Score and ECC run beside the frame path: the first frame at or after kFaultFrame they take throws.
  for (const std::string stage : {"capture", "analyze", "score", "ecc", "render"}) {
    CAPTURE(stage);
    const fs::path out = d.dir.parent_path() / ("realtime-" + stage);
    std::vector<std::string> extra = faultArgs(stage, kFaultFrame);
    extra.emplace_back("--realtime");
    // The grid search alone and a generous age limit, so that a relocalization reaches ECC even under
    // ThreadSanitizer.
    for (const char* s : {"search.angle_search=none", "pipeline.max_age_ms=5000"}) {
      extra.emplace_back("--set");
      extra.emplace_back(s);
    }
    const Outcome o = runWatched(d.replayArgs(out, extra), d.dir.parent_path() / (stage + ".log"), kLimitS);
    MESSAGE("real time, " << stage << " throws from frame " << kFaultFrame << ": ended after " << o.wall_s
                          << " s, exit code " << o.code);
    checkFailedRun(o, out, stage, kFaultFrame, kFrames);
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE("faults: a stage that throws ends a sequential run with that error, naming the frame and stage") {
  const Drive d = makeWornDrive("fault-sequential", kLosslessFrames);
  for (const std::string stage : {"analyze", "ecc"}) {
    CAPTURE(stage);
    const fs::path out = d.dir.parent_path() / ("sequential-" + stage);
    std::vector<std::string> extra = faultArgs(stage, kFaultFrame);
    extra.emplace_back("--sequential");
    const Outcome o = runWatched(d.replayArgs(out, extra), d.dir.parent_path() / (stage + ".log"), kLimitS);
    CHECK(checkFailedRun(o, out, stage, kFaultFrame, kLosslessFrames) == kFaultFrame);
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}
