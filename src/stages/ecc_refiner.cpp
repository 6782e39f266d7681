#include "stages/ecc_refiner.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "core/image_util.h"

namespace sd {

namespace {

// ECC needs some room for its Gaussian filter and gradients; a pyramid level smaller than this is skipped.
constexpr int kMinLevelSide = 24;

cv::Mat toMat32(const cv::Matx33d& H) {
  cv::Mat m(3, 3, CV_32F);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m.at<float>(i, j) = static_cast<float>(H(i, j));
  return m;
}

cv::Matx33d fromMat32(const cv::Mat& m) {
  cv::Matx33d H;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) H(i, j) = m.at<float>(i, j);
  return H;
}

double maxCornerShift(const cv::Matx33d& A, const cv::Matx33d& B, cv::Size size) {
  const double w = size.width - 1.0, h = size.height - 1.0;
  const cv::Point2d c[4] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
  double m = 0;
  for (const auto& p : c) {
    const cv::Point2d a = applyH(A, p), b = applyH(B, p);
    const double d = std::hypot(a.x - b.x, a.y - b.y);
    m = std::isfinite(d) ? std::max(m, d) : HUGE_VAL;
  }
  return m;
}

}  // namespace

std::string EccRefinerOptions::check() const {
  if (max_iterations < 1 || max_iterations > 10000)
    return "'max_iterations' must be in [1, 10000], got " + formatNumber(max_iterations);
  if (!(epsilon >= 0 && epsilon < 1)) return "'epsilon' must be in [0, 1), got " + formatNumber(epsilon);
  if (window_px < 3 || window_px > 1001 || window_px % 2 == 0)
    return "'window_px' must be an odd size in [3, 1001], got " + formatNumber(window_px);
  if (gauss_filt_size < 1 || gauss_filt_size > 31 || gauss_filt_size % 2 == 0)
    return "'gauss_filt_size' must be an odd size in [1, 31], got " + formatNumber(gauss_filt_size);
  if (!(working_scale >= 0.05 && working_scale <= 1.0))
    return "'working_scale' must be in [0.05, 1], got " + formatNumber(working_scale);
  if (pyramid_levels < 1 || pyramid_levels > 6)
    return "'pyramid_levels' must be in [1, 6], got " + formatNumber(pyramid_levels);
  if (!(max_corner_shift_px >= 0 && std::isfinite(max_corner_shift_px)))
    return "'max_corner_shift_px' must be >= 0 (0 = no limit), got " + formatNumber(max_corner_shift_px);
  if (!(min_gain >= 0 && min_gain < 1)) return "'min_gain' must be in [0, 1), got " + formatNumber(min_gain);
  if (!(min_correlation >= -1 && min_correlation <= 1))
    return "'min_correlation' must be in [-1, 1], got " + formatNumber(min_correlation);
  return {};
}

EccRefiner::EccRefiner(EccRefinerOptions options) : opt_(std::move(options)) {
  if (std::string err = opt_.check(); !err.empty()) throw std::invalid_argument("ecc: " + err);
}

cv::Mat EccRefiner::buildMask(cv::Size db_size, const std::vector<cv::Point2f>& db_points) const {
  if (db_size.width <= 0 || db_size.height <= 0) return {};
  cv::Mat mask = cv::Mat::zeros(db_size, CV_8U);
  const int half = opt_.window_px / 2;
  const cv::Rect image(0, 0, db_size.width, db_size.height);
  for (const auto& p : db_points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) continue;
    const cv::Rect win =
        cv::Rect(cvRound(p.x) - half, cvRound(p.y) - half, opt_.window_px, opt_.window_px) & image;
    if (win.area() > 0) mask(win).setTo(255);
  }
  return mask;
}

namespace {
// The ECC criterion at full size: the database image warped into the live frame by W (live -> db pixels),
// against the live image, on the mask's pixels.
double fullResCorrelation(const cv::Mat& live, const cv::Mat& db, const cv::Mat& db_mask,
                          const cv::Matx33d& W) {
  cv::Mat warped, warped_mask;
  cv::warpPerspective(db, warped, cv::Mat(W), live.size(), cv::INTER_LINEAR | cv::WARP_INVERSE_MAP);
  cv::warpPerspective(db_mask, warped_mask, cv::Mat(W), live.size(),
                      cv::INTER_NEAREST | cv::WARP_INVERSE_MAP);
  if (cv::countNonZero(warped_mask) < 16) return -1.0;
  return cv::computeECC(live, warped, warped_mask);
}
}  // namespace

