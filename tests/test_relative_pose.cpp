// RelativePoseEstimator through the Relocalizer: the live camera's metric offset from the chosen database
// view (triangulated with a neighbour view, PnP on the live frame), scored against the simulator's exact
// truth (station along the road and lateral offset of both cameras), on a snowy drive whose road shows no
// texture to align on; and the lanes it draws against the exact truth, beside the paper's configuration.
#include <doctest/doctest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>

#include "core/geodesy.h"
#include "io/folder_view_source.h"
#include "io/pose_log.h"
#include "pipeline/config_loader.h"
#include "pipeline/relocalizer.h"
#include "sim/truth.h"
#include "stages/pose_interpolator.h"
#include "test_support.h"

using namespace sd;
namespace fs = std::filesystem;

namespace {

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct PoseScores {
  std::vector<double> lateral_err, forward_err, f1_3;
  int frames = 0, with_pose = 0;
  int behind_view = 0;  ///< frames whose chosen view is more than 0.3 m ahead of the live camera (truth)
};

PoseScores run(const fs::path& drive, const sim::TruthSet& truth, const std::string& config,
               const std::vector<std::string>& overrides = {}, int every = 4, const fs::path& db = {}) {
  const SafeDriveConfig cfg =
      loadConfig(std::string(SAFEDRIVE_SOURCE_DIR) + "/config/" + config + ".yaml", overrides);
  const Relocalizer reloc(cfg);
  const FolderViewSource source((db.empty() ? drive / "db" : db).string(), cfg.folder);
  const DirectViewProvider provider(source, reloc.matcher());
  PoseInterpolator gps(cfg.pose, readPoseLog((drive / "live" / "gps.csv").string()));
  std::map<std::string, const sim::TruthFrame*> db_by_file;
  for (const auto& d : truth.db()) db_by_file[fs::path(d.image).filename().string()] = &d;
  PoseScores s;
  for (const auto& f : truth.live()) {
    if (f.frame % every != 0) continue;
    const PoseLookup p = gps.at(f.t_s);
    REQUIRE_MESSAGE(p.ok(), "no GPS pose at frame " << f.frame << ": " << p.reason);
    const cv::Mat live = cv::imread(truth.path(f.image), cv::IMREAD_COLOR);
    REQUIRE_MESSAGE(!live.empty(), truth.path(f.image) << ": cannot read");
    ViewRequest shape;
    shape.fov_deg = f.fov_deg;
    shape.width = live.cols;
    shape.height = live.rows;
    const AlignOutput a = reloc.alignSearch(live, *p.pose, shape, provider);
    ++s.frames;
    const cv::Mat mask = a.ok ? a.lanes.marker_mask : cv::Mat::zeros(live.size(), CV_8U);
    s.f1_3.push_back(truth.scoreLive(f.frame, mask).at3.f1);
    if (!a.ok || !a.pose.ok) continue;
    ++s.with_pose;
    const auto it = db_by_file.find(fs::path(a.db->view.source).filename().string());
    REQUIRE_MESSAGE(it != db_by_file.end(), "chosen view " << a.db->view.source << " is not in the truth");
    const sim::TruthFrame& d = *it->second;
    if (d.station_m - f.station_m > 0.3) ++s.behind_view;
    // The truth offset in the chosen view's axes: the heading search turns a view away from the road's
    // direction, so (station, lateral) along the road differ from (forward, right) of the view's camera.
    const LocalEnu enu(d.pose.lat_deg, d.pose.lon_deg);
    const Eigen::Vector3d e = enu.toEnu(f.pose.lat_deg, f.pose.lon_deg);
    const double h = a.db->view.pose.heading_deg * 3.14159265358979323846 / 180.0;
    const double truth_forward = e.x() * std::sin(h) + e.y() * std::cos(h);
    const double truth_right = e.x() * std::cos(h) - e.y() * std::sin(h);
    s.lateral_err.push_back(std::abs(a.pose.lateral_m - truth_right));
    s.forward_err.push_back(std::abs(a.pose.forward_m - truth_forward));
  }
  return s;
}

double mean(const std::vector<double>& v) {
  double m = 0;
  for (double x : v) m += x;
  return v.empty() ? NAN : m / static_cast<double>(v.size());
}

}  // namespace

