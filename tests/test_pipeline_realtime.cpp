// The real-time pipeline (`safedrive replay --realtime`, issue 4): frames paced by their time stamps as a
// camera delivers them, latest frame wins. With the frame path made slower than the frames arrive
// (pipeline.inject_analyze_delay_ms), frames older than pipeline.max_age_ms are dropped and none reaches the
// sink; under a slow scorer (pipeline.inject_score_delay_ms, off the frame path) drops are counted and no
// costly stage starts on a stale frame; alignments finished on earlier frames are carried forward without
// blinking; SIGINT ends a real-time run cleanly. Issue 8: a frame's latency starts when it was taken (slow
// reads count); a slow render never draws an alignment from a later frame; relocalization holds one thread.
// The drives run at machinePace().realtimeFps(): the scenario's 15 frames/s, or slower where this build on
// this machine could not keep up with it (sanitizers, load), so that the premises (frames drawn, alignments
// landing within the drive) hold and the checks test the pipeline, not the machine's speed.
// Concurrent: runs under ThreadSanitizer too (label "tsan"; the replays are children of this process).
#include <doctest/doctest.h>

#include <algorithm>
#include <map>
#include <set>
#include <thread>

#include "pipeline/config_loader.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

// The limits the replays run with: config/default.yaml, as `replayArgs` passes it.
PipelineOptions projectPipelineOptions() { return projectConfig("default").pipeline; }

std::uint64_t dropsOf(const json& summary, const std::string& reason) {
  return summary["drops"].value(reason, std::uint64_t{0});
}

std::uint64_t dropsStartingWith(const json& summary, const std::string& prefix) {
  std::uint64_t n = 0;
  for (const auto& [k, v] : summary["drops"].items())
    if (k.rfind(prefix, 0) == 0) n += v.get<std::uint64_t>();
  return n;
}

// Every line of a real-time frames.jsonl: one per frame read, processed or dropped with the reason.
void checkOneLinePerFrame(const std::vector<json>& lines, const json& summary) {
  std::set<int> frames;
  std::map<std::string, std::uint64_t> dropped;
  std::int64_t processed = 0;
  for (const auto& l : lines) {
    frames.insert(l["frame"].get<int>());
    if (l["status"] == "processed") {
      ++processed;
    } else {
      CHECK(l["status"] == "dropped");
      ++dropped[l["drop_reason"].get<std::string>()];
    }
  }
  const auto frames_in = summary["frames_in"].get<std::int64_t>();
  CHECK(static_cast<std::int64_t>(lines.size()) == frames_in);
  CHECK(static_cast<std::int64_t>(frames.size()) == frames_in);
  CHECK((frames.empty() || (*frames.begin() == 0 && *frames.rbegin() == frames_in - 1)));
  CHECK(processed == summary["frames_out"].get<std::int64_t>());
  for (const auto& [reason, n] : dropped) {
    CAPTURE(reason);
    CHECK(n == dropsOf(summary, reason));
  }
}

}  // namespace

