#include "sim/evaluation.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/units.h"
#include "io/frame_source.h"

namespace sd::sim {

namespace fs = std::filesystem;

std::vector<RunFrame> readRunFrames(const std::string& run_dir) {
  const std::string path = (fs::path(run_dir) / "frames.jsonl").string();
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open run file");
  std::vector<RunFrame> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    try {
      const auto j = nlohmann::json::parse(line);
      RunFrame f;
      f.frame = j.at("frame").get<int>();
      f.t_s = j.value("t_s", 0.0);
      if (j.contains("lane_mask") && !j["lane_mask"].is_null())
        f.lane_mask = j["lane_mask"].get<std::string>();
      if (j.contains("candidate") && !j["candidate"].is_null()) {
        const auto& c = j["candidate"];
        RunCandidate rc;
        rc.lat_deg = c.at("lat").get<double>();
        rc.lon_deg = c.at("lon").get<double>();
        rc.heading_deg = c.value("heading_deg", 0.0);
        rc.pitch_deg = c.value("pitch_deg", 0.0);
        rc.file = c.value("file", std::string());
        f.candidate = rc;
      }
      f.source = j.value("source", std::string("none"));
      out.push_back(std::move(f));
    } catch (const std::exception& e) {
      throw std::runtime_error(path + ":" + std::to_string(n) + ": bad frame record: " + e.what());
    }
  }
  return out;
}

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

struct GpsRow {
  double t, lat, lon;
};

std::vector<GpsRow> readGps(const std::string& path) {
  std::vector<GpsRow> rows;
  std::ifstream in(path);
  if (!in) return rows;
  std::string header, line;
  std::getline(in, header);
  std::vector<std::string> cols;
  {
    std::string c;
    for (char ch : header + ",") {
      if (ch == ',') {
        cols.push_back(c);
        c.clear();
      } else if (ch != '\r') {
        c += ch;
      }
    }
  }
  auto idx = [&](const char* name) {
    auto it = std::find(cols.begin(), cols.end(), name);
    return it == cols.end() ? -1 : static_cast<int>(it - cols.begin());
  };
  const int it = idx("t_s"), ilat = idx("lat"), ilon = idx("lon");
  if (it < 0 || ilat < 0 || ilon < 0) return rows;
  while (std::getline(in, line)) {
    std::vector<std::string> v;
    std::string c;
    for (char ch : line + ",") {
      if (ch == ',') {
        v.push_back(c);
        c.clear();
      } else if (ch != '\r') {
        c += ch;
      }
    }
    if (static_cast<int>(v.size()) <= std::max({it, ilat, ilon}) || v[it].empty() || v[ilat].empty() ||
        v[ilon].empty())
      continue;
    rows.push_back({std::stod(v[it]), std::stod(v[ilat]), std::stod(v[ilon])});
  }
  return rows;
}

// GPS position at t by linear interpolation between fixes (held at the ends).
bool gpsAt(const std::vector<GpsRow>& g, double t, double& lat, double& lon) {
  if (g.empty()) return false;
  auto it = std::lower_bound(g.begin(), g.end(), t, [](const GpsRow& r, double v) { return r.t < v; });
  if (it == g.begin()) {
    lat = it->lat;
    lon = it->lon;
  } else if (it == g.end()) {
    lat = g.back().lat;
    lon = g.back().lon;
  } else {
    const GpsRow& a = *(it - 1);
    const GpsRow& b = *it;
    const double u = (t - a.t) / std::max(1e-9, b.t - a.t);
    lat = a.lat + u * (b.lat - a.lat);
    lon = a.lon + u * (b.lon - a.lon);
  }
  return true;
}

nlohmann::json laneJson(const LaneScore& s, bool has) {
  nlohmann::json j = {{"has_mask", has},    {"precision_3px", s.at3.precision}, {"recall_3px", s.at3.recall},
                      {"f1_3px", s.at3.f1}, {"precision_5px", s.at5.precision}, {"recall_5px", s.at5.recall},
                      {"f1_5px", s.at5.f1}, {"predicted_px", s.at3.predicted},  {"truth_px", s.at3.truth}};
  j["mean_line_dist_px"] =
      s.mean_line_dist_px >= 0 ? nlohmann::json(s.mean_line_dist_px) : nlohmann::json(nullptr);
  return j;
}

