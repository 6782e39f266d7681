#include "pipeline/relocalizer.h"

#include <algorithm>
#include <cmath>

#include "core/camera.h"
#include "core/geodesy.h"
#include "core/homography.h"
#include "core/time.h"

namespace sd {

namespace {
/// The live frame's own lanes as the result (no alignment, or one the live paint contradicts): its marker
/// mask, nothing pasted from the database view.
ProjectedLanes liveOnly(const LaneDetection& live, cv::Size size) {
  ProjectedLanes p;
  p.marker_mask = live.marker_mask.clone();
  p.paste_mask = cv::Mat::zeros(size, CV_8U);
  p.lanes = live.lanes;
  return p;
}

/// A request for the view `along_m` ahead of v0 and `right_m` to its right, looking the way v0 looks.
ViewRequest requestBeside(const View& v0, double along_m, double right_m) {
  const LocalEnu enu(v0.pose.lat_deg, v0.pose.lon_deg);
  const double hd = v0.pose.heading_deg * 3.14159265358979323846 / 180.0;
  const LatLon p = enu.toGeo(Eigen::Vector3d(along_m * std::sin(hd) + right_m * std::cos(hd),
                                             along_m * std::cos(hd) - right_m * std::sin(hd), 0.0));
  ViewRequest req;
  req.lat_deg = p.lat_deg;
  req.lon_deg = p.lon_deg;
  req.heading_deg = v0.pose.heading_deg;
  req.pitch_deg = v0.pose.pitch_deg;
  req.fov_deg = v0.fov_deg;
  req.width = v0.image.cols;
  req.height = v0.image.rows;
  return req;
}
}  // namespace

Relocalizer::Relocalizer(const SafeDriveConfig& cfg)
    : matcher_(cfg.matcher),
      search_(cfg.search, matcher_),
      shared_(cfg.shared),
      ecc_(cfg.ecc),
      road_(cfg.road_plane),
      road_near_pose_([&cfg] {
        RoadPlaneOptions o = cfg.road_plane;
        o.max_lateral_m = std::min(o.max_lateral_m, cfg.relative_pose.refine_lateral_m);
        o.max_longitudinal_m = std::min(o.max_longitudinal_m, cfg.relative_pose.refine_longitudinal_m);
        // Starting next to the optimum, any real gain is a better alignment; min_ncc still demands road
        // texture to judge by (snow gives none, and the pose is kept).
        o.min_gain = std::min(o.min_gain, cfg.relative_pose.refine_min_gain);
        return o;
      }()),
      pose_(cfg.relative_pose),
      camera_fov_deg_(cfg.camera.hfov_deg),
      lanes_(cfg.lanes),
      projector_(cfg.projector),
      fusion_(cfg.fusion),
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
    return failed(live_bgr, std::move(out));
  }
  out.db = out.search.best;
  out.match = out.search.match;
  if (pose_.options().enabled) {
    out.pose = relativePose(*out.db, live, live_bgr.size(), shape.fov_deg, views, &out.match);
    out.timings_ms.emplace_back("relative_pose", out.pose.time_ms);
    sw.reset();
    if (reanchor(out.db, out.match, out.pose, live, live_bgr.size(), shape.fov_deg, views))
      out.timings_ms.emplace_back("reanchor", sw.ms());
  }
  sw.reset();
  if (alongRoad(out.db, out.match, out.pose, live, live_bgr.size(), shape, views))
    out.timings_ms.emplace_back("along", sw.ms());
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
    return failed(live_bgr, std::move(out));
  }
  return finish(live_bgr, std::move(out), camera_fov_deg_);
}

AlignOutput Relocalizer::failed(const cv::Mat& live_bgr, AlignOutput out) const {
  if (!fusion_.options().enabled) return out;
  Stopwatch sw;
  out.live_lanes = lanes_.detect(live_bgr);
  out.lanes = liveOnly(out.live_lanes, live_bgr.size());
  out.live_only = true;
  out.timings_ms.emplace_back("live_lanes", sw.ms());
  return out;
}

