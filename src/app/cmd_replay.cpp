#include "app/cmd_replay.h"

#include <csignal>
#include <cstdio>
#include <filesystem>
#include <opencv2/core/utility.hpp>

#include "core/camera.h"
#include "io/imu_input.h"
#include "io/looped_recording.h"
#include "io/pose_log.h"
#include "io/poses/registry.h"
#include "io/store_view_source.h"
#include "io/undistort_source.h"
#include "io/video_frame_source.h"
#include "pipeline/cached_views.h"
#include "pipeline/display_sink.h"
#include "pipeline/json_out.h"

namespace sd {

namespace {

std::atomic<bool> g_stop{false};

extern "C" void onSigint(int) { g_stop.store(true); }

// SIGINT ends the run cleanly: the capture stops, frames in flight finish, outputs are flushed.
class SigintScope {
 public:
  SigintScope() {
    g_stop.store(false);
    struct sigaction sa {};
    sa.sa_handler = onSigint;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~SigintScope() {
    sigaction(SIGINT, &old_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_ {};
  struct sigaction old_term_ {};
};

void printSummary(const RunSummary& s, const Pipeline& p, const std::string& out) {
  std::printf("\nframes in %lld, out %lld (relocalized %lld, propagated %lld, no overlay %lld); %s\n",
              static_cast<long long>(s.frames_in), static_cast<long long>(s.frames_out),
              static_cast<long long>(s.relocalized), static_cast<long long>(s.propagated),
              static_cast<long long>(s.no_overlay), s.end_reason.c_str());
  std::printf("%s", const_cast<Pipeline&>(p).stats().table().c_str());
  const auto& cache = s.json["cache"];
  std::printf("prefetch cache: %s\n", cache.dump().c_str());
  if (s.json.contains("provider")) std::printf("imagery provider: %s\n", s.json["provider"].dump().c_str());
  if (s.json.contains("display")) std::printf("display: %s\n", s.json["display"].dump().c_str());
  std::printf("throughput %.1f frames/s; outputs in %s\n", s.json["throughput_fps"].get<double>(),
              out.c_str());
}

}  // namespace

RunSummary runReplay(const ReplayArgs& a) {
#if defined(__SANITIZE_THREAD__)
  // OpenCV's parallel loops run TBB templates compiled into the uninstrumented libopencv_core, so
  // ThreadSanitizer cannot see where they end and reports every buffer they hand back as a race. Under TSan
  // they run serially in the calling thread; the pipeline's own threads stay concurrent and checked.
  cv::setNumThreads(0);
#endif
  SafeDriveConfig cfg = loadConfig(a.config, a.sets);
  // No display: said at once (the window itself opens just before the first frame is read).
  if (a.display)
    if (const std::string why = displayUnavailable(); !why.empty()) throw std::runtime_error(why);
  // Opened once: with --loop it is the first pass too (the looped source opens the file again per pass
  // after).
  auto opened = std::make_unique<VideoFrameSource>(a.video, a.frames_csv);
  const VideoFrameSource& source = *opened;  // read before the run only: a later pass replaces it
  // --loop N: the drive played N times as one longer one (io/looped_recording.h): its frames, fixes and IMU
  // samples each pass shifted by the recording's length plus one frame interval.
  double loop_first_s = 0, loop_period_s = 0;
  if (a.loop > 1) {
    const std::optional<double> rate = source.frameRate();
    const std::optional<std::int64_t> n = source.frameCount();
    if (!rate || !n || *n < 1)
      throw std::runtime_error("--loop: " + a.video +
                               " gives no frame count or rate (give its --frames-csv)");
    const std::vector<double>& t = source.timesS();
    loop_first_s = t.empty() ? 0.0 : t.front();
    const double last_s = t.empty() ? static_cast<double>(*n - 1) / *rate : t.back();
    loop_period_s = loopPeriodS(loop_first_s, last_s, *rate);
  }
  if (!a.pose_mode.empty()) cfg.pose.mode = a.pose_mode;
  if (std::string err = cfg.pose.check(); !err.empty()) throw std::runtime_error("--pose-mode: " + err);
  PoseReadOptions read_opt;
  read_opt.bad_lines = parseBadLinePolicy(a.pose_bad_lines);
  PoseReadResult read = readPoses(a.poses, a.poses_format, read_opt);
  if (read.bad_lines > 0 || read.no_fix > 0)
    std::fprintf(stderr, "%s: %s\n", a.poses.c_str(), read.summary().c_str());
  // An IMU log given on the command line (any layout of io/imu_input.h; an accelerometer's forward
  // acceleration taken out with the fixes' speeds) wins over the orientation the pose format carries.
  ImuInputOptions imu_opt;
  imu_opt.speed_log = &read.poses;
  ImuLog imu = a.imu.empty() ? std::move(read.imu) : readImuInput(a.imu, imu_opt);
  if (a.loop > 1) {
    read.poses = loopPoseLog(read.poses, a.loop, loop_first_s, loop_period_s);
    imu = loopImuLog(imu, a.loop, loop_first_s, loop_period_s);
  }
  PoseInterpolator interp(cfg.pose, std::move(read.poses), std::move(imu));
  std::shared_ptr<ProviderViewSource> filled;  // set when a network provider fills the store
  std::shared_ptr<const ViewSource> views = openDatabase(a.db_dir, cfg, &filled);
  ViewRequest shape;
  shape.width = source.size().width;
  shape.height = source.size().height;
  shape.fov_deg = a.fov_deg > 0 ? a.fov_deg : cfg.camera.hfov_deg;
  if (a.fov_deg <= 0 && !cfg.camera.calibration.empty())
    shape.fov_deg =
        CameraIntrinsics::loadCalibration(cfg.camera.calibration).scaled(shape.width, shape.height).hfovDeg();
  Pipeline pipeline(cfg, std::move(interp), views, shape);
  RunOptions opt;
  opt.realtime = a.realtime;
  opt.use_graph = !a.sequential;
  opt.out_dir = a.out;
  opt.trace_file = a.trace;
  opt.progress = a.progress;
  opt.stop = &g_stop;
  SigintScope sigint;
  // q, Esc or closing the window stops the run as SIGINT does (it sets the same flag)
  std::unique_ptr<DisplaySink> display = a.display ? std::make_unique<DisplaySink>(&g_stop) : nullptr;
  opt.display = display.get();
  std::unique_ptr<LoopedFrameSource> looped;
  if (a.loop > 1)
    looped = std::make_unique<LoopedFrameSource>(
        [&a, &opened]() -> std::unique_ptr<FrameSource> {
          if (opened) return std::move(opened);
          return std::make_unique<VideoFrameSource>(a.video, a.frames_csv);
        },
        a.loop, loop_period_s);
  FrameSource& recording = looped ? static_cast<FrameSource&>(*looped) : *opened;
  UndistortSource live(recording,
                       cfg.camera.calibration);  // a calibration: frames undistorted before the method
  RunSummary s = runPipeline(pipeline, live, opt);
  if (filled) {
    // A lossless run ends with what it planned stored (the next run asks nothing); a stopped one drops it.
    if (a.realtime || g_stop.load()) filled->stop();
    filled->waitIdle();
    s.json["provider"] = filled->json();
  }
  s.json["derived"] = derivedJson();
  // Empty or unusable input is an error, never an empty success (one line, no summary of nothing).
  if (s.frames_in == 0 && s.end_reason != "stopped")
    throw std::runtime_error(s.end_reason == "end of stream" ? a.video + ": no frames" : s.end_reason);
  // A pose log that covers none of the frames (another clock, another drive) is as unusable as an empty one.
  std::uint64_t gate_full = 0, no_pose = 0;
  for (const auto& [reason, n] : pipeline.stats().drops()) {
    if (reason == "gate_full") gate_full += n;
    if (reason.rfind("no_pose_", 0) == 0) no_pose += n;
  }
  const auto posed = static_cast<std::uint64_t>(s.frames_in) - gate_full;
  if (s.end_reason == "end of stream" && posed > 0 && no_pose == posed)
    throw std::runtime_error(a.poses + ": no frame of " + a.video +
                             " has a pose (the log's times do not overlap the frames')");
  s.json["video"] = a.video;
  s.json["poses"] = {{"file", a.poses},
                     {"format", read.format},
                     {"mode", cfg.pose.mode},
                     {"bad_lines", read.bad_lines},
                     {"no_fix", read.no_fix}};
  s.json["config"] = a.config.empty() ? "<defaults>" : a.config;
  writeJsonFile((std::filesystem::path(a.out) / "summary.json").string(), s.json);
  printSummary(s, pipeline, a.out);
  return s;
}

void addReplayCommand(CLI::App& app) {
  auto a = std::make_shared<ReplayArgs>();
  CLI::App* cmd =
      app.add_subcommand("replay", "Run a recorded drive (video + pose log) through the pipeline");
  cmd->add_option("--video", a->video, "video file of the drive")->required()->check(CLI::ExistingFile);
  cmd->add_option("--frames-csv", a->frames_csv, "per-frame time stamps (frame_index,pts_time_s)");
  cmd->add_option("--poses", a->poses,
                  "pose log: generic CSV, DriveData, NMEA, GPX, KITTI oxts, gpsd JSON, "
                  "comma2k19, GoPro GPS5 (see --poses-format)")
      ->required();
  cmd->add_option("--poses-format", a->poses_format, "pose log format, or auto (detected from the content)")
      ->check(CLI::IsMember([] {
        std::vector<std::string> v{"auto"};
        for (const auto& f : poseFormats()) v.push_back(f);
        return v;
      }()));
  cmd->add_option("--pose-mode", a->pose_mode,
                  "causal (fixes at or before each frame, as live; default) or smooth (look-ahead "
                  "interpolation, offline); default: the config's pose.mode")
      ->check(CLI::IsMember({"causal", "smooth"}));
  cmd->add_option("--pose-bad-lines", a->pose_bad_lines, "a bad line of the pose log: stop (default) or skip")
      ->check(CLI::IsMember({"stop", "skip"}));
  cmd->add_option("--imu", a->imu, "IMU log CSV: t_s,pitch_deg,roll_deg or t_s,qw,qx,qy,qz or t_s,ax,ay,az");
  cmd->add_option("--db,--db-dir", a->db_dir,
                  "database: an imagery store (.sqlite) or a folder with poses.csv")
      ->required();
  cmd->add_option("--out", a->out, "output folder")->required();
  cmd->add_flag("--realtime", a->realtime, "pace by the time stamps and drop stale frames, as a live camera");
  cmd->add_option("--trace", a->trace, "write a Chrome trace-event JSON (Perfetto, chrome://tracing)");
  cmd->add_option("--config", a->config, "YAML config (default: built-in defaults = config/default.yaml)");
  cmd->add_option("--set", a->sets, "override a config value: section.key=value (repeatable)");
  cmd->add_option("--fov", a->fov_deg, "horizontal field of view of the camera in degrees")
      ->check(CLI::Range(1.0, 179.0));
  cmd->add_flag("--display", a->display,
                "show each rendered frame in a window with its latency; q, Esc or closing it ends the run");
  cmd->add_flag("--sequential", a->sequential,
                "run the stages in order on one thread (deterministic, lossless)");
  cmd->add_flag("--no-progress{false}", a->progress, "no progress bar");
  cmd->add_option("--loop", a->loop,
                  "play the recording N times end to end as one longer drive (soak runs: tools/soak.sh)")
      ->check(CLI::Range(1, 1000000));
  cmd->callback([a]() {
    if (a->sequential && a->realtime) throw std::runtime_error("replay: --sequential cannot be --realtime");
    const RunSummary s = runReplay(*a);
    if (s.end_reason != "end of stream" && s.end_reason != "stopped") {
      std::fprintf(stderr, "safedrive replay: %s\n", s.end_reason.c_str());
      throw CLI::RuntimeError(1);
    }
  });
}

}  // namespace sd
