#include "app/relocalizer.h"

#include "core/camera.h"
#include "core/time.h"

namespace sd {

Relocalizer::Relocalizer(const SafeDriveConfig& cfg)
    : matcher_(cfg.matcher),
      search_(cfg.search, matcher_),
      shared_(cfg.shared),
      ecc_(cfg.ecc),
      road_(cfg.road_plane),
      camera_fov_deg_(cfg.camera.hfov_deg),
      lanes_(cfg.lanes),
      projector_(cfg.projector),
      overlay_(cfg.overlay) {}

AlignOutput Relocalizer::alignSearch(const cv::Mat& live_bgr, const GeoPose& guess, const ViewRequest& shape,
                                     const PreparedViewProvider& views) const {
  AlignOutput out;
  Stopwatch sw;
  const Features live = matcher_.extract(live_bgr);
  out.timings_ms.emplace_back("live_features", sw.ms());
  sw.reset();
  out.search = search_.search(live, guess, shape, views);
  out.timings_ms.emplace_back("search", sw.ms());
  if (!out.search.ok) {
    out.reason = out.search.reason;
    return out;
  }
  out.db = out.search.best;
  out.match = out.search.match;
  return finish(live_bgr, std::move(out), shape.fov_deg);
}

AlignOutput Relocalizer::alignDirect(const cv::Mat& live_bgr, const cv::Mat& db_bgr,
                                     const std::string& name) const {
  AlignOutput out;
  Stopwatch sw;
  const Features live = matcher_.extract(live_bgr);
  out.timings_ms.emplace_back("live_features", sw.ms());
  sw.reset();
  auto pv = std::make_shared<PreparedView>();
  pv->view.image = db_bgr;
  pv->view.key = "direct";
  pv->view.source = name;
  pv->features = matcher_.extract(db_bgr);
  out.timings_ms.emplace_back("db_features", sw.ms());
  sw.reset();
  out.match = matcher_.match(pv->features, live);
  out.timings_ms.emplace_back("match", sw.ms());
  out.db = pv;
  if (!out.match.ok) {
    out.reason = "no match: " + out.match.reason;
    return out;
  }
  return finish(live_bgr, std::move(out), camera_fov_deg_);
}

AlignOutput Relocalizer::finish(const cv::Mat& live_bgr, AlignOutput out, double live_fov_deg) const {
  Stopwatch sw;
  out.H_feature = out.match.H;
  out.ecc = refine(out.db->view.image, live_bgr, out.match);
  out.H_refined = out.ecc.H;
  out.timings_ms.emplace_back("ecc", sw.ms());
  sw.reset();
  out.road = refineRoad(out.db->view, live_bgr, out.H_refined, live_fov_deg);
  out.H_road = out.road.H;
  out.timings_ms.emplace_back("road_plane", sw.ms());
  sw.reset();
  out.db_lanes = lanes_.detect(out.db->view.image);
  out.timings_ms.emplace_back("lanes", sw.ms());
  sw.reset();
  out.lanes = projector_.project(out.db_lanes, out.H_road, live_bgr.size());
  out.timings_ms.emplace_back("project", sw.ms());
  out.ok = true;
  return out;
}

EccResult Relocalizer::refine(const cv::Mat& db_bgr, const cv::Mat& live_bgr,
                              const MatchResult& match) const {
  return ecc_.refine(db_bgr, live_bgr, match.H, shared_.filter(db_bgr, live_bgr, match.H, match.db_points));
}

RoadPlaneResult Relocalizer::refineRoad(const View& db, const cv::Mat& live_bgr, const cv::Matx33d& H,
                                        double live_fov_deg) const {
  RoadPlaneGeometry g;
  g.db_camera =
      CameraIntrinsics::fromFov(db.fov_deg > 0 ? db.fov_deg : live_fov_deg, db.image.cols, db.image.rows);
  g.live_camera = CameraIntrinsics::fromFov(live_fov_deg, live_bgr.cols, live_bgr.rows);
  g.db_pitch_deg = db.pose.pitch_deg;
  g.db_roll_deg = db.pose.roll_deg;
  g.camera_height_m = db.pose.alt_m;
  return road_.refine(db.image, live_bgr, H, g);
}

cv::Mat Relocalizer::renderOverlay(const cv::Mat& live_bgr, const AlignOutput& a) const {
  if (!a.ok) return live_bgr.clone();
  return overlay_.render(live_bgr, a.db->view.image, a.H_road, a.lanes);
}

}  // namespace sd