struct Stats {
  std::vector<double> v;
  void add(double x) {
    if (std::isfinite(x)) v.push_back(x);
  }
  nlohmann::json json() const {
    if (v.empty()) return nullptr;
    std::vector<double> s = v;
    std::sort(s.begin(), s.end());
    double sum = 0;
    for (double x : s) sum += x;
    auto q = [&](double f) {
      return s[static_cast<std::size_t>(
          std::min<double>(s.size() - 1, std::floor(f * (s.size() - 1) + 0.5)))];
    };
    return {
        {"mean", sum / s.size()}, {"median", q(0.5)}, {"p90", q(0.9)}, {"max", s.back()}, {"n", s.size()}};
  }
  double mean() const {
    double sum = 0;
    for (double x : v) sum += x;
    return v.empty() ? kNaN : sum / v.size();
  }
};

// The live GPS log's outages (issue 8: "the demo drive's GPS gap"): consecutive fixes farther apart than
// kGapFactor times their median interval. Each is scored by the frames inside it against the frames around
// it (as far before and after it as it is long, outside any other gap), for the run and the baseline: a
// pipeline that bridges the gap (visual odometry, the tracked alignment) scores the same inside as around.
constexpr double kGapFactor = 2.5;

nlohmann::json gpsGapsJson(const std::vector<GpsRow>& gps, const std::vector<double>& t_s,
                           const std::vector<double>& f1_sys, const std::vector<double>& f1_base) {
  nlohmann::json out = nlohmann::json::array();
  if (gps.size() < 3) return out;
  std::vector<double> times;
  times.reserve(gps.size());
  for (const GpsRow& g : gps) times.push_back(g.t);
  const std::optional<double> fix_rate = frameRateFromTimes(times);  // 1 / the median interval
  if (!fix_rate) return out;
  const double median_dt = 1.0 / *fix_rate;
  std::vector<std::pair<double, double>> gaps;
  for (size_t i = 1; i < gps.size(); ++i)
    if (gps[i].t - gps[i - 1].t > kGapFactor * median_dt) gaps.emplace_back(gps[i - 1].t, gps[i].t);
  auto inGap = [&](double t) {
    for (const auto& [a, b] : gaps)
      if (t > a && t < b) return true;
    return false;
  };
  for (const auto& [a, b] : gaps) {
    const double len = b - a;
    Stats in_sys, in_base, around_sys, around_base;
    for (size_t i = 0; i < t_s.size(); ++i) {
      const double t = t_s[i];
      if (!std::isfinite(t)) continue;
      if (t > a && t < b) {
        in_sys.add(f1_sys[i]);
        in_base.add(f1_base[i]);
      } else if (t > a - len && t < b + len && !inGap(t)) {
        around_sys.add(f1_sys[i]);
        around_base.add(f1_base[i]);
      }
    }
    auto mean = [](const Stats& st) {
      return st.v.empty() ? nlohmann::json(nullptr) : nlohmann::json(st.mean());
    };
    nlohmann::json g = {{"start_s", a},
                        {"end_s", b},
                        {"frames_in", in_sys.v.size()},
                        {"frames_around", around_sys.v.size()},
                        {"system_f1_3px_in", mean(in_sys)},
                        {"system_f1_3px_around", mean(around_sys)},
                        {"baseline_f1_3px_in", mean(in_base)},
                        {"baseline_f1_3px_around", mean(around_base)}};
    out.push_back(g);
  }
  return out;
}

struct LaneStats {
  Stats p3, r3, f3, p5, r5, f5, dist;
  long with_mask = 0, frames = 0;
  void add(const LaneScore& s, bool has) {
    ++frames;
    with_mask += has;
    p3.add(s.at3.precision);
    r3.add(s.at3.recall);
    f3.add(s.at3.f1);
    p5.add(s.at5.precision);
    r5.add(s.at5.recall);
    f5.add(s.at5.f1);
    if (s.mean_line_dist_px >= 0) dist.add(s.mean_line_dist_px);
  }
  nlohmann::json json() const {
    return {{"frames", frames},
            {"frames_with_mask", with_mask},
            {"precision_3px", p3.mean()},
            {"recall_3px", r3.mean()},
            {"f1_3px", f3.mean()},
            {"precision_5px", p5.mean()},
            {"recall_5px", r5.mean()},
            {"f1_5px", f5.mean()},
            {"f1_3px_stats", f3.json()},
            {"f1_5px_stats", f5.json()},
            {"mean_line_dist_px", dist.json()}};
  }
};

