// Benchmark: the road-plane refinement after the method's alignment, before vs after, on a synth recording
// (lane F1 against exact truth) and on real pairs of Udacity's solidWhiteRight drive (against the lanes the
// detector finds on the unmodified live frame), with the refinement's time per frame on one core.
//   bench_road_plane [--synth OUT] [--frames a,b,c] [--guess truth|gps] [--config FILE] [--set s.k=v]...
//                    [--no-real]
// --set road_plane.KEY=VALUE sets the refiner's options (enabled is forced on); other sections go to the
// method's config. Prints one line per frame and the means.
#include <tbb/global_control.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "core/config.h"
#include "core/time.h"
#include "io/csv.h"
#include "io/folder_view_source.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/conditions.h"
#include "sim/truth.h"
#include "stages/road_plane_refiner.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

struct Tally {
  double f3_before = 0, f5_before = 0, f3_after = 0, f5_after = 0, ms = 0;
  int n = 0, accepted = 0;
  void add(double a3, double a5, double b3, double b5, double t, bool acc) {
    f3_before += a3, f5_before += a5, f3_after += b3, f5_after += b5, ms += t;
    ++n;
    accepted += acc ? 1 : 0;
  }
  void print(const char* what) const {
    if (n == 0) return;
    std::printf("%s: %d frames, F1@3 %.3f -> %.3f, F1@5 %.3f -> %.3f, accepted %d, refine %.1f ms/frame\n",
                what, n, f3_before / n, f3_after / n, f5_before / n, f5_after / n, accepted, ms / n);
  }
};

RoadPlaneGeometry geometryOf(const View& v, const cv::Mat& live, double live_fov_deg) {
  RoadPlaneGeometry g;
  g.db_camera = CameraIntrinsics::fromFov(v.fov_deg, v.image.cols, v.image.rows);
  g.live_camera = CameraIntrinsics::fromFov(live_fov_deg, live.cols, live.rows);
  g.db_pitch_deg = v.pose.pitch_deg;
  g.db_roll_deg = v.pose.roll_deg;
  g.camera_height_m = v.pose.alt_m;
  return g;
}

/// The GPS fix nearest in time (gps.csv: t_s,lat,lon,alt_m,heading_deg,...).
GeoPose gpsAt(const std::vector<std::vector<double>>& gps, double t_s) {
  GeoPose g;
  double best = 1e18;
  for (const auto& r : gps)
    if (r.size() >= 5 && std::abs(r[0] - t_s) < best) {
      best = std::abs(r[0] - t_s);
      g.lat_deg = r[1], g.lon_deg = r[2], g.heading_deg = r[4];
    }
  return g;
}

