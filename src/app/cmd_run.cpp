#include "app/cmd_run.h"

#include <sys/stat.h>

#include <atomic>
#include <condition_variable>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <mutex>
#include <thread>

#include "core/camera.h"
#include "io/gpsd_source.h"
#include "io/imu_input.h"
#include "io/pose_log.h"
#include "io/store_view_source.h"
#include "io/undistort_source.h"
#include "io/v4l2_camera.h"
#include "io/video_frame_source.h"
#include "io/video_writer.h"
#include "pipeline/display_sink.h"
#include "pipeline/json_out.h"

namespace sd {

namespace {

namespace fs = std::filesystem;

std::atomic<bool> g_run_stop{false};
extern "C" void onRunSignal(int) { g_run_stop.store(true); }

// SIGINT/SIGTERM end the run cleanly: the capture stops, frames in flight finish, outputs are flushed.
class StopSignals {
 public:
  StopSignals() {
    g_run_stop.store(false);
    struct sigaction sa {};
    sa.sa_handler = onRunSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, &old_int_);
    sigaction(SIGTERM, &sa, &old_term_);
  }
  ~StopSignals() {
    sigaction(SIGINT, &old_int_, nullptr);
    sigaction(SIGTERM, &old_term_, nullptr);
  }

 private:
  struct sigaction old_int_ {};
  struct sigaction old_term_ {};
};

bool isDeviceNode(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) return S_ISCHR(st.st_mode);
  return path.rfind("/dev/", 0) == 0;  // a missing /dev/videoN: the camera path says "no such device"
}

/// A video file as a live camera: frame times on the steady clock from the first read on (the real-time
/// graph then paces the frames by them, as a camera would deliver them).
class FileCamera : public FrameSource {
 public:
  FileCamera(const std::string& path, const std::string& frames_csv) : video_(path, frames_csv) {}
  FrameRead read() override {
    FrameRead r = video_.read();
    if (r.status != FrameStatus::kFrame) return r;
    if (!started_) {
      started_ = true;
      t0_steady_ = steadyNowNs();
      t0_media_ = r.frame->t_media_ns;
    }
    auto f = std::make_shared<Frame>(*r.frame);
    f->t_media_ns = t0_steady_ + (r.frame->t_media_ns - t0_media_);
    return FrameRead::ok(std::move(f));
  }
  std::optional<std::int64_t> frameCount() const override { return video_.frameCount(); }
  std::optional<double> frameRate() const override { return video_.frameRate(); }
  std::string describe() const override { return video_.describe() + " as a live camera"; }
  cv::Size size() const { return video_.size(); }
  double fps() const { return video_.fps(); }

 private:
  VideoFrameSource video_;
  bool started_ = false;
  Nanos t0_steady_ = 0, t0_media_ = 0;
};

/// Writes every frame it passes on to DIR/video.mp4 and DIR/frame_times.csv (seconds since `origin_ns`).
class RecordingSource : public FrameSource {
 public:
  RecordingSource(FrameSource& inner, const std::string& dir, double fps, Nanos origin_ns)
      : inner_(inner), dir_(dir), fps_(fps > 0 ? fps : 30), origin_ns_(origin_ns) {
    fs::create_directories(dir);
    times_.open(fs::path(dir) / "frame_times.csv");
    if (!times_) throw std::runtime_error((fs::path(dir) / "frame_times.csv").string() + ": cannot write");
    times_ << "frame_index,pts_time_s\n";
  }
  FrameRead read() override {
    FrameRead r = inner_.read();
    if (r.status != FrameStatus::kFrame) return r;
    const double t = nsToS(r.frame->t_media_ns - origin_ns_);
    if (t <= last_t_) return r;  // frame_times.csv must increase: a frame with the same stamp is not recorded
    if (!video_)
      video_ =
          std::make_unique<VideoWriter>((fs::path(dir_) / "video.mp4").string(), fps_, r.frame->image.size());
    if (!video_->write(r.frame->image)) return r;
    char line[64];
    std::snprintf(line, sizeof line, "%lld,%.6f\n", static_cast<long long>(frames_), t);
    times_ << line;
    times_.flush();
    last_t_ = t;
    ++frames_;
    return r;
  }
  std::optional<std::int64_t> frameCount() const override { return inner_.frameCount(); }
  std::optional<double> frameRate() const override { return inner_.frameRate(); }
  std::string describe() const override { return inner_.describe() + ", recorded to " + dir_; }
  std::int64_t frames() const { return frames_; }
  void close() {
    if (video_) video_->close();
    times_.close();
  }