// Lateral lane error at a distance ahead on the road, in metres: for every truth lane polyline that crosses
// the image row where the road is `ahead_m` in front of the (exact) live camera, the nearest predicted pixel
// on that row (+-1 row) within `search_m` sideways; its offset in pixels times depth / fx. Lines with no
// predicted pixel within search_m are counted as missed.
struct LateralResult {
  std::vector<double> errors_m;  // one per matched truth line
  int lines = 0, missed = 0;
};

LateralResult lateralErrorAhead(const cv::Mat& pred, const TruthFrame& tf, double ahead_m, double search_m) {
  LateralResult r;
  if (tf.width <= 0 || tf.height <= 0 || tf.fov_deg <= 0) return r;
  const CameraIntrinsics K = CameraIntrinsics::fromFov(tf.fov_deg, tf.width, tf.height);
  const double h = tf.pose.alt_m > 0 ? tf.pose.alt_m : 1.4;
  // Angle below the optical axis of the road point ahead_m in front (pitch positive up).
  const double below = std::atan2(h, ahead_m) + tf.pose.pitch_deg * kDegToRad;
  const double y = K.cy + K.fy * std::tan(below);
  const double depth = std::hypot(ahead_m, h) * std::cos(below);
  const int row = static_cast<int>(std::lround(y));
  if (row < 1 || row >= tf.height - 1 || depth <= 0) return r;
  const double px_per_m = K.fx / depth;
  const int win = std::max(1, static_cast<int>(std::lround(search_m * px_per_m)));
  for (const TruthLane& lane : tf.lanes) {
    // x of the polyline at row y (points run from the bottom upwards).
    double xt = -1;
    for (std::size_t i = 1; i < lane.points.size(); ++i) {
      const cv::Point2f a = lane.points[i - 1], b = lane.points[i];
      if ((a.y - y) * (b.y - y) > 0 || a.y == b.y) continue;
      xt = a.x + (y - a.y) / (b.y - a.y) * (b.x - a.x);
      break;
    }
    if (xt < 0 || xt > tf.width - 1) continue;
    ++r.lines;
    double best = 1e18;
    if (!pred.empty()) {
      for (int yy = row - 1; yy <= row + 1; ++yy) {
        const uchar* P = pred.ptr<uchar>(yy);
        const int x0 = std::max(0, static_cast<int>(xt) - win),
                  x1 = std::min(pred.cols - 1, static_cast<int>(xt) + win);
        for (int x = x0; x <= x1; ++x)
          if (P[x]) best = std::min(best, std::abs(x - xt));
      }
    }
    if (best > win) {
      ++r.missed;
    } else {
      r.errors_m.push_back(best / px_per_m);
    }
  }
  return r;
}

struct LateralStats {
  Stats err;
  long lines = 0, missed = 0;
  void add(const LateralResult& r) {
    for (double e : r.errors_m) err.add(e);
    lines += r.lines;
    missed += r.missed;
  }
  nlohmann::json json(double ahead_m) const {
    nlohmann::json j = err.json();
    if (j.is_null()) j = nlohmann::json::object();
    j["ahead_m"] = ahead_m;
    j["lines"] = lines;
    j["missed"] = missed;
    j["missed_fraction"] =
        lines > 0 ? nlohmann::json(static_cast<double>(missed) / lines) : nlohmann::json(nullptr);
    return j;
  }
};

constexpr double kLateralAheadM = 10.0;  // where the lateral lane error is measured
constexpr double kLateralSearchM = 1.0;  // a predicted pixel farther than this sideways is a missed line

cv::Mat overlay(const cv::Mat& frame, const cv::Mat& mask, const cv::Scalar& colour) {
  cv::Mat out = frame.clone();
  if (!mask.empty()) out.setTo(colour, mask);
  return out;
}

