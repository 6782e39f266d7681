// Benchmark: the whole pipeline on the demo drive, lossless and real time, against decoding the same video
// alone, in the same run.
//   bench_pipeline [--scenario NAME] [--drive DIR] [--frames N] [--config FILE] [--set section.key=value]...
//                  [--out DIR]
// The demo drive is `safedrive synth --scenario NAME` (default "worn"; "clear" is the synth's default scene)
// with panoramas off (replay does not use them), generated into --out (default: a temporary folder) unless
// --drive gives an existing synth output folder; --frames shortens a generated drive. Prints, per mode, the
// frames processed, the throughput in frames/s, the end-to-end latency p50/p95/p99/max, and the ratio of the
// throughput to the decode-only throughput. Real time is paced by the video's time stamps, so its throughput
// is at most the video's frame rate.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "app/cmd_replay.h"
#include "core/time.h"
#include "io/video_frame_source.h"
#include "sim/synth.h"

namespace fs = std::filesystem;
using namespace sd;

namespace {

struct ModeFigures {
  std::string mode;
  std::int64_t frames_in = 0, frames_out = 0;
  double fps = 0, p50 = 0, p95 = 0, p99 = 0, max = 0;
  std::string drops;
  std::int64_t measured = 0;  ///< drawn with an alignment measured on the frame (relocalized or tracked)
  std::int64_t aligned = 0;   ///< drawn with any alignment
};

ModeFigures figuresOf(const std::string& mode, const RunSummary& s) {
  ModeFigures f;
  f.mode = mode;
  f.frames_in = s.frames_in;
  f.frames_out = s.frames_out;
  f.fps = s.json.value("throughput_fps", 0.0);
  if (s.json.contains("stages") && s.json["stages"].contains("end_to_end")) {
    const auto& e = s.json["stages"]["end_to_end"];
    f.p50 = e.value("p50_ms", 0.0);
    f.p95 = e.value("p95_ms", 0.0);
    f.p99 = e.value("p99_ms", 0.0);
    f.max = e.value("max_ms", 0.0);
  }
  f.drops = s.json.contains("drops") ? s.json["drops"].dump() : "{}";
  f.measured = s.relocalized + s.tracked;
  f.aligned = s.relocalized + s.tracked + s.propagated + s.predicted;
  return f;
}

int usage() {
  std::fprintf(stderr,
               "usage: bench_pipeline [--scenario NAME] [--drive DIR] [--frames N] [--config FILE] "
               "[--set section.key=value]... [--out DIR]\n");
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenario = "worn", drive, config = std::string(SAFEDRIVE_SOURCE_DIR) + "/config/default.yaml",
              out;
  int frames = 0;
  std::vector<std::string> sets;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (i + 1 >= argc) return usage();
    const std::string v = argv[++i];
    if (a == "--scenario")
      scenario = v;
    else if (a == "--drive")
      drive = v;
    else if (a == "--frames")
      frames = std::atoi(v.c_str());
    else if (a == "--config")
      config = v;
    else if (a == "--set")
      sets.push_back(v);
    else if (a == "--out")
      out = v;
    else
      return usage();
  }
  if (out.empty())
    out = (fs::temp_directory_path() / ("safedrive-bench-pipeline-" + std::to_string(::getpid()))).string();
  try {
    if (drive.empty()) {
      drive = (fs::path(out) / "drive").string();
      std::string scen = scenario;
      const fs::path beside = fs::path(SAFEDRIVE_SOURCE_DIR) / "config" / "scenarios" / (scenario + ".yaml");
      if (fs::exists(beside)) scen = beside.string();
      std::vector<std::string> overrides = {"panoramas.enabled=false"};
      if (frames > 0) overrides.push_back("live.frames=" + std::to_string(frames));
      const sim::SynthConfig cfg = sim::loadScenario(scen, overrides, 1);
      const sim::SynthSummary s = sim::synthesize(cfg, drive);
      std::printf(
          "drive: scenario %s, %d live frames %dx%d at %.1f frames/s, %d database images, made in %.1f s -> "
          "%s\n",
          scenario.c_str(), s.live_frames, cfg.live.width, cfg.live.height, cfg.live.fps, s.db_images,
          s.seconds, drive.c_str());
    }
    const fs::path d(drive);
    const std::string video = (d / "live" / "video.mp4").string(),
                      times = (d / "live" / "frame_times.csv").string();

    // Decode only: the same video through the same frame source, nothing else.
    std::int64_t decoded = 0;
    Stopwatch sw;
    {
      VideoFrameSource src(video, times);
      while (src.read().status == FrameStatus::kFrame) ++decoded;
    }
    const double decode_s = sw.ms() / 1000.0;
    const double decode_fps = decode_s > 0 ? static_cast<double>(decoded) / decode_s : 0.0;

    std::vector<ModeFigures> modes;
    for (const bool realtime : {false, true}) {
      ReplayArgs a;
      a.video = video;
      a.frames_csv = times;
      a.poses = (d / "live" / "gps.csv").string();
      a.imu = (d / "live" / "imu.csv").string();
      a.db_dir = (d / "db").string();
      a.config = config;
      a.sets = sets;
      a.realtime = realtime;
      a.progress = false;
      a.out = (fs::path(out) / (realtime ? "realtime" : "lossless")).string();
      // The drive's camera: its truth holds the field of view of every live frame.
      a.fov_deg = 0;
      std::ifstream truth(d / "truth" / "live.jsonl");
      std::string first;
      if (std::getline(truth, first)) a.fov_deg = nlohmann::json::parse(first).value("fov_deg", 0.0);
      std::printf("\n== %s ==\n", realtime ? "realtime" : "lossless");
      modes.push_back(figuresOf(realtime ? "realtime" : "lossless", runReplay(a)));
    }

    std::printf("\nbench_pipeline: %s (%lld frames)\n", drive.c_str(), static_cast<long long>(decoded));
    std::printf("%-12s %8s %8s %10s %9s %9s %9s %9s %10s\n", "mode", "read", "drawn", "frames/s", "e2e p50",
                "e2e p95", "e2e p99", "e2e max", "vs decode");
    std::printf("%-12s %8lld %8s %10.2f %9s %9s %9s %9s %10s\n", "decode-only",
                static_cast<long long>(decoded), "-", decode_fps, "-", "-", "-", "-", "1.000");
    for (const auto& m : modes)
      std::printf("%-12s %8lld %8lld %10.2f %9.1f %9.1f %9.1f %9.1f %10.3f\n", m.mode.c_str(),
                  static_cast<long long>(m.frames_in), static_cast<long long>(m.frames_out), m.fps, m.p50,
                  m.p95, m.p99, m.max, decode_fps > 0 ? m.fps / decode_fps : 0.0);
    for (const auto& m : modes) std::printf("drops %-9s %s\n", m.mode.c_str(), m.drops.c_str());
    for (const auto& m : modes)
      std::printf("alignment %-9s drawn with one %lld of %lld frames, measured on the frame %lld (%.1f%%)\n",
                  m.mode.c_str(), static_cast<long long>(m.aligned), static_cast<long long>(m.frames_out),
                  static_cast<long long>(m.measured),
                  m.frames_out > 0 ? 100.0 * static_cast<double>(m.measured) / m.frames_out : 0.0);
    std::printf("(latencies in ms; real time is paced by the video's time stamps; outputs in %s)\n",
                out.c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_pipeline: %s\n", e.what());
    return 1;
  }
  return 0;
}