std::vector<std::vector<double>> readNumbers(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::vector<double>> rows;
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) r.push_back(cell.empty() ? 0.0 : std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

int main(int argc, char** argv) {
  tbb::global_control one_core(tbb::global_control::max_allowed_parallelism, 1);
  cv::setNumThreads(1);
  std::string synth, config, guess_mode = "truth";
  std::vector<int> frames;
  std::vector<std::string> sets, rp_sets;
  bool real = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() { return i + 1 < argc ? std::string(argv[++i]) : std::string(); };
    if (a == "--synth")
      synth = next();
    else if (a == "--config")
      config = next();
    else if (a == "--guess")
      guess_mode = next();
    else if (a == "--no-real")
      real = false;
    else if (a == "--frames") {
      std::stringstream ss(next());
      std::string c;
      while (std::getline(ss, c, ',')) frames.push_back(std::stoi(c));
    } else if (a == "--set") {
      const std::string s = next();
      (s.rfind("road_plane.", 0) == 0 ? rp_sets : sets).push_back(s);
    } else {
      std::fprintf(stderr, "unknown argument %s\n", a.c_str());
      return 2;
    }
  }
  const SafeDriveConfig cfg = loadConfig(config, sets);
  RoadPlaneOptions rpo;
  ConfigReader reader("");
  for (const auto& s : rp_sets) reader.addOverride(s);
  reader.section("road_plane", rpo);
  rpo.enabled = true;
  const Relocalizer reloc(cfg);
  const RoadPlaneRefiner rp(rpo);
  const LaneProjector projector(cfg.projector);

  if (!synth.empty()) {
    const sim::TruthSet truth = sim::TruthSet::load(synth);
    FolderViewSource source((fs::path(synth) / "db").string(), cfg.folder);
    DirectViewProvider provider(source, reloc.matcher());
    const auto gps = readNumbers((fs::path(synth) / "live" / "gps.csv").string());
    if (frames.empty())
      for (int f = 0; f < static_cast<int>(truth.live().size()); f += 6) frames.push_back(f);
    Tally tally;
    for (int f : frames) {
      const sim::TruthFrame& tf = truth.live().at(static_cast<size_t>(f));
      const cv::Mat live = cv::imread(truth.path(tf.image));
      GeoPose guess = guess_mode == "gps" ? gpsAt(gps, tf.t_s) : tf.pose;
      ViewRequest shape;
      shape.fov_deg = tf.fov_deg;
      shape.width = live.cols;
      shape.height = live.rows;
      const AlignOutput out = reloc.alignSearch(live, guess, shape, provider);
      if (!out.ok) {
        std::printf("frame %d: no alignment (%s)\n", f, out.reason.c_str());
        continue;
      }
      const sim::LaneScore before = truth.scoreLive(f, out.lanes.marker_mask);
      Stopwatch sw;
      const RoadPlaneResult r =
          rp.refine(out.db->view.image, live, out.H_refined, geometryOf(out.db->view, live, tf.fov_deg));
      const double ms = sw.ms();
      const ProjectedLanes lanes = projector.project(out.db_lanes, r.H, live.size());
      const sim::LaneScore after = truth.scoreLive(f, lanes.marker_mask);
      std::printf(
          "frame %3d lateral %+.2f m: F1@3 %.3f -> %.3f, F1@5 %.3f -> %.3f | %s ncc %.3f -> %.3f t=(%+.2f "
          "%+.2f "
          "%+.2f) m, %.1f ms %s\n",
          f, tf.lateral_m, before.at3.f1, after.at3.f1, before.at5.f1, after.at5.f1,
          r.refined ? "accepted" : "kept", r.ncc_start, r.ncc_final, r.t_m[0], r.t_m[1], r.t_m[2], ms,
          r.refined ? "" : r.reason.c_str());
      tally.add(before.at3.f1, before.at5.f1, after.at3.f1, after.at5.f1, ms, r.refined);
    }
    tally.print(("synth " + synth).c_str());
  }

  if (real) {
    const std::string video =
        std::string(SAFEDRIVE_DATA_DIR) + "/udacity-lanelines/test_videos/solidWhiteRight.mp4";
    cv::VideoCapture cap(video, cv::CAP_FFMPEG);
    if (!cap.isOpened()) {
      std::fprintf(stderr, "cannot open %s\n", video.c_str());
      return 1;
    }
    std::vector<cv::Mat> vf;
    cv::Mat m;
    while (vf.size() < 221 && cap.read(m)) vf.push_back(m.clone());
    const LaneDetector det(cfg.lanes);
    for (bool black : {true, false}) {
      Tally tally;
      for (int idx : {33, 57, 75, 98, 124, 152, 186, 213}) {
        if (idx >= static_cast<int>(vf.size())) continue;
        const cv::Mat& db = vf[static_cast<size_t>((idx / 10) * 10)];
        const cv::Mat live =
            black ? sim::paintRoadBlack(vf[static_cast<size_t>(idx)]) : vf[static_cast<size_t>(idx)];
        const AlignOutput out = reloc.alignDirect(live, db, "db");
        if (!out.ok) continue;
        const cv::Mat want = det.detect(vf[static_cast<size_t>(idx)]).marker_mask;
        const PixelScore b3 = scoreLanePixels(out.lanes.marker_mask, want, 3),
                         b5 = scoreLanePixels(out.lanes.marker_mask, want, 5);
        View v = out.db->view;
        v.fov_deg = 54.0;
        Stopwatch sw;
        const RoadPlaneResult r = rp.refine(db, live, out.H_refined, geometryOf(v, live, 54.0));
        const double ms = sw.ms();
        const ProjectedLanes lanes = projector.project(out.db_lanes, r.H, live.size());
        const PixelScore a3 = scoreLanePixels(lanes.marker_mask, want, 3),
                         a5 = scoreLanePixels(lanes.marker_mask, want, 5);
        std::printf(
            "real %s live %3d db %3d: F1@3 %.3f -> %.3f, F1@5 %.3f -> %.3f | %s ncc %.3f -> %.3f, %.1f ms "
            "%s\n",
            black ? "road-blacked" : "unmodified", idx, (idx / 10) * 10, b3.f1, a3.f1, b5.f1, a5.f1,
            r.refined ? "accepted" : "kept", r.ncc_start, r.ncc_final, ms, r.refined ? "" : r.reason.c_str());
        tally.add(b3.f1, b5.f1, a3.f1, a5.f1, ms, r.refined);
      }
      tally.print(black ? "real solidWhiteRight, live road blacked out"
                        : "real solidWhiteRight, unmodified live");
    }
  }
  return 0;
}