cv::Mat labelled(const cv::Mat& img, const std::string& text, cv::Size size) {
  cv::Mat out;
  cv::resize(img, out, size, 0, 0, cv::INTER_AREA);
  cv::rectangle(out, cv::Point(0, 0), cv::Point(size.width - 1, 18), cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(out, text, cv::Point(4, 14), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(255, 255, 255), 1,
              cv::LINE_AA);
  return out;
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

}  // namespace

cv::Mat plotSeries(const std::vector<std::vector<double>>& series, const std::vector<std::string>& names,
                   const std::vector<cv::Scalar>& colours, const std::string& title,
                   const std::string& y_label) {
  const int W = 960, H = 420, l = 60, r = 20, t = 40, b = 50;
  cv::Mat img(H, W, CV_8UC3, cv::Scalar(255, 255, 255));
  std::size_t n = 0;
  for (const auto& s : series) n = std::max(n, s.size());
  const int pw = W - l - r, ph = H - t - b;
  auto X = [&](double i) { return l + static_cast<int>(std::lround(n > 1 ? i * pw / (n - 1.0) : pw / 2.0)); };
  auto Y = [&](double v) { return t + static_cast<int>(std::lround((1.0 - std::clamp(v, 0.0, 1.0)) * ph)); };
  for (int k = 0; k <= 5; ++k) {
    const double v = k / 5.0;
    cv::line(img, cv::Point(l, Y(v)), cv::Point(W - r, Y(v)), cv::Scalar(225, 225, 225), 1);
    cv::putText(img, fmt("%.1f", v), cv::Point(l - 35, Y(v) + 5), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  cv::rectangle(img, cv::Point(l, t), cv::Point(W - r, H - b), cv::Scalar(80, 80, 80), 1);
  for (int k = 0; k <= 10 && n > 1; ++k) {
    const double i = k * (n - 1) / 10.0;
    cv::putText(img, std::to_string(static_cast<int>(std::lround(i))), cv::Point(X(i) - 10, H - b + 18),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  cv::putText(img, "frame", cv::Point(W / 2 - 20, H - 10), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0),
              1, cv::LINE_AA);
  cv::putText(img, y_label, cv::Point(5, t - 10), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  cv::putText(img, title, cv::Point(l + 150, 25), cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 1,
              cv::LINE_AA);
  for (std::size_t s = 0; s < series.size(); ++s) {
    const auto& v = series[s];
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!std::isfinite(v[i])) continue;
      if (i + 1 < v.size() && std::isfinite(v[i + 1]))
        cv::line(img, cv::Point(X(i), Y(v[i])), cv::Point(X(i + 1), Y(v[i + 1])), colours[s], 2, cv::LINE_AA);
      else
        cv::circle(img, cv::Point(X(i), Y(v[i])), 2, colours[s], cv::FILLED);
    }
    const int ly = t + 18 + static_cast<int>(s) * 18;
    cv::line(img, cv::Point(W - r - 230, ly - 4), cv::Point(W - r - 200, ly - 4), colours[s], 3);
    cv::putText(img, names[s], cv::Point(W - r - 192, ly), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  }
  return img;
}

std::string gpsGapsText(const nlohmann::json& summary, const std::string& indent) {
  std::string text;
  if (!summary.contains("gps_gaps") || !summary["gps_gaps"].is_array()) return text;
  auto f = [](const nlohmann::json& j) {
    return j.is_number() ? fmt("%.3f", j.get<double>()) : std::string("-");
  };
  for (const auto& g : summary["gps_gaps"]) {
    text += indent + fmt("GPS gap %.3f", g["start_s"].get<double>()) +
            fmt("-%.3f s: F1@3px ", g["end_s"].get<double>()) + f(g["system_f1_3px_in"]) + " over its " +
            std::to_string(g["frames_in"].get<long>()) + " frames, " + f(g["system_f1_3px_around"]) +
            " over the " + std::to_string(g["frames_around"].get<long>()) + " around it; live frame alone " +
            f(g["baseline_f1_3px_in"]) + " / " + f(g["baseline_f1_3px_around"]) + "\n";
  }
  return text;
}

nlohmann::json evaluateRun(const TruthSet& truth, const std::string& run_dir,
                           const BaselineDetector& baseline, const std::string& out_dir,
                           const EvalOptions& opt) {
  if (std::string e = opt.check(); !e.empty()) throw std::runtime_error("eval: " + e);
  const std::vector<RunFrame> run = readRunFrames(run_dir);
  const std::vector<GpsRow> gps = readGps(truth.path("live/gps.csv"));
  const auto& live = truth.live();
  LaneStats sys, base;
  LateralStats lat_sys, lat_base;
  long aligned = 0;
  Stats pos_err, head_err, gps_err;
  std::map<std::string, long> sources;
  long unknown_frames = 0;
  nlohmann::json frames = nlohmann::json::array();
  std::vector<double> f1_sys(live.size(), kNaN), f1_base(live.size(), kNaN), t_frame(live.size(), kNaN);
  std::vector<cv::Mat> pred_masks(live.size()), base_masks(live.size());
  std::vector<int> scored;
  std::vector<bool> seen(live.size(), false);
  for (const RunFrame& rf : run) {
    if (rf.frame < 0 || rf.frame >= static_cast<int>(live.size()) ||
        seen[static_cast<std::size_t>(rf.frame)]) {
      ++unknown_frames;
      continue;
    }
    const auto fi = static_cast<std::size_t>(rf.frame);
    seen[fi] = true;
    const TruthFrame& tf = live[fi];
    const cv::Mat tmask = truth.mask(tf);
    cv::Mat pred;
    if (!rf.lane_mask.empty()) {
      const std::string p = (fs::path(run_dir) / rf.lane_mask).string();
      pred = cv::imread(p, cv::IMREAD_GRAYSCALE);
      if (pred.empty())
        throw std::runtime_error(p + ": cannot read lane mask of frame " + std::to_string(rf.frame));
      if (pred.size() != tmask.size())
        throw std::runtime_error(p + ": lane mask is " + std::to_string(pred.cols) + "x" +
                                 std::to_string(pred.rows) + ", the live frame " +
                                 std::to_string(tmask.cols) + "x" + std::to_string(tmask.rows));
    }
    const LaneScore ss = scoreLaneMask(pred, tmask, tf.lanes);
    sys.add(ss, !pred.empty());
    nlohmann::json fj = {
        {"frame", rf.frame}, {"t_s", rf.t_s}, {"source", rf.source}, {"truth_px", ss.at3.truth}};
    fj["system"] = laneJson(ss, !pred.empty());
    const LateralResult ls = lateralErrorAhead(pred, tf, kLateralAheadM, kLateralSearchM);
    lat_sys.add(ls);
    fj["system"]["lateral_error_m"] = ls.errors_m;
    ++sources[rf.source];
    if (rf.source != "none") ++aligned;
    if (rf.candidate) {
      const double pe =
          distanceM(tf.pose.lat_deg, tf.pose.lon_deg, rf.candidate->lat_deg, rf.candidate->lon_deg);
      const double he = std::abs(angleDiffDeg(tf.pose.heading_deg, rf.candidate->heading_deg));
      pos_err.add(pe);
      head_err.add(he);
      fj["system"]["position_error_m"] = pe;
      fj["system"]["heading_error_deg"] = he;
    } else {
      fj["system"]["position_error_m"] = nullptr;
      fj["system"]["heading_error_deg"] = nullptr;
    }
    cv::Mat bmask;
    if (baseline) {
      const std::string ip = truth.path(tf.image);
      const cv::Mat img = cv::imread(ip, cv::IMREAD_COLOR);
      if (img.empty()) throw std::runtime_error(ip + ": cannot read live frame");
      bmask = baseline(img);
      const LaneScore bs = scoreLaneMask(bmask, tmask, tf.lanes);
      base.add(bs, true);
      fj["baseline"] = laneJson(bs, true);
      const LateralResult lb = lateralErrorAhead(bmask, tf, kLateralAheadM, kLateralSearchM);
      lat_base.add(lb);
      fj["baseline"]["lateral_error_m"] = lb.errors_m;
      f1_base[fi] = bs.at3.f1;
    }
    double glat = 0, glon = 0;
    if (gpsAt(gps, tf.t_s, glat, glon)) {
      const double ge = distanceM(tf.pose.lat_deg, tf.pose.lon_deg, glat, glon);
      gps_err.add(ge);
      fj["gps_position_error_m"] = ge;
    }
    f1_sys[fi] = ss.at3.f1;
    t_frame[fi] = tf.t_s;
    pred_masks[fi] = pred;
    base_masks[fi] = bmask;
    scored.push_back(rf.frame);
    frames.push_back(fj);
  }
  long missing = 0;
  for (bool s : seen) missing += !s;
  nlohmann::json summary = {
      {"system", sys.json()},
      {"system_position_error_m", pos_err.json()},
      {"system_heading_error_deg", head_err.json()},
      {"baseline", baseline ? base.json() : nlohmann::json(nullptr)},
      {"gps_position_error_m", gps_err.json()},
      {"sources", sources},
      {"aligned_fraction",
       scored.empty() ? nlohmann::json(nullptr)
                      : nlohmann::json(static_cast<double>(aligned) / static_cast<double>(scored.size()))},
      {"system_lateral_error", lat_sys.json(kLateralAheadM)},
      {"baseline_lateral_error", baseline ? lat_base.json(kLateralAheadM) : nlohmann::json(nullptr)},
      {"gps_gaps", gpsGapsJson(gps, t_frame, f1_sys, f1_base)},
      {"frames_scored", scored.size()},
      {"truth_frames_missing_in_run", missing},
      {"run_frames_without_truth", unknown_frames}};
  nlohmann::json metrics = {
      {"truth", truth.path("")}, {"run", run_dir}, {"summary", summary}, {"frames", frames}};

  fs::create_directories(out_dir);
  {
    std::ofstream f(fs::path(out_dir) / "metrics.json");
    if (!f) throw std::runtime_error(out_dir + "/metrics.json: cannot write");
    f << metrics.dump(2) << "\n";
  }
  const cv::Mat plot = plotSeries({f1_sys, f1_base}, {"SafeDrive (run)", "baseline: live frame only"},
                                  {cv::Scalar(200, 90, 20), cv::Scalar(40, 40, 220)},
                                  "lane-pixel F1 at 3 px per live frame", "F1");
  cv::imwrite((fs::path(out_dir) / "f1_per_frame.png").string(), plot);

  // Contact sheet: live frame, truth, result, baseline for a few evenly spaced frames.
  if (!scored.empty()) {
    const int rows = std::min<int>(opt.contact_frames, static_cast<int>(scored.size()));
    const cv::Size tile(320, 240);
    cv::Mat sheet(rows * tile.height, 4 * tile.width, CV_8UC3, cv::Scalar(0, 0, 0));
    for (int k = 0; k < rows; ++k) {
      const int f = scored[static_cast<std::size_t>(rows == 1 ? 0 : k * (scored.size() - 1) / (rows - 1))];
      const TruthFrame& tf = live[static_cast<std::size_t>(f)];
      const cv::Mat img = cv::imread(truth.path(tf.image), cv::IMREAD_COLOR);
      const cv::Mat tm = truth.mask(tf);
      const auto fi = static_cast<std::size_t>(f);
      const std::vector<cv::Mat> tiles{
          labelled(img, "live frame " + std::to_string(f), tile),
          labelled(overlay(img, tm, cv::Scalar(0, 255, 0)),
                   "truth (" + std::to_string(cv::countNonZero(tm)) + " px)", tile),
          labelled(overlay(img, pred_masks[fi], cv::Scalar(255, 0, 255)),
                   "result F1@3px " + fmt("%.3f", f1_sys[fi]), tile),
          labelled(overlay(img, base_masks[fi], cv::Scalar(0, 0, 255)),
                   "baseline F1@3px " + fmt("%.3f", f1_base[fi]), tile)};
      for (int c = 0; c < 4; ++c)
        tiles[static_cast<std::size_t>(c)].copyTo(
            sheet(cv::Rect(c * tile.width, k * tile.height, tile.width, tile.height)));
    }
    cv::imwrite((fs::path(out_dir) / "contact_sheet.png").string(), sheet);
  }
  return metrics;
}

}  // namespace sd::sim
