// The lossless pipeline end to end (issue 4): `safedrive replay` on a worn-paint synthetic drive made at test
// time, scored against the drive's truth; the same output on every run and from both drivers (the
// sequential runner and the oneTBB flow graph); end of file and SIGINT end a run cleanly.
// Concurrent: runs under ThreadSanitizer too (label "tsan"; the replays are children of this process).
#include <doctest/doctest.h>

#include <opencv2/videoio.hpp>

#include "pipeline/replay_pacer.h"
#include "test_support.h"

using namespace sd;
using namespace sd::test;

namespace {

// Measured on this drive (40 frames, seed 1) with config/default.yaml at commit time: F1 0.162 at 3 px and
// 0.254 at 5 px (the live-only baseline detector scores 0.000: the paint is worn off). The floors sit just
// below, so that a change that loses lanes fails here.
constexpr double kF1Floor3px = 0.15;
constexpr double kF1Floor5px = 0.24;

int countPoseless(const std::vector<json>& lines) {
  int n = 0;
  for (const auto& l : lines) n += l["pose"].is_null();
  return n;
}

// Frames of a run's overlay video (read back: the file was finalised).
int videoFrames(const fs::path& file) {
  cv::VideoCapture cap(file.string(), cv::CAP_FFMPEG);
  if (!cap.isOpened()) return -1;
  int n = 0;
  for (cv::Mat f; cap.read(f);) ++n;
  return n;
}

// A video's frame rate as its container gives it (ffmpeg's reader; what a player uses).
double videoFps(const fs::path& file) {
  cv::VideoCapture cap(file.string(), cv::CAP_FFMPEG);
  return cap.isOpened() ? cap.get(cv::CAP_PROP_FPS) : -1;
}

}  // namespace

