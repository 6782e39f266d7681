#include "app/cmd_align.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "core/camera.h"
#include "io/image_io.h"
#include "io/store_view_source.h"
#include "pipeline/cached_views.h"
#include "pipeline/config_loader.h"
#include "pipeline/json_out.h"
#include "pipeline/relocalizer.h"
#include "stages/overlay_renderer.h"

namespace sd {

namespace {

struct AlignArgs {
  std::string live, db_dir, db_image, guess, config, out;
  std::vector<std::string> sets;
  double fov_deg = 0;
};

GeoPose parseGuess(const std::string& text) {
  std::vector<double> v;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char* end = nullptr;
    const double d = std::strtod(item.c_str(), &end);
    if (item.empty() || !end || *end != '\0' || !std::isfinite(d))
      throw std::runtime_error("--guess: '" + item +
                               "' is not a finite number (expected LAT,LON,HEADING,PITCH)");
    v.push_back(d);
  }
  if (v.size() != 3 && v.size() != 4)
    throw std::runtime_error("--guess: expected LAT,LON,HEADING[,PITCH], got " + std::to_string(v.size()) +
                             " values in '" + text + "'");
  if (std::abs(v[0]) > 90 || std::abs(v[1]) > 180)
    throw std::runtime_error("--guess: latitude must be in [-90, 90] and longitude in [-180, 180]");
  GeoPose g;
  g.lat_deg = v[0];
  g.lon_deg = v[1];
  g.heading_deg = v[2];
  g.pitch_deg = v.size() > 3 ? v[3] : 0.0;
  return g;
}

int runAlign(const AlignArgs& a) {
  SafeDriveConfig cfg = loadConfig(a.config, a.sets);
  const cv::Mat live = loadImageOrThrow(a.live);
  std::filesystem::create_directories(a.out);
  Relocalizer reloc(cfg);

  AlignOutput result;
  if (!a.db_image.empty()) {
    const cv::Mat db = loadImageOrThrow(a.db_image);
    result = reloc.alignDirect(live, db, a.db_image);
  } else {
    const GeoPose guess = parseGuess(a.guess);
    std::shared_ptr<ProviderViewSource> filled;
    const std::shared_ptr<ViewSource> views = openDatabase(a.db_dir, cfg, &filled);
    const ViewSource& source = *views;
    double fov = a.fov_deg > 0 ? a.fov_deg : cfg.camera.hfov_deg;
    if (a.fov_deg <= 0 && !cfg.camera.calibration.empty())
      fov = CameraIntrinsics::loadCalibration(cfg.camera.calibration).scaled(live.cols, live.rows).hfovDeg();
    ViewRequest shape;
    shape.fov_deg = fov;
    shape.width = live.cols;
    shape.height = live.rows;
    if (filled) {  // one frame, no frame path: the store is filled at the guess first, on this thread
      ViewRequest f = shape;
      f.lat_deg = guess.lat_deg;
      f.lon_deg = guess.lon_deg;
      f.heading_deg = guess.heading_deg;
      filled->fillNow(f);
    }
    DirectViewProvider provider(source, reloc.matcher());
    result = reloc.alignSearch(live, guess, shape, provider);
  }

  const std::filesystem::path out(a.out);
  nlohmann::json j = alignmentJson(result);
  j["live"] = a.live;
  j["config"] = cfg.file.empty() ? nlohmann::json("<defaults>") : nlohmann::json(cfg.file);
  if (!a.guess.empty()) j["guess"] = toJson(parseGuess(a.guess));
  writeImageOrThrow((out / "overlay.png").string(), reloc.renderOverlay(live, result));
  if (result.ok)
    writeImageOrThrow((out / "difference.png").string(),
                      OverlayRenderer::differenceImage(live, result.db->view.image, result.H_refined));
  // with no alignment and fusion on, the live frame's own lanes: what the pipeline draws
  if (result.ok || result.live_only)
    writeImageOrThrow((out / "lane_mask.png").string(), result.lanes.marker_mask);
  writeJsonFile((out / "result.json").string(), j);
  if (!result.ok) {
    std::fprintf(stderr, "safedrive align: no alignment: %s%s\n", result.reason.c_str(),
                 result.live_only ? " (the live frame's own lanes drawn)" : "");
    return 3;
  }
  std::printf("aligned %s to %s: %d inliers (%s tier, %.1f ms), ECC %s, %zu lanes -> %s\n", a.live.c_str(),
              result.db->view.source.c_str(), result.match.inliers, result.match.tier.c_str(),
              result.match.time_ms,
              result.ecc.refined ? ("correlation " + std::to_string(result.ecc.correlation)).c_str()
                                 : ("not refined (" + result.ecc.reason + ")").c_str(),
              result.lanes.lanes.size(), a.out.c_str());
  return 0;
}

}  // namespace

void addAlignCommand(CLI::App& app) {
  auto args = std::make_shared<AlignArgs>();
  CLI::App* cmd =
      app.add_subcommand("align", "Align one live frame to database imagery and project its lanes");
  cmd->add_option("--live", args->live, "live camera frame (JPEG/PNG)")->required();
  auto* dir = cmd->add_option("--db,--db-dir", args->db_dir,
                              "database: an imagery store (.sqlite, `safedrive db build`) or a folder with "
                              "poses.csv (file,lat,lon,heading,pitch,fov)");
  auto* img = cmd->add_option("--db-image", args->db_image, "align against this one database image instead");
  cmd->add_option("--guess", args->guess, "pose guess LAT,LON,HEADING[,PITCH] (degrees) for --db");
  cmd->add_option("--config", args->config, "YAML config (default: built-in defaults = config/default.yaml)");
  cmd->add_option("--set", args->sets, "override a config value: section.key=value (repeatable)");
  cmd->add_option("--fov", args->fov_deg, "horizontal field of view of the live camera in degrees");
  cmd->add_option("--out", args->out,
                  "output folder (overlay.png, difference.png, lane_mask.png, result.json)")
      ->required();
  dir->excludes(img);
  cmd->callback([args]() {
    if (args->db_dir.empty() && args->db_image.empty())
      throw std::runtime_error("align: give --db STORE|DIR with --guess, or --db-image FILE");
    if (!args->db_dir.empty() && args->guess.empty())
      throw std::runtime_error("align: --db needs --guess LAT,LON,HEADING[,PITCH]");
    const int code = runAlign(*args);
    if (code != 0) throw CLI::RuntimeError(code);
  });
}

}  // namespace sd
