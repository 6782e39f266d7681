#include "io/folder_view_source.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>

#include "core/camera.h"
#include "core/homography.h"
#include "core/rotation.h"
#include "io/image_io.h"
#include "io/stored_view_choice.h"

namespace sd {

namespace fs = std::filesystem;

std::string FolderSourceOptions::check() const {
  if (!(max_distance_m > 0)) return "max_distance_m must be > 0";
  if (!(max_heading_diff_deg > 0 && max_heading_diff_deg <= 180))
    return "max_heading_diff_deg must be in (0, 180]";
  if (!(cache_mb >= 0)) return "cache_mb must be >= 0";
  if (!(snap_angle_deg >= 0 && snap_angle_deg <= 45)) return "snap_angle_deg must be in [0, 45]";
  return {};
}

std::size_t FolderSourceOptions::cacheBytes() const {
  const double bytes = cache_mb * 1024 * 1024;
  if (!(bytes > 0)) return 0;
  return bytes < static_cast<double>(std::numeric_limits<std::size_t>::max())
             ? static_cast<std::size_t>(bytes)
             : std::numeric_limits<std::size_t>::max();
}

namespace {

std::vector<std::string> splitCsvLine(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  std::stringstream ss(line);
  while (std::getline(ss, cell, ',')) {
    const auto b = cell.find_first_not_of(" \t\r");
    const auto e = cell.find_last_not_of(" \t\r");
    cells.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
  }
  if (!line.empty() && line.back() == ',') cells.emplace_back();
  return cells;
}

double parseNumber(const std::string& text, const std::string& where, const std::string& column) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || !end || *end != '\0' || !std::isfinite(v))
    throw std::runtime_error(where + ": column '" + column + "': '" + text + "' is not a finite number");
  return v;
}

}  // namespace

FolderViewSource::FolderViewSource(const std::string& dir, FolderSourceOptions options)
    : dir_(dir), opt_(options), frame_(0, 0), decoded_(options.cacheBytes()) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("folder source: " + err);
  if (!fs::is_directory(dir)) throw std::runtime_error(dir + ": database folder does not exist");
  const std::string csv = (fs::path(dir) / "poses.csv").string();
  std::ifstream in(csv);
  if (!in) throw std::runtime_error(csv + ": cannot open (a database folder needs poses.csv)");
  std::string line;
  if (!std::getline(in, line)) throw std::runtime_error(csv + ": empty file (expected a header row)");
  const auto header = splitCsvLine(line);
  auto col = [&](const std::string& name, bool required) {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    if (required)
      throw std::runtime_error(csv + ": header has no column '" + name +
                               "' (need file,lat,lon,heading,pitch,fov)");
    return -1;
  };
  const int c_file = col("file", true), c_lat = col("lat", true), c_lon = col("lon", true),
            c_head = col("heading", true), c_pitch = col("pitch", true), c_fov = col("fov", true),
            c_alt = col("alt", false), c_roll = col("roll", false), c_height = col("camera_height_m", false);
  int lineno = 1;
  while (std::getline(in, line)) {
    ++lineno;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto cells = splitCsvLine(line);
    const std::string where = csv + ":" + std::to_string(lineno);
    if (cells.size() < header.size())
      throw std::runtime_error(where + ": " + std::to_string(cells.size()) + " cells, header has " +
                               std::to_string(header.size()));
    StoredImage s;
    s.file = (fs::path(dir) / cells[c_file]).string();
    if (!fs::exists(s.file))
      throw std::runtime_error(where + ": image '" + cells[c_file] + "' does not exist");
    s.pose.lat_deg = parseNumber(cells[c_lat], where, "lat");
    s.pose.lon_deg = parseNumber(cells[c_lon], where, "lon");
    s.pose.heading_deg = wrap360(parseNumber(cells[c_head], where, "heading"));
    s.pose.pitch_deg = parseNumber(cells[c_pitch], where, "pitch");
    s.fov_deg = parseNumber(cells[c_fov], where, "fov");
    if (c_alt >= 0 && !cells[c_alt].empty()) s.pose.alt_m = parseNumber(cells[c_alt], where, "alt");
    if (c_roll >= 0 && !cells[c_roll].empty()) s.pose.roll_deg = parseNumber(cells[c_roll], where, "roll");
    if (c_height >= 0 && !cells[c_height].empty()) {
      s.camera_height_m = parseNumber(cells[c_height], where, "camera_height_m");
      if (!(s.camera_height_m > 0.1 && s.camera_height_m < 10))
        throw std::runtime_error(where +
                                 ": camera_height_m must be in (0.1, 10) m (the camera above the road)");
    }
    if (std::abs(s.pose.lat_deg) > 90 || std::abs(s.pose.lon_deg) > 180)
      throw std::runtime_error(where + ": latitude/longitude out of range");
    if (!(s.fov_deg > 1 && s.fov_deg < 179))
      throw std::runtime_error(where + ": fov must be in (1, 179) degrees");
    images_.push_back(s);
  }
  if (images_.empty()) throw std::runtime_error(csv + ": lists no image");
  frame_ = LocalEnu(images_[0].pose.lat_deg, images_[0].pose.lon_deg);
  enu_.reserve(images_.size());
  for (const auto& s : images_) enu_.push_back(frame_.toEnu(s.pose.lat_deg, s.pose.lon_deg));
}