AlignOutput Relocalizer::finish(const cv::Mat& live_bgr, AlignOutput out, double live_fov_deg) const {
  Stopwatch sw;
  out.H_feature = out.match.H;
  out.ecc = refine(out.db->view.image, live_bgr, out.match);
  out.H_refined = out.ecc.H;
  out.timings_ms.emplace_back("ecc", sw.ms());
  sw.reset();
  out.road = refineRoad(out.db->view, live_bgr, out.H_refined, live_fov_deg, &out.pose);
  out.timings_ms.emplace_back("road_plane", sw.ms());
  sw.reset();
  // The view's lanes as the prefetcher prepared them (off the frame path), else detected now.
  out.db_lanes = out.db->lanes ? *out.db->lanes : lanes_.detect(out.db->view.image);
  out.timings_ms.emplace_back("lanes", sw.ms());
  sw.reset();
  out.H_road = out.road.H;
  cv::Matx33d H_draw = out.H_road;
  if (fusion_.options().enabled) {
    const CameraIntrinsics live_camera =
        CameraIntrinsics::fromFov(live_fov_deg, live_bgr.cols, live_bgr.rows);
    out.live_lanes = lanes_.detect(live_bgr);
    std::optional<LaneFusionResult> fused;
    out.road = checkRoadAgainstLive(std::move(out.road), out.H_refined, out.db_lanes, out.live_lanes,
                                    live_camera, 0, 0, &fused, out.pose.ok);
    out.H_road = out.road.H;
    out.fusion = fused
                     ? *fused
                     : fusion_.fuse(out.db_lanes, out.H_road, out.live_lanes, live_camera, 0, 0, out.pose.ok);
    out.timings_ms.emplace_back("fusion", sw.ms());
    sw.reset();
    H_draw = out.fusion.H;
  }
  if (out.fusion.decision == FusionDecision::kRejected) {
    // The alignment contradicts the paint the live frame shows: only the live lanes are given.
    out.lanes = liveOnly(out.live_lanes, live_bgr.size());
  } else {
    out.lanes = projector_.project(out.db_lanes, H_draw, live_bgr.size());
    if ((out.fusion.decision == FusionDecision::kConfirmed ||
         out.fusion.decision == FusionDecision::kUnchecked) &&
        !out.live_lanes.marker_mask.empty())
      cv::bitwise_or(out.lanes.marker_mask, out.live_lanes.marker_mask, out.lanes.marker_mask);
  }
  out.H_draw = H_draw;
  out.timings_ms.emplace_back("project", sw.ms());
  out.ok = true;
  return out;
}

EccResult Relocalizer::refine(const cv::Mat& db_bgr, const cv::Mat& live_bgr,
                              const MatchResult& match) const {
  return ecc_.refine(db_bgr, live_bgr, match.H, shared_.filter(db_bgr, live_bgr, match.H, match.db_points));
}

RoadPlaneGeometry Relocalizer::roadGeometry(const View& db, cv::Size live_size, double live_fov_deg) const {
  RoadPlaneGeometry g;
  g.db_camera =
      CameraIntrinsics::fromFov(db.fov_deg > 0 ? db.fov_deg : live_fov_deg, db.image.cols, db.image.rows);
  g.live_camera = CameraIntrinsics::fromFov(live_fov_deg, live_size.width, live_size.height);
  g.db_pitch_deg = db.pose.pitch_deg;
  g.db_roll_deg = db.pose.roll_deg;
  g.camera_height_m = db.camera_height_m;  // 0 = unknown: the configured height (never the GPS altitude)
  return g;
}

namespace {
// The road ZNCC a fit ends with (its start's when it did not refine): fits from two starts score the same
// road pixels, so the higher one is the better alignment.
double roadScore(const RoadPlaneResult& r) { return r.refined ? r.ncc_final : r.ncc_start; }
}  // namespace