TEST_CASE("relative pose: metric live offset against the exact truth on a snowy road") {
  const fs::path drive = test::synthAlignDrive("relative-pose", "snow", test::fullOr(32, 17), 5, 70, 45);
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  // Under a sanitizer frames 0 and 16 (of 17 rendered, the database from 10 m to 45 m), the statistics
  // asserted in the Release build only.
  const PoseScores ours = run(drive, truth, "default", {}, test::fullOr(4, 16));
  const PoseScores paper = run(drive, truth, "paper", {}, test::fullOr(4, 16));
  fs::remove_all(drive);
  MESSAGE("snow, default: metric pose on "
          << ours.with_pose << "/" << ours.frames << " frames, lateral error median "
          << median(ours.lateral_err) << " m, forward error median " << median(ours.forward_err)
          << " m; lane F1@3px " << mean(ours.f1_3) << " (paper config " << mean(paper.f1_3) << ")");
  CHECK(paper.with_pose == 0);  // the paper's configuration has no metric pose
  if (!test::kAssertStatistics) return;
  CHECK(ours.with_pose >= ours.frames * 3 / 4);
  CHECK(median(ours.lateral_err) < 0.15);
  CHECK(median(ours.forward_err) < 0.4);
  CHECK(mean(ours.f1_3) > mean(paper.f1_3));
}

TEST_CASE(
    "relative pose: views 10 m apart (panoramas, Street View): the neighbour is the next view, not none") {
  const fs::path drive =
      test::synthAlignDrive("relative-pose-sparse", "snow", test::fullOr(32, 17), 5, 70, 45);
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  // The database drive (a view every 2 m) thinned to every fifth view.
  const fs::path sparse = drive / "db10";
  fs::create_directories(sparse);
  {
    std::ifstream in(drive / "db" / "poses.csv");
    std::ofstream out(sparse / "poses.csv");
    std::string line;
    std::getline(in, line);
    out << line << "\n";
    for (int i = 0; std::getline(in, line); ++i) {
      if (i % 5 != 0) continue;
      out << line << "\n";
      const std::string file = line.substr(0, line.find(','));
      fs::copy_file(drive / "db" / file, sparse / file);
    }
  }
  const int every = test::fullOr(4, 16);
  const PoseScores near_only =
      run(drive, truth, "default", {"relative_pose.max_baseline_m=0"}, every, sparse);
  // relative_pose.max_baseline_m is off by default (config/default.yaml says why): set as for a panorama
  // store.
  const PoseScores ours = run(drive, truth, "default", {"relative_pose.max_baseline_m=12"}, every, sparse);
  fs::remove_all(drive);
  MESSAGE("snow, views 10 m apart: metric pose on "
          << ours.with_pose << "/" << ours.frames << " frames (neighbour at 2 m only: " << near_only.with_pose
          << "), lateral error median " << median(ours.lateral_err) << " m; lane F1@3px " << mean(ours.f1_3)
          << " (" << mean(near_only.f1_3) << ")");
  CHECK(near_only.with_pose == 0);  // the view 2 m on is the chosen one itself: no neighbour
  CHECK(ours.with_pose >= ours.frames / 2);
  if (!test::kAssertStatistics) return;
  CHECK(median(ours.lateral_err) < 0.3);
  CHECK(mean(ours.f1_3) > mean(near_only.f1_3));
}