std::string FolderViewSource::describe() const {
  return "folder " + dir_ + " (" + std::to_string(images_.size()) + " images)";
}

int FolderViewSource::nearest(const ViewRequest& req, std::string* why) const {
  if (!std::isfinite(req.lat_deg) || !std::isfinite(req.lon_deg) || !std::isfinite(req.heading_deg)) {
    if (why) *why = "request position or heading is not finite";
    return -1;
  }
  const Eigen::Vector3d p = frame_.toEnu(req.lat_deg, req.lon_deg);
  const NearestStored n = nearestStored(
      images_.size(), [&](std::size_t i) { return (enu_[i] - p).head<2>().norm(); },
      [&](std::size_t i) {
        return !(std::abs(angleDiffDeg(images_[i].pose.heading_deg, req.heading_deg)) >
                 opt_.max_heading_diff_deg);
      });
  if (n.index < 0 || n.distance_m > opt_.max_distance_m) {
    if (why) {
      char buf[256];
      std::snprintf(buf, sizeof buf,
                    "no database image within %.1f m of (%.7f, %.7f) looking within %.0f deg of heading %.2f "
                    "(nearest image of any heading: %.1f m)",
                    opt_.max_distance_m, req.lat_deg, req.lon_deg, opt_.max_heading_diff_deg, req.heading_deg,
                    n.nearest_any_m);
      *why = buf;
    }
    return -1;
  }
  return n.index;
}

bool FolderViewSource::snaps(int i, const ViewRequest& req) const {
  const StoredImage& s = images_[i];
  return opt_.snap_angle_deg > 0 &&
         std::abs(angleDiffDeg(s.pose.heading_deg, req.heading_deg)) <= opt_.snap_angle_deg &&
         std::abs(s.pose.pitch_deg - req.pitch_deg) <= opt_.snap_angle_deg;
}

std::string FolderViewSource::viewKey(const ViewRequest& req) const {
  const int i = nearest(req, nullptr);
  if (i < 0) return {};
  return images_[i].file + viewKeySuffix(req, snaps(i, req));
}

cv::Mat FolderViewSource::decoded(int index, std::string* why) const {
  const std::string key = std::to_string(index);
  if (const auto hit = decoded_.get(key)) return *hit;
  cv::Mat img = loadImage(images_[index].file, why);  // decoded outside the cache's lock
  if (!img.empty()) decoded_.put(key, std::make_shared<const cv::Mat>(img), matBytes(img));
  return img;
}

ViewResult FolderViewSource::fetch(const ViewRequest& req) const {
  ViewResult r;
  if (req.width <= 0 || req.height <= 0 || !(req.fov_deg > 1 && req.fov_deg < 179)) {
    r.reason = "request size or fov is invalid";
    return r;
  }
  const int i = nearest(req, &r.reason);
  if (i < 0) return r;
  const StoredImage& s = images_[i];
  cv::Mat img = decoded(i, &r.reason);
  if (img.empty()) return r;
  const CameraIntrinsics k_stored = CameraIntrinsics::fromFov(s.fov_deg, img.cols, img.rows);
  const CameraIntrinsics k_req = CameraIntrinsics::fromFov(req.fov_deg, req.width, req.height);
  // A snapped request keeps the stored camera's angles (only the intrinsics change, if at all).
  const bool snapped = snaps(i, req);
  const double to_heading = snapped ? s.pose.heading_deg : req.heading_deg;
  const double to_pitch = snapped ? s.pose.pitch_deg : req.pitch_deg;
  const double to_roll = snapped ? s.pose.roll_deg : 0.0;
  const cv::Matx33d H = rotationHomography(k_stored, s.pose.heading_deg, s.pose.pitch_deg, s.pose.roll_deg,
                                           k_req, to_heading, to_pitch, to_roll);
  View v;
  v.key = viewKey(req);
  v.source = s.file;
  v.pose = s.pose;
  v.fov_deg = req.fov_deg;
  v.camera_height_m = s.camera_height_m;
  v.pose.heading_deg = wrap360(to_heading);
  v.pose.pitch_deg = to_pitch;
  v.pose.roll_deg = to_roll;
  if (maxDeviationFromIdentity(H) < 1e-9 && img.cols == req.width && img.rows == req.height) {
    v.image = img;  // the stored view itself: no resampling, so an exact match stays exact
  } else {
    try {
      cv::warpPerspective(img, v.image, cv::Mat(H), cv::Size(req.width, req.height), cv::INTER_LINEAR,
                          cv::BORDER_CONSTANT, cv::Scalar::all(0));
    } catch (const cv::Exception& e) {
      r.reason = s.file + ": cannot warp to the requested view: " + e.what();
      return r;
    }
  }
  r.view = std::move(v);
  return r;
}

}  // namespace sd
