#include "app/cmd_db.h"

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/geodesy.h"
#include "core/progress.h"
#include "core/time.h"
#include "io/csv.h"
#include "io/imagery_store.h"
#include "io/imu_input.h"
#include "io/mapillary_provider.h"
#include "io/pose_log.h"
#include "io/poses/registry.h"
#include "io/streetview_provider.h"
#include "io/video_frame_source.h"
#include "pipeline/config_loader.h"
#include "stages/pose_interpolator.h"

namespace sd {

namespace fs = std::filesystem;

namespace {

std::string readBytes(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot open for reading");
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

std::string encodeJpeg(const cv::Mat& img, int quality, const std::string& what) {
  std::vector<unsigned char> buf;
  if (!cv::imencode(".jpg", img, buf, {cv::IMWRITE_JPEG_QUALITY, quality}))
    throw std::runtime_error(what + ": cannot encode as JPEG");
  return std::string(buf.begin(), buf.end());
}

// The crash-safety test holds a build here (after N committed batches, with the next batch half written and
// its transaction open) until it kills the process. Unset in normal use.
int holdAfterBatches() {
  const char* v = std::getenv("SAFEDRIVE_TEST_HOLD_AFTER_BATCHES");
  return v && *v ? std::atoi(v) : 0;
}

[[noreturn]] void holdForKill(int batches) {
  std::fprintf(stderr, "\nholding after %d batches\n", batches);
  std::fflush(stderr);
  char c;
  while (true)
    if (::read(STDIN_FILENO, &c, 1) <= 0) ::pause();
}

}  // namespace

DbBuildSummary runDbBuild(const DbBuildArgs& a) {
  if (!(a.every_m > 0)) throw std::runtime_error("db build: --every-m must be > 0");
  Stopwatch clock;
  const SafeDriveConfig cfg = loadConfig(a.config);
  VideoFrameSource video(a.video, a.frames_csv);
  PoseLog poses = readPoseLog(a.poses);
  ImuInputOptions imu_opt;  // any layout of io/imu_input.h; an accelerometer's forward acceleration taken out
  imu_opt.speed_log = &poses;
  ImuLog imu = a.imu.empty() ? ImuLog{} : readImuInput(a.imu, imu_opt);
  PoseInterpolator interp(cfg.pose, std::move(poses), std::move(imu));
  const double fov = a.fov_deg > 0 ? a.fov_deg : cfg.camera.hfov_deg;
  const std::string source = a.source.empty() ? "drive:" + fs::path(a.video).filename().string() : a.source;
  if (!fs::path(a.out).parent_path().empty()) fs::create_directories(fs::path(a.out).parent_path());
  ImageryStore store(a.out, ImageryStore::Mode::kCreate);
  ImageryStore::Batch batch(store, a.batch);
  const int hold = holdAfterBatches();
  DbBuildSummary sum;
  const long long total = video.frameCount().value_or(0);
  ProgressBar bar("db build", a.progress);
  std::optional<GeoPose> last;
  int in_batch = 0;
  while (true) {
    FrameRead r = video.read();
    if (r.status == FrameStatus::kEnd) break;
    if (r.status == FrameStatus::kError) throw std::runtime_error(r.error);
    ++sum.frames;
    bar.update(sum.frames, total);
    const PoseLookup p = interp.at(r.frame->t_media_ns);
    if (!p.ok()) {
      ++sum.no_pose;
      continue;
    }
    const GeoPose& g = *p.pose;
    if (last && distanceM(last->lat_deg, last->lon_deg, g.lat_deg, g.lon_deg) < a.every_m) continue;
    last = g;
    char key[32];
    std::snprintf(key, sizeof key, "frame %06llu", static_cast<unsigned long long>(r.frame->seq));
    if (store.contains(source, key)) {  // resuming an interrupted build
      ++sum.skipped_existing;
      continue;
    }
    StoredView v;
    v.lat_deg = g.lat_deg;
    v.lon_deg = g.lon_deg;
    v.alt_m = g.alt_m;
    v.heading_deg = wrap360(g.heading_deg);
    v.pitch_deg = g.pitch_deg;
    v.roll_deg = g.roll_deg;
    v.camera_height_m = a.camera_height_m;
    v.fov_deg = fov;
    v.width = r.frame->image.cols;
    v.height = r.frame->image.rows;
    v.source = source;
    v.source_key = key;
    v.licence = a.licence;
    v.jpeg = encodeJpeg(r.frame->image, a.jpeg_quality, a.video + " " + key);
    if (batch.add(v)) ++sum.stored;
    in_batch = (in_batch + 1) % std::max(1, a.batch);
    if (hold > 0 && batch.committedBatches() >= hold && in_batch == std::max(1, a.batch / 2))
      holdForKill(batch.committedBatches());
  }
  batch.commit();
  sum.seconds = clock.ms() / 1000.0;
  return sum;
}

long long runDbImport(const DbImportArgs& a) {
  const std::string csv_path = a.poses.empty() ? (fs::path(a.dir) / "poses.csv").string() : a.poses;
  CsvReader csv(csv_path);
  const int c_file = csv.column("file"), c_lat = csv.column("lat"), c_lon = csv.column("lon");
  const auto c_head = csv.findAnyColumn({"heading", "heading_deg"});
  const auto c_pitch = csv.findAnyColumn({"pitch", "pitch_deg"});
  const auto c_roll = csv.findAnyColumn({"roll", "roll_deg"});
  const auto c_alt = csv.findAnyColumn({"alt", "alt_m"});
  const auto c_fov = csv.findAnyColumn({"fov", "fov_deg"});
  const auto c_height = csv.findColumn("camera_height_m");
  const auto c_time = csv.findColumn("captured_at_ms");
  const auto c_pano_id = csv.findColumn("pano_id");
  const auto c_pano = csv.findAnyColumn({"panorama", "is_pano"});
  if (!c_head) throw std::runtime_error(csv_path + ":1: missing column 'heading'");
  const std::string source =
      a.source.empty() ? "import:" + fs::path(a.dir).lexically_normal().filename().string() : a.source;
  if (!fs::path(a.out).parent_path().empty()) fs::create_directories(fs::path(a.out).parent_path());
  ImageryStore store(a.out, ImageryStore::Mode::kCreate);
  ImageryStore::Batch batch(store, a.batch);
  long long added = 0, rows = 0, panos = 0, total = 0;
  {
    std::ifstream count_in(csv_path);
    std::string l;
    while (std::getline(count_in, l))
      if (l.find_first_not_of(" \t\r") != std::string::npos) ++total;
    total = std::max(0LL, total - 1);  // the header
  }
  ProgressBar bar("db import", a.progress);
  while (csv.next()) {
    ++rows;
    StoredView v;
    const std::string file = csv.text(c_file);
    const std::string path = (fs::path(a.dir) / file).string();
    v.lat_deg = csv.number(c_lat);
    v.lon_deg = csv.number(c_lon);
    v.heading_deg = wrap360(csv.number(*c_head));
    if (c_pitch) v.pitch_deg = csv.optionalNumber(*c_pitch).value_or(0.0);
    if (c_roll) v.roll_deg = csv.optionalNumber(*c_roll).value_or(0.0);
    if (c_alt) v.alt_m = csv.optionalNumber(*c_alt).value_or(0.0);
    if (c_height) v.camera_height_m = csv.optionalNumber(*c_height).value_or(0.0);
    if (c_time) v.captured_at_ms = static_cast<std::int64_t>(csv.optionalNumber(*c_time).value_or(0.0));
    if (std::abs(v.lat_deg) > 90 || std::abs(v.lon_deg) > 180)
      throw std::runtime_error(csv.whereLine() + ": latitude/longitude out of range");
    // A panorama: a pano_id column, a panorama column saying 1, or no fov (an image of the whole sphere).
    v.panorama = c_pano_id.has_value() || (c_pano && csv.optionalNumber(*c_pano).value_or(0) != 0) ||
                 (!c_fov && a.fov_deg <= 0);
    if (!v.panorama) {
      v.fov_deg = c_fov ? csv.number(*c_fov) : a.fov_deg;
      if (!(v.fov_deg > 1 && v.fov_deg < 179))
        throw std::runtime_error(csv.whereLine() + ": fov must be in (1, 179) degrees");
    }
    v.source = source;
    v.source_key = c_pano_id ? csv.text(*c_pano_id) : file;
    v.licence = a.licence;
    // A JPEG is stored as it is (the folder's pixels exactly); other formats are encoded once.
    std::string bytes = readBytes(path);
    std::string why;
    cv::Mat img = decodeViewBlob(bytes, std::int64_t{1} << 28, &why);
    if (img.empty()) {
      img = cv::imread(path, cv::IMREAD_COLOR);
      if (img.empty()) throw std::runtime_error(csv.whereLine() + ": " + path + ": cannot decode: " + why);
      bytes = encodeJpeg(img, 95, path);
    }
    if (v.panorama && img.cols != 2 * img.rows)
      throw std::runtime_error(csv.whereLine() + ": " + path + " is a panorama row but is " +
                               std::to_string(img.cols) + "x" + std::to_string(img.rows) + ", not 2:1");
    v.width = img.cols;
    v.height = img.rows;
    v.jpeg = std::move(bytes);
    if (batch.add(v)) {
      ++added;
      panos += v.panorama ? 1 : 0;
    }
    bar.update(rows, total);
  }
  batch.commit();
  if (a.verbose)
    std::printf("db import: %lld rows of %s, %lld new views (%lld panoramas) in %s (%lld in all)\n", rows,
                csv_path.c_str(), added, panos, a.out.c_str(), static_cast<long long>(store.count()));
  return added;
}

DbFetchSummary runDbFetch(const DbFetchArgs& a, ImageryProvider& provider) {
  if (!(a.every_m > 0)) throw std::runtime_error("db fetch: --every-m must be > 0");
  if (a.width < 16 || a.height < 16) throw std::runtime_error("db fetch: --size must be at least 16x16");
  Stopwatch clock;
  const SafeDriveConfig cfg = loadConfig(a.config, a.sets);
  const PoseReadResult route = readPoses(a.route, a.route_format);
  const std::vector<RoutePoint> points = sampleRoute(route.poses, a.every_m);
  if (!fs::path(a.out).parent_path().empty()) fs::create_directories(fs::path(a.out).parent_path());
  ImageryStore store(a.out, ImageryStore::Mode::kCreate);
  const std::string cmd = "db fetch-" + provider.source();
  DbFetchSummary sum;
  sum.points = static_cast<long long>(points.size());
  ProgressBar bar(cmd, a.progress);
  constexpr std::size_t kKeepFailures = 5;
  for (std::size_t i = 0; i < points.size(); ++i) {
    ProviderRequest req;
    req.lat_deg = points[i].lat_deg;
    req.lon_deg = points[i].lon_deg;
    req.heading_deg = points[i].heading_deg;
    req.pitch_deg = a.pitch_deg;
    req.fov_deg = a.fov_deg > 0 ? a.fov_deg : cfg.camera.hfov_deg;
    req.width = a.width;
    req.height = a.height;
    const FetchOutcome o = provider.fetchInto(req, store);
    sum.stored += o.stored;
    sum.already += o.already;
    switch (o.status) {
      case FetchStatus::kStored:
      case FetchStatus::kAlready:
        break;
      case FetchStatus::kNoImagery:
        ++sum.no_imagery;
        break;
      case FetchStatus::kFailed:
      case FetchStatus::kDenied:
      case FetchStatus::kOverQuota:
        ++sum.failed;
        if (sum.failures.size() < kKeepFailures) sum.failures.push_back(o.message);
        break;
    }
    bar.update(static_cast<long long>(i + 1), sum.points);
    if (o.status == FetchStatus::kDenied || o.status == FetchStatus::kOverQuota) {
      sum.stopped = o.message;
      sum.not_tried = sum.points - static_cast<long long>(i + 1);
      break;
    }
  }
  sum.requests = provider.requests();
  sum.seconds = clock.ms() / 1000.0;
  if (sum.stored == 0 && sum.already == 0) {
    std::string msg = cmd + ": nothing could be fetched along " + a.route + " (" +
                      std::to_string(sum.points) + " points: " + std::to_string(sum.no_imagery) +
                      " without imagery, " + std::to_string(sum.failed) + " failed";
    if (sum.not_tried) msg += ", " + std::to_string(sum.not_tried) + " not tried";
    msg += ")";
    if (!sum.stopped.empty())
      msg += "; stopped: " + sum.stopped;
    else if (!sum.failures.empty())
      msg += "; first failure: " + sum.failures.front();
    throw std::runtime_error(msg);
  }
  return sum;
}

namespace {

void printFetchSummary(const std::string& cmd, const DbFetchSummary& s, const std::string& out) {
  for (const auto& f : s.failures) std::fprintf(stderr, "%s: %s\n", cmd.c_str(), f.c_str());
  if (!s.stopped.empty()) std::fprintf(stderr, "%s: stopped early: %s\n", cmd.c_str(), s.stopped.c_str());
  std::printf(
      "%s: %lld route points: %lld views stored, %lld already stored, %lld points without imagery, %lld "
      "failed, %lld not tried; %lld HTTP requests in %.1f s -> %s\n",
      cmd.c_str(), s.points, s.stored, s.already, s.no_imagery, s.failed, s.not_tried, s.requests, s.seconds,
      out.c_str());
}

// The options of fetch-gsv and fetch-mapillary, one set for both.
void addFetchOptions(CLI::App* c, DbFetchArgs& f) {
  c->add_option("--route", f.route, "the route: GPX or a pose log (poses CSV, NMEA, ...)")
      ->required()
      ->check(CLI::ExistingPath);
  c->add_option("--route-format", f.route_format, "format of the route (auto: detected)")
      ->capture_default_str();
  c->add_option("--out", f.out, "the store (.sqlite): created, or filled further without duplicates")
      ->required();
  c->add_option("--every-m", f.every_m, "a request every this many metres along the route")
      ->capture_default_str();
  c->add_option("--fov", f.fov_deg, "horizontal fov of the live camera (default: the config's camera)");
  c->add_option("--width", f.width, "the live camera's frame width")->capture_default_str();
  c->add_option("--height", f.height, "the live camera's frame height")->capture_default_str();
  c->add_option("--pitch", f.pitch_deg, "pitch of the requested views in degrees")->capture_default_str();
  c->add_option("--base-url", f.base_url, "the service's base URL (default: the config's)");
  c->add_option("--config", f.config, "YAML config (camera, streetview and mapillary sections)");
  c->add_option("--set", f.sets, "override a config value: section.key=value (repeatable)");
  c->add_flag("--no-progress{false}", f.progress, "no progress bar");
}

void writeCoveragePng(const ImageryStore& store, const std::string& png) {
  const std::vector<StoredView> views = store.all();
  const int W = 900, H = 900, margin = 30;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  if (!views.empty()) {
    const LocalEnu enu(views.front().lat_deg, views.front().lon_deg);
    std::vector<Eigen::Vector3d> p;
    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (const auto& v : views) {
      p.push_back(enu.toEnu(v.lat_deg, v.lon_deg));
      x0 = std::min(x0, p.back().x());
      x1 = std::max(x1, p.back().x());
      y0 = std::min(y0, p.back().y());
      y1 = std::max(y1, p.back().y());
    }
    const double span = std::max({x1 - x0, y1 - y0, 10.0});
    const double s = (W - 2 * margin) / span;
    const double tick = std::max(6.0, 0.025 * W);
    for (std::size_t i = 0; i < views.size(); ++i) {
      const cv::Point2d c(margin + (p[i].x() - x0) * s, H - margin - (p[i].y() - y0) * s);
      if (views[i].panorama) {
        cv::circle(img, c, 4, cv::Scalar(0, 140, 255), 1, cv::LINE_AA);
      } else {
        const double h = views[i].heading_deg * M_PI / 180.0;
        const cv::Point2d d(std::sin(h) * tick, -std::cos(h) * tick);
        cv::line(img, c, c + d, cv::Scalar(200, 80, 0), 1, cv::LINE_AA);
        cv::circle(img, c, 2, cv::Scalar(0, 0, 0), cv::FILLED, cv::LINE_AA);
      }
    }
    char label[128];
    std::snprintf(label, sizeof label, "%zu views, %.0f m x %.0f m (north up)", views.size(), x1 - x0,
                  y1 - y0);
    cv::putText(img, label, {margin, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  if (!cv::imwrite(png, img)) throw std::runtime_error(png + ": cannot write the coverage image");
}

void runInfo(const std::string& path, std::string png) {
  const ImageryStore store(path, ImageryStore::Mode::kReadOnly);
  const StoreInfo s = store.info();
  std::printf("%s: SafeDrive imagery store, schema version %d\n", path.c_str(), s.schema_version);
  std::printf("  views %lld (%lld perspective, %lld panoramas), %.1f MB of images, %lld derived entries\n",
              static_cast<long long>(s.images), static_cast<long long>(s.images - s.panoramas),
              static_cast<long long>(s.panoramas), s.bytes / 1e6, static_cast<long long>(s.derived));
  if (s.images > 0) {
    const double ns = distanceM(s.min_lat, s.min_lon, s.max_lat, s.min_lon);
    const double ew = distanceM(s.min_lat, s.min_lon, s.min_lat, s.max_lon);
    std::printf("  extent lat %.7f .. %.7f, lon %.7f .. %.7f (%.0f m north-south, %.0f m east-west)\n",
                s.min_lat, s.max_lat, s.min_lon, s.max_lon, ns, ew);
  }
  for (const auto& [src, n] : s.sources)
    std::printf("  source %s: %lld views\n", src.c_str(), static_cast<long long>(n));
  if (png.empty()) png = path + ".coverage.png";
  writeCoveragePng(store, png);
  std::printf("  coverage: %s\n", png.c_str());
}

int runCheck(const std::string& path, bool progress) {
  const ImageryStore store(path, ImageryStore::Mode::kReadOnly);
  ProgressBar bar("db check", progress);
  const StoreCheck c = store.check([&](std::int64_t done, std::int64_t total) { bar.update(done, total); });
  for (const auto& p : c.problems) std::printf("%s: %s\n", path.c_str(), p.c_str());
  if (!c.problems.empty()) {
    std::fprintf(stderr, "safedrive db check: %s: %zu problems\n", path.c_str(), c.problems.size());
    return 1;
  }
  std::printf("%s: ok (%lld views decoded, integrity, R*Tree and references checked)\n", path.c_str(),
              static_cast<long long>(c.images_checked));
  return 0;
}

}  // namespace

void addDbCommand(CLI::App& app) {
  CLI::App* db = app.add_subcommand("db", "Build, fill and inspect an imagery store (one SQLite file)");
  db->require_subcommand(1);

  auto b = std::make_shared<DbBuildArgs>();
  CLI::App* build =
      db->add_subcommand("build", "Store the frames of an earlier clear drive, one every --every-m");
  build->add_option("--video", b->video, "video of the drive")->required()->check(CLI::ExistingFile);
  build->add_option("--frames-csv", b->frames_csv, "per-frame time stamps (frame_index,pts_time_s)");
  build->add_option("--poses", b->poses, "pose log CSV (t_s,lat,lon[,heading_deg,...])")->required();
  build->add_option("--imu", b->imu,
                    "IMU log CSV: t_s,pitch_deg,roll_deg or t_s,qw,qx,qy,qz or t_s,ax,ay,az");
  build->add_option("--out", b->out, "the store (.sqlite): created, or resumed without duplicates")
      ->required();
  build->add_option("--every-m", b->every_m, "distance between stored frames in metres")
      ->capture_default_str();
  build->add_option("--fov", b->fov_deg, "horizontal fov of the drive's camera (default: the config's)");
  build->add_option("--camera-height", b->camera_height_m,
                    "camera height above the road in metres (0 = unknown)");
  build->add_option("--source", b->source, "source name (default drive:<video file name>)");
  build->add_option("--licence", b->licence, "licence of the imagery");
  build->add_option("--batch", b->batch, "views per transaction (a crash loses at most one batch)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  build->add_option("--config", b->config, "YAML config (pose interpolation, camera)");
  build->add_flag("--no-progress{false}", b->progress, "no progress bar");
  build->callback([b]() {
    const DbBuildSummary s = runDbBuild(*b);
    std::printf(
        "db build: %lld frames, %lld views stored (%lld already there, %lld without a pose) in %.1f s "
        "(%.1f views/s) -> %s\n",
        s.frames, s.stored, s.skipped_existing, s.no_pose, s.seconds,
        s.seconds > 0 ? s.stored / s.seconds : 0.0, b->out.c_str());
  });

  auto im = std::make_shared<DbImportArgs>();
  CLI::App* imp = db->add_subcommand("import", "Import a folder of images or panoramas with their poses CSV");
  imp->add_option("--dir", im->dir, "folder of the images")->required()->check(CLI::ExistingDirectory);
  imp->add_option("--poses", im->poses,
                  "CSV: file,lat,lon,heading[,pitch,roll,alt,fov,camera_height_m,captured_at_ms]; panoramas: "
                  "a pano_id column or no fov (default DIR/poses.csv)");
  imp->add_option("--out", im->out, "the store (.sqlite)")->required();
  imp->add_option("--fov", im->fov_deg, "fov of every image when the CSV has no fov column");
  imp->add_option("--source", im->source, "source name (default import:<folder name>)");
  imp->add_option("--licence", im->licence, "licence of the imagery");
  imp->add_flag("--no-progress{false}", im->progress, "no progress bar");
  imp->callback([im]() { runDbImport(*im); });

  auto info_path = std::make_shared<std::string>();
  auto info_png = std::make_shared<std::string>();
  CLI::App* info = db->add_subcommand("info", "Counts, extent, sources and a coverage PNG of a store");
  info->add_option("store", *info_path, "the store")->required();
  info->add_option("--png", *info_png, "coverage image (default STORE.coverage.png)");
  info->callback([info_path, info_png]() { runInfo(*info_path, *info_png); });

  auto gsv = std::make_shared<DbFetchArgs>();
  CLI::App* fgsv = db->add_subcommand(
      "fetch-gsv", "Fill a store with Street View along a route (key in $SAFEDRIVE_GSV_KEY) before a drive");
  addFetchOptions(fgsv, *gsv);
  fgsv->callback([gsv]() {
    StreetViewOptions o = loadConfig(gsv->config, gsv->sets).streetview;
    if (!gsv->base_url.empty()) o.base_url = gsv->base_url;
    StreetViewProvider p(o);
    printFetchSummary("db fetch-gsv", runDbFetch(*gsv, p), gsv->out);
  });

  auto mly = std::make_shared<DbFetchArgs>();
  CLI::App* fmly = db->add_subcommand(
      "fetch-mapillary",
      "Fill a store with Mapillary images along a route (token in $SAFEDRIVE_MAPILLARY_TOKEN)");
  addFetchOptions(fmly, *mly);
  fmly->callback([mly]() {
    MapillaryOptions o = loadConfig(mly->config, mly->sets).mapillary;
    if (!mly->base_url.empty()) o.base_url = mly->base_url;
    MapillaryProvider p(o);
    printFetchSummary("db fetch-mapillary", runDbFetch(*mly, p), mly->out);
  });

  auto check_path = std::make_shared<std::string>();
  auto check_progress = std::make_shared<bool>(true);
  CLI::App* check = db->add_subcommand("check", "Integrity, orphans and undecodable images of a store");
  check->add_option("store", *check_path, "the store")->required();
  check->add_flag("--no-progress{false}", *check_progress, "no progress bar");
  check->callback([check_path, check_progress]() {
    if (runCheck(*check_path, *check_progress) != 0) throw CLI::RuntimeError(1);
  });
}

}  // namespace sd