RoadPlaneResult Relocalizer::refineRoad(const View& db, const cv::Mat& live_bgr, const cv::Matx33d& H,
                                        double live_fov_deg, const RelativePoseResult* pose) const {
  const RoadPlaneGeometry g = roadGeometry(db, live_bgr.size(), live_fov_deg);
  RoadPlaneResult photometric = road_.refine(db.image, live_bgr, H, g);
  if (!pose || !pose->ok) {
    if (!road_.options().same_pose_start) return photometric;
    // The database camera's own pose as a second start; both fits score the same road pixels.
    const cv::Matx33d K_live = g.live_camera.K(), K_db = g.db_camera.K();
    RoadPlaneResult same = road_.refine(db.image, live_bgr, K_live * K_db.inv(), g);
    if (!(roadScore(same) > roadScore(photometric))) return photometric;
    if (!same.refined) same.reason = "database camera's own pose (photometric refit: " + same.reason + ")";
    return same;
  }
  // Without road_best_of_starts, a converged fit from the feature homography is kept as it is (a PnP on
  // 15-30 facade points can be a few decimetres off sideways).
  if (photometric.refined && !pose_.options().road_best_of_starts) return photometric;
  // The metric pose's road plane, refined photometrically only nearby so repeated texture cannot pull the
  // lanes sideways: the only fit where the first did not converge (snow, a road the live camera does not
  // show).
  RoadPlaneResult near_pose = road_near_pose_.refine(db.image, live_bgr, pose->H_road, g);
  if (!near_pose.refined)
    near_pose.reason = "metric pose's road homography (photometric refit: " + near_pose.reason + ")";
  if (!photometric.refined) return near_pose;
  // Both starts: the feature homography's rotation comes from facades a few metres off and can lead the fit
  // to a wrong optimum (measured on the worn drives: lanes 100+ px off with the metric pose within 5 cm);
  // the two fits score the same road pixels, so the higher road ZNCC is the better alignment.
  return roadScore(near_pose) > roadScore(photometric) ? near_pose : photometric;
}

RoadPlaneResult Relocalizer::checkRoadAgainstLive(
    RoadPlaneResult road, const cv::Matx33d& H_start, const LaneDetection& db_lanes,
    const LaneDetection& live_lanes, const CameraIntrinsics& live_camera, double live_pitch_deg,
    double live_roll_deg, std::optional<LaneFusionResult>* fused, bool metric_pose) const {
  if (!fusion_.options().enabled || road.H == H_start) return road;
  LaneFusionResult by_road =
      fusion_.fuse(db_lanes, road.H, live_lanes, live_camera, live_pitch_deg, live_roll_deg, metric_pose);
  if (by_road.agreement_after >= 0) {  // else too little live paint to judge by
    LaneFusionResult by_start =
        fusion_.fuse(db_lanes, H_start, live_lanes, live_camera, live_pitch_deg, live_roll_deg, metric_pose);
    if (by_start.agreement_after >= by_road.agreement_after + fusion_.options().prefer_start_margin) {
      RoadPlaneResult kept;
      kept.H = H_start;
      kept.ncc_start = road.ncc_start;
      kept.ncc_final = road.ncc_start;
      kept.reason = "the live lanes agree better with the start homography (" +
                    std::to_string(by_start.agreement_after) + ") than with the road fit (" +
                    std::to_string(by_road.agreement_after) + ")";
      if (fused) *fused = std::move(by_start);
      return kept;
    }
  }
  if (fused) *fused = std::move(by_road);
  return road;
}

