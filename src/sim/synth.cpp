#include "sim/synth.h"

#include <tbb/parallel_for.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>

#include "core/camera.h"
#include "core/time.h"
#include "sim/renderer.h"
#include "sim/rng.h"
#include "sim/scene.h"
#include "sim/trajectory.h"
#include "sim/truth.h"
#include "sim/world.h"

namespace sd::sim {

namespace fs = std::filesystem;

void SynthConfig::read(ConfigReader& r) {
  r.section("world", world);
  r.section("conditions", conditions);
  r.section("db_conditions", db_conditions);
  r.section("database", database);
  r.section("live", live);
  r.section("gps", gps);
  r.section("imu", imu);
  r.section("panoramas", panoramas);
  r.section("truth", truth);
  r.finish();
}

namespace {
template <class Opt>
void dumpSection(std::ostringstream& os, const char* name, const Opt& opt) {
  ConfigDumper d;
  const_cast<Opt&>(opt).visit(d);
  os << name << ":\n";
  for (const auto& [k, v] : d.items) {
    const bool text =
        !v.empty() && (std::isalpha(static_cast<unsigned char>(v[0])) && v != "true" && v != "false");
    os << "  " << k << ": " << (text ? "\"" + v + "\"" : v) << "\n";
  }
}

std::string exeDir() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string() : p.parent_path().string();
}

void writeText(const fs::path& p, const std::string& text) {
  std::ofstream f(p, std::ios::binary);
  if (!f) throw std::runtime_error(p.string() + ": cannot write");
  f << text;
}

void writeImage(const fs::path& p, const cv::Mat& img, const std::vector<int>& params = {}) {
  bool ok = false;
  try {
    ok = cv::imwrite(p.string(), img, params);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(p.string() + ": cannot write image: " + e.what());
  }
  if (!ok) throw std::runtime_error(p.string() + ": cannot write image");
}

std::string num(const char* fmt, double v) {
  char b[64];
  std::snprintf(b, sizeof b, fmt, v);
  return b;
}

std::string frameName(int i) {
  char b[16];
  std::snprintf(b, sizeof b, "%06d", i);
  return b;
}

cv::Mat depthCm(const cv::Mat& depth) {
  cv::Mat out;
  depth.convertTo(out, CV_16U, 100.0);
  return out;
}

class Progress {
 public:
  Progress(const ProgressFn& fn, double total) : fn_(fn), total_(total) {}
  void add(const std::string& phase, double units) {
    if (!fn_) return;
    std::lock_guard<std::mutex> lock(mu_);
    done_ += units;
    fn_(phase, std::min(1.0, done_ / total_));
  }

 private:
  const ProgressFn& fn_;
  double total_, done_ = 0;
  std::mutex mu_;
};

// One rendered view and its truth files.
TruthFrame renderView(const Renderer& renderer, const GeoPose& pose, const CameraIntrinsics& K,
                      const ConditionOptions& cond, std::uint64_t frame_seed, const TruthOptions& topt,
                      const fs::path& out, const std::string& kind, int index, cv::Mat& image) {
  const World& world = renderer.scene().world();
  const RenderOutput r = renderer.render(pose, K, cond, frame_seed);
  image = r.image;
  TruthFrame t;
  t.frame = index;
  t.pose = pose;
  const Eigen::Vector3d p = world.toEnu(pose);
  const GroundInfo g = world.road().ground(p.x(), p.y());
  t.station_m = g.s;
  t.lateral_m = g.d;
  t.fov_deg = K.hfovDeg();
  t.width = K.width;
  t.height = K.height;
  const std::string base = "truth/" + kind + "/" + frameName(index);
  const cv::Mat mask = r.marker != 0;
  t.mask = base + "_mask.png";
  writeImage(out / t.mask, mask);
  if (topt.write_labels) {
    t.labels = base + "_labels.png";
    writeImage(out / t.labels, r.marker);
  }
  if (topt.write_depth) writeImage(out / (base + "_depth.png"), depthCm(r.depth));
  t.paint_px = cv::countNonZero(mask);
  t.lanes = truthLanes(world, pose, K, r.depth);
  return t;
}

void writeJsonl(const fs::path& p, const std::vector<TruthFrame>& frames) {
  std::string text;
  for (const TruthFrame& f : frames) text += truthToJson(f).dump() + "\n";
  writeText(p, text);
}

void encodeVideo(const fs::path& live, double fps, int crf) {
  // x264 in one thread with bit-exact muxing, no metadata: the same frames give the same bytes.
  const std::string cmd =
      "ffmpeg -nostdin -hide_banner -loglevel error -y -framerate " + num("%.6f", fps) + " -i '" +
      (live / "frames" / "%06d.png").string() + "' -c:v libx264 -preset veryfast -crf " +
      std::to_string(crf) +
      " -pix_fmt yuv420p -threads 1 -x264-params threads=1 -fflags +bitexact -flags:v +bitexact "
      "-map_metadata -1 '" +
      (live / "video.mp4").string() + "' 2>&1";
  const int rc = std::system(cmd.c_str());
  if (rc != 0)
    throw std::runtime_error("ffmpeg failed (exit " + std::to_string(rc) + ") writing " +
                             (live / "video.mp4").string() + "; set live.video=false to skip the video");
}

}  // namespace

