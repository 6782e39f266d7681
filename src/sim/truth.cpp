#include "sim/truth.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "sim/renderer.h"

namespace sd::sim {

std::vector<TruthLane> truthLanes(const World& world, const GeoPose& pose, const CameraIntrinsics& K,
                                  const cv::Mat& depth) {
  const RoadGeometry& road = world.road();
  const Eigen::Vector3d cam = world.toEnu(pose);
  const GroundInfo gi = road.ground(cam.x(), cam.y());
  std::vector<TruthLane> out;
  // Beyond this depth a line is thinner than a pixel: the mask breaks up and no detector can be asked for it.
  const double z_max = road.options().line_width_m * K.fx;
  for (const LaneLine& line : road.laneLines()) {
    TruthLane cur;
    cur.id = line.id;
    cur.color = line.yellow ? "yellow" : "white";
    cur.style = line.dashed ? "dashed" : "solid";
    auto flush = [&]() {
      if (cur.points.size() >= 2) out.push_back(cur);
      cur.points.clear();
    };
    double s = gi.s - 3.0;
    while (s < gi.s + 160.0) {
      const double ahead = s - gi.s;
      const double step = ahead < 20 ? 0.25 : ahead < 60 ? 0.5 : 1.0;
      bool ok = road.linesPaintedAt(s) && (!line.dashed || road.dashOn(s));  // dashed: one polyline per dash
      cv::Point2d px;
      double z = 0;
      if (ok) {
        const Eigen::Vector2d p = road.pointAt(s, line.d);
        ok = Renderer::project(world, pose, K, Eigen::Vector3d(p.x(), p.y(), 0.0), px, &z) && z > 0.3 &&
             z <= z_max && px.x >= 0 && px.y >= 0 && px.x <= K.width - 1 && px.y <= K.height - 1;
        if (ok && !depth.empty()) {
          const float dz =
              depth.at<float>(static_cast<int>(std::lround(px.y)), static_cast<int>(std::lround(px.x)));
          ok = dz > 0 && dz >= z - std::max(0.3, 0.02 * z);
        }
      }
      if (ok) {
        cur.points.emplace_back(static_cast<float>(px.x), static_cast<float>(px.y));
      } else {
        flush();
      }
      s += step;
    }
    flush();
  }
  return out;
}

nlohmann::json truthToJson(const TruthFrame& f) {
  nlohmann::json lanes = nlohmann::json::array();
  for (const TruthLane& l : f.lanes) {
    nlohmann::json pts = nlohmann::json::array();
    for (const auto& p : l.points)
      pts.push_back({std::round(static_cast<double>(p.x) * 100) / 100,
                     std::round(static_cast<double>(p.y) * 100) / 100});
    lanes.push_back({{"id", l.id}, {"color", l.color}, {"style", l.style}, {"points", pts}});
  }
  return {{"frame", f.frame},
          {"t_s", f.t_s},
          {"pose",
           {{"lat", f.pose.lat_deg},
            {"lon", f.pose.lon_deg},
            {"alt_m", f.pose.alt_m},
            {"heading_deg", f.pose.heading_deg},
            {"pitch_deg", f.pose.pitch_deg},
            {"roll_deg", f.pose.roll_deg}}},
          {"station_m", f.station_m},
          {"lateral_m", f.lateral_m},
          {"fov_deg", f.fov_deg},
          {"width", f.width},
          {"height", f.height},
          {"image", f.image},
          {"mask", f.mask},
          {"labels", f.labels},
          {"paint_px", f.paint_px},
          {"lanes", lanes}};
}

TruthFrame truthFromJson(const nlohmann::json& j) {
  TruthFrame f;
  f.frame = j.at("frame").get<int>();
  f.t_s = j.at("t_s").get<double>();
  const auto& p = j.at("pose");
  f.pose.lat_deg = p.at("lat").get<double>();
  f.pose.lon_deg = p.at("lon").get<double>();
  f.pose.alt_m = p.at("alt_m").get<double>();
  f.pose.heading_deg = p.at("heading_deg").get<double>();
  f.pose.pitch_deg = p.at("pitch_deg").get<double>();
  f.pose.roll_deg = p.at("roll_deg").get<double>();
  f.station_m = j.at("station_m").get<double>();
  f.lateral_m = j.at("lateral_m").get<double>();
  f.fov_deg = j.at("fov_deg").get<double>();
  f.width = j.at("width").get<int>();
  f.height = j.at("height").get<int>();
  f.image = j.at("image").get<std::string>();
  f.mask = j.at("mask").get<std::string>();
  f.labels = j.value("labels", std::string());
  f.paint_px = j.value("paint_px", 0L);
  for (const auto& l : j.at("lanes")) {
    TruthLane t;
    t.id = l.at("id").get<std::string>();
    t.color = l.at("color").get<std::string>();
    t.style = l.at("style").get<std::string>();
    for (const auto& q : l.at("points")) t.points.emplace_back(q.at(0).get<float>(), q.at(1).get<float>());
    f.lanes.push_back(std::move(t));
  }
  return f;
}

LaneScore scoreLaneMask(const cv::Mat& predicted, const cv::Mat& truth, const std::vector<TruthLane>& lanes) {
  LaneScore s;
  const cv::Mat pred = predicted.empty() ? cv::Mat::zeros(truth.size(), CV_8U) : predicted;
  s.at3 = scoreLanePixels(pred, truth, 3.0);
  s.at5 = scoreLanePixels(pred, truth, 5.0);
  if (cv::countNonZero(pred) == 0) return s;
  cv::Mat dist;
  cv::distanceTransform(pred == 0, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  double sum = 0;
  for (const TruthLane& l : lanes)
    for (const auto& p : l.points) {
      const int x = std::clamp(static_cast<int>(std::lround(p.x)), 0, dist.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(p.y)), 0, dist.rows - 1);
      sum += dist.at<float>(y, x);
      ++s.line_points;
    }
  if (s.line_points > 0) s.mean_line_dist_px = sum / static_cast<double>(s.line_points);
  return s;
}

namespace {
std::vector<TruthFrame> readJsonl(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open truth file");
  std::vector<TruthFrame> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    try {
      out.push_back(truthFromJson(nlohmann::json::parse(line)));
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ":" + std::to_string(n) + ": bad truth record: " + e.what());
    }
  }
  return out;
}
}  // namespace

