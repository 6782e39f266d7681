#include "stages/relative_pose.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>
#include <stdexcept>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/geodesy.h"
#include "core/homography.h"
#include "core/image_util.h"
#include "core/rotation.h"
#include "core/time.h"

namespace sd {

namespace {

cv::Matx33d toCv(const Eigen::Matrix3d& m) {
  cv::Matx33d o;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) o(r, c) = m(r, c);
  return o;
}

/// 2-NN ratio test in both directions, kept when both agree: pairs (index in a, index in b).
std::vector<std::pair<int, int>> mutualMatches(const cv::Mat& a, const cv::Mat& b, double ratio) {
  std::vector<std::pair<int, int>> out;
  if (a.empty() || b.empty() || a.type() != b.type() || a.cols != b.cols || a.rows < 2 || b.rows < 2)
    return out;
  cv::BFMatcher bf(a.type() == CV_8U ? cv::NORM_HAMMING : cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> ab, ba;
  bf.knnMatch(a, b, ab, 2);
  bf.knnMatch(b, a, ba, 2);
  std::vector<int> best_ba(static_cast<std::size_t>(b.rows), -1);
  for (const auto& m : ba)
    if (m.size() == 2 && m[0].distance < ratio * m[1].distance)
      best_ba[static_cast<std::size_t>(m[0].queryIdx)] = m[0].trainIdx;
  for (const auto& m : ab)
    if (m.size() == 2 && m[0].distance < ratio * m[1].distance &&
        best_ba[static_cast<std::size_t>(m[0].trainIdx)] == m[0].queryIdx)
      out.emplace_back(m[0].queryIdx, m[0].trainIdx);
  return out;
}

/// Descriptor distance of rows a (of A) and b (of B): Hamming for binary descriptors, L2 otherwise.
double descriptorDistance(const cv::Mat& A, int a, const cv::Mat& B, int b) {
  return cv::norm(A.row(a), B.row(b), A.type() == CV_8U ? cv::NORM_HAMMING : cv::NORM_L2);
}

/// The nearest and the second nearest candidate of one point by descriptor distance, for the ratio test.
struct NearestTwo {
  double best = 1e18, second = 1e18;
  int best_j = -1;  ///< the nearest candidate (-1: none offered)

  void offer(double d, int j) {
    if (d < best) {
      second = best;
      best = d;
      best_j = j;
    } else if (d < second) {
      second = d;
    }
  }
  /// A nearest candidate that beats the second nearest by the ratio (a lone candidate passes).
  bool passes(double ratio) const { return best_j >= 0 && best < ratio * second; }
};

/// Matches of descriptor rows a (at predicted live positions pred) among the live rows b (at pts_b) within
/// radius_px of the prediction only: the nearest must beat the second nearest there by the ratio, and each
/// live point keeps its best match. Pairs (index in a, index in b).
std::vector<std::pair<int, int>> guidedMatches(const cv::Mat& a, const std::vector<cv::Point2f>& pred,
                                               const cv::Mat& b, const std::vector<cv::Point2f>& pts_b,
                                               double radius_px, double ratio) {
  std::vector<std::pair<int, int>> out;
  if (a.empty() || b.empty() || a.type() != b.type() || a.cols != b.cols) return out;
  const double r2 = radius_px * radius_px;
  std::vector<double> taken(pts_b.size(), 1e18);
  std::vector<int> owner(pts_b.size(), -1);
  for (int i = 0; i < a.rows; ++i) {
    const cv::Point2f& p = pred[static_cast<std::size_t>(i)];
    NearestTwo n;
    for (int j = 0; j < static_cast<int>(pts_b.size()); ++j) {
      const double dx = pts_b[static_cast<std::size_t>(j)].x - p.x,
                   dy = pts_b[static_cast<std::size_t>(j)].y - p.y;
      if (dx * dx + dy * dy > r2) continue;
      n.offer(descriptorDistance(a, i, b, j), j);
    }
    if (!n.passes(ratio)) continue;
    if (n.best < taken[static_cast<std::size_t>(n.best_j)]) {
      taken[static_cast<std::size_t>(n.best_j)] = n.best;
      owner[static_cast<std::size_t>(n.best_j)] = i;
    }
  }
  for (int j = 0; j < static_cast<int>(owner.size()); ++j)
    if (owner[static_cast<std::size_t>(j)] >= 0) out.emplace_back(owner[static_cast<std::size_t>(j)], j);
  return out;
}

/// Matches guided by the known epipolar geometry of two database views: for each point of view 0, the
/// points of view 1 within max_px of its epipolar line; the nearest descriptor wins when it beats the second
/// nearest by the ratio. Pairs (index in 0, index in 1).
std::vector<std::pair<int, int>> epipolarMatches(const Features& f0, const Features& f1, const cv::Matx33d& F,
                                                 double max_px, double ratio) {
  std::vector<std::pair<int, int>> out;
  if (f0.descriptors.empty() || f1.descriptors.empty() || f0.descriptors.type() != f1.descriptors.type() ||
      f0.descriptors.cols != f1.descriptors.cols)
    return out;
  for (int i = 0; i < static_cast<int>(f0.points.size()); ++i) {
    const cv::Point2f& x0 = f0.points[static_cast<std::size_t>(i)];
    const cv::Vec3d l = F * cv::Vec3d(x0.x, x0.y, 1.0);
    const double nl = std::hypot(l[0], l[1]);
    if (nl < 1e-12) continue;
    NearestTwo n;
    for (int j = 0; j < static_cast<int>(f1.points.size()); ++j) {
      const cv::Point2f& x1 = f1.points[static_cast<std::size_t>(j)];
      if (std::abs(l[0] * x1.x + l[1] * x1.y + l[2]) / nl > max_px) continue;
      n.offer(descriptorDistance(f0.descriptors, i, f1.descriptors, j), j);
    }
    if (n.passes(ratio)) out.emplace_back(i, n.best_j);
  }
  return out;
}

CameraIntrinsics cameraOf(const View& v) {
  return CameraIntrinsics::fromFov(v.fov_deg, v.image.cols, v.image.rows);
}

double rotationAngleDeg(const cv::Matx33d& R) {
  const double c = std::clamp((cv::trace(R) - 1.0) / 2.0, -1.0, 1.0);
  return std::acos(c) * 180.0 / 3.14159265358979323846;
}

}  // namespace

std::string RelativePoseOptions::check() const {
  if (!(baseline_m > 0 && baseline_m <= 50))
    return "'baseline_m' must be in (0, 50] m, got " + formatNumber(baseline_m);
  if (!(min_baseline_m > 0 && min_baseline_m <= baseline_m))
    return "'min_baseline_m' must be in (0, baseline_m], got " + formatNumber(min_baseline_m);
  if (!(max_baseline_m == 0 || (max_baseline_m >= baseline_m && max_baseline_m <= 50)))
    return "'max_baseline_m' must be 0 (baseline_m only) or in [baseline_m, 50] m, got " +
           formatNumber(max_baseline_m);
  if (!(ratio > 0 && ratio <= 1)) return "'ratio' must be in (0, 1], got " + formatNumber(ratio);
  if (!(live_ratio > 0 && live_ratio <= 1))
    return "'live_ratio' must be in (0, 1], got " + formatNumber(live_ratio);
  if (!(max_triangulation_px > 0 && max_triangulation_px <= 20))
    return "'max_triangulation_px' must be in (0, 20], got " + formatNumber(max_triangulation_px);
  if (!(min_depth_m >= 0 && min_depth_m < max_depth_m))
    return "'min_depth_m' must be >= 0 and below 'max_depth_m', got " + formatNumber(min_depth_m);
  if (!(max_depth_m > 0 && max_depth_m <= 10000))
    return "'max_depth_m' must be in (0, 10000], got " + formatNumber(max_depth_m);
  if (!(pnp_reprojection_px > 0 && pnp_reprojection_px <= 20))
    return "'pnp_reprojection_px' must be in (0, 20], got " + formatNumber(pnp_reprojection_px);
  if (pnp_iterations < 10 || pnp_iterations > 100000)
    return "'pnp_iterations' must be in [10, 100000], got " + formatNumber(pnp_iterations);
  if (min_inliers < 6) return "'min_inliers' must be >= 6, got " + formatNumber(min_inliers);
  if (!(max_lateral_m > 0 && max_lateral_m <= 50))
    return "'max_lateral_m' must be in (0, 50] m, got " + formatNumber(max_lateral_m);
  if (!(max_distance_m > 0 && max_distance_m <= 500))
    return "'max_distance_m' must be in (0, 500] m, got " + formatNumber(max_distance_m);
  if (!(max_rotation_deg > 0 && max_rotation_deg <= 90))
    return "'max_rotation_deg' must be in (0, 90], got " + formatNumber(max_rotation_deg);
  if (!(camera_height_m > 0.1 && camera_height_m < 10))
    return "'camera_height_m' must be in (0.1, 10) m, got " + formatNumber(camera_height_m);
  if (!(refine_lateral_m >= 0 && refine_lateral_m <= 5))
    return "'refine_lateral_m' must be in [0, 5] m, got " + formatNumber(refine_lateral_m);
  if (!(reanchor_back_m >= 0 && reanchor_back_m <= 20))
    return "'reanchor_back_m' must be in [0, 20] m, got " + formatNumber(reanchor_back_m);
  if (!(reanchor_ahead_m >= 0 && reanchor_ahead_m <= 50))
    return "'reanchor_ahead_m' must be in [0, 50] m, got " + formatNumber(reanchor_ahead_m);
  if (robust_min_inliers < 6)
    return "'robust_min_inliers' must be >= 6, got " + formatNumber(robust_min_inliers);
  if (!(guide_radius_px >= 0 && guide_radius_px <= 500))
    return "'guide_radius_px' must be in [0, 500] px, got " + formatNumber(guide_radius_px);
  if (!(refine_min_gain >= 0 && refine_min_gain < 2))
    return "'refine_min_gain' must be in [0, 2), got " + formatNumber(refine_min_gain);
  if (!(refine_longitudinal_m >= 0 && refine_longitudinal_m <= 20))
    return "'refine_longitudinal_m' must be in [0, 20] m, got " + formatNumber(refine_longitudinal_m);
  return {};
}

RelativePoseEstimator::RelativePoseEstimator(RelativePoseOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("relative_pose: " + err);
}

RelativePoseResult RelativePoseEstimator::estimate(const View& v0, const Features& f0, const View& v1,
                                                   const Features& f1, const Features& live,
                                                   const CameraIntrinsics& K_live, bool pool_robust,
                                                   const cv::Matx33d* H_guide) const {
  RelativePoseResult r;
  if (!opt_.enabled) {
    r.reason = "relative pose disabled";
    return r;
  }
  Stopwatch sw;
  try {
    const CameraIntrinsics K0 = cameraOf(v0), K1 = cameraOf(v1);
    if (!K0.check().empty() || !K1.check().empty() || !K_live.check().empty()) {
      r.reason = "a camera is unusable (image size or fov)";
      return r;
    }
    // V1 in V0's camera axes, from the two database poses (the same height above the road).
    const LocalEnu enu(v0.pose.lat_deg, v0.pose.lon_deg);
    const Eigen::Vector3d c1 = enu.toEnu(v1.pose.lat_deg, v1.pose.lon_deg);
    const Eigen::Vector3d c1_flat(c1.x(), c1.y(), 0.0);
    r.baseline_m = c1_flat.norm();
    if (r.baseline_m < opt_.min_baseline_m) {
      r.reason = "neighbour view only " + formatNumber(r.baseline_m) + " m from the chosen one";
      return r;
    }
    const Eigen::Matrix3d R0 = cameraToEnu(v0.pose.heading_deg, v0.pose.pitch_deg, v0.pose.roll_deg);
    const Eigen::Matrix3d R1 = cameraToEnu(v1.pose.heading_deg, v1.pose.pitch_deg, v1.pose.roll_deg);
    const Eigen::Matrix3d R10 = R1.transpose() * R0;
    const Eigen::Vector3d t10 = R1.transpose() * (-c1_flat);

    // Metric structure from V0 and V1: matches along the epipolar lines their known poses give.
    const cv::Matx33d R10m = toCv(R10);
    const cv::Vec3d t10v(t10.x(), t10.y(), t10.z());
    const cv::Matx33d tx(0, -t10v[2], t10v[1], t10v[2], 0, -t10v[0], -t10v[1], t10v[0], 0);
    const cv::Matx33d F = K1.K().inv().t() * tx * R10m * K0.K().inv();
    cv::Mat P0 = cv::Mat::zeros(3, 4, CV_64F), P1(3, 4, CV_64F);
    cv::Mat(K0.K()).copyTo(P0(cv::Rect(0, 0, 3, 3)));
    {
      cv::Matx34d Rt;
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) Rt(i, j) = R10(i, j);
        Rt(i, 3) = t10(i);
      }
      cv::Mat(K1.K() * Rt).copyTo(P1);
    }
    const cv::Matx33d K0m = K0.K(), K1m = K1.K(), R10c = R10m;
    const cv::Vec3d t10c(t10.x(), t10.y(), t10.z());
    // One descriptor family (the fast tier's ORB corners, or the robust tier's SIFT/AKAZE features):
    // triangulated from V0 and V1, then matched in the live frame. Adds to obj/img; counts the matches
    // between the database views and the structure points.
    std::vector<cv::Point3d> obj;
    std::vector<cv::Point2d> img;
    int db_matches = 0;
    // The pooled attempt takes only live matches near where the view's matched homography puts them.
    const cv::Matx33d* guide = pool_robust && H_guide && opt_.guide_radius_px > 0 ? H_guide : nullptr;
    const auto addFamily = [&](const std::vector<cv::Point2f>& pts0, const cv::Mat& desc0,
                               const std::vector<cv::Point2f>& pts1, const cv::Mat& desc1,
                               const std::vector<cv::Point2f>& ptsl, const cv::Mat& descl) {
      Features a, b;
      a.points = pts0;
      a.descriptors = desc0;
      b.points = pts1;
      b.descriptors = desc1;
      const auto m01 = epipolarMatches(a, b, F, opt_.max_triangulation_px, opt_.ratio);
      db_matches += static_cast<int>(m01.size());
      if (m01.size() < 2) return;
      std::vector<cv::Point2d> p0, p1;
      for (const auto& [i0, i1] : m01) {
        p0.emplace_back(pts0[static_cast<std::size_t>(i0)]);
        p1.emplace_back(pts1[static_cast<std::size_t>(i1)]);
      }
      cv::Mat X4;
      cv::triangulatePoints(P0, P1, p0, p1, X4);
      std::unordered_map<int, cv::Point3d> structure;  // index in pts0 -> point in V0 axes
      for (int i = 0; i < X4.cols; ++i) {
        const double w = X4.at<double>(3, i);
        if (std::abs(w) < 1e-12) continue;
        const cv::Vec3d X(X4.at<double>(0, i) / w, X4.at<double>(1, i) / w, X4.at<double>(2, i) / w);
        const cv::Vec3d Xb = R10c * X + t10c;
        if (X[2] < opt_.min_depth_m || X[2] > opt_.max_depth_m || Xb[2] < opt_.min_depth_m) continue;
        const cv::Vec3d q0 = K0m * X, q1 = K1m * Xb;
        const double e0 = std::hypot(q0[0] / q0[2] - p0[static_cast<std::size_t>(i)].x,
                                     q0[1] / q0[2] - p0[static_cast<std::size_t>(i)].y);
        const double e1 = std::hypot(q1[0] / q1[2] - p1[static_cast<std::size_t>(i)].x,
                                     q1[1] / q1[2] - p1[static_cast<std::size_t>(i)].y);
        if (e0 > opt_.max_triangulation_px || e1 > opt_.max_triangulation_px) continue;
        structure[m01[static_cast<std::size_t>(i)].first] = cv::Point3d(X[0], X[1], X[2]);
      }
      r.structure_points += static_cast<int>(structure.size());
      if (structure.size() < 2) return;
      // The live corners matched to the structure's descriptors only (a smaller set makes the ratio test
      // more telling).
      std::vector<int> idx;
      cv::Mat sdesc;
      std::vector<cv::Point2f> pred;
      for (const auto& kv : structure) {
        idx.push_back(kv.first);
        sdesc.push_back(desc0.row(kv.first));
        if (guide) {
          const cv::Point2f& x0 = pts0[static_cast<std::size_t>(kv.first)];
          const cv::Vec3d q = (*guide) * cv::Vec3d(x0.x, x0.y, 1.0);
          pred.emplace_back(std::abs(q[2]) > 1e-12 ? cv::Point2f(static_cast<float>(q[0] / q[2]),
                                                                 static_cast<float>(q[1] / q[2]))
                                                   : cv::Point2f(-1e9f, -1e9f));
        }
      }
      const auto pairs = guide
                             ? guidedMatches(sdesc, pred, descl, ptsl, opt_.guide_radius_px, opt_.live_ratio)
                             : mutualMatches(sdesc, descl, opt_.live_ratio);
      for (const auto& [a_i, b_i] : pairs) {
        obj.push_back(structure.at(idx[static_cast<std::size_t>(a_i)]));
        img.emplace_back(ptsl[static_cast<std::size_t>(b_i)]);
      }
    };
    addFamily(f0.points, f0.descriptors, f1.points, f1.descriptors, live.points, live.descriptors);
    if (pool_robust && f0.robust && f1.robust && live.robust)
      addFamily(f0.robust->points, f0.robust->descriptors, f1.robust->points, f1.robust->descriptors,
                live.robust->points, live.robust->descriptors);
    if (db_matches < opt_.min_inliers) {
      r.reason = "too few matches between the two database views (" + std::to_string(db_matches) + ")";
      return r;
    }
    if (r.structure_points < opt_.min_inliers) {
      r.reason = "too few triangulated points (" + std::to_string(r.structure_points) + ")";
      return r;
    }
    r.correspondences = static_cast<int>(obj.size());
    if (r.correspondences < opt_.min_inliers) {
      r.reason = "too few live matches to the structure (" + std::to_string(r.correspondences) + ")";
      return r;
    }
    cv::Mat rvec = cv::Mat::zeros(3, 1, CV_64F), tvec = cv::Mat::zeros(3, 1, CV_64F);
    std::vector<int> inl;
    const bool ok = cv::solvePnPRansac(obj, img, cv::Mat(K_live.K()), cv::noArray(), rvec, tvec, false,
                                       opt_.pnp_iterations, static_cast<float>(opt_.pnp_reprojection_px),
                                       0.999, inl, cv::SOLVEPNP_EPNP);
    // The robust tier's features come from degraded frames: a pose from them needs more support.
    const int need = pool_robust ? std::max(opt_.min_inliers, opt_.robust_min_inliers) : opt_.min_inliers;
    if (!ok || inl.size() < static_cast<std::size_t>(need)) {
      r.reason = "PnP found " + std::to_string(inl.size()) + " inliers, need " + std::to_string(need);
      r.inliers = static_cast<int>(inl.size());
      return r;
    }
    // Least squares on the inliers.
    std::vector<cv::Point3d> obj_in;
    std::vector<cv::Point2d> img_in;
    for (int i : inl) {
      obj_in.push_back(obj[static_cast<std::size_t>(i)]);
      img_in.push_back(img[static_cast<std::size_t>(i)]);
    }
    cv::solvePnPRefineLM(obj_in, img_in, cv::Mat(K_live.K()), cv::noArray(), rvec, tvec);
    r.inliers = static_cast<int>(inl.size());
    cv::Mat Rm;
    cv::Rodrigues(rvec, Rm);
    r.R = cv::Matx33d(Rm);
    r.t = cv::Vec3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));

    // Where the live camera is on the road, in V0's axes.
    const Eigen::Vector3d n = roadNormalDownInCamera(v0.pose.pitch_deg, v0.pose.roll_deg);
    const Eigen::Vector3d right = roadRightInCamera(n);
    const Eigen::Vector3d fwd = right.cross(n);
    const cv::Vec3d c_live = -(r.R.t() * r.t);
    const Eigen::Vector3d cl(c_live[0], c_live[1], c_live[2]);
    r.lateral_m = cl.dot(right);
    r.forward_m = cl.dot(fwd);
    if (std::abs(r.lateral_m) > opt_.max_lateral_m || cl.norm() > opt_.max_distance_m ||
        rotationAngleDeg(r.R) > opt_.max_rotation_deg) {
      r.reason = "implausible live pose (lateral " + formatNumber(r.lateral_m) + " m, forward " +
                 formatNumber(r.forward_m) + " m, rotation " + formatNumber(rotationAngleDeg(r.R)) + " deg)";
      return r;
    }
    const double h = v0.camera_height_m > 0 ? v0.camera_height_m : opt_.camera_height_m;
    const cv::Vec3d nv(n.x(), n.y(), n.z());
    const cv::Matx33d H = normalizeH(K_live.K() * (r.R + r.t * nv.t() * (1.0 / h)) * K0m.inv());
    if (!isUsableH(H)) {
      r.reason = "road homography of the pose is not usable";
      return r;
    }
    r.H_road = H;
    r.ok = true;
  } catch (const std::exception& e) {
    r = RelativePoseResult{};
    r.reason = std::string("relative pose failed: ") + e.what();
  }
  r.time_ms = sw.ms();
  return r;
}

}  // namespace sd