std::string SynthConfig::yaml() const {
  std::ostringstream os;
  os << "%YAML:1.0\n---\n# safedrive synth: effective settings (seed " << seed << ")\n";
  dumpSection(os, "world", world);
  dumpSection(os, "conditions", conditions);
  dumpSection(os, "db_conditions", db_conditions);
  dumpSection(os, "database", database);
  dumpSection(os, "live", live);
  dumpSection(os, "gps", gps);
  dumpSection(os, "imu", imu);
  dumpSection(os, "panoramas", panoramas);
  dumpSection(os, "truth", truth);
  return os.str();
}

std::string findScenario(const std::string& name) {
  if (name.empty() || name == "default") return {};
  if (name.find('/') != std::string::npos || (name.size() > 5 && name.substr(name.size() - 5) == ".yaml")) {
    if (!fs::exists(name)) throw std::runtime_error(name + ": scenario file not found");
    return name;
  }
  std::vector<fs::path> places;
  if (const char* env = std::getenv("SAFEDRIVE_SCENARIOS")) places.emplace_back(env);
  places.emplace_back("config/scenarios");
  const std::string exe = exeDir();
  if (!exe.empty()) {
    places.push_back(fs::path(exe) / "config" / "scenarios");
    places.push_back(fs::path(exe) / ".." / "config" / "scenarios");
    places.push_back(fs::path(exe) / ".." / ".." / "config" / "scenarios");
    places.push_back(fs::path(exe) / ".." / "share" / "safedrive" / "scenarios");
  }
  std::string looked;
  for (const fs::path& p : places) {
    const fs::path f = p / (name + ".yaml");
    if (fs::exists(f)) return f.lexically_normal().string();
    looked += (looked.empty() ? "" : ", ") + f.string();
  }
  if (name == "clear") return {};  // the defaults are the clear scenario
  throw std::runtime_error("scenario '" + name + "' not found (looked in " + looked + ")");
}

SynthConfig loadScenario(const std::string& name, const std::vector<std::string>& overrides,
                         std::uint64_t seed) {
  ConfigReader r(findScenario(name));
  for (const std::string& o : overrides) r.addOverride(o);
  SynthConfig c;
  c.seed = seed;
  c.read(r);
  return c;
}