 private:
  FrameSource& inner_;
  std::string dir_;
  double fps_;
  Nanos origin_ns_;
  std::unique_ptr<VideoWriter> video_;
  std::ofstream times_;
  std::int64_t frames_ = 0;
  double last_t_ = -1;
};

/// The gpsd events of a run: fixes mapped onto the frames' clock, kept for the recording and counted.
class GpsFeed {
 public:
  GpsFeed(const std::string& url, Nanos origin_ns, const std::string& record_dir)
      : src_(parseGpsdUrl(url)), origin_ns_(origin_ns) {
    if (!record_dir.empty()) {
      raw_.open(fs::path(record_dir) / "gpsd.jsonl");
      if (!raw_) throw std::runtime_error((fs::path(record_dir) / "gpsd.jsonl").string() + ": cannot write");
    }
    thread_ = std::thread([this] { loop(); });
  }
  ~GpsFeed() { stop(); }
  void stop() {
    done_.store(true);
    if (thread_.joinable()) thread_.join();
    std::lock_guard<std::mutex> lock(mu_);
    if (pending_) commit(*pending_);
    pending_.reset();
  }
  /// Waits up to timeout_s for the first fix; false when none came.
  bool waitFirstFix(double timeout_s) {
    std::unique_lock<std::mutex> lock(mu_);
    return cv_.wait_for(lock, std::chrono::duration<double>(timeout_s), [&] { return fixes_ > 0; });
  }
  PoseLog log() const {
    std::lock_guard<std::mutex> lock(mu_);
    return log_;
  }
  /// Every committed fix is also handed to `sink` (the pipeline's pose stage), from the feed's thread.
  void setSink(std::function<void(const PoseSample&)> sink) {
    std::lock_guard<std::mutex> lock(mu_);
    sink_ = std::move(sink);
  }
  GpsdStatus status() const { return src_.status(); }
  std::string describe() const { return src_.describe(); }

 private:
  void loop() {
    while (!done_.load()) {
      auto e = src_.next(0.1);
      if (!e) continue;
      if (e->kind == GpsdEventKind::kConnected || e->kind == GpsdEventKind::kDisconnected) {
        std::fprintf(stderr, "%s: %s\n", src_.describe().c_str(),
                     e->kind == GpsdEventKind::kConnected ? "connected" : ("lost: " + e->detail).c_str());
        continue;
      }
      if (raw_.is_open()) raw_ << e->json << "\n" << std::flush;
      if (e->kind != GpsdEventKind::kFix) continue;
      std::lock_guard<std::mutex> lock(mu_);
      clock_.observe(e->sample.t_s, e->t_received_ns);
      PoseSample s = e->sample;
      s.t_s = nsToS(clock_.toSteadyNs(e->sample.t_s) - origin_ns_);
      // gpsd reports an epoch again as more of its sentences arrive: the newest report of an epoch is kept
      if (pending_ && !e->same_epoch) commit(*pending_);
      pending_ = s;
      ++fixes_;
      cv_.notify_all();
    }
  }
  void commit(const PoseSample& s) {  // under mu_
    if (!log_.samples.empty() && s.t_s <= log_.samples.back().t_s) return;
    log_.samples.push_back(s);
    if (sink_) sink_(s);
  }

  GpsdSource src_;
  Nanos origin_ns_;
  std::ofstream raw_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  GpsdClockMap clock_;
  std::optional<PoseSample> pending_;
  PoseLog log_;
  std::int64_t fixes_ = 0;
  std::function<void(const PoseSample&)> sink_;
  std::atomic<bool> done_{false};
  std::thread thread_;
};

}  // namespace

