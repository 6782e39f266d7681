#include "app/cmd_demo.h"

#include <CLI/CLI.hpp>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "app/cmd_db.h"
#include "app/cmd_replay.h"
#include "app/cmd_synth.h"
#include "core/progress.h"
#include "pipeline/config_loader.h"
#include "sim/evaluation.h"
#include "sim/synth.h"
#include "sim/truth.h"

namespace sd {

namespace fs = std::filesystem;

namespace {

struct DemoArgs {
  std::string scenario = "worn";
  int seed = 1;
  bool realtime = false;
  std::string config;
  std::string out = "out/demo";
  std::string cache;
  bool progress = true;
};

fs::path cacheRoot(const std::string& given) {
  if (!given.empty()) return given;
  if (const char* x = std::getenv("XDG_CACHE_HOME"); x && *x) return fs::path(x) / "safedrive" / "drives";
  if (const char* h = std::getenv("HOME"); h && *h) return fs::path(h) / ".cache" / "safedrive" / "drives";
  return fs::temp_directory_path() / "safedrive-drives";
}

std::string readFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// The drive for (scenario, seed): reused when an earlier demo made it with the same effective settings.
fs::path drive(const DemoArgs& a) {
  const sim::SynthConfig cfg = sim::loadScenario(a.scenario, {}, static_cast<std::uint64_t>(a.seed));
  const std::string settings = cfg.yaml();
  const fs::path dir =
      cacheRoot(a.cache) / (fs::path(a.scenario).stem().string() + "-seed" + std::to_string(a.seed));
  const fs::path stamp = dir / ".complete";
  if (fs::exists(stamp) && readFile(stamp) == settings) {
    std::printf("demo: using the cached drive %s\n", dir.c_str());
    return dir;
  }
  std::printf("demo: synthesizing the '%s' drive into %s (once; later demos reuse it)\n", a.scenario.c_str(),
              dir.c_str());
  fs::remove_all(dir);
  sim::SynthSummary s;
  {
    ProgressBar bar("synth", a.progress);
    s = sim::synthesize(cfg, dir.string(),
                        [&](const std::string& phase, double f) { bar.updateFraction(f, phase); });
  }
  std::printf("demo: %d database images, %d panoramas, %d live frames in %.1f s\n", s.db_images, s.panoramas,
              s.live_frames, s.seconds);
  std::ofstream(stamp) << settings;
  return dir;
}

// The demo's imagery store: the drive's clear database frames imported once into DRIVE/db.sqlite (the
// panoramas stay out of it, so the demo's views and figures are those of the folder it came from).
fs::path demoStore(const fs::path& dir) {
  const fs::path store = dir / "db.sqlite";
  const fs::path stamp = dir / ".store-complete";
  if (fs::exists(stamp) && fs::exists(store)) return store;
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(store.string() + suffix);
  DbImportArgs im;
  im.dir = (dir / "db").string();
  im.out = store.string();
  im.source = "synth:clear-database-drive";
  im.progress = false;
  im.verbose = false;
  const long long n = runDbImport(im);
  std::printf("demo: imagery store %s (%lld views of the clear drive)\n", store.c_str(), n);
  std::ofstream(stamp) << "1\n";
  return store;
}

}  // namespace

void addDemoCommand(CLI::App& app) {
  auto a = std::make_shared<DemoArgs>();
  CLI::App* cmd = app.add_subcommand(
      "demo", "Synthesize a drive (cached), replay it through the pipeline and score it against the truth");
  cmd->add_option("--scenario", a->scenario, "scenario name (config/scenarios/NAME.yaml) or a .yaml path")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "random seed of the drive")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--realtime", a->realtime, "pace by the time stamps and drop stale frames, as a live camera");
  cmd->add_option("--config", a->config, "YAML config of the pipeline (default: built-in defaults)");
  cmd->add_option("--out", a->out, "output folder")->capture_default_str();
  cmd->add_option("--cache", a->cache, "where drives are cached (default: ~/.cache/safedrive/drives)");
  cmd->add_flag("--no-progress{false}", a->progress, "no progress bars");
  cmd->callback([a]() {
    const fs::path dir = drive(*a);
    const sim::TruthSet truth = sim::TruthSet::load(dir.string());
    const double fov = truth.live().empty() ? 0.0 : truth.live().front().fov_deg;
    ReplayArgs r;
    r.video = (dir / "live" / "video.mp4").string();
    r.frames_csv = (dir / "live" / "frame_times.csv").string();
    r.poses = (dir / "live" / "gps.csv").string();
    r.imu = (dir / "live" / "imu.csv").string();
    r.db_dir = demoStore(dir).string();
    r.out = a->out;
    r.trace = (fs::path(a->out) / "trace.json").string();
    r.config = a->config;
    r.fov_deg = fov;
    r.realtime = a->realtime;
    r.progress = a->progress;
    fs::create_directories(a->out);
    const RunSummary s = runReplay(r);
    // Score against the truth; the baseline is lane detection on the live frame alone.
    const SafeDriveConfig cfg = loadConfig(a->config);
    const LaneDetector detector(cfg.lanes);
    const sim::BaselineDetector baseline = [&detector](const cv::Mat& bgr) {
      return detector.detect(bgr).marker_mask;
    };
    const nlohmann::json m = sim::evaluateRun(truth, a->out, baseline, a->out);
    const auto& sum = m["summary"];
    auto num = [](const nlohmann::json& j, const char* k) {
      return j.is_object() && j.contains(k) && j[k].is_number() ? j[k].get<double>() : -1.0;
    };
    const auto& e2e =
        s.json["stages"].contains("end_to_end") ? s.json["stages"]["end_to_end"] : nlohmann::json();
    std::printf("\nSafeDrive demo, '%s' drive (%s mode)\n", a->scenario.c_str(),
                a->realtime ? "real-time" : "lossless");
    std::printf(
        "  lane F1 vs truth: SafeDrive %.3f @3px, %.3f @5px; live-frame detection alone %.3f @3px, %.3f "
        "@5px\n",
        num(sum["system"], "f1_3px"), num(sum["system"], "f1_5px"), num(sum["baseline"], "f1_3px"),
        num(sum["baseline"], "f1_5px"));
    std::printf("%s", sim::gpsGapsText(sum, "  ").c_str());
    std::printf("  latency end to end: p50 %.1f ms, p95 %.1f ms, p99 %.1f ms; throughput %.1f frames/s\n",
                num(e2e, "p50_ms"), num(e2e, "p95_ms"), num(e2e, "p99_ms"),
                s.json["throughput_fps"].get<double>());
    std::printf(
        "  outputs in %s: overlay.mp4, frames.jsonl, summary.json, metrics.json, f1_per_frame.png, "
        "contact_sheet.png, trace.json (Perfetto / chrome://tracing)\n",
        a->out.c_str());
    if (s.end_reason != "end of stream" && s.end_reason != "stopped") {
      std::fprintf(stderr, "safedrive demo: %s\n", s.end_reason.c_str());
      throw CLI::RuntimeError(1);
    }
  });
}

}  // namespace sd
