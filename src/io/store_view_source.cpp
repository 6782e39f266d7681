#include "io/store_view_source.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

#include "core/camera.h"
#include "core/equirect.h"
#include "core/homography.h"
#include "core/rotation.h"
#include "io/stored_view_choice.h"

namespace sd {

namespace {

std::optional<LocalEnu> anchorOf(const ImageryStore& s, bool allow_empty) {
  const std::int64_t id = s.firstId();
  const auto first = id > 0 ? s.get(id, false) : std::nullopt;
  if (!first) {
    if (allow_empty) return std::nullopt;
    throw std::runtime_error(s.path() + ": the imagery store holds no view");
  }
  return LocalEnu(first->lat_deg, first->lon_deg);
}

}  // namespace

StoreViewSource::StoreViewSource(const std::string& path, FolderSourceOptions options, bool allow_empty)
    : path_(path),
      opt_(options),
      store_(std::make_unique<ImageryStore>(path, ImageryStore::Mode::kReadOnly)),
      frame_(anchorOf(*store_, allow_empty)),
      decoded_(options.cacheBytes()) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("store source: " + err);
  const StoreInfo info = store_->info();
  count_ = info.images;
  panoramas_ = info.panoramas;
}

void StoreViewSource::invalidate() {
  const StoreInfo info = store_->info();
  count_ = info.images;
  panoramas_ = info.panoramas;
  std::lock_guard<std::mutex> lock(memo_mu_);
  ++generation_;
  memo_.clear();
}

bool StoreViewSource::splitKey(const std::string& view_key, std::int64_t* id, std::string* rest) const {
  const std::string head = path_ + "#";
  if (view_key.compare(0, head.size(), head) != 0) return false;
  std::size_t i = head.size(), j = i;
  while (j < view_key.size() && view_key[j] >= '0' && view_key[j] <= '9') ++j;
  if (j == i || j - i > 18) return false;
  *id = std::stoll(view_key.substr(i, j - i));
  *rest = view_key.substr(j);
  return true;
}

std::optional<std::string> StoreViewSource::loadDerived(const std::string& view_key, const std::string& kind,
                                                        const std::string& params) const {
  std::int64_t id = 0;
  std::string rest;
  if (!splitKey(view_key, &id, &rest)) return std::nullopt;
  try {
    return store_->derived(id, kind + rest, params);
  } catch (const std::exception&) {
    return std::nullopt;  // a damaged row: made again
  }
}

bool StoreViewSource::saveDerived(const std::string& view_key, const std::string& kind,
                                  const std::string& params, const std::string& data) const {
  std::int64_t id = 0;
  std::string rest;
  if (!splitKey(view_key, &id, &rest)) return false;
  std::lock_guard<std::mutex> lock(derived_mu_);
  if (derived_readonly_) return false;
  try {
    if (!derived_writer_)
      derived_writer_ = std::make_unique<ImageryStore>(path_, ImageryStore::Mode::kReadWrite);
    derived_writer_->putDerived(id, kind + rest, params, data);
    return true;
  } catch (const std::exception&) {
    derived_readonly_ = !derived_writer_;  // cannot open for writing: do not try at every view
    return false;
  }
}

std::string StoreViewSource::describe() const {
  return "store " + path_ + " (" + std::to_string(count_.load()) + " views, " +
         std::to_string(panoramas_.load()) + " panoramas)";
}

std::vector<StoredView> StoreViewSource::near(double lat_deg, double lon_deg, double radius_m,
                                              double heading_deg, double heading_window_deg) const {
  return store_->near(lat_deg, lon_deg, radius_m, heading_deg, heading_window_deg);
}

