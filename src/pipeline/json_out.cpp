#include "pipeline/json_out.h"

#include <fstream>
#include <stdexcept>

#include "core/homography.h"

namespace sd {

nlohmann::json toJson(const cv::Matx33d& H) { return toRowMajor(normalizeH(H)); }

nlohmann::json toJson(const std::vector<LanePolyline>& lanes) {
  nlohmann::json arr = nlohmann::json::array();
  for (const auto& l : lanes) {
    nlohmann::json pts = nlohmann::json::array();
    for (const auto& p : l.points) pts.push_back({p.x, p.y});
    arr.push_back({{"color", l.color}, {"points", pts}});
  }
  return arr;
}

nlohmann::json toJson(const GeoPose& p) {
  return {{"lat", p.lat_deg},         {"lon", p.lon_deg},
          {"alt_m", p.alt_m},         {"heading_deg", p.heading_deg},
          {"pitch_deg", p.pitch_deg}, {"roll_deg", p.roll_deg}};
}

nlohmann::json toJson(const LaneFusionResult& f) {
  return {{"decision", toString(f.decision)},
          {"corrected", f.corrected},
          {"agreement_before", f.agreement_before},
          {"agreement_after", f.agreement_after},
          {"lateral_m", f.lateral_m},
          {"yaw_deg", f.yaw_deg},
          {"pitch_deg", f.pitch_deg},
          {"forward_m", f.forward_m},
          {"along_m", f.along_m},
          {"live_lane_px", f.live_lane_px},
          {"live_on_lane_px", f.live_on_lane_px},
          {"time_ms", f.time_ms}};
}

nlohmann::json toJson(const RelativePoseResult& p) {
  return {{"ok", p.ok},
          {"reason", p.reason},
          {"lateral_m", p.lateral_m},
          {"forward_m", p.forward_m},
          {"inliers", p.inliers},
          {"correspondences", p.correspondences},
          {"structure_points", p.structure_points},
          {"robust_features", p.robust_features},
          {"baseline_m", p.baseline_m},
          {"time_ms", p.time_ms}};
}

nlohmann::json alignmentJson(const AlignOutput& a) {
  nlohmann::json j;
  j["ok"] = a.ok;
  if (!a.reason.empty()) j["reason"] = a.reason;
  if (a.db) {
    nlohmann::json c = toJson(a.db->view.pose);
    c["file"] = a.db->view.source;
    c["fov_deg"] = a.db->view.fov_deg;
    c["key"] = a.db->view.key;
    j["candidate"] = c;
  } else {
    j["candidate"] = nullptr;
  }
  j["matches"] = a.match.matches;
  j["inliers"] = a.match.inliers;
  // Which matcher tier produced the homography (fast ORB, or the robust tier when the fast one found too few
  // inliers), its inliers and its time; for the chosen candidate.
  nlohmann::json tier = {{"tier", a.match.tier},       {"inliers", a.match.inliers},
                         {"time_ms", a.match.time_ms}, {"fast_inliers", a.match.fast_inliers},
                         {"fast_ms", a.match.fast_ms}, {"robust_tried", a.match.robust_tried}};
  if (a.match.robust_tried) {
    tier["robust_inliers"] = a.match.robust_inliers;
    tier["robust_ms"] = a.match.robust_ms;
  }
  j["match"] = tier;
  j["H_feature"] = a.match.ok ? toJson(a.H_feature) : nlohmann::json(nullptr);
  j["H_refined"] = a.ok ? toJson(a.H_refined) : nlohmann::json(nullptr);
  j["ecc_refined"] = a.ecc.refined;
  j["ecc_correlation"] = a.ecc.refined ? nlohmann::json(a.ecc.correlation) : nlohmann::json(nullptr);
  if (!a.ecc.reason.empty()) j["ecc_reason"] = a.ecc.reason;
  j["H_road"] = a.ok ? toJson(a.H_road) : nlohmann::json(nullptr);
  j["H_drawn"] = a.ok ? toJson(a.H_draw) : nlohmann::json(nullptr);
  if (a.pose.ok || !a.pose.reason.empty()) j["relative_pose"] = toJson(a.pose);
  if (a.ok && a.fusion.decision != FusionDecision::kDisabled) j["fusion"] = toJson(a.fusion);
  j["road_plane"] = {
      {"refined", a.road.refined}, {"ncc_start", a.road.ncc_start}, {"ncc_final", a.road.ncc_final}};
  if (!a.road.reason.empty()) j["road_plane"]["reason"] = a.road.reason;
  j["lanes"] = toJson(a.lanes.lanes);
  // where the lanes come from: the database view (projected, maybe fused), or the live frame alone
  j["lanes_from"] = a.ok ? "database" : (a.live_only ? "live" : "none");
  nlohmann::json t = nlohmann::json::object();
  double total = 0;
  for (const auto& [k, v] : a.timings_ms) {
    t[k] = v;
    total += v;
  }
  t["total"] = total;
  j["timings_ms"] = t;
  if (a.search.requests > 0) {
    nlohmann::json cands = nlohmann::json::array();
    for (const auto& c : a.search.log) {
      nlohmann::json e = {{"phase", c.phase},
                          {"lat", c.request.lat_deg},
                          {"lon", c.request.lon_deg},
                          {"heading_deg", c.request.heading_deg},
                          {"pitch_deg", c.request.pitch_deg},
                          {"view", c.key},
                          {"inliers", c.inliers}};
      if (!c.reason.empty()) e["reason"] = c.reason;
      cands.push_back(e);
    }
    j["search"] = {
        {"requests", a.search.requests}, {"views_scored", a.search.views_scored}, {"candidates", cands}};
  }
  return j;
}

void writeJsonFile(const std::string& path, const nlohmann::json& j) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error(path + ": cannot open for writing");
  out << j.dump(2) << "\n";
  if (!out) throw std::runtime_error(path + ": write failed");
}

}  // namespace sd