SynthSummary synthesize(const SynthConfig& cfg, const std::string& out_dir, const ProgressFn& progress_fn) {
  Stopwatch clock;
  const fs::path out(out_dir);
  for (const char* d : {"db", "panoramas", "live/frames", "truth/db", "truth/live"})
    fs::create_directories(out / d);
  auto world = std::make_shared<const World>(cfg.world, cfg.seed);
  const RoadGeometry& road = world->road();
  const Scene db_scene(world, hashCombine(cfg.seed, hashName("db")));
  const Scene live_scene(world, hashCombine(cfg.seed, hashName("live")));
  const Scene pano_scene(world, hashCombine(cfg.seed, hashName("pano")));
  const Renderer db_r(db_scene), live_r(live_scene), pano_r(pano_scene);

  // Work plan.
  const DatabaseOptions& dbo = cfg.database;
  const double db_end = dbo.end_m < 0 ? road.length() : std::min(dbo.end_m, road.length());
  const int n_db = static_cast<int>(std::floor((db_end - dbo.start_m) / dbo.spacing_m + 1e-9)) + 1;
  const PanoramaOptions& po = cfg.panoramas;
  const int n_pano = po.enabled ? static_cast<int>(std::floor(road.length() / po.spacing_m + 1e-9)) + 1 : 0;
  const LiveOptions& lo = cfg.live;
  const int n_live = lo.frames;
  const double frame_px = static_cast<double>(lo.width) * lo.height;
  const double pano_units = static_cast<double>(po.width) * (po.width / 2) / frame_px;
  const double db_units = static_cast<double>(dbo.width) * dbo.height / frame_px;
  Progress progress(progress_fn,
                    n_db * db_units + n_pano * pano_units + n_live + (lo.video ? n_live * 0.1 : 0) + 1);

  writeText(out / "scenario.yaml", cfg.yaml());

  // Database drive: clear, dense, along the lane centre.
  const CameraIntrinsics Kdb = CameraIntrinsics::fromFov(dbo.fov_deg, dbo.width, dbo.height);
  std::vector<TruthFrame> db_truth(static_cast<std::size_t>(n_db));
  tbb::parallel_for(0, n_db, [&](int i) {
    const double s = dbo.start_m + i * dbo.spacing_m;
    const GeoPose pose = world->poseOnRoad(s, dbo.lateral_m, dbo.camera_height_m, 0.0, dbo.pitch_deg, 0.0);
    cv::Mat img;
    TruthFrame t = renderView(db_r, pose, Kdb, cfg.db_conditions,
                              hashCombine(cfg.seed, hashName("dbframe"), i), cfg.truth, out, "db", i, img);
    t.image = "db/" + frameName(i) + "." + dbo.format;
    if (dbo.format == "jpg")
      writeImage(out / t.image, img, {cv::IMWRITE_JPEG_QUALITY, dbo.jpeg_quality});
    else
      writeImage(out / t.image, img);
    db_truth[static_cast<std::size_t>(i)] = std::move(t);
    progress.add("database", db_units);
  });
  {
    // alt is the GPS-style altitude; the camera's height above the road is its own column.
    std::string csv = "file,lat,lon,heading,pitch,fov,alt,roll,camera_height_m\n";
    for (const TruthFrame& t : db_truth)
      csv += frameName(t.frame) + "." + dbo.format + "," + num("%.9f", t.pose.lat_deg) + "," +
             num("%.9f", t.pose.lon_deg) + "," + num("%.6f", t.pose.heading_deg) + "," +
             num("%.6f", t.pose.pitch_deg) + "," + num("%.6f", dbo.fov_deg) + "," +
             num("%.3f", t.pose.alt_m) + "," + num("%.6f", t.pose.roll_deg) + "," +
             num("%.3f", dbo.camera_height_m) + "\n";
    writeText(out / "db" / "poses.csv", csv);
    writeJsonl(out / "truth" / "db.jsonl", db_truth);
  }

  // Panoramas of a Street View car.
  if (n_pano > 0) {
    std::vector<std::string> rows(static_cast<std::size_t>(n_pano));
    tbb::parallel_for(0, n_pano, [&](int i) {
      const double s = i * po.spacing_m;
      const GeoPose pose = world->poseOnRoad(s, po.lateral_m, po.camera_height_m, 0.0, 0.0, 0.0);
      const RenderOutput r = pano_r.renderPanorama(pose, po.width, cfg.db_conditions,
                                                   hashCombine(cfg.seed, hashName("panoframe"), i));
      char id[32];
      std::snprintf(id, sizeof id, "pano_%04d", i);
      const std::string file = std::string(id) + ".jpg";
      writeImage(out / "panoramas" / file, r.image, {cv::IMWRITE_JPEG_QUALITY, po.jpeg_quality});
      rows[static_cast<std::size_t>(i)] = std::string(id) + "," + file + "," + num("%.9f", pose.lat_deg) +
                                          "," + num("%.9f", pose.lon_deg) + "," + num("%.3f", pose.alt_m) +
                                          "," + num("%.6f", pose.heading_deg) + "," + num("%.3f", s) + "\n";
      progress.add("panoramas", pano_units);
    });
    std::string csv = "pano_id,file,lat,lon,alt,heading,station_m\n";
    for (const auto& r : rows) csv += r;
    writeText(out / "panoramas" / "index.csv", csv);
  }

  // Live drive: degraded, its own trajectory, recorded like a phone would.
  const LiveTrajectory traj(*world, lo, cfg.seed);
  const CameraIntrinsics Klive = CameraIntrinsics::fromFov(lo.fov_deg, lo.width, lo.height);
  std::vector<TruthFrame> live_truth(static_cast<std::size_t>(n_live));
  tbb::parallel_for(0, n_live, [&](int i) {
    const double t = i / lo.fps;
    const TrajectorySample s = traj.at(t);
    cv::Mat img;
    TruthFrame tf =
        renderView(live_r, s.pose, Klive, cfg.conditions, hashCombine(cfg.seed, hashName("liveframe"), i),
                   cfg.truth, out, "live", i, img);
    tf.t_s = t;
    tf.image = "live/frames/" + frameName(i) + ".png";
    writeImage(out / tf.image, img);
    live_truth[static_cast<std::size_t>(i)] = std::move(tf);
    progress.add("live", 1.0);
  });
  writeJsonl(out / "truth" / "live.jsonl", live_truth);
  {
    std::string csv = "frame_index,pts_time_s\n";
    for (int i = 0; i < n_live; ++i) csv += std::to_string(i) + "," + num("%.6f", i / lo.fps) + "\n";
    writeText(out / "live" / "frame_times.csv", csv);
  }
  writeGpsCsv((out / "live" / "gps.csv").string(), simulateGps(*world, traj, cfg.gps, cfg.seed));
  writeImuCsv((out / "live" / "imu.csv").string(), simulateImu(traj, cfg.imu, cfg.seed));
  if (lo.video) {
    encodeVideo(out / "live", lo.fps, lo.video_crf);
    progress.add("video", n_live * 0.1);
  }

  // World description for readers of the truth.
  {
    nlohmann::json legend = nlohmann::json::object();
    for (int m = 1; m <= kWord; ++m) legend[std::to_string(m)] = markerName(m);
    nlohmann::json lines = nlohmann::json::array();
    for (const LaneLine& l : road.laneLines())
      lines.push_back({{"id", l.id},
                       {"offset_m", l.d},
                       {"color", l.yellow ? "yellow" : "white"},
                       {"style", l.dashed ? "dashed" : "solid"}});
    nlohmann::json w = {{"origin", {{"lat", cfg.world.origin_lat_deg}, {"lon", cfg.world.origin_lon_deg}}},
                        {"seed", cfg.seed},
                        {"road_length_m", road.length()},
                        {"intersection_station_m", cfg.world.intersection_station_m},
                        {"lane_lines", lines},
                        {"marker_classes", legend},
                        {"live_frames", n_live},
                        {"db_images", n_db},
                        {"panoramas", n_pano}};
    writeText(out / "truth" / "world.json", w.dump(2) + "\n");
  }
  progress.add("done", 1.0);
  SynthSummary sum;
  sum.db_images = n_db;
  sum.panoramas = n_pano;
  sum.live_frames = n_live;
  sum.seconds = clock.ms() / 1000.0;
  return sum;
}

}  // namespace sd::sim