std::shared_ptr<const StoredView> StoreViewSource::nearest(const ViewRequest& req, std::string* why) const {
  if (!std::isfinite(req.lat_deg) || !std::isfinite(req.lon_deg) || !std::isfinite(req.heading_deg)) {
    if (why) *why = "request position or heading is not finite";
    return nullptr;
  }
  // A search asks for the same request several times (its key, then its pixels): answered from a memo.
  std::string memo_key(3 * sizeof(double), '\0');
  std::memcpy(memo_key.data(), &req.lat_deg, sizeof(double));
  std::memcpy(memo_key.data() + sizeof(double), &req.lon_deg, sizeof(double));
  std::memcpy(memo_key.data() + 2 * sizeof(double), &req.heading_deg, sizeof(double));
  std::uint64_t generation = 0;
  {
    std::lock_guard<std::mutex> lock(memo_mu_);
    auto it = memo_.find(memo_key);
    if (it != memo_.end()) {
      if (!it->second.first && why) *why = it->second.second;
      return it->second.first;
    }
    generation = generation_;
  }
  std::string reason;
  auto found = nearestUncached(req, &reason);
  std::lock_guard<std::mutex> lock(memo_mu_);
  if (memo_.size() >= 4096) memo_.clear();
  if (generation == generation_) memo_.emplace(memo_key, std::make_pair(found, reason));
  if (!found && why) *why = reason;
  return found;
}

std::shared_ptr<const StoredView> StoreViewSource::nearestUncached(const ViewRequest& req,
                                                                   std::string* why) const {
  // The R*Tree narrows the store to a box around a disc a little wider than max_distance_m; the choice among
  // those is the folder source's: distance in the local frame, the first in id order on a tie.
  const double radius = opt_.max_distance_m * 1.01 + 1.0;
  const LocalEnu* frame = nullptr;  // once set, frame_ never changes: used outside the lock
  {
    std::lock_guard<std::mutex> lock(frame_mu_);
    if (!frame_) frame_ = anchorOf(*store_, true);
    if (!frame_) {
      if (why) *why = path_ + ": the imagery store holds no view yet";
      return nullptr;
    }
    frame = &*frame_;
  }
  std::vector<StoredView> cands = store_->aroundBox(req.lat_deg, req.lon_deg, radius);
  const Eigen::Vector3d p = frame->toEnu(req.lat_deg, req.lon_deg);
  const NearestStored n = nearestStored(
      cands.size(),
      [&](std::size_t i) { return (frame->toEnu(cands[i].lat_deg, cands[i].lon_deg) - p).head<2>().norm(); },
      [&](std::size_t i) {
        return cands[i].panorama ||
               !(std::abs(angleDiffDeg(cands[i].heading_deg, req.heading_deg)) > opt_.max_heading_diff_deg);
      });
  if (n.index < 0 || n.distance_m > opt_.max_distance_m) {
    if (why) {
      char buf[320];
      if (std::isfinite(n.nearest_any_m))
        std::snprintf(buf, sizeof buf,
                      "no stored view within %.1f m of (%.7f, %.7f) looking within %.0f deg of heading %.2f "
                      "(nearest view of any heading: %.1f m)",
                      opt_.max_distance_m, req.lat_deg, req.lon_deg, opt_.max_heading_diff_deg,
                      req.heading_deg, n.nearest_any_m);
      else
        std::snprintf(buf, sizeof buf, "no stored view within %.1f m of (%.7f, %.7f) at any heading",
                      opt_.max_distance_m, req.lat_deg, req.lon_deg);
      *why = buf;
    }
    return nullptr;
  }
  return std::make_shared<const StoredView>(std::move(cands[static_cast<std::size_t>(n.index)]));
}

bool StoreViewSource::snaps(const StoredView& s, const ViewRequest& req) const {
  return !s.panorama && opt_.snap_angle_deg > 0 &&
         std::abs(angleDiffDeg(s.heading_deg, req.heading_deg)) <= opt_.snap_angle_deg &&
         std::abs(s.pitch_deg - req.pitch_deg) <= opt_.snap_angle_deg;
}

std::string StoreViewSource::viewKey(const ViewRequest& req) const {
  std::shared_ptr<const StoredView> s;
  try {
    s = nearest(req, nullptr);
  } catch (const std::exception&) {
    return {};
  }
  if (!s) return {};
  return path_ + "#" + std::to_string(s->id) + viewKeySuffix(req, snaps(*s, req));
}

