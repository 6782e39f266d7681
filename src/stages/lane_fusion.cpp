#include "stages/lane_fusion.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <stdexcept>
#include <vector>

#include "core/homography.h"
#include "core/image_util.h"
#include "core/rotation.h"
#include "core/time.h"
#include "core/units.h"

namespace sd {

namespace {

/// The correction of a road homography in the live camera: K R (I + t n^T / h) K^-1.
struct Correction {
  Eigen::Matrix3d K, K_inv;
  Eigen::Vector3d n, right, x_axis{1, 0, 0};
  double h = 1.4;

  cv::Matx33d operator()(double lateral_m, double yaw_deg, double pitch_deg, double forward_m = 0) const {
    const Eigen::Matrix3d R =
        (Eigen::AngleAxisd(yaw_deg * kDegToRad, n) * Eigen::AngleAxisd(pitch_deg * kDegToRad, x_axis))
            .toRotationMatrix();
    const Eigen::Vector3d t = lateral_m * right + forward_m * right.cross(n);
    const Eigen::Matrix3d C = K * R * (Eigen::Matrix3d::Identity() + t * n.transpose() / h) * K_inv;
    cv::Matx33d out;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) out(r, c) = C(r, c);
    return out;
  }
};

/// Evenly spread non-zero pixels of a mask, at most `max_n`.
std::vector<cv::Point2d> samplePixels(const cv::Mat& mask, int max_n) {
  std::vector<cv::Point> all;
  if (!mask.empty()) cv::findNonZero(mask, all);
  std::vector<cv::Point2d> out;
  if (all.empty()) return out;
  const double stride = std::max(1.0, static_cast<double>(all.size()) / std::max(1, max_n));
  for (double i = 0; i < static_cast<double>(all.size()); i += stride) {
    const cv::Point& p = all[static_cast<std::size_t>(i)];
    out.emplace_back(p.x, p.y);
  }
  return out;
}

/// The pixel H maps p to, when in front of the camera (w > 0 of the unnormalised H).
std::optional<cv::Point> mapPixel(const cv::Matx33d& H, const cv::Point2d& p) {
  const double X = H(0, 0) * p.x + H(0, 1) * p.y + H(0, 2);
  const double Y = H(1, 0) * p.x + H(1, 1) * p.y + H(1, 2);
  const double Z = H(2, 0) * p.x + H(2, 1) * p.y + H(2, 2);
  if (!(Z > 1e-9)) return std::nullopt;
  return cv::Point(static_cast<int>(std::lround(X / Z)), static_cast<int>(std::lround(Y / Z)));
}

/// Mean truncated distance of the samples, mapped by H, to the nearest live lane pixel.
double chamfer(const std::vector<cv::Point2d>& pts, const cv::Matx33d& H, const cv::Mat& dist, double trunc) {
  double sum = 0;
  for (const auto& p : pts) {
    double d = trunc;
    if (const std::optional<cv::Point> q = mapPixel(H, p))
      if (q->x >= 0 && q->y >= 0 && q->x < dist.cols && q->y < dist.rows)
        d = std::min<double>(trunc, dist.at<float>(q->y, q->x));
    sum += d;
  }
  return pts.empty() ? trunc : sum / static_cast<double>(pts.size());
}

/// The same over the samples that H maps into the image (in front of the camera) on rows y_min..y_max
/// (y_max < 0: the last row), when at least 50 and `min_share` of them do (else `trunc`): shifting the view
/// along the road moves paint out of the frame, which is not a worse fit.
double chamferInside(const std::vector<cv::Point2d>& pts, const cv::Matx33d& H, const cv::Mat& dist,
                     double trunc, double min_share, int y_min = 0, int y_max = -1) {
  if (y_max < 0) y_max = dist.rows - 1;
  double sum = 0;
  std::size_t inside = 0;
  for (const auto& p : pts) {
    const std::optional<cv::Point> q = mapPixel(H, p);
    if (!q || q->x < 0 || q->y < y_min || q->x >= dist.cols || q->y > y_max) continue;
    sum += std::min<double>(trunc, dist.at<float>(q->y, q->x));
    ++inside;
  }
  if (inside < 50 || static_cast<double>(inside) < min_share * static_cast<double>(pts.size())) return trunc;
  return sum / static_cast<double>(inside);
}

/// The live pixels the fit uses: all the live paint, or with near_px >= 0 the lane lines and the other
/// markings' pixels within near_px of the database paint projected by H.
cv::Mat livePixels(const LaneDetection& live, const cv::Mat& db_mask, const cv::Matx33d& H, double near_px) {
  if (near_px < 0 || live.class_mask.empty()) return live.marker_mask;
  cv::Mat warped;
  cv::warpPerspective(db_mask, warped, cv::Mat(H), live.marker_mask.size(), cv::INTER_NEAREST,
                      cv::BORDER_CONSTANT, 0);
  return liveMarkingsNear(live, warped, near_px);
}

/// The band within `radius` of a detection's fitted lane polylines (only its dashed ones with dashed_only).
cv::Mat laneBand(const LaneDetection& d, double radius, bool dashed_only) {
  cv::Mat band = cv::Mat::zeros(d.marker_mask.size(), CV_8U);
  const int thickness = 2 * static_cast<int>(std::ceil(radius)) + 1;
  for (const LanePolyline& l : d.lanes) {
    if (dashed_only && l.style != "dashed") continue;
    std::vector<cv::Point> pts;
    pts.reserve(l.points.size());
    for (const cv::Point2f& p : l.points) pts.emplace_back(cvRound(p.x), cvRound(p.y));
    if (pts.size() >= 2) cv::polylines(band, pts, false, cv::Scalar(255), thickness, cv::LINE_8);
  }
  return band;
}

/// Live paint pixels within radius of the live detection's fitted lane polylines.
int paintOnLanes(const LaneDetection& d, double radius) {
  if (d.lanes.empty() || d.marker_mask.empty()) return 0;
  return cv::countNonZero(laneBand(d, radius, false) & d.marker_mask);
}

/// How well the database lanes projected by H agree with the live lane pixels: the F1 of (share of live lane
/// pixels within radius of the projection) and (share of projected lane pixels within radius of live paint,
/// counted only on the rows where the live frame shows paint: what it cannot see is not evidence).
double agreement(const cv::Mat& db_mask, const cv::Matx33d& H, const cv::Mat& live_mask,
                 const cv::Mat& live_dist, const std::vector<cv::Point2d>& live_pts, double radius) {
  if (live_pts.empty()) return 0.0;
  cv::Mat warped;
  cv::warpPerspective(db_mask, warped, cv::Mat(H), live_mask.size(), cv::INTER_NEAREST, cv::BORDER_CONSTANT,
                      0);
  if (cv::countNonZero(warped) == 0) return 0.0;
  cv::Mat dist;
  cv::distanceTransform(warped == 0, dist, cv::DIST_L2, 3);
  long ok = 0;
  int y_min = live_mask.rows, y_max = -1;
  for (const auto& p : live_pts) {
    const int x = static_cast<int>(p.x), y = static_cast<int>(p.y);
    if (dist.at<float>(y, x) <= radius) ++ok;
    y_min = std::min(y_min, y);
    y_max = std::max(y_max, y);
  }
  const double recall = static_cast<double>(ok) / static_cast<double>(live_pts.size());
  long proj = 0, proj_ok = 0;
  for (int y = std::max(0, y_min); y <= y_max; ++y) {
    const uchar* W = warped.ptr<uchar>(y);
    const float* D = live_dist.ptr<float>(y);
    for (int x = 0; x < warped.cols; ++x)
      if (W[x]) {
        ++proj;
        proj_ok += D[x] <= radius;
      }
  }
  const double precision = proj ? static_cast<double>(proj_ok) / static_cast<double>(proj) : 0.0;
  return precision + recall > 0 ? 2 * precision * recall / (precision + recall) : 0.0;
}

/// The database pixels of its dashed lane lines (the paint within `radius` of a dashed polyline).
cv::Mat dashPixels(const LaneDetection& db, double radius) {
  return laneBand(db, radius, true) & db.marker_mask;
}

/// The vanishing point (live pixels) of the database lane lines projected by H: the least-squares
/// intersection of the lines through each polyline's bottom point and its middle one. Empty when fewer than
/// two lines, or when they are near parallel.
std::optional<cv::Point2d> vanishingPoint(const std::vector<LanePolyline>& lanes, const cv::Matx33d& H) {
  Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  int n = 0;
  for (const LanePolyline& l : lanes) {
    if (l.points.size() < 2) continue;
    const cv::Point2d p0 = applyH(H, l.points.front());
    const cv::Point2d p1 = applyH(H, l.points[l.points.size() / 2]);
    const Eigen::Vector3d line = Eigen::Vector3d(p0.x, p0.y, 1).cross(Eigen::Vector3d(p1.x, p1.y, 1));
    const double norm = std::hypot(line.x(), line.y());
    if (!std::isfinite(norm) || norm < 1e-9) continue;
    const Eigen::Vector2d ab(line.x() / norm, line.y() / norm);
    A += ab * ab.transpose();
    b -= ab * (line.z() / norm);
    ++n;
  }
  if (n < 2 || std::abs(A.determinant()) < 1e-3) return std::nullopt;
  const Eigen::Vector2d v = A.ldlt().solve(b);
  if (!v.allFinite()) return std::nullopt;
  return cv::Point2d(v.x(), v.y());
}

/// The shift along the lane lines that puts the database view's dashes on the live ones.
struct AlongShift {
  cv::Matx33d H;         ///< the shifted homography (normalised)
  double agreement = 0;  ///< its agreement with the live paint
  double along_m = 0;    ///< the shift (metres, negative: towards the camera)
};

/// Along the lane lines, by their dashes: the lines' direction in the live camera (their vanishing point) and
/// the road plane through it give the shift's homography. H_cur: the current homography, oriented as
/// H_front (not normalised); dist: distance to the live paint; agreement_now: the agreement to beat (by
/// o.along_min_gain, and at least o.min_agreement). None when no shift does.
template <class Agree>
std::optional<AlongShift> shiftAlongLanes(const LaneDetection& db_lanes, const LaneDetection& live_lanes,
                                          const cv::Matx33d& H_cur, const Correction& C, const cv::Mat& dist,
                                          const LaneFusionOptions& o, double agreement_now, Agree&& agree) {
  const std::vector<cv::Point2d> dash_pts = samplePixels(dashPixels(db_lanes, 2.0), o.max_samples);
  const std::optional<cv::Point2d> vp = vanishingPoint(db_lanes.lanes, H_cur);
  if (static_cast<int>(dash_pts.size()) < std::min(o.along_min_dash_px, o.max_samples) || !vp)
    return std::nullopt;
  Eigen::Vector3d dir = C.K_inv * Eigen::Vector3d(vp->x, vp->y, 1);
  dir.normalize();
  if (dir.z() < 0) dir = -dir;
  // The road normal: the assumed one made perpendicular to the lines' direction.
  Eigen::Vector3d n_road = C.n - dir * C.n.dot(dir);
  if (n_road.norm() <= 0.5) return std::nullopt;
  n_road.normalize();
  auto shifted = [&](double a) {
    const Eigen::Matrix3d S =
        C.K * (Eigen::Matrix3d::Identity() + a * dir * n_road.transpose() / C.h) * C.K_inv;
    cv::Matx33d m;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) m(i, j) = S(i, j);
    return m * H_cur;
  };
  // The dash chamfer's local minima (dashes repeat: a shift and its alias a period away both put them on the
  // live ones), the three lowest judged by the agreement of all the paint: the alias that moves the view the
  // wrong way leaves the near road it should cover without paint.
  // Only the rows where the live frame shows dashes of its own are evidence (fog hides the far ones).
  int y_min = 0, y_max = dist.rows - 1;
  std::vector<cv::Point> live_dash;
  cv::findNonZero(dashPixels(live_lanes, 2.0), live_dash);
  if (!live_dash.empty()) {
    y_min = dist.rows;
    y_max = -1;
    for (const cv::Point& p : live_dash) {
      y_min = std::min(y_min, p.y);
      y_max = std::max(y_max, p.y);
    }
  }
  const double c0 = chamferInside(dash_pts, H_cur, dist, o.truncate_px, 0.0, y_min, y_max);
  std::vector<std::pair<double, double>> scan;  // (shift, cost)
  if (c0 >= o.along_min_miss_px)
    for (double a = -o.along_max_m; a <= std::min(o.along_max_ahead_m, o.along_max_m) + 1e-9;
         a += o.along_step_m)
      scan.emplace_back(a, chamferInside(dash_pts, shifted(a), dist, o.truncate_px, 0.0, y_min, y_max) +
                               o.along_penalty_px_per_m * std::abs(a));
  std::vector<std::pair<double, double>> minima;  // (cost, shift)
  for (std::size_t i = 0; i < scan.size(); ++i) {
    const double c = scan[i].second;
    if ((i > 0 && scan[i - 1].second < c) || (i + 1 < scan.size() && scan[i + 1].second <= c)) continue;
    // a shift that brings the dashes nearer the live paint by along_min_drop_px
    if (c <= c0 - o.along_min_drop_px && std::abs(scan[i].first) > 1e-9)
      minima.emplace_back(c, scan[i].first);
  }
  std::sort(minima.begin(), minima.end());
  if (minima.size() > 3) minima.resize(3);
  std::optional<AlongShift> best;
  for (const auto& [c, a] : minima) {
    const cv::Matx33d H_along = normalizeH(shifted(a));
    const double along_agreement = isUsableH(H_along) ? agree(H_along) : -1.0;
    if (along_agreement >= o.min_agreement && along_agreement >= agreement_now + o.along_min_gain) {
      best = AlongShift{H_along, along_agreement, a};
      agreement_now = along_agreement;
    }
  }
  return best;
}

}  // namespace