RelativePoseResult Relocalizer::relativePose(const PreparedView& db, const Features& live, cv::Size live_size,
                                             double live_fov_deg, const PreparedViewProvider& views,
                                             const MatchResult* match) const {
  const RelativePoseOptions& o = pose_.options();
  RelativePoseResult best;
  best.reason = "no neighbour database view";
  const View& v0 = db.view;
  // A neighbour ahead along the view's heading, else behind, looking the same way (a pure baseline): the
  // nearest view other than V0 at baseline_m, or at a multiple of it up to max_baseline_m.
  const int steps =
      o.max_baseline_m > 0 ? std::max(1, static_cast<int>(o.max_baseline_m / o.baseline_m + 1e-9)) : 1;
  for (double dir : {1.0, -1.0}) {
    ViewRequest req;
    std::string key;
    for (int k = 1; k <= steps; ++k) {
      req = requestBeside(v0, dir * k * o.baseline_m, 0.0);
      key = views.key(req);
      if (!key.empty() && key != v0.key) break;
    }
    if (key.empty() || key == v0.key) continue;
    std::string why;
    const PreparedViewPtr v1 = views.get(req, &why);
    if (!v1) continue;
    const CameraIntrinsics K_live =
        CameraIntrinsics::fromFov(live_fov_deg, live_size.width, live_size.height);
    RelativePoseResult r = pose_.estimate(v0, db.features, v1->view, v1->features, live, K_live);
    if (r.ok) return r;
    // Too few corners survive night or mixed weather: the robust tier's features (computed once per image
    // and kept with it) are pooled in.
    if (o.robust_features && matcher_.ensureRobust(db.features) && matcher_.ensureRobust(v1->features) &&
        matcher_.ensureRobust(live)) {
      const cv::Matx33d* guide = match && match->ok ? &match->H : nullptr;
      RelativePoseResult pooled =
          pose_.estimate(v0, db.features, v1->view, v1->features, live, K_live, true, guide);
      pooled.robust_features = true;
      pooled.time_ms += r.time_ms;
      if (pooled.ok) return pooled;
      if (pooled.structure_points > r.structure_points) r = std::move(pooled);
    }
    if (best.reason == "no neighbour database view" || r.structure_points > best.structure_points) best = r;
  }
  return best;
}

bool Relocalizer::reanchor(PreparedViewPtr& db, MatchResult& match, RelativePoseResult& pose,
                           const Features& live, cv::Size live_size, double live_fov_deg,
                           const PreparedViewProvider& views) const {
  const RelativePoseOptions& o = pose_.options();
  if (!(o.reanchor_back_m > 0) || !pose.ok || !db) return false;
  // How badly placed a view is: the live camera behind it (its image starts beyond the live near road), or
  // far ahead of it (small, far-off lanes).
  const auto misplaced = [&o](double forward_m) {
    return forward_m < 0 ? -forward_m : std::max(0.0, forward_m - o.reanchor_ahead_m);
  };
  if (misplaced(pose.forward_m) <= 0) return false;
  try {
    const View& v0 = db->view;
    const ViewRequest req = requestBeside(v0, pose.forward_m - o.reanchor_back_m, pose.lateral_m);
    const std::string key = views.key(req);
    if (key.empty() || key == v0.key) return false;
    std::string why;
    const PreparedViewPtr v1 = views.get(req, &why);
    if (!v1) return false;
    MatchResult m1 = matcher_.match(v1->features, live);
    if (!m1.ok || m1.inliers < search_.options().min_inliers) return false;
    RelativePoseResult p1 = relativePose(*v1, live, live_size, live_fov_deg, views, &m1);
    if (!p1.ok || misplaced(p1.forward_m) >= misplaced(pose.forward_m)) return false;
    db = v1;
    match = std::move(m1);
    pose = std::move(p1);
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

bool Relocalizer::alongRoad(PreparedViewPtr& db, MatchResult& match, RelativePoseResult& pose,
                            const Features& live, cv::Size live_size, const ViewRequest& shape,
                            const PreparedViewProvider& views) const {
  if (search_.options().along_steps <= 0 || pose.ok || !db || !match.ok) return false;
  SearchResult s = search_.along(live, *db, match.inliers, shape, views);
  if (!s.ok) return false;
  db = s.best;
  match = std::move(s.match);
  if (pose_.options().enabled) pose = relativePose(*db, live, live_size, shape.fov_deg, views, &match);
  return true;
}

cv::Mat Relocalizer::renderOverlay(const cv::Mat& live_bgr, const AlignOutput& a) const {
  if (!a.ok) {  // the live frame's own lanes, when fusion gave them (live_only), else the frame as it is
    cv::Mat out = live_bgr.clone();
    if (a.live_only) overlay_.drawLines(out, a.lanes.lanes);
    return out;
  }
  return overlay_.render(live_bgr, a.db->view.image, a.H_draw, a.lanes);
}

}  // namespace sd
