#include "stages/road_plane_refiner.h"

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

#include "core/homography.h"
#include "core/image_util.h"
#include "core/rotation.h"

namespace sd {

namespace {

// A level smaller than this cannot show the road region in enough pixels to correlate.
constexpr int kMinLevelSide = 24;
// Pixels outside the live frame are filled with this, so any bilinear blend with them is clearly invalid.
constexpr float kOutside = -1e4f;
// A warp that keeps fewer than this share of the road pixels inside the live frame is not scored.
constexpr double kMinValidShare = 0.5;
// Longest scan per parameter, whatever the step; bounds the time of a pathological geometry.
constexpr int kMaxScanSteps = 200;

/// Road normal (pointing down, towards the road) in the database camera's axes.
Eigen::Vector3d roadNormalDown(const RoadPlaneGeometry& g) {
  return roadNormalDownInCamera(g.db_pitch_deg, g.db_roll_deg);
}

/// One pyramid level: images at scale s of the full-resolution database image, and the road region.
struct Level {
  double s = 1.0;
  cv::Rect roi;   // bounding box of the road region, level pixels of the database image
  cv::Mat templ;  // database grey inside roi
  cv::Mat mask;   // road region inside roi (CV_8U)
  cv::Mat live;   // live grey at this scale
  int mask_count = 0;
};

/// The model H(tau) = H0 + K_live tau m^T and its derivatives, all in full-resolution pixels.
struct Model {
  cv::Matx33d H0;
  cv::Matx33d K_live;
  cv::Vec3d m;  // K_db^-T n