cv::Mat liveMarkingsNear(const LaneDetection& live, const cv::Mat& projected_paint, double near_px) {
  if (near_px < 0 || live.class_mask.empty() || live.class_mask.size() != live.marker_mask.size() ||
      projected_paint.size() != live.marker_mask.size())
    return live.marker_mask;
  cv::Mat near;
  const int k = 2 * static_cast<int>(std::ceil(near_px)) + 1;
  cv::dilate(projected_paint, near, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  const cv::Mat lines = live.class_mask == static_cast<int>(MarkingClass::kLaneLine);
  return live.marker_mask & (lines | near);
}

const char* toString(FusionDecision d) {
  switch (d) {
    case FusionDecision::kDisabled:
      return "disabled";
    case FusionDecision::kNoLiveLanes:
      return "no_live_lanes";
    case FusionDecision::kConfirmed:
      return "confirmed";
    case FusionDecision::kUnchecked:
      return "unchecked";
    case FusionDecision::kRejected:
      return "rejected";
  }
  return "unknown";
}

std::string LaneFusionOptions::check() const {
  if (min_live_lane_px < 1) return "'min_live_lane_px' must be >= 1, got " + formatNumber(min_live_lane_px);
  if (!(max_lateral_m >= 0 && max_lateral_m <= 3))
    return "'max_lateral_m' must be in [0, 3] m, got " + formatNumber(max_lateral_m);
  if (!(lateral_step_m > 0 && lateral_step_m <= 1))
    return "'lateral_step_m' must be in (0, 1] m, got " + formatNumber(lateral_step_m);
  if (!(max_yaw_deg >= 0 && max_yaw_deg <= 10))
    return "'max_yaw_deg' must be in [0, 10], got " + formatNumber(max_yaw_deg);
  if (!(yaw_step_deg > 0 && yaw_step_deg <= 5))
    return "'yaw_step_deg' must be in (0, 5], got " + formatNumber(yaw_step_deg);
  if (!(max_pitch_deg >= 0 && max_pitch_deg <= 10))
    return "'max_pitch_deg' must be in [0, 10], got " + formatNumber(max_pitch_deg);
  if (!(pitch_step_deg > 0 && pitch_step_deg <= 5))
    return "'pitch_step_deg' must be in (0, 5], got " + formatNumber(pitch_step_deg);
  if (!(truncate_px > 0 && truncate_px <= 100))
    return "'truncate_px' must be in (0, 100], got " + formatNumber(truncate_px);
  if (!(agree_radius_px > 0 && agree_radius_px <= 50))
    return "'agree_radius_px' must be in (0, 50], got " + formatNumber(agree_radius_px);
  if (!(min_agreement > 0 && min_agreement <= 1))
    return "'min_agreement' must be in (0, 1], got " + formatNumber(min_agreement);
  if (!(reject_agreement >= 0 && reject_agreement <= min_agreement))
    return "'reject_agreement' must be in [0, min_agreement], got " + formatNumber(reject_agreement);
  if (!(min_gain >= 0 && min_gain < 1)) return "'min_gain' must be in [0, 1), got " + formatNumber(min_gain);
  if (!(reject_min_on_lane_share >= 0 && reject_min_on_lane_share <= 1))
    return "'reject_min_on_lane_share' must be in [0, 1], got " + formatNumber(reject_min_on_lane_share);
  if (reject_min_live_lane_px < min_live_lane_px)
    return "'reject_min_live_lane_px' must be >= min_live_lane_px, got " +
           formatNumber(reject_min_live_lane_px);
  if (!(max_forward_m >= 0 && max_forward_m <= 20))
    return "'max_forward_m' must be in [0, 20] m, got " + formatNumber(max_forward_m);
  if (!(forward_step_m > 0 && forward_step_m <= 5))
    return "'forward_step_m' must be in (0, 5] m, got " + formatNumber(forward_step_m);
  if (!(prefer_start_margin >= 0 && prefer_start_margin <= 1))
    return "'prefer_start_margin' must be in [0, 1], got " + formatNumber(prefer_start_margin);
  if (max_samples < 10) return "'max_samples' must be >= 10, got " + formatNumber(max_samples);
  if (!(along_max_m >= 0 && along_max_m <= 30))
    return "'along_max_m' must be in [0, 30] m, got " + formatNumber(along_max_m);
  if (!(along_step_m > 0 && along_step_m <= 5))
    return "'along_step_m' must be in (0, 5] m, got " + formatNumber(along_step_m);
  if (!(along_min_gain >= 0 && along_min_gain < 1))
    return "'along_min_gain' must be in [0, 1), got " + formatNumber(along_min_gain);
  if (!(along_penalty_px_per_m >= 0 && along_penalty_px_per_m <= 10))
    return "'along_penalty_px_per_m' must be in [0, 10], got " + formatNumber(along_penalty_px_per_m);
  if (along_min_dash_px < 1)
    return "'along_min_dash_px' must be >= 1, got " + formatNumber(along_min_dash_px);
  if (along_min_live_px < 0)
    return "'along_min_live_px' must be >= 0, got " + formatNumber(along_min_live_px);
  if (!(along_max_ahead_m >= 0 && along_max_ahead_m <= 30))
    return "'along_max_ahead_m' must be in [0, 30] m, got " + formatNumber(along_max_ahead_m);
  if (!(along_min_drop_px > 0 && along_min_drop_px <= truncate_px))
    return "'along_min_drop_px' must be in (0, truncate_px], got " + formatNumber(along_min_drop_px);
  if (!(along_min_miss_px >= 0 && along_min_miss_px <= truncate_px))
    return "'along_min_miss_px' must be in [0, truncate_px], got " + formatNumber(along_min_miss_px);
  if (!(camera_height_m > 0.1 && camera_height_m < 10))
    return "'camera_height_m' must be in (0.1, 10) m, got " + formatNumber(camera_height_m);
  return {};
}

LaneFusion::LaneFusion(LaneFusionOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("fusion: " + err);
}

LaneFusionResult LaneFusion::fuse(const LaneDetection& db_lanes, const cv::Matx33d& H,
                                  const LaneDetection& live_lanes, const CameraIntrinsics& live_camera,
                                  double live_pitch_deg, double live_roll_deg, bool metric_pose) const {
  LaneFusionResult r;
  r.H = H;
  if (!opt_.enabled) return r;
  Stopwatch sw;
  try {
    r.decision = FusionDecision::kNoLiveLanes;
    if (live_lanes.marker_mask.empty() || db_lanes.marker_mask.empty() || !isUsableH(H) ||
        !live_camera.check().empty())
      return r;
    const cv::Mat& db_mask = db_lanes.marker_mask;
    const cv::Mat live_mask = livePixels(live_lanes, db_mask, H, opt_.markings_near_px);
    r.live_lane_px = cv::countNonZero(live_mask);
    // Too little paint to fit the lateral offset and turn by: maybe enough to place the dashes by.
    const bool full_fit = r.live_lane_px >= opt_.min_live_lane_px;
    const bool along = opt_.along_max_m > 0 && !metric_pose;
    if (!full_fit && !(along && opt_.along_min_live_px > 0 && r.live_lane_px >= opt_.along_min_live_px))
      return r;

    // The fit: database lane pixels against the distance to the nearest live lane pixel.
    cv::Mat dist;
    cv::distanceTransform(live_mask == 0, dist, cv::DIST_L2, 3);
    const std::vector<cv::Point2d> live_pts = samplePixels(live_mask, 4 * opt_.max_samples);
    auto agree = [&](const cv::Matx33d& Hx) {
      return agreement(db_mask, Hx, live_mask, dist, live_pts, opt_.agree_radius_px);
    };
    r.agreement_before = agree(H);
    r.agreement_after = r.agreement_before;
    const std::vector<cv::Point2d> db_pts = samplePixels(db_mask, opt_.max_samples);
    Correction C;
    const cv::Matx33d K = live_camera.K();
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) C.K(i, j) = K(i, j);
    C.K_inv = C.K.inverse();
    C.n = roadNormalDownInCamera(live_pitch_deg, live_roll_deg);
    C.right = roadRightInCamera(C.n);
    C.h = opt_.camera_height_m;
    // H oriented by the database view's bottom centre, which lies on the road: its road pixels then map with
    // w > 0 (in front of the live camera), and a correction C (not normalised: its w is the depth of the
    // moved point) keeps that meaning, so the samples it moves behind the camera count as misses.
    // normalizeH() could flip the sign (H(2,2) < 0 when the image's corner lies beyond the road's horizon).
    const cv::Point2d db_road(0.5 * (db_mask.cols - 1), db_mask.rows - 1.0);
    const cv::Matx33d H_front = orientH(H, db_road);
    auto cost = [&](double lat, double yaw, double pitch, double fwd) {
      return chamfer(db_pts, C(lat, yaw, pitch, fwd) * H_front, dist, opt_.truncate_px);
    };
    double best_lat = 0, best_yaw = 0, best_pitch = 0, best_fwd = 0, best = full_fit ? cost(0, 0, 0, 0) : 0;
    if (full_fit)
      for (double lat = -opt_.max_lateral_m; lat <= opt_.max_lateral_m + 1e-9; lat += opt_.lateral_step_m)
        for (double yaw = -opt_.max_yaw_deg; yaw <= opt_.max_yaw_deg + 1e-9; yaw += opt_.yaw_step_deg) {
          const double c = cost(lat, yaw, 0, 0);
          if (c < best - 1e-9) {
            best = c;
            best_lat = lat;
            best_yaw = yaw;
          }
        }
    // Along the road only dashes and transverse paint tell (a solid line looks the same anywhere).
    if (full_fit && opt_.max_forward_m > 0)
      for (double f = -opt_.max_forward_m; f <= opt_.max_forward_m + 1e-9; f += opt_.forward_step_m) {
        const double c = cost(best_lat, best_yaw, 0, f);
        if (c < best - 1e-9) {
          best = c;
          best_fwd = f;
        }
      }
    if (full_fit)
      for (double p = -opt_.max_pitch_deg; p <= opt_.max_pitch_deg + 1e-9; p += opt_.pitch_step_deg) {
        const double c = cost(best_lat, best_yaw, p, best_fwd);
        if (c < best - 1e-9) {
          best = c;
          best_pitch = p;
        }
      }
    // Local refinement, one parameter at a time, at a quarter of the scan steps.
    const int n_params = opt_.max_forward_m > 0 ? 4 : 3;
    for (int round = 0; full_fit && round < 3; ++round) {
      const double steps[4] = {opt_.lateral_step_m / 4, opt_.yaw_step_deg / 4, opt_.pitch_step_deg / 4,
                               opt_.forward_step_m / 4};
      for (int k = 0; k < n_params; ++k)
        for (int a = -3; a <= 3; ++a) {
          if (a == 0) continue;
          double v[4] = {best_lat, best_yaw, best_pitch, best_fwd};
          v[k] += a * steps[k];
          if (std::abs(v[0]) > opt_.max_lateral_m || std::abs(v[1]) > opt_.max_yaw_deg ||
              std::abs(v[2]) > opt_.max_pitch_deg || std::abs(v[3]) > opt_.max_forward_m)
            continue;  // the scanned range bounds the correction
          const double c = cost(v[0], v[1], v[2], v[3]);
          if (c < best - 1e-9) {
            best = c;
            best_lat = v[0];
            best_yaw = v[1];
            best_pitch = v[2];
            best_fwd = v[3];
          }
        }
    }
    const cv::Matx33d H_fit = normalizeH(C(best_lat, best_yaw, best_pitch, best_fwd) * H);
    double after = full_fit && isUsableH(H_fit) ? agree(H_fit) : -1.0;
    // The correction is used only when it makes the projection agree with the live lanes: a fit to a few
    // stray live pixels (snow, reflections) must not pull the lanes away.
    if (after >= opt_.min_agreement && after >= r.agreement_before + opt_.min_gain) {
      r.H = H_fit;
      r.corrected = true;
      r.agreement_after = after;
      r.lateral_m = best_lat;
      r.yaw_deg = best_yaw;
      r.pitch_deg = best_pitch;
      r.forward_m = best_fwd;
    }
    if (along) {
      // (oriented as H_front: not normalised)
      const cv::Matx33d H_cur =
          r.corrected ? C(r.lateral_m, r.yaw_deg, r.pitch_deg, r.forward_m) * H_front : H_front;
      if (const std::optional<AlongShift> s =
              shiftAlongLanes(db_lanes, live_lanes, H_cur, C, dist, opt_, r.agreement_after, agree)) {
        r.H = s->H;
        r.corrected = true;
        r.agreement_after = s->agreement;
        r.along_m = s->along_m;
        after = std::max(after, s->agreement);
      }
    }
    const double best_agreement = std::max(r.agreement_before, after);
    if (!full_fit) {
      // Judged by little paint: confirmed only by the dashes placed, otherwise left as it is.
      if (r.corrected) r.decision = FusionDecision::kConfirmed;
    } else if (r.agreement_after >= opt_.min_agreement) {
      r.decision = FusionDecision::kConfirmed;
    } else {
      r.decision = FusionDecision::kUnchecked;
      if (best_agreement < opt_.reject_agreement) {
        // Judged on all the live paint either way: the share on fitted lines tells lanes from clutter.
        r.live_on_lane_px = paintOnLanes(live_lanes, opt_.agree_radius_px);
        if (r.live_on_lane_px >= opt_.reject_min_live_lane_px &&
            r.live_on_lane_px >= opt_.reject_min_on_lane_share * cv::countNonZero(live_lanes.marker_mask))
          r.decision = FusionDecision::kRejected;
      }
    }
  } catch (const std::exception&) {
    // cv::Exception included: the projection stays as it was, unchecked.
    r.H = H;
    r.corrected = false;
    r.decision = FusionDecision::kUnchecked;
  }
  r.time_ms = sw.ms();
  return r;
}

}  // namespace sd