TEST_CASE(
    "relative pose: the view just behind the live camera replaces one ahead of it, and the better road fit "
    "is kept") {
  // Worn paint: the road shows texture, the live frame no paint. A database view ahead of the live camera
  // starts beyond the live near road (the lanes nearest the car are lost); the search picks whichever view
  // matches best, often 1-2 m ahead. Scored against the exact truth (stations, lane pixels).
  const fs::path drive = test::synthAlignDrive("reanchor", "worn", test::fullOr(36, 25), 7, 70, 45);
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  // Under a sanitizer frames 0, 12 and 24 (of 25 rendered, the database from 10 m to 45 m), the statistics
  // asserted in the Release build only.
  const int every = test::fullOr(2, 12);
  const PoseScores ours = run(drive, truth, "default", {}, every);
  const PoseScores no_reanchor = run(drive, truth, "default", {"relative_pose.reanchor_back_m=0"}, every);
  const PoseScores one_start =
      run(drive, truth, "default", {"relative_pose.road_best_of_starts=false"}, every);
  fs::remove_all(drive);
  MESSAGE("worn, default: " << ours.behind_view << "/" << ours.with_pose
                            << " frames with the view ahead of the "
                            << "live camera, lane F1@3px " << mean(ours.f1_3) << "; without re-anchoring "
                            << no_reanchor.behind_view << "/" << no_reanchor.with_pose << ", F1 "
                            << mean(no_reanchor.f1_3) << "; road fit from the feature homography only: F1 "
                            << mean(one_start.f1_3));
  CHECK(ours.frames > 0);
  if (!test::kAssertStatistics) return;
  CHECK(ours.with_pose >= ours.frames * 3 / 4);
  CHECK(no_reanchor.behind_view >= 3);  // the situation the step is for does occur on this drive
  CHECK(ours.behind_view * 3 <= no_reanchor.behind_view);
  CHECK(mean(ours.f1_3) > mean(no_reanchor.f1_3));
  CHECK(mean(ours.f1_3) >= mean(one_start.f1_3));
}

TEST_CASE("relative pose: at night the robust tier's features give the metric pose the corners cannot") {
  // Night: headlights, street lights, noise and blur leave too few ORB corners matching the triangulated
  // structure; the SIFT features the search computed anyway are pooled in. Scored against the exact truth.
  const fs::path drive = test::synthAlignDrive("pose-night", "night", test::fullOr(32, 17), 9, 70, 45);
  const sim::TruthSet truth = sim::TruthSet::load(drive.string());
  // Under a sanitizer frames 0 and 16 (of 17 rendered, the database from 10 m to 45 m), the statistics
  // asserted in the Release build only.
  const PoseScores ours = run(drive, truth, "default", {}, test::fullOr(4, 16));  // on by default
  const PoseScores corners =
      run(drive, truth, "default", {"relative_pose.robust_features=false"}, test::fullOr(4, 16));
  fs::remove_all(drive);
  MESSAGE("night, robust_features on: metric pose on "
          << ours.with_pose << "/" << ours.frames << " frames, lateral error median "
          << median(ours.lateral_err) << " m, lane F1@3px " << mean(ours.f1_3)
          << "; corners only: " << corners.with_pose << "/" << corners.frames << ", lateral "
          << median(corners.lateral_err) << " m, F1 " << mean(corners.f1_3));
  CHECK(ours.frames > 0);
  if (!test::kAssertStatistics) return;
  CHECK(ours.with_pose >= ours.frames * 3 / 4);
  CHECK(ours.with_pose > corners.with_pose);
  CHECK(median(ours.lateral_err) < 0.3);
  CHECK(mean(ours.f1_3) > mean(corners.f1_3));
}

TEST_CASE("RelativePoseOptions: max_baseline_m is 0 or between baseline_m and 50 m, naming the key") {
  RelativePoseOptions o;
  CHECK(o.check().empty());
  o.max_baseline_m = 12;
  CHECK(o.check().empty());
  for (double bad : {-1.0, 0.5 * o.baseline_m, 60.0}) {
    CAPTURE(bad);
    o.max_baseline_m = bad;
    CHECK(o.check().find("max_baseline_m") != std::string::npos);
  }
}