LiveRunSummary runLive(const RunArgs& a) {
  SafeDriveConfig cfg = loadConfig(a.config, a.sets);
  // No display: said at once (the window itself opens just before the first frame is read).
  if (a.display)
    if (const std::string why = displayUnavailable(); !why.empty()) throw std::runtime_error(why);
  const Nanos origin = steadyNowNs();
  // The camera.
  std::unique_ptr<FrameSource> camera;
  cv::Size size;
  double fps = a.fps;
  V4l2Camera* v4l2 = nullptr;
  if (isDeviceNode(a.camera)) {
    V4l2CameraOptions o;
    o.device = a.camera;
    o.width = a.width;
    o.height = a.height;
    o.fps = a.fps;
    o.format = a.camera_format;
    o.stop = &g_run_stop;
    auto cam = std::make_unique<V4l2Camera>(o);
    size = cv::Size(cam->format().width, cam->format().height);
    if (cam->format().fps > 0) fps = cam->format().fps;
    v4l2 = cam.get();
    camera = std::move(cam);
  } else {
    if (!fs::is_regular_file(a.camera)) throw std::runtime_error(a.camera + ": no such video file or device");
    auto file = std::make_unique<FileCamera>(a.camera, a.frames_csv);
    size = file->size();
    fps = file->fps();
    camera = std::move(file);
  }
  UndistortSource undistorted(*camera, cfg.camera.calibration);
  FrameSource* live = &undistorted;
  std::unique_ptr<RecordingSource> recording;
  if (!a.record.empty()) {
    recording = std::make_unique<RecordingSource>(undistorted, a.record, fps, origin);
    live = recording.get();
  }
  // GPS.
  std::unique_ptr<GpsFeed> gps;
  if (!a.gps.empty()) {
    gps = std::make_unique<GpsFeed>(a.gps, origin, a.record);
    if (a.gps_wait_s > 0 && !gps->waitFirstFix(a.gps_wait_s))
      std::fprintf(stderr, "%s: no fix within %.1f s (%s); starting without one\n", gps->describe().c_str(),
                   a.gps_wait_s, gps->status().last_error.c_str());
  }
  ImuLog imu = a.imu.empty() ? ImuLog{} : readImuInput(a.imu);  // attitude, quaternion or accelerometer CSV
  // The pipeline, in its real-time mode.
  std::shared_ptr<const ViewSource> views = openViewSource(a.db_dir, cfg.folder);
  ViewRequest shape;
  shape.width = size.width;
  shape.height = size.height;
  shape.fov_deg = a.fov_deg > 0 ? a.fov_deg : cfg.camera.hfov_deg;
  if (a.fov_deg <= 0 && !cfg.camera.calibration.empty())
    shape.fov_deg =
        undistortedCamera(CameraIntrinsics::loadCalibration(cfg.camera.calibration), size.width, size.height)
            .hfovDeg();
  cfg.pose.mode = "causal";  // live: only fixes at or before each frame exist
  // Each fix as it comes (an epoch is committed when the next one begins), after the ones so far.
  Pipeline pipeline(cfg, PoseInterpolator(cfg.pose, {}, std::move(imu)), views, shape);
  if (gps) {
    // The feed's fixes are on the recording's clock (seconds since the run began); frames carry the steady
    // clock itself (the driver's CLOCK_MONOTONIC time stamps, or the file camera's pacing).
    gps->setSink([&pipeline, origin](const PoseSample& s) {
      PoseSample steady = s;
      steady.t_s += nsToS(origin);
      pipeline.addPose(steady);
    });
    // fixes committed between the copy and the sink: added now (addPose refuses what it has already)
    for (PoseSample s : gps->log().samples) {
      s.t_s += nsToS(origin);
      pipeline.addPose(s);
    }
  }
  // The feed outlives the pipeline: its sink is removed first, also when the run throws.
  struct SinkGuard {
    GpsFeed* feed;
    ~SinkGuard() {
      if (feed) feed->setSink(nullptr);
    }
  } sink_guard{gps.get()};
  RunOptions opt;
  opt.realtime = true;
  opt.use_graph = true;
  opt.out_dir = a.out;
  opt.trace_file = a.trace;
  opt.progress = a.progress;
  opt.stop = &g_run_stop;
  StopSignals signals;
  // q, Esc or closing the window stops the run as SIGINT does (it sets the same flag)
  std::unique_ptr<DisplaySink> display = a.display ? std::make_unique<DisplaySink>(&g_run_stop) : nullptr;
  opt.display = display.get();
  LiveRunSummary out;
  out.run = runPipeline(pipeline, *live, opt);
  if (recording) {
    recording->close();
    out.frames_recorded = recording->frames();
  }
  if (gps) {
    gps->stop();
    const PoseLog log = gps->log();
    const GpsdStatus st = gps->status();
    out.fixes = st.fixes;
    out.no_fix = st.no_fix;
    out.gps_connects = st.connects;
    out.poses_recorded = static_cast<std::int64_t>(log.samples.size());
    if (!a.record.empty() && !log.samples.empty())
      writePoseLog((fs::path(a.record) / "poses.csv").string(), log);
    out.run.json["gps"] = {{"source", gps->describe()},  {"fixes", st.fixes},
                           {"no_fix", st.no_fix},        {"no_fix_periods", st.no_fix_periods},
                           {"connects", st.connects},    {"bad_lines", st.bad_lines},
                           {"last_error", st.last_error}};
  }
  if (v4l2) out.camera_reconnects = v4l2->reconnects();
  out.run.json["camera"] = live->describe();
  out.run.json["camera_reconnects"] = out.camera_reconnects;
  if (recording)
    out.run.json["recorded"] = {
        {"dir", a.record}, {"frames", out.frames_recorded}, {"poses", out.poses_recorded}};
  writeJsonFile((fs::path(a.out) / "summary.json").string(), out.run.json);
  if (out.run.frames_in == 0 && out.run.end_reason != "stopped")
    throw std::runtime_error(out.run.end_reason == "end of stream" ? a.camera + ": no frames"
                                                                   : out.run.end_reason);
  return out;
}

