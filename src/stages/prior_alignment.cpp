#include "stages/prior_alignment.h"

#include <Eigen/Geometry>
#include <cmath>
#include <stdexcept>

#include "core/geodesy.h"
#include "core/homography.h"
#include "core/image_util.h"
#include "core/rotation.h"

namespace sd {

std::string PriorAlignmentOptions::check() const {
  if (!(live_camera_height_m > 0.1 && live_camera_height_m < 10))
    return "'live_camera_height_m' must be in (0.1, 10) m, got " + formatNumber(live_camera_height_m);
  if (!(db_camera_height_m > 0.1 && db_camera_height_m < 10))
    return "'db_camera_height_m' must be in (0.1, 10) m, got " + formatNumber(db_camera_height_m);
  if (!(max_distance_m > 0 && max_distance_m <= 100))
    return "'max_distance_m' must be in (0, 100] m, got " + formatNumber(max_distance_m);
  if (!(max_heading_diff_deg > 0 && max_heading_diff_deg <= 90))
    return "'max_heading_diff_deg' must be in (0, 90], got " + formatNumber(max_heading_diff_deg);
  if (!(keep_carried_margin <= 1))
    return "'keep_carried_margin' must be <= 1 (< 0: off), got " + formatNumber(keep_carried_margin);
  if (!(fit_max_lateral_m >= 0 && fit_max_lateral_m <= 3))
    return "'fit_max_lateral_m' must be in [0, 3] m, got " + formatNumber(fit_max_lateral_m);
  if (!(fit_lateral_step_m > 0 && fit_lateral_step_m <= 1))
    return "'fit_lateral_step_m' must be in (0, 1] m, got " + formatNumber(fit_lateral_step_m);
  if (!(fit_max_yaw_deg >= 0 && fit_max_yaw_deg <= 10))
    return "'fit_max_yaw_deg' must be in [0, 10], got " + formatNumber(fit_max_yaw_deg);
  if (!(fit_max_pitch_deg >= 0 && fit_max_pitch_deg <= 10))
    return "'fit_max_pitch_deg' must be in [0, 10], got " + formatNumber(fit_max_pitch_deg);
  if (!(fit_max_forward_m >= 0 && fit_max_forward_m <= 20))
    return "'fit_max_forward_m' must be in [0, 20] m, got " + formatNumber(fit_max_forward_m);
  if (!(min_agreement > 0 && min_agreement <= 1))
    return "'min_agreement' must be in (0, 1], got " + formatNumber(min_agreement);
  if (min_live_lane_px < 1) return "'min_live_lane_px' must be >= 1, got " + formatNumber(min_live_lane_px);
  return {};
}

LaneFusionOptions PriorAlignmentOptions::fitOptions(const LaneFusionOptions& base) const {
  LaneFusionOptions o = base;
  o.enabled = true;
  o.max_lateral_m = fit_max_lateral_m;
  o.lateral_step_m = fit_lateral_step_m;
  o.max_yaw_deg = fit_max_yaw_deg;
  o.max_pitch_deg = fit_max_pitch_deg;
  o.max_forward_m = fit_max_forward_m;
  // Metres off before the fit: every live marking counts (the crosswalk that tells where along the road).
  o.markings_near_px = -1;
  o.min_agreement = min_agreement;
  o.reject_agreement = std::min(o.reject_agreement, min_agreement);
  o.min_live_lane_px = min_live_lane_px;
  // GPS is metres off sideways: the dashes alone (fusion.along_min_live_px) never confirm an alignment from
  // the poses, only the full fit does.
  o.along_min_live_px = 0;
  o.reject_min_live_lane_px = std::max(o.reject_min_live_lane_px, min_live_lane_px);
  o.camera_height_m = live_camera_height_m;
  return o;
}

PriorAligner::PriorAligner(PriorAlignmentOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("prior: " + err);
}

PriorAlignmentResult PriorAligner::align(const View& db, const GeoPose& live,
                                         const CameraIntrinsics& live_camera) const {
  PriorAlignmentResult r;
  if (!opt_.enabled) {
    r.reason = "prior alignment disabled";
    return r;
  }
  try {
    if (db.image.empty() || !live_camera.check().empty()) {
      r.reason = "no database image or live camera";
      return r;
    }
    r.heading_diff_deg = angleDiffDeg(db.pose.heading_deg, live.heading_deg);
    if (std::abs(r.heading_diff_deg) > opt_.max_heading_diff_deg) {
      r.reason = "database view heading differs by " + formatNumber(r.heading_diff_deg) + " deg";
      return r;
    }
    const double h_db = db.camera_height_m > 0 ? db.camera_height_m : opt_.db_camera_height_m;
    const double h_live = opt_.live_camera_height_m;
    // ENU at the database camera's foot on the road; both cameras at their heights above the same plane.
    const LocalEnu enu(db.pose.lat_deg, db.pose.lon_deg);
    Eigen::Vector3d p_live = enu.toEnu(live.lat_deg, live.lon_deg);
    p_live.z() = h_live;
    const Eigen::Vector3d p_db(0, 0, h_db);
    r.distance_m = std::hypot(p_live.x(), p_live.y());
    if (r.distance_m > opt_.max_distance_m) {
      r.reason = "nearest database view is " + formatNumber(r.distance_m) + " m from the live position";
      return r;
    }
    const Eigen::Matrix3d C_db = cameraToEnu(db.pose.heading_deg, db.pose.pitch_deg, db.pose.roll_deg);
    const Eigen::Matrix3d C_live = cameraToEnu(live.heading_deg, live.pitch_deg, live.roll_deg);
    const Eigen::Matrix3d R = C_live.transpose() * C_db;
    const Eigen::Vector3d t = C_live.transpose() * (p_db - p_live);
    const Eigen::Vector3d n = roadNormalDownInCamera(db.pose.pitch_deg, db.pose.roll_deg);
    const Eigen::Vector3d right = roadRightInCamera(n);
    const Eigen::Vector3d d_db = C_db.transpose() * (p_live - p_db);  // live camera in db camera axes
    r.lateral_m = d_db.dot(right);
    r.forward_m = d_db.dot(right.cross(n));
    const Eigen::Matrix3d M = R + t * n.transpose() / h_db;
    cv::Matx33d Mc;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) Mc(i, j) = M(i, j);
    const CameraIntrinsics K_db =
        CameraIntrinsics::fromFov(db.fov_deg > 0 ? db.fov_deg : 60.0, db.image.cols, db.image.rows);
    const cv::Matx33d H = normalizeH(live_camera.K() * Mc * K_db.K().inv());
    if (!isUsableH(H)) {
      r.reason = "road homography of the poses is not usable";
      return r;
    }
    r.H = H;
    r.ok = true;
  } catch (const std::exception& e) {
    r = PriorAlignmentResult{};
    r.reason = std::string("prior alignment failed: ") + e.what();
  }
  return r;
}

}  // namespace sd