  cv::Matx33d H(const cv::Vec3d& tau) const {
    const cv::Vec3d u = K_live * tau;
    return H0 + cv::Matx33d(u[0] * m[0], u[0] * m[1], u[0] * m[2], u[1] * m[0], u[1] * m[1], u[1] * m[2],
                            u[2] * m[0], u[2] * m[1], u[2] * m[2]);
  }
};

/// The homography from level pixels of the database region (roi origin) to level pixels of the live frame.
cv::Matx33d levelH(const cv::Matx33d& H_full, const Level& L) {
  const cv::Matx33d Hs = rescaleH(H_full, L.s, L.s);
  const cv::Matx33d T(1, 0, L.roi.x, 0, 1, L.roi.y, 0, 0, 1);
  return Hs * T;
}

/// Live frame warped onto the database road region; `valid` marks pixels that came from inside the frame.
void warpLive(const Level& L, const cv::Matx33d& H_full, cv::Mat& warped, cv::Mat& valid) {
  cv::warpPerspective(L.live, warped, cv::Mat(levelH(H_full, L)), L.roi.size(),
                      cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_CONSTANT, cv::Scalar(kOutside));
  cv::bitwise_and(warped > -0.5f, L.mask, valid);
}

/// ZNCC of the template and the warped live frame over `valid`; -1 when too few pixels or no texture.
double zncc(const Level& L, const cv::Mat& warped, const cv::Mat& valid) {
  double st = 0, sw = 0, stt = 0, sww = 0, stw = 0;
  long n = 0;
  for (int y = 0; y < L.roi.height; ++y) {
    const float* t = L.templ.ptr<float>(y);
    const float* w = warped.ptr<float>(y);
    const uchar* v = valid.ptr<uchar>(y);
    for (int x = 0; x < L.roi.width; ++x) {
      if (!v[x]) continue;
      st += t[x];
      sw += w[x];
      stt += double(t[x]) * t[x];
      sww += double(w[x]) * w[x];
      stw += double(t[x]) * w[x];
      ++n;
    }
  }
  if (n < kMinValidShare * L.mask_count || n < 16) return -1.0;
  const double vt = stt - st * st / n, vw = sww - sw * sw / n;
  // A flat region (painted out, saturated) has no alignment to offer.
  if (!(vt > 1e-3 * n) || !(vw > 1e-3 * n)) return -1.0;
  return (stw - st * sw / n) / std::sqrt(vt * vw);
}

double score(const Level& L, const Model& M, const cv::Vec3d& tau) {
  const cv::Matx33d H = M.H(tau);
  if (!isUsableH(H)) return -1.0;
  cv::Mat warped, valid;
  warpLive(L, H, warped, valid);
  return zncc(L, warped, valid);
}

/// Largest level-pixel shift of the road region's corners per unit of tau component k (for scan steps).
double shiftPerUnit(const Level& L, const Model& M, int k, double delta) {
  const cv::Vec3d zero(0, 0, 0);
  cv::Vec3d d(0, 0, 0);
  d[k] = delta;
  const cv::Matx33d A = levelH(M.H(zero), L), B = levelH(M.H(d), L);
  double worst = 0;
  for (int y = 0; y < L.roi.height; ++y) {
    const uchar* v = L.mask.ptr<uchar>(y);
    for (int x = 0; x < L.roi.width; x += std::max(1, L.roi.width / 16)) {
      if (!v[x]) continue;
      const cv::Point2d a = applyH(A, {double(x), double(y)}), b = applyH(B, {double(x), double(y)});
      const double s = std::hypot(a.x - b.x, a.y - b.y);
      if (std::isfinite(s)) worst = std::max(worst, s);
    }
  }
  return worst / delta;
}

/// Best tau along component k over [centre - range, centre + range]; returns the best score.
double scan(const Level& L, const Model& M, cv::Vec3d& tau, int k, double range, double step_px) {
  const double per_unit = shiftPerUnit(L, M, k, 1e-3);
  double best = score(L, M, tau);
  if (!(per_unit > 0)) return best;
  const double step = std::max(step_px / per_unit, range / kMaxScanSteps);
  const double centre = tau[k];
  cv::Vec3d best_tau = tau;
  for (double v = centre - range; v <= centre + range + 1e-12; v += step) {
    cv::Vec3d t = tau;
    t[k] = v;
    const double s = score(L, M, t);
    if (s > best) {
      best = s;
      best_tau = t;
    }
  }
  tau = best_tau;
  return best;
}

/// Gauss-Newton on the ZNCC at one level (ECC's linearisation), with step halving; returns the final score.
double gaussNewton(const Level& L, const Model& M, cv::Vec3d& tau, int iterations) {
  double best = score(L, M, tau);
  const double inv_s = 1.0 / L.s;
  for (int it = 0; it < iterations; ++it) {
    const cv::Matx33d H = M.H(tau);
    cv::Mat warped, valid;
    warpLive(L, H, warped, valid);
    cv::Mat gx, gy;
    cv::Sobel(warped, gx, CV_32F, 1, 0, 3, 1.0 / 8);
    cv::Sobel(warped, gy, CV_32F, 0, 1, 3, 1.0 / 8);
    cv::erode(valid, valid, cv::Mat());  // gradients next to the frame border are meaningless
    std::vector<cv::Vec3d> J;
    std::vector<double> T, W;
    J.reserve(static_cast<size_t>(L.mask_count));
    for (int y = 0; y < L.roi.height; ++y) {
      const uchar* v = valid.ptr<uchar>(y);
      const float* t = L.templ.ptr<float>(y);
      const float* w = warped.ptr<float>(y);
      const float* px = gx.ptr<float>(y);
      const float* py = gy.ptr<float>(y);
      const double yf = (L.roi.y + y + 0.5) * inv_s - 0.5;
      for (int x = 0; x < L.roi.width; ++x) {
        if (!v[x]) continue;
        const double xf = (L.roi.x + x + 0.5) * inv_s - 0.5;
        const double X = H(0, 0) * xf + H(0, 1) * yf + H(0, 2);
        const double Y = H(1, 0) * xf + H(1, 1) * yf + H(1, 2);
        const double Z = H(2, 0) * xf + H(2, 1) * yf + H(2, 2);
        const double a = M.m[0] * xf + M.m[1] * yf + M.m[2];
        const double xo = X / Z, yo = Y / Z, az = a / Z;
        // d(live pixel)/du for u = K_live tau, at full resolution; times s for level pixels.
        const cv::Vec3d dxdu(az, 0, -xo * az), dydu(0, az, -yo * az);
        const cv::Vec3d g = (double(px[x]) * dxdu + double(py[x]) * dydu) * L.s;
        J.push_back(M.K_live.t() * g);
        T.push_back(t[x]);
        W.push_back(w[x]);
      }
    }
    const size_t n = J.size();
    if (n < 16) break;
    double mt = 0, mw = 0;
    cv::Vec3d mj(0, 0, 0);
    for (size_t i = 0; i < n; ++i) {
      mt += T[i];
      mw += W[i];
      mj += J[i];
    }
    mt /= n;
    mw /= n;
    mj *= 1.0 / n;
    double vt = 0, vw = 0;
    for (size_t i = 0; i < n; ++i) {
      vt += (T[i] - mt) * (T[i] - mt);
      vw += (W[i] - mw) * (W[i] - mw);
    }
    const double st = std::sqrt(vt / n), sw = std::sqrt(vw / n);
    if (!(st > 1e-3) || !(sw > 1e-3)) break;
    cv::Matx33d A = cv::Matx33d::zeros();
    cv::Vec3d b(0, 0, 0);
    for (size_t i = 0; i < n; ++i) {
      const cv::Vec3d j = (J[i] - mj) * (1.0 / sw);
      const double r = (T[i] - mt) / st - (W[i] - mw) / sw;
      A += j * j.t();
      b += j * r;
    }
    for (int k = 0; k < 3; ++k) A(k, k) *= 1.0 + 1e-6;
    cv::Vec3d step;
    if (!cv::solve(A, b, step, cv::DECOMP_CHOLESKY)) break;
    bool improved = false;
    for (int half = 0; half < 4 && !improved; ++half, step *= 0.5) {
      const cv::Vec3d cand = tau + step;
      const double s = score(L, M, cand);
      if (s > best) {
        best = s;
        tau = cand;
        improved = true;
      }
    }
    if (!improved) break;
    if (cv::norm(step) < 1e-5) break;
  }
  return best;
}

}  // namespace

std::string RoadPlaneOptions::check() const {
  if (!(camera_height_m > 0.1 && camera_height_m < 10))
    return "'camera_height_m' must be in (0.1, 10) m, got " + formatNumber(camera_height_m);
  if (!(min_range_m >= 0 && min_range_m < max_range_m))
    return "'min_range_m' must be >= 0 and below 'max_range_m', got " + formatNumber(min_range_m);
  if (!(max_range_m > 0 && max_range_m <= 1000))
    return "'max_range_m' must be in (0, 1000] m, got " + formatNumber(max_range_m);
  if (!(half_width_m > 0 && half_width_m <= 100))
    return "'half_width_m' must be in (0, 100] m, got " + formatNumber(half_width_m);
  if (!(max_lateral_m >= 0 && max_lateral_m <= 20))
    return "'max_lateral_m' must be in [0, 20] m, got " + formatNumber(max_lateral_m);
  if (!(max_longitudinal_m >= 0 && max_longitudinal_m <= 50))
    return "'max_longitudinal_m' must be in [0, 50] m, got " + formatNumber(max_longitudinal_m);
  if (!(working_scale >= 0.05 && working_scale <= 1.0))
    return "'working_scale' must be in [0.05, 1], got " + formatNumber(working_scale);
  if (pyramid_levels < 1 || pyramid_levels > 6)
    return "'pyramid_levels' must be in [1, 6], got " + formatNumber(pyramid_levels);
  if (!(scan_step_px >= 0.25 && scan_step_px <= 10))
    return "'scan_step_px' must be in [0.25, 10], got " + formatNumber(scan_step_px);
  if (max_iterations < 0 || max_iterations > 1000)
    return "'max_iterations' must be in [0, 1000], got " + formatNumber(max_iterations);
  if (!(min_gain >= 0 && min_gain < 2)) return "'min_gain' must be in [0, 2), got " + formatNumber(min_gain);
  if (!(min_ncc >= -1 && min_ncc <= 1)) return "'min_ncc' must be in [-1, 1], got " + formatNumber(min_ncc);
  if (!(min_road_fraction >= 0 && min_road_fraction < 1))
    return "'min_road_fraction' must be in [0, 1), got " + formatNumber(min_road_fraction);
  if (!(min_live_texture >= 0 && min_live_texture < 100))
    return "'min_live_texture' must be in [0, 100) grey levels, got " + formatNumber(min_live_texture);
  return {};
}

RoadPlaneRefiner::RoadPlaneRefiner(RoadPlaneOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("road_plane: " + err);
}

namespace {

/// Road region at scale s of the database image: pixels whose ray meets the road within the range and band.
cv::Mat roadMaskAt(const RoadPlaneGeometry& g, double h, const RoadPlaneOptions& o, double s) {
  const CameraIntrinsics& k = g.db_camera;
  const int w = std::max(1, static_cast<int>(std::lround(k.width * s)));
  const int ht = std::max(1, static_cast<int>(std::lround(k.height * s)));
  cv::Mat mask = cv::Mat::zeros(ht, w, CV_8U);
  const Eigen::Vector3d n = roadNormalDown(g);
  // Horizontal axes on the road: right (camera x without its normal part) and forward.
  const Eigen::Vector3d right = roadRightInCamera(n);
  if (right.isZero()) return mask;
  const Eigen::Vector3d fwd = right.cross(n);  // right x down = forward
  for (int y = 0; y < ht; ++y) {
    uchar* row = mask.ptr<uchar>(y);
    const double yf = (y + 0.5) / s - 0.5;
    for (int x = 0; x < w; ++x) {
      const double xf = (x + 0.5) / s - 0.5;
      const Eigen::Vector3d q((xf - k.cx) / k.fx, (yf - k.cy) / k.fy, 1.0);
      const double nq = n.dot(q);
      if (nq <= 1e-9) continue;
      const Eigen::Vector3d X = q * (h / nq);
      const double f = X.dot(fwd), l = X.dot(right);
      if (f >= o.min_range_m && f <= o.max_range_m && std::abs(l) <= o.half_width_m) row[x] = 255;
    }
  }
  return mask;
}

}  // namespace

cv::Mat RoadPlaneRefiner::roadMask(const RoadPlaneGeometry& g) const {
  if (!g.db_camera.check().empty()) return {};
  const double h = g.camera_height_m > 0 ? g.camera_height_m : opt_.camera_height_m;
  return roadMaskAt(g, h, opt_, 1.0);
}

RoadPlaneResult RoadPlaneRefiner::refine(const cv::Mat& db_bgr, const cv::Mat& live_bgr,
                                         const cv::Matx33d& H_start, const RoadPlaneGeometry& g) const {
  RoadPlaneResult r;
  r.H = H_start;
  if (!opt_.enabled) {
    r.reason = "road-plane refinement disabled";
    return r;
  }
  try {
    if (std::string e = g.db_camera.check(); !e.empty()) {
      r.reason = "database camera: " + e;
      return r;
    }
    if (std::string e = g.live_camera.check(); !e.empty()) {
      r.reason = "live camera: " + e;
      return r;
    }
    const cv::Mat db = toGreyFloat(db_bgr), live = toGreyFloat(live_bgr);
    if (db.empty() || live.empty()) {
      r.reason = "database or live image is empty or has an unsupported channel count";
      return r;
    }
    if (db.cols != g.db_camera.width || db.rows != g.db_camera.height) {
      r.reason = "database image size differs from the database camera's";
      return r;
    }
    if (!isUsableH(H_start)) {
      r.reason = "start homography is not finite or not invertible";
      return r;
    }
    const double h = g.camera_height_m > 0 ? g.camera_height_m : opt_.camera_height_m;
    const Eigen::Vector3d n = roadNormalDown(g);
    Model M;
    M.H0 = normalizeH(H_start);
    M.K_live = g.live_camera.K();
    const cv::Matx33d Kd_inv = g.db_camera.K().inv();
    const cv::Vec3d nv(n.x(), n.y(), n.z());
    M.m = Kd_inv.t() * nv;

    // Levels from the finest (working_scale) down; the last one is where the scan runs.
    std::vector<Level> levels;
    for (int i = 0; i < opt_.pyramid_levels; ++i) {
      Level L;
      L.s = opt_.working_scale / std::pow(2.0, i);
      cv::Mat full_mask = roadMaskAt(g, h, opt_, L.s);
      if (std::min(full_mask.cols, full_mask.rows) < kMinLevelSide) break;
      const int count = cv::countNonZero(full_mask);
      if (count < opt_.min_road_fraction * full_mask.total() || count < 16) {
        if (i == 0) {
          r.reason = "road region covers too little of the database image (" +
                     formatNumber(100.0 * count / full_mask.total()) + " %)";
          return r;
        }
        break;
      }
      cv::Mat db_s = db, live_s = live;
      if (L.s < 1.0) {
        // Same convention as rescaleH: with dsize empty, x' = (x + 0.5) s - 0.5 exactly.
        cv::resize(db, db_s, cv::Size(), L.s, L.s, cv::INTER_AREA);
        cv::resize(live, live_s, cv::Size(), L.s, L.s, cv::INTER_AREA);
      }
      if (db_s.size() != full_mask.size())
        cv::resize(full_mask, full_mask, db_s.size(), 0, 0, cv::INTER_NEAREST);
      L.roi = cv::boundingRect(full_mask);
      L.templ = db_s(L.roi).clone();
      L.mask = full_mask(L.roi).clone();
      L.live = live_s.clone();
      if (opt_.min_live_texture > 0) {
        // Flat live pixels become "outside": a blend touching one is not scored (see warpLive).
        cv::Mat mean, sq;
        cv::blur(live_s, mean, cv::Size(3, 3));
        cv::blur(live_s.mul(live_s), sq, cv::Size(3, 3));
        const cv::Mat var = sq - mean.mul(mean);
        L.live.setTo(kOutside, var < opt_.min_live_texture * opt_.min_live_texture);
      }
      L.mask_count = cv::countNonZero(L.mask);
      levels.push_back(std::move(L));
    }
    if (levels.empty()) {
      r.reason = "images too small for the road-plane refinement at working_scale " +
                 formatNumber(opt_.working_scale);
      return r;
    }

    cv::Vec3d tau(0, 0, 0);
    const Level& coarse = levels.back();
    // Camera axes: x right (lateral), z forward (longitudinal); t = -R * (live centre in db axes).
    const double lat_range = opt_.max_lateral_m / h, lon_range = opt_.max_longitudinal_m / h;
    if (lat_range > 0) scan(coarse, M, tau, 0, lat_range, opt_.scan_step_px);
    if (lon_range > 0) scan(coarse, M, tau, 2, lon_range, opt_.scan_step_px);
    if (lat_range > 0) {
      const double per_unit = shiftPerUnit(coarse, M, 0, 1e-3);
      if (per_unit > 0) scan(coarse, M, tau, 0, 4.0 * opt_.scan_step_px / per_unit, opt_.scan_step_px);
    }
    for (auto it = levels.rbegin(); it != levels.rend(); ++it) gaussNewton(*it, M, tau, opt_.max_iterations);

    const Level& fine = levels.front();
    r.ncc_start = score(fine, M, cv::Vec3d(0, 0, 0));
    r.ncc_final = score(fine, M, tau);
    r.t_m = tau * h;
    const cv::Matx33d H = normalizeH(M.H(tau));
    if (!isUsableH(H)) {
      r.reason = "road-plane homography is not invertible";
      return r;
    }
    if (std::abs(r.t_m[0]) > 1.5 * opt_.max_lateral_m + 0.1 ||
        std::abs(r.t_m[2]) > 1.5 * opt_.max_longitudinal_m + 0.1) {
      r.reason = "road-plane offset left the scanned range";
      return r;
    }
    if (!(r.ncc_final >= opt_.min_ncc)) {
      r.reason = "road ZNCC " + formatNumber(r.ncc_final) + " below min_ncc " + formatNumber(opt_.min_ncc);
      return r;
    }
    if (!(r.ncc_final >= r.ncc_start + opt_.min_gain)) {
      r.reason = "road ZNCC " + formatNumber(r.ncc_final) + " does not beat the start's " +
                 formatNumber(r.ncc_start) + " by min_gain " + formatNumber(opt_.min_gain);
      return r;
    }
    r.H = H;
    r.refined = true;
  } catch (const cv::Exception& e) {
    r = RoadPlaneResult{};
    r.H = H_start;
    r.reason = std::string("road-plane refinement failed: ") + e.msg;
  } catch (const std::exception& e) {
    r = RoadPlaneResult{};
    r.H = H_start;
    r.reason = std::string("road-plane refinement failed: ") + e.what();
  }
  return r;
}

}  // namespace sd