void addRunCommand(CLI::App& app) {
  auto a = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "Run live: a camera and gpsd through the real-time pipeline");
  cmd->add_option("--camera", a->camera,
                  "V4L2 device (/dev/videoN), or a video file played as a live camera (paced by its time "
                  "stamps)");
  cmd->add_option("--frames-csv", a->frames_csv, "a video file's frame times (frame_index,pts_time_s)");
  cmd->add_option("--gps", a->gps, "gpsd to read fixes from: gpsd://HOST:PORT (default port 2947)");
  cmd->add_option("--gps-wait", a->gps_wait_s, "wait up to this many seconds for a first fix before starting")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--imu", a->imu,
                  "IMU log CSV: t_s,pitch_deg,roll_deg or t_s,qw,qx,qy,qz (body FRD -> NED) or t_s,ax,ay,az "
                  "(m/s^2, FRD); io/imu_input.h");
  cmd->add_option("--db,--db-dir", a->db_dir,
                  "database: an imagery store (.sqlite) or a folder with poses.csv")
      ->required();
  cmd->add_option("--out", a->out, "output folder (frames.jsonl, overlay.mp4, summary.json)");
  cmd->add_option("--record", a->record,
                  "record the raw stream and the fixes in the replay formats (video.mp4, frame_times.csv, "
                  "poses.csv, gpsd.jsonl)");
  cmd->add_option(
      "--size",
      [a](const std::vector<std::string>& v) {
        const auto x = v[0].find('x');
        if (x == std::string::npos) return false;
        a->width = std::stoi(v[0].substr(0, x));
        a->height = std::stoi(v[0].substr(x + 1));
        return a->width > 0 && a->height > 0;
      },
      "camera frame size WIDTHxHEIGHT (default 1280x720)");
  cmd->add_option("--fps", a->fps, "camera frame rate (default 30)")->check(CLI::PositiveNumber);
  cmd->add_option("--camera-format", a->camera_format, "auto, mjpeg or yuyv")
      ->check(CLI::IsMember({"auto", "mjpeg", "yuyv"}));
  cmd->add_option("--fov", a->fov_deg, "horizontal field of view of the camera in degrees")
      ->check(CLI::Range(1.0, 179.0));
  cmd->add_option("--trace", a->trace, "write a Chrome trace-event JSON");
  cmd->add_option("--config", a->config, "YAML config (default: built-in defaults = config/default.yaml)");
  cmd->add_option("--set", a->sets, "override a config value: section.key=value (repeatable)");
  cmd->add_flag("--display", a->display,
                "show each rendered frame in a window with its latency; q, Esc or closing it ends the run");
  cmd->add_flag("--no-progress{false}", a->progress, "no progress bar");
  cmd->callback([a]() {
    const LiveRunSummary s = runLive(*a);
    std::printf("\nframes in %lld, out %lld (relocalized %lld, propagated %lld, no overlay %lld); %s\n",
                static_cast<long long>(s.run.frames_in), static_cast<long long>(s.run.frames_out),
                static_cast<long long>(s.run.relocalized), static_cast<long long>(s.run.propagated),
                static_cast<long long>(s.run.no_overlay), s.run.end_reason.c_str());
    if (!a->gps.empty())
      std::printf("gps: %lld fixes, %lld without a fix, %lld connection(s)\n",
                  static_cast<long long>(s.fixes), static_cast<long long>(s.no_fix),
                  static_cast<long long>(s.gps_connects));
    if (s.run.json.contains("display")) std::printf("display: %s\n", s.run.json["display"].dump().c_str());
    if (!a->record.empty())
      std::printf("recorded %lld frames and %lld fixes to %s\n", static_cast<long long>(s.frames_recorded),
                  static_cast<long long>(s.poses_recorded), a->record.c_str());
    std::printf("outputs in %s\n", a->out.c_str());
    if (s.run.end_reason != "end of stream" && s.run.end_reason != "stopped") {
      std::fprintf(stderr, "safedrive run: %s\n", s.run.end_reason.c_str());
      throw CLI::RuntimeError(1);
    }
  });
}

}  // namespace sd