TruthSet TruthSet::load(const std::string& dir) {
  namespace fs = std::filesystem;
  TruthSet t;
  fs::path root(dir);
  if (!fs::exists(root / "truth" / "live.jsonl") && fs::exists(root / "live.jsonl"))
    root = root.parent_path();
  if (!fs::exists(root / "truth" / "live.jsonl"))
    throw std::runtime_error(dir + ": not a synth output folder (no truth/live.jsonl)");
  t.root_ = root.string();
  t.live_ = readJsonl((root / "truth" / "live.jsonl").string());
  if (fs::exists(root / "truth" / "db.jsonl")) t.db_ = readJsonl((root / "truth" / "db.jsonl").string());
  return t;
}

std::string TruthSet::path(const std::string& relative) const {
  return (std::filesystem::path(root_) / relative).string();
}

cv::Mat TruthSet::mask(const TruthFrame& f) const {
  const std::string p = path(f.mask);
  cv::Mat m = cv::imread(p, cv::IMREAD_GRAYSCALE);
  if (m.empty()) throw std::runtime_error(p + ": cannot read truth mask");
  return m;
}

LaneScore TruthSet::scoreLive(int frame, const cv::Mat& predicted) const {
  if (frame < 0 || frame >= static_cast<int>(live_.size()))
    throw std::runtime_error(root_ + ": no truth for live frame " + std::to_string(frame));
  const TruthFrame& f = live_[static_cast<std::size_t>(frame)];
  return scoreLaneMask(predicted, mask(f), f.lanes);
}

}  // namespace sd::sim