TEST_CASE(
    "pipeline: a lossless replay of a worn drive draws lanes above the measured F1 floor, ends cleanly at "
    "end "
    "of file, and a second run writes the same frames.jsonl apart from timings") {
  const Drive d = makeWornDrive("pipe-lossless", 40);
  const sim::TruthSet truth = sim::TruthSet::load(d.dir.string());
  std::vector<std::vector<json>> runs;
  for (int k = 0; k < 2; ++k) {
    CAPTURE(k);
    const fs::path out = d.dir.parent_path() / ("run" + std::to_string(k));
    // The horizon of paper.yaml (0.5 s) so that the drive's last frames have no pose (the default's 5 s
    // bridges them): the path under test below.
    const RunResult r =
        runSafedrive(shellJoin(d.replayArgs(out, {"--set", "pose.extrapolation_horizon_s=0.5"})));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    // End of file: the summary is printed and written, every frame has its line, the video is finalised.
    CHECK(r.output.find("frames in 40, out 40") != std::string::npos);
    CHECK(r.output.find("end of stream") != std::string::npos);
    const json s = readJson(out / "summary.json");
    CHECK(s["end_reason"] == "end of stream");
    CHECK(s["mode"] == "lossless");
    CHECK(s["frames_in"] == 40);
    CHECK(s["frames_out"] == 40);
    std::vector<json> lines = readJsonl(out / "frames.jsonl");
    REQUIRE(lines.size() == 40);
    for (std::size_t i = 0; i < lines.size(); ++i) {
      CHECK(lines[i]["frame"] == i);  // lossless: rendered and written in frame order
      CHECK(lines[i]["status"] == "processed");
      CHECK(lines[i]["latency_ms"]["end_to_end"].get<double>() > 0);
    }
    CHECK(videoFrames(out / "overlay.mp4") == 40);
    // ... at the drive's rate, so that it plays in real time (it was written at 25 fps whatever the source).
    const double drive_fps = videoFps(d.dir / "live" / "video.mp4");
    REQUIRE(drive_fps > 0);
    CHECK(drive_fps != doctest::Approx(25.0));  // else this check could not fail
    CHECK(videoFps(out / "overlay.mp4") == doctest::Approx(drive_fps).epsilon(0.01));
    // The drive ends 0.6 s after its last GPS fix (interpolator horizon 0.5 s): those frames have no pose,
    // say why, are counted as drops, and keep the overlay by the tracked motion.
    const int poseless = countPoseless(lines);
    CHECK(poseless >= 1);
    CHECK(s["drops"].value("no_pose_beyond_horizon", 0) == poseless);
    const int drawn = checkOverlayContinuity(lines);
    CHECK(drawn == 40);  // every frame is relocalized (relocalize_every = 1) or, without a pose, propagated
    runs.push_back(std::move(lines));
  }
  const RunF1 f1 = meanLaneF1(truth, d.dir.parent_path() / "run0", runs[0]);
  MESSAGE("worn drive, 40 frames 320x240, lossless: lane F1 " << f1.at3 << " at 3 px, " << f1.at5
                                                              << " at 5 px");
  CHECK(f1.frames == 40);
  CHECK(f1.at3 >= kF1Floor3px);
  CHECK(f1.at5 >= kF1Floor5px);
  for (std::size_t i = 0; i < runs[0].size(); ++i) {
    CAPTURE(i);
    CHECK(withoutTimings(runs[0][i]) == withoutTimings(runs[1][i]));
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "pipeline: the sequential runner and the lossless flow graph write the same frames.jsonl apart from "
    "timings") {
  const Drive d = makeWornDrive("pipe-drivers", 40);
  // Relocalizing every third frame and propagating in between: the graph relocalizes two frames at once and
  // lets the frames in between overtake them, so the render order and the motion carried between
  // alignments must be put back exactly as the sequential runner has them.
  const std::vector<std::string> every3 = {"--set", "pipeline.relocalize_every=3"};
  std::vector<std::vector<json>> runs;
  for (const bool sequential : {true, false}) {
    CAPTURE(sequential);
    const fs::path out = d.dir.parent_path() / (sequential ? "sequential" : "graph");
    std::vector<std::string> extra = every3;
    if (sequential) extra.emplace_back("--sequential");
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(out, extra)));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    const json s = readJson(out / "summary.json");
    CHECK(s["mode"] == (sequential ? "sequential" : "lossless"));
    CHECK(s["end_reason"] == "end of stream");
    std::vector<json> lines = readJsonl(out / "frames.jsonl");
    REQUIRE(lines.size() == 40);
    CHECK(checkOverlayContinuity(lines) == 40);
    int relocalized = 0, propagated = 0;
    for (const auto& l : lines) {
      relocalized += l["source"] == "relocalized";
      propagated += l["source"] == "propagated";
      if (l["source"] == "relocalized") CHECK(l["frame"].get<int>() % 3 == 0);
    }
    // Frames 0, 3, ..., 36 are relocalized (measured: all 13; frame 39 has no pose), the others propagated.
    CHECK(relocalized >= 10);
    CHECK(relocalized + propagated == 40);
    CHECK(s["relocalized"] == relocalized);
    CHECK(s["propagated"] == propagated);
    runs.push_back(std::move(lines));
  }
  for (std::size_t i = 0; i < runs[0].size(); ++i) {
    CAPTURE(i);
    CHECK(withoutTimings(runs[0][i]) == withoutTimings(runs[1][i]));
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE("pipeline: SIGINT ends a lossless run cleanly, with its outputs flushed and the summary printed") {
  const Drive d = makeWornDrive("pipe-sigint", 40);
  for (const bool sequential : {false, true}) {
    CAPTURE(sequential);
    const fs::path out = d.dir.parent_path() / (sequential ? "sequential" : "graph");
    std::vector<std::string> extra;
    if (sequential) extra.emplace_back("--sequential");
    Child child(d.replayArgs(out, extra), d.dir.parent_path() / (sequential ? "seq.log" : "graph.log"));
    // Interrupt once a few frames are out (waiting on frames.jsonl itself, never on the clock).
    const bool started = child.waitForLines(out / "frames.jsonl", 3, 300);
    INFO(child.output());
    REQUIRE(started);
    child.signal(SIGINT);
    const int code = child.wait();
    const std::string log = child.output();
    INFO(log);
    CHECK(code == 0);
    CHECK(log.find("frames in ") != std::string::npos);  // the end-of-run summary
    CHECK(log.find("stopped") != std::string::npos);
    const json s = readJson(out / "summary.json");
    CHECK(s["end_reason"] == "stopped");
    const std::vector<json> lines = readJsonl(out / "frames.jsonl");
    const auto out_n = s["frames_out"].get<std::size_t>();
    CHECK(lines.size() == out_n);
    CHECK(out_n >= 3);
    CHECK(out_n < 40);                         // stopped early, not at the end of the file
    CHECK(s["frames_in"] == s["frames_out"]);  // lossless: every frame read was finished
    for (std::size_t i = 0; i < lines.size(); ++i) CHECK(lines[i]["frame"] == i);
    CHECK(videoFrames(out / "overlay.mp4") == static_cast<int>(out_n));
  }
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "pipeline: with tracking on, the frames between relocalizations are measured by tracking, both drivers "
    "write the same frames.jsonl, and the lanes are not worse than those carried by motion alone") {
  const Drive d = makeWornDrive("pipe-track", 40);
  const sim::TruthSet truth = sim::TruthSet::load(d.dir.string());
  const std::vector<std::string> every3 = {"--set", "pipeline.relocalize_every=3"};
  // Carried by motion alone (tracking off), the reference.
  const fs::path plain = d.dir.parent_path() / "plain";
  {
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(plain, every3)));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
  }
  const std::vector<json> plain_lines = readJsonl(plain / "frames.jsonl");
  const RunF1 f1_plain = meanLaneF1(truth, plain, plain_lines);
  std::vector<std::vector<json>> runs;
  for (const bool sequential : {true, false}) {
    CAPTURE(sequential);
    const fs::path out = d.dir.parent_path() / (sequential ? "sequential" : "graph");
    std::vector<std::string> extra = every3;
    extra.insert(extra.end(), {"--set", "track.enabled=true"});
    if (sequential) extra.emplace_back("--sequential");
    const RunResult r = runSafedrive(shellJoin(d.replayArgs(out, extra)));
    INFO(r.output);
    REQUIRE(r.exit_code == 0);
    const json s = readJson(out / "summary.json");
    std::vector<json> lines = readJsonl(out / "frames.jsonl");
    REQUIRE(lines.size() == 40);
    checkOverlayContinuity(lines);
    int relocalized = 0, tracked = 0, predicted = 0, none = 0;
    for (const auto& l : lines) {
      const std::string src = l["source"];
      relocalized += src == "relocalized";
      tracked += src == "tracked";
      predicted += src == "predicted";
      none += src == "none";
      CHECK(src != "propagated");  // tracking on: measured by tracking, or predicted
      const double c = l["confidence"].get<double>();
      CHECK(c >= 0);
      CHECK(c <= 1);
      if (src == "none") CHECK(c == 0);
      if (src == "tracked") {
        CHECK(l["track"]["ok"] == true);
        CHECK(l["frame"].get<int>() % 3 != 0);
      }
    }
    CHECK(s["tracked"] == tracked);
    CHECK(s["predicted"] == predicted);
    CHECK(s["propagated"] == 0);
    MESSAGE("tracking on: " << relocalized << " relocalized, " << tracked << " tracked, " << predicted
                            << " predicted, " << none << " none");
    // Measured on this drive at commit time: 14 relocalized, 16 of the 26 frames between them tracked, 10
    // predicted (the tracker's correlation below track.min_correlation), none lost.
    CHECK(relocalized >= 10);
    CHECK(tracked >= 14);
    runs.push_back(std::move(lines));
  }
  for (std::size_t i = 0; i < runs[0].size(); ++i) {
    CAPTURE(i);
    CHECK(withoutTimings(runs[0][i]) == withoutTimings(runs[1][i]));
  }
  const RunF1 f1 = meanLaneF1(truth, d.dir.parent_path() / "graph", runs[1]);
  MESSAGE("relocalized every 3rd frame: lane F1@3px " << f1.at3 << " tracked, " << f1_plain.at3
                                                      << " carried by motion alone");
  // Measured at commit time: 0.799 tracked, 0.806 carried by motion alone (tracking is off by default).
  CHECK(f1.at3 >= f1_plain.at3 - 0.01);
  fs::remove_all(d.dir.parent_path());  // kept when a REQUIRE failed, for a look
}

