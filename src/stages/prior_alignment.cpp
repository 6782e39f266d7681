#include "stages/prior_alignment.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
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

LivePoseFromH PriorAligner::livePose(const View& db, const cv::Matx33d& H,
                                     const CameraIntrinsics& live_camera, double max_skew) const {
  LivePoseFromH r;
  try {
    if (db.image.empty() || !live_camera.check().empty() || !isUsableH(H)) {
      r.reason = "no database image, live camera or usable homography";
      return r;
    }
    const double h_db = db.camera_height_m > 0 ? db.camera_height_m : opt_.db_camera_height_m;
    const CameraIntrinsics K_db =
        CameraIntrinsics::fromFov(db.fov_deg > 0 ? db.fov_deg : 60.0, db.image.cols, db.image.rows);
    const cv::Matx33d Mc = live_camera.K().inv() * H * K_db.K();
    Eigen::Matrix3d M;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) M(i, j) = Mc(i, j);
    // M = s (R + t n^T / h_db): directions in the road plane (n^T v = 0) are only rotated and scaled.
    const Eigen::Vector3d n = roadNormalDownInCamera(db.pose.pitch_deg, db.pose.roll_deg);
    const Eigen::Vector3d right = roadRightInCamera(n);
    const Eigen::Vector3d fwd = right.cross(n);
    Eigen::Vector3d a = M * right, b = M * fwd;
    if (b.z() < 0) {  // H is known up to its sign: the road ahead stays ahead of the live camera
      M = -M;
      a = -a;
      b = -b;
    }
    const double la = a.norm(), lb = b.norm();
    if (!(la > 1e-12 && lb > 1e-12)) {
      r.reason = "homography collapses the road plane";
      return r;
    }
    const double ratio = la / lb, cosang = a.dot(b) / (la * lb);
    if (std::abs(ratio - 1.0) > max_skew || std::abs(cosang) > max_skew) {
      r.reason = "not the road homography of a camera over the road (axis ratio " + formatNumber(ratio) +
                 ", cosine " + formatNumber(cosang) + ")";
      return r;
    }
    const double s = std::sqrt(la * lb);
    // The nearest rotation taking (right, fwd, n) to the images of right and fwd (SVD of the pair).
    Eigen::Matrix3d A;
    A.col(0) = a / la;
    A.col(1) = b / lb;
    A.col(2) = (a / la).cross(b / lb).normalized();
    Eigen::Matrix3d B;
    B.col(0) = right;
    B.col(1) = fwd;
    B.col(2) = right.cross(fwd);
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(A * B.transpose(), Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0) {
      Eigen::Matrix3d U = svd.matrixU();
      U.col(2) = -U.col(2);
      R = U * svd.matrixV().transpose();
    }
    const Eigen::Vector3d t = h_db * (M * n / s - R * n);
    const Eigen::Matrix3d C_db = cameraToEnu(db.pose.heading_deg, db.pose.pitch_deg, db.pose.roll_deg);
    const Eigen::Matrix3d C_live = C_db * R.transpose();
    const Eigen::Vector3d p_db(0, 0, h_db);
    const Eigen::Vector3d p_live = p_db - C_live * t;
    const LocalEnu enu(db.pose.lat_deg, db.pose.lon_deg);
    const LatLon ll = enu.toGeo(Eigen::Vector3d(p_live.x(), p_live.y(), 0.0));
    r.pose.lat_deg = ll.lat_deg;
    r.pose.lon_deg = ll.lon_deg;
    enuToHeadingPitchRoll(C_live, r.pose.heading_deg, r.pose.pitch_deg, r.pose.roll_deg);
    r.height_m = p_live.z();
    r.pose.alt_m = r.height_m;
    const Eigen::Vector3d d_db = C_db.transpose() * (p_live - p_db);
    r.lateral_m = d_db.dot(right);
    r.forward_m = d_db.dot(fwd);
    r.ok = std::isfinite(r.pose.lat_deg) && std::isfinite(r.pose.lon_deg) && std::isfinite(r.height_m);
    if (!r.ok) r.reason = "pose from the homography is not finite";
  } catch (const std::exception& e) {
    r = LivePoseFromH{};
    r.reason = std::string("pose from the homography failed: ") + e.what();
  }
  return r;
}

}  // namespace sd