TEST_CASE(
    "realtime: with the frame path made slower than the frames arrive, frames older than max_age are dropped "
    "and none reaches the sink") {
  // Analysis (on the frame path, serial) made 6x slower than the frame interval on purpose, inside the stage:
  // frames queue behind it (up to max_in_flight), so without the age check before rendering the frames at the
  // back of the queue would reach the sink older than max_age. The test counts them, from what the sink
  // wrote: a frame's age when it reached the render stage is its end-to-end latency less its render time.
  const Drive d = makeWornDrive("rt-stale", 45, machinePace().realtimeFps());
  const double interval_ms = d.frameIntervalMs();
  // Analysis 6 frame intervals long, and a max_age of 2.6 delays: a frame admitted as a slot frees waits
  // behind two others and is about 3 delays old at render, so it is stale; the first frame, which finds the
  // path empty, has 1.6 delays (9.6 intervals) left for its decode, its real analysis and the process's
  // warm-up (measured up to 1.15 s under ThreadSanitizer on a loaded machine, where 3 intervals and 2.5
  // delays left none of 45 frames drawn).
  const double delay_ms = 6 * interval_ms;
  const double max_age_ms = 2.6 * delay_ms;
  const fs::path out = d.dir.parent_path() / "run";
  const RunResult r = runSafedrive(shellJoin(d.replayArgs(
      out, {"--realtime", "--set", "pipeline.inject_analyze_delay_ms=" + std::to_string(delay_ms), "--set",
            "pipeline.max_age_ms=" + std::to_string(max_age_ms), "--set", "pipeline.max_in_flight=3"})));
  {
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const json s = readJson(out / "summary.json");
  CHECK(s["end_reason"] == "end of stream");
  CHECK(s["frames_in"] == d.frames);
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  checkOneLinePerFrame(lines, s);
  const std::vector<json> done = processedByFrame(lines);
  int too_old = 0;
  double oldest = 0;
  for (const auto& l : done) {
    const auto& lat = l["latency_ms"];
    const double age_at_render = lat["end_to_end"].get<double>() - lat["render"].get<double>();
    oldest = std::max(oldest, age_at_render);
    too_old += age_at_render > max_age_ms;
  }
  MESSAGE("analysis delay " << delay_ms << " ms, frame interval " << interval_ms << " ms, max_age "
                            << max_age_ms << " ms: " << done.size() << "/" << d.frames
                            << " frames drawn, oldest at render " << oldest << " ms; drops "
                            << s["drops"].dump());
  CHECK(too_old == 0);
  // The premise: the slow stage did make frames stale, and some frames were still fresh enough to draw.
  CHECK(dropsOf(s, "stale_at_render") >= 1);
  CHECK(done.size() >= 1);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "realtime: with scoring 3x slower than the frame interval, the relocalizer skips frames while busy, no "
    "costly stage starts on a stale frame, and every drop is counted") {
  const Drive d = makeWornDrive("rt-overload", 60, machinePace().realtimeFps());
  const PipelineOptions po = projectPipelineOptions();
  const double interval_ms = d.frameIntervalMs();
  const double delay_ms = 3 * interval_ms;
  const fs::path out = d.dir.parent_path() / "run";
  const RunResult r = runSafedrive(shellJoin(d.replayArgs(
      out, {"--realtime", "--set", "pipeline.inject_score_delay_ms=" + std::to_string(delay_ms)})));
  {
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const json s = readJson(out / "summary.json");
  CHECK(s["mode"] == "realtime");
  CHECK(s["end_reason"] == "end of stream");
  CHECK(s["frames_in"] == d.frames);
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  checkOneLinePerFrame(lines, s);
  const std::vector<json> done = processedByFrame(lines);
  REQUIRE(done.size() >= static_cast<std::size_t>(d.frames) / 2);
  MESSAGE("overload (score delay " << delay_ms << " ms, frame interval " << interval_ms << " ms): "
                                   << done.size() << "/" << d.frames << " frames drawn, end-to-end p99 "
                                   << s["stages"]["end_to_end"]["p99_ms"].get<double>() << " ms; drops "
                                   << s["drops"].dump());

  // Drops: every frame with a pose that went through analysis was offered to the relocalizer, which took
  // it, found it stale, or was busy. A scoring run takes at least the injected delay, so the scorer started
  // at most once per delay of the run's wall time and refused frames meanwhile.
  const auto admitted = s["frames_in"].get<std::uint64_t>() - dropsOf(s, "gate_full");
  const std::uint64_t offered = admitted - dropsStartingWith(s, "no_pose_");
  const std::uint64_t scored = s["stages"].contains("start_age_score")
                                   ? s["stages"]["start_age_score"]["count"].get<std::uint64_t>()
                                   : 0;
  CHECK(scored >= 1);
  CHECK(scored + dropsOf(s, "stale_at_score") + dropsOf(s, "scorer_busy") == offered);
  CHECK(static_cast<double>(scored) <= s["wall_s"].get<double>() * 1000.0 / delay_ms + 1);
  CHECK(dropsOf(s, "scorer_busy") >= scored);

  // No costly stage started on a frame older than max_age: the start ages of every stage that ran (summary)
  // and of each frame and of the alignment it draws (frames.jsonl).
  for (const char* stage : {"start_age_score", "start_age_ecc", "start_age_render"}) {
    CAPTURE(stage);
    if (s["stages"].contains(stage)) CHECK(s["stages"][stage]["max_ms"].get<double>() <= po.max_age_ms);
  }
  CHECK(s["stages"]["start_age_render"]["count"] == s["frames_out"]);
  for (const auto& l : done) {
    CAPTURE(l["frame"].get<int>());
    REQUIRE(l.contains("age_at_start_ms"));
    CHECK(l["age_at_start_ms"]["render"].get<double>() <= po.max_age_ms);
    if (l.contains("aligned_age_at_start_ms"))
      for (const auto& [stage, age] : l["aligned_age_at_start_ms"].items())
        CHECK(age.get<double>() <= po.max_age_ms);
  }
  checkOverlayContinuity(lines);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "realtime: alignments finished beside the frame path are drawn on the frames after, carried by the "
    "tracked motion, and the overlay never blinks") {
  const Drive d = makeWornDrive("rt-carry", 90, machinePace().realtimeFps());
  // The grid search alone (no heading/pitch bisection) and a generous age limit, so that alignments land
  // within this short drive even under ThreadSanitizer (there a relocalization takes about 3 s); the
  // overload case above holds the default age limit.
  const double max_age_ms = 5000;
  const fs::path out = d.dir.parent_path() / "run";
  const RunResult r =
      runSafedrive(shellJoin(d.replayArgs(out, {"--realtime", "--set", "search.angle_search=none", "--set",
                                                "pipeline.max_age_ms=" + std::to_string(max_age_ms)})));
  {
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const json s = readJson(out / "summary.json");
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  checkOneLinePerFrame(lines, s);
  const int drawn = checkOverlayContinuity(lines);
  int carried = 0, first_drawn = -1;
  std::set<int> alignments;
  for (const auto& l : processedByFrame(lines)) {
    if (l["source"] == "none") continue;
    if (first_drawn < 0) first_drawn = l["frame"].get<int>();
    alignments.insert(l["aligned_on_frame"].get<int>());
    carried += l["aligned_on_frame"].get<int>() < l["frame"].get<int>();
    REQUIRE(l.contains("aligned_age_at_start_ms"));
    for (const auto& [stage, age] : l["aligned_age_at_start_ms"].items()) {
      CAPTURE(stage);
      CHECK(age.get<double>() <= max_age_ms);
    }
  }
  MESSAGE("real time, grid search: " << drawn << " of " << s["frames_out"].get<int>()
                                     << " frames drawn, from frame " << first_drawn << ", with "
                                     << alignments.size() << " alignments; drops " << s["drops"].dump());
  CHECK(drawn >= 1);
  CHECK(carried >= 1);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE("realtime: SIGINT ends a real-time run cleanly, with its outputs flushed and the summary printed") {
  const Drive d = makeWornDrive("rt-sigint", 60, machinePace().realtimeFps());
  const fs::path out = d.dir.parent_path() / "run";
  Child child(d.replayArgs(out, {"--realtime"}), d.dir.parent_path() / "replay.log");
  const bool started = child.waitForLines(out / "frames.jsonl", 5, 300);
  INFO(child.output());
  REQUIRE(started);
  child.signal(SIGINT);
  const int code = child.wait();
  const std::string log = child.output();
  INFO(log);
  CHECK(code == 0);
  CHECK(log.find("frames in ") != std::string::npos);
  CHECK(log.find("stopped") != std::string::npos);
  const json s = readJson(out / "summary.json");
  CHECK(s["end_reason"] == "stopped");
  CHECK(s["frames_in"].get<int>() < d.frames);  // stopped early, not at the end of the file
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  CHECK(lines.size() >= 5);
  checkOneLinePerFrame(lines, s);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "realtime: a frame's age starts when it was taken, so decoding and the reader's lag are inside its "
    "latency (lossless: from the start of its read)") {
  // Each read made slower than the frame interval (pipeline.inject_read_delay_ms, as a slow decoder): the
  // reader falls further behind the drive's clock with every frame. Frame k, taken at t0 + (t_k - t_0),
  // cannot be read before t0 + (k + 1) * delay (t0: when the first read began), so its end-to-end latency is
  // at least (k + 1) * delay - (t_k - t_0), and in lossless replay at least one delay.
  const Drive d = makeWornDrive("rt-origin", 15, machinePace().realtimeFps());
  const double delay_ms = 1.5 * d.frameIntervalMs();
  for (const bool realtime : {true, false}) {
    CAPTURE(realtime);
    const fs::path out = d.dir.parent_path() / (realtime ? "realtime" : "lossless");
    std::vector<std::string> extra = {"--set", "pipeline.inject_read_delay_ms=" + std::to_string(delay_ms),
                                      "--set", "pipeline.max_age_ms=60000",
                                      "--set", "search.angle_search=none"};
    if (realtime) extra.emplace_back("--realtime");
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(out, extra)));
    {
      INFO(r.output);
      REQUIRE(r.exit_code == 0);
    }
    const std::vector<json> lines = readJsonl(out / "frames.jsonl");
    const std::vector<json> done = processedByFrame(lines);
    REQUIRE(!done.empty());
    const double t0_s = lines.front()["t_s"].get<double>();
    double worst_margin = 1e9;
    for (const auto& l : done) {
      const int k = l["frame"].get<int>();
      CAPTURE(k);
      const double e2e = l["latency_ms"]["end_to_end"].get<double>();
      const double floor_ms =
          realtime ? (k + 1) * delay_ms - 1000.0 * (l["t_s"].get<double>() - t0_s) : delay_ms;
      worst_margin = std::min(worst_margin, e2e - floor_ms);
      CHECK(e2e >= floor_ms);
      if (realtime) CHECK(l["age_at_start_ms"]["render"].get<double>() >= floor_ms);
    }
    const std::string mode = realtime ? "real time" : "lossless";
    MESSAGE(mode << ", read delay " << delay_ms << " ms: " << done.size()
                 << " frames drawn, end-to-end minus its floor >= " << worst_margin << " ms");
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "realtime: with a slow render, analysis and relocalization run ahead, and no frame is drawn with an "
    "alignment measured on a later frame") {
  // Rendering made 3x slower than the frame interval on purpose: up to max_in_flight analysed frames wait
  // for it, and the relocalizer finishes alignments on frames that have not been rendered yet. Those are in
  // the later frame's pixels: drawn on an earlier one they would be off by the motion in between.
  const Drive d = makeWornDrive("rt-ahead", 30, machinePace().realtimeFps());
  const double delay_ms = 3 * d.frameIntervalMs();
  const fs::path out = d.dir.parent_path() / "run";
  const RunResult r = runSafedrive(shellJoin(
      d.replayArgs(out, {"--realtime", "--set", "pipeline.inject_render_delay_ms=" + std::to_string(delay_ms),
                         "--set", "pipeline.max_age_ms=60000", "--set", "pipeline.max_in_flight=3", "--set",
                         "search.angle_search=none"})));
  {
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const json s = readJson(out / "summary.json");
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  checkOneLinePerFrame(lines, s);
  int drawn = 0, ahead = 0, carried = 0;
  for (const auto& l : processedByFrame(lines)) {
    if (l["source"] == "none") continue;
    ++drawn;
    const int frame = l["frame"].get<int>(), on = l["aligned_on_frame"].get<int>();
    CAPTURE(frame);
    CAPTURE(on);
    ahead += on > frame;
    carried += on < frame;
    CHECK(on <= frame);
    CHECK((l["source"] == "relocalized") == (on == frame));
  }
  MESSAGE("render delay " << delay_ms << " ms: " << drawn << " of " << s["frames_out"].get<int>()
                          << " frames drawn with an alignment, " << carried
                          << " carried from earlier frames, " << ahead << " from later frames; drops "
                          << s["drops"].dump());
  CHECK(ahead == 0);
  CHECK(drawn >= 1);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "realtime: relocalization holds one thread, as the graph promises: the scorer's nested parallel_for runs "
    "in a one-thread arena of its own") {
  // Scoring and ECC share one serial node so that the frame path always has a thread of its own; the
  // candidate search's parallel_for inside it used to spread over every thread of the graph's arena all
  // the same (2 on this machine). summary.json's relocalization_threads is the concurrency of the arena the
  // relocalizer's view look-ups ran in (the search makes them from inside its parallel_for).
  const Drive d = makeWornDrive("rt-arena", 40, machinePace().realtimeFps());
  const fs::path out = d.dir.parent_path() / "run";
  const RunResult r = runSafedrive(shellJoin(d.replayArgs(
      out, {"--realtime", "--set", "search.angle_search=none", "--set", "pipeline.max_age_ms=5000"})));
  {
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const json s = readJson(out / "summary.json");
  MESSAGE("real time: relocalization ran with " << s["relocalization_threads"].get<int>() << " thread(s), "
                                                << std::thread::hardware_concurrency()
                                                << " hardware threads");
  REQUIRE(s["stages"].contains("score"));  // the premise: relocalization ran
  CHECK(s["relocalization_threads"] == 1);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}