TEST_CASE(
    "ReplayPacer: frames are taken at their time stamps' spacing from the first read, handed over decoded") {
  sd::ReplayPacer pacer;
  const sd::Nanos ms = 1'000'000;
  // The first frame's read began at 1000 ms (media 5000 ms) and took 8 ms to decode.
  sd::ReplayPacer::Times t = pacer.schedule(1000 * ms, 5000 * ms, 1008 * ms);
  CHECK(t.taken == 1000 * ms);
  CHECK(t.due == 1008 * ms);
  // The next one, 66.7 ms later in the recording, read early (at 1009 ms) in 5 ms: taken at 1066.7 ms.
  t = pacer.schedule(1009 * ms, 5000 * ms + 66'700'000, 1014 * ms);
  CHECK(t.taken == 1000 * ms + 66'700'000);
  CHECK(t.due == 1000 * ms + 66'700'000 + 5 * ms);
  // A reader that lags (read 200 ms late): taken as stamped all the same, so its age counts the lag.
  t = pacer.schedule(1333 * ms, 5133 * ms, 1340 * ms);
  CHECK(t.taken == 1133 * ms);
  CHECK(t.due == 1140 * ms);  // already past: handed over at once
}

TEST_CASE("replay --loop: the drive played three times as one, time running on, poses found in every pass") {
  const Drive d = makeWornDrive("pipe-loop", 12);
  const fs::path out = d.dir.parent_path() / "loop";
  const RunResult r = runSafedrive(shellJoin(d.replayArgs(out, {"--loop", "3"})));
  INFO(r.output);
  REQUIRE(r.exit_code == 0);
  CHECK(r.output.find("frames in 36, out 36") != std::string::npos);
  const std::vector<json> lines = readJsonl(out / "frames.jsonl");
  REQUIRE(lines.size() == 36);
  int posed[3] = {0, 0, 0};
  for (std::size_t i = 0; i < lines.size(); ++i) {
    CAPTURE(i);
    CHECK(lines[i]["frame"] == i);
    if (i > 0) CHECK(lines[i]["t_s"].get<double>() > lines[i - 1]["t_s"].get<double>());
    if (i >= 12)  // pass k's frame is pass 0's one a period later
      CHECK(lines[i]["t_s"].get<double>() - lines[i - 12]["t_s"].get<double>() ==
            doctest::Approx(12.0 / d.fps).epsilon(1e-6));
    posed[i / 12] += !lines[i]["pose"].is_null();
  }
  CHECK(posed[0] > 0);
  CHECK(posed[1] == posed[0]);  // the fixes were looped with the frames
  CHECK(posed[2] == posed[0]);
  CHECK(videoFrames(out / "overlay.mp4") == 36);

  const RunResult bad = runSafedrive(shellJoin(d.replayArgs(out, {"--loop", "0"})));
  CHECK(bad.exit_code != 0);
  CHECK(bad.output.find("--loop") != std::string::npos);
}