EccResult EccRefiner::refine(const cv::Mat& db_image, const cv::Mat& live_image,
                             const cv::Matx33d& H_db_to_live,
                             const std::vector<cv::Point2f>& db_points) const {
  EccResult r;
  r.H = H_db_to_live;
  if (!opt_.enabled) {
    r.reason = "ECC disabled";
    return r;
  }
  try {
    // findTransformECC(template, input, W) maximises the correlation of I_input(W(x)) with I_template(x), and
    // its mask marks valid pixels of the INPUT image. The paper's windows lie on the database image, so the
    // database image is the input, the live image the template, and W maps live -> database pixels: W = H^-1.
    const cv::Mat db = toGreyFloat(db_image), live = toGreyFloat(live_image);
    if (db.empty()) {
      r.reason = "database image is empty or has an unsupported channel count";
      return r;
    }
    if (live.empty()) {
      r.reason = "live image is empty or has an unsupported channel count";
      return r;
    }
    if (!isUsableH(H_db_to_live)) {
      r.reason = "input homography is not finite or not invertible";
      return r;
    }
    if (db_points.empty()) {
      r.reason = "no inlier points to build the ECC mask";
      return r;
    }
    const cv::Mat mask = buildMask(db.size(), db_points);
    if (cv::countNonZero(mask) == 0) {
      r.reason = "ECC mask is empty (no inlier point inside the database image)";
      return r;
    }

    cv::Matx33d W = normalizeH(normalizeH(H_db_to_live).inv());
    double rho = 0;
    int levels_run = 0;
    const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, opt_.max_iterations,
                                    opt_.epsilon);
    for (int level = opt_.pyramid_levels - 1; level >= 0; --level) {
      const double s = opt_.working_scale / std::pow(2.0, level);
      cv::Mat db_s = db, live_s = live, mask_s = mask;
      if (s < 1.0) {
        // With dsize left empty, resize maps x' = (x + 0.5) s - 0.5 with exactly this s, as rescaleH assumes.
        cv::resize(db, db_s, cv::Size(), s, s, cv::INTER_AREA);
        cv::resize(live, live_s, cv::Size(), s, s, cv::INTER_AREA);
        cv::resize(mask, mask_s, cv::Size(), s, s, cv::INTER_NEAREST);
      }
      const int side = std::min({db_s.cols, db_s.rows, live_s.cols, live_s.rows});
      if (side < kMinLevelSide || cv::countNonZero(mask_s) == 0) continue;
      cv::Mat Wm = toMat32(s < 1.0 ? rescaleH(W, s, s) : W);
      rho = cv::findTransformECC(live_s, db_s, Wm, cv::MOTION_HOMOGRAPHY, criteria, mask_s,
                                 opt_.gauss_filt_size);
      const cv::Matx33d Ws = fromMat32(Wm);
      W = s < 1.0 ? rescaleH(Ws, 1.0 / s, 1.0 / s) : normalizeH(Ws);
      ++levels_run;
    }
    if (levels_run == 0) {
      r.reason = "images too small for ECC at working_scale " + formatNumber(opt_.working_scale);
      return r;
    }
    if (!isUsableH(W)) {
      r.reason = "ECC returned a non-invertible warp";
      return r;
    }
    const cv::Matx33d H = normalizeH(W.inv());
    if (!isUsableH(H)) {
      r.reason = "ECC returned a non-invertible warp";
      return r;
    }
    r.correlation = rho;
    if (!(rho >= opt_.min_correlation)) {
      r.reason = "ECC correlation " + formatNumber(rho) + " below min_correlation " +
                 formatNumber(opt_.min_correlation);
      return r;
    }
    if (opt_.max_corner_shift_px > 0) {
      const double shift = maxCornerShift(H, H_db_to_live, db.size());
      if (!(shift <= opt_.max_corner_shift_px)) {
        r.reason = "ECC moved an image corner by " + formatNumber(shift) + " px (max_corner_shift_px " +
                   formatNumber(opt_.max_corner_shift_px) + ")";
        return r;
      }
    }
    if (opt_.verify_full_res) {
      // ECC ran on smoothed, resized images; at full size and on the same mask, the refinement must agree
      // better with the live frame than the feature homography it started from, or it is not used.
      const double before = fullResCorrelation(live, db, mask, normalizeH(normalizeH(H_db_to_live).inv()));
      const double after = fullResCorrelation(live, db, mask, W);
      if (!(after >= before + opt_.min_gain)) {
        r.reason = "ECC result does not agree better at full size (correlation " + formatNumber(after) +
                   " vs " + formatNumber(before) + " for the feature homography, min_gain " +
                   formatNumber(opt_.min_gain) + ")";
        return r;
      }
    }
    r.H = H;
    r.refined = true;
  } catch (const cv::Exception& e) {
    r.refined = false;
    r.H = H_db_to_live;
    r.reason = std::string("ECC did not converge: ") + e.msg;
  } catch (const std::exception& e) {
    r.refined = false;
    r.H = H_db_to_live;
    r.reason = std::string("ECC failed: ") + e.what();
  }
  return r;
}

}  // namespace sd