cv::Mat StoreViewSource::decoded(const StoredView& s, std::string* why) const {
  const std::string key = std::to_string(s.id);
  if (const auto hit = decoded_.get(key)) return *hit;
  const auto full = store_->get(s.id, true);
  if (!full) {
    if (why) *why = path_ + ": view " + std::to_string(s.id) + " vanished from the store";
    return {};
  }
  std::string w;
  cv::Mat img = decodeViewBlob(full->jpeg, kMaxPixels, &w);  // decoded outside the cache's lock
  if (img.empty()) {
    if (why) *why = path_ + ": view " + std::to_string(s.id) + ": " + w;
    return img;
  }
  decoded_.put(key, std::make_shared<const cv::Mat>(img), matBytes(img));
  return img;
}

ViewResult StoreViewSource::fetch(const ViewRequest& req) const {
  ViewResult r;
  if (req.width <= 0 || req.height <= 0 || !(req.fov_deg > 1 && req.fov_deg < 179)) {
    r.reason = "request size or fov is invalid";
    return r;
  }
  try {
    const std::shared_ptr<const StoredView> sp = nearest(req, &r.reason);
    if (!sp) return r;
    const StoredView& s = *sp;
    cv::Mat img = decoded(s, &r.reason);
    if (img.empty()) return r;
    View v;
    v.key = viewKey(req);
    v.source = path_ + "#" + std::to_string(s.id);
    v.pose.lat_deg = s.lat_deg;
    v.pose.lon_deg = s.lon_deg;
    v.pose.alt_m = s.alt_m;
    v.camera_height_m = s.camera_height_m;
    v.fov_deg = req.fov_deg;
    if (s.panorama) {
      // A new perspective view at exactly the requested angles.
      v.image = perspectiveFromEquirect(img, s.heading_deg, req.heading_deg, req.pitch_deg, req.fov_deg,
                                        req.width, req.height);
      v.pose.heading_deg = wrap360(req.heading_deg);
      v.pose.pitch_deg = req.pitch_deg;
      v.pose.roll_deg = 0.0;
    } else {
      CameraIntrinsics k_stored = CameraIntrinsics::fromFov(s.fov_deg, img.cols, img.rows);
      if (s.fx > 0 && s.fy > 0) {
        k_stored.fx = s.fx;
        k_stored.fy = s.fy;
        k_stored.cx = s.cx;
        k_stored.cy = s.cy;
        if (s.width > 0 && s.height > 0 && (s.width != img.cols || s.height != img.rows))
          k_stored = k_stored.scaled(img.cols, img.rows);
      }
      const CameraIntrinsics k_req = CameraIntrinsics::fromFov(req.fov_deg, req.width, req.height);
      const bool snapped = snaps(s, req);
      const double to_heading = snapped ? s.heading_deg : req.heading_deg;
      const double to_pitch = snapped ? s.pitch_deg : req.pitch_deg;
      const double to_roll = snapped ? s.roll_deg : 0.0;
      const cv::Matx33d H = rotationHomography(k_stored, s.heading_deg, s.pitch_deg, s.roll_deg, k_req,
                                               to_heading, to_pitch, to_roll);
      v.pose.heading_deg = wrap360(to_heading);
      v.pose.pitch_deg = to_pitch;
      v.pose.roll_deg = to_roll;
      if (maxDeviationFromIdentity(H) < 1e-9 && img.cols == req.width && img.rows == req.height) {
        v.image = img;
      } else {
        cv::warpPerspective(img, v.image, cv::Mat(H), cv::Size(req.width, req.height), cv::INTER_LINEAR,
                            cv::BORDER_CONSTANT, cv::Scalar::all(0));
      }
    }
    r.view = std::move(v);
  } catch (const std::exception& e) {
    r.view.reset();
    r.reason = e.what();
  }
  return r;
}

std::shared_ptr<ViewSource> openViewSource(const std::string& path, const FolderSourceOptions& options) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const bool sqlite_name = fs::path(path).extension() == ".sqlite";
  if (fs::is_directory(path, ec) && !sqlite_name) return std::make_shared<FolderViewSource>(path, options);
  if (sqlite_name || ImageryStore::looksLikeStore(path))
    return std::make_shared<StoreViewSource>(path, options);
  if (!fs::exists(path, ec))
    throw std::runtime_error(
        path + ": does not exist (a database is a folder with poses.csv or a .sqlite imagery store)");
  throw std::runtime_error(path + ": neither a database folder nor an imagery store (not an SQLite file)");
}

}  // namespace sd
