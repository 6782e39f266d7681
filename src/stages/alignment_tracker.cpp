#include "stages/alignment_tracker.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "core/image_util.h"
#include "core/time.h"

namespace sd {

namespace {

// ECC needs room for its filter and gradients.
constexpr int kMinSide = 24;

}  // namespace

std::string AlignmentTrackerOptions::check() const {
  if (!(working_scale >= 0.05 && working_scale <= 1)) return "working_scale must be in [0.05, 1]";
  if (model != "translation" && model != "euclidean" && model != "affine" && model != "homography")
    return "model must be translation, euclidean, affine or homography (got \"" + model + "\")";
  if (max_iterations < 1 || max_iterations > 1000) return "max_iterations must be in [1, 1000]";
  if (!(epsilon >= 0 && epsilon < 1)) return "epsilon must be in [0, 1)";
  if (gauss_filt_size < 1 || gauss_filt_size > 31 || gauss_filt_size % 2 == 0)
    return "gauss_filt_size must be an odd size in [1, 31]";
  if (!(road_top_fraction >= 0 && road_top_fraction < 1)) return "road_top_fraction must be in [0, 1)";
  if (!(min_correlation >= -1 && min_correlation <= 1)) return "min_correlation must be in [-1, 1]";
  if (!(max_shift_px > 0)) return "max_shift_px must be > 0";
  if (!(min_mask_fraction > 0 && min_mask_fraction <= 1)) return "min_mask_fraction must be in (0, 1]";
  if (!(reloc_consistency_px >= 0)) return "reloc_consistency_px must be >= 0 (0 = accept every one)";
  if (!(reloc_better_margin >= 0 && reloc_better_margin < 1)) return "reloc_better_margin must be in [0, 1)";
  if (!(reloc_check_confidence >= 0 && reloc_check_confidence <= 1))
    return "reloc_check_confidence must be in [0, 1]";
  if (reloc_every_frames < 1) return "reloc_every_frames must be >= 1";
  return {};
}

AlignmentTracker::AlignmentTracker(AlignmentTrackerOptions options) : opt_(std::move(options)) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("track: " + err);
  model_ = opt_.model == "translation" ? cv::MOTION_TRANSLATION
           : opt_.model == "euclidean" ? cv::MOTION_EUCLIDEAN
           : opt_.model == "affine"    ? cv::MOTION_AFFINE
                                       : cv::MOTION_HOMOGRAPHY;
}

void AlignmentTracker::setFrame(std::uint64_t seq, const cv::Mat& live_bgr) {
  if (have_live_ && seq == live_seq_ && live_bgr.size() == live_size_) return;
  have_live_ = false;
  live_small_.release();
  try {
    const cv::Mat grey = toGreyFloat(live_bgr);
    if (grey.empty()) return;
    cv::resize(grey, live_small_, cv::Size(), opt_.working_scale, opt_.working_scale, cv::INTER_AREA);
    live_size_ = live_bgr.size();
    live_seq_ = seq;
    have_live_ = true;
  } catch (const cv::Exception&) {
    live_small_.release();
  }
}

const AlignmentTracker::Prepared& AlignmentTracker::prepare(const std::string& db_key,
                                                            const cv::Mat& db_bgr) {
  if (!db_.db_small.empty() && db_key == db_key_ && db_bgr.size() == db_size_) return db_;
  db_ = Prepared{};
  db_key_ = db_key;
  db_size_ = db_bgr.size();
  const cv::Mat grey = toGreyFloat(db_bgr);
  if (grey.empty()) return db_;
  cv::resize(grey, db_.db_small, cv::Size(), opt_.working_scale, opt_.working_scale, cv::INTER_AREA);
  db_.road_small = cv::Mat::zeros(db_.db_small.size(), CV_8U);
  const int top = static_cast<int>(std::floor(opt_.road_top_fraction * db_.db_small.rows));
  db_.road_small.rowRange(top, db_.db_small.rows).setTo(255);
  return db_;
}

int AlignmentTracker::landed(const Prepared& p, const cv::Matx33d& Hs, cv::Mat* warped_db,
                             cv::Mat* warped_mask) const {
  cv::Mat m;
  cv::warpPerspective(p.road_small, m, cv::Mat(Hs), live_small_.size(), cv::INTER_NEAREST,
                      cv::BORDER_CONSTANT, 0);
  if (warped_db)
    cv::warpPerspective(p.db_small, *warped_db, cv::Mat(Hs), live_small_.size(), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, 0);
  const int n = cv::countNonZero(m);
  if (warped_mask) *warped_mask = std::move(m);
  return n;
}

double AlignmentTracker::roadShift(const cv::Matx33d& A, const cv::Matx33d& B, cv::Size db_size) const {
  const double w = db_size.width - 1.0, h = db_size.height - 1.0, top = opt_.road_top_fraction * h;
  const cv::Point2d c[4] = {{0, top}, {w, top}, {w, h}, {0, h}};
  double sum = 0;
  for (const auto& p : c) {
    const cv::Point2d a = applyH(A, p), b = applyH(B, p);
    const double d = std::hypot(a.x - b.x, a.y - b.y);
    if (!std::isfinite(d)) return HUGE_VAL;
    sum += d;
  }
  return sum / 4;
}

TrackResult AlignmentTracker::track(const std::string& db_key, const cv::Mat& db_bgr,
                                    const cv::Matx33d& H_pred) {
  Stopwatch sw;
  TrackResult r;
  r.H = H_pred;
  try {
    if (!have_live_) {
      r.reason = "no live frame";
      return r;
    }
    if (!isUsableH(H_pred)) {
      r.reason = "predicted homography is not usable";
      return r;
    }
    const Prepared& p = prepare(db_key, db_bgr);
    if (p.db_small.empty() ||
        std::min({p.db_small.cols, p.db_small.rows, live_small_.cols, live_small_.rows}) < kMinSide) {
      r.reason = "images too small at working_scale " + formatNumber(opt_.working_scale);
      return r;
    }
    const double s = opt_.working_scale;
    const cv::Matx33d Hs = rescaleH(H_pred, s, s);
    const int road = cv::countNonZero(p.road_small);
    const int in = landed(p, Hs, nullptr, nullptr);
    if (road == 0 || in < opt_.min_mask_fraction * road) {
      r.reason = "only " + std::to_string(in) + " of " + std::to_string(road) +
                 " road pixels land in the live frame";
      return r;
    }
    // The database image warped into the live frame by the prediction is the ECC input (its mask, the
    // warped road region, is on the input), the live frame the template; the warp W maps live pixels to
    // those of the warped image, so that the database -> live map is W^-1 Hs.
    cv::Mat warped, warped_mask;
    landed(p, Hs, &warped, &warped_mask);
    const int motion = model_;
    cv::Mat W = motion == cv::MOTION_HOMOGRAPHY ? cv::Mat::eye(3, 3, CV_32F) : cv::Mat::eye(2, 3, CV_32F);
    const cv::TermCriteria criteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, opt_.max_iterations,
                                    opt_.epsilon);
    r.correlation =
        cv::findTransformECC(live_small_, warped, W, motion, criteria, warped_mask, opt_.gauss_filt_size);
    cv::Matx33d Wc = cv::Matx33d::eye();
    for (int i = 0; i < W.rows; ++i)
      for (int j = 0; j < 3; ++j) Wc(i, j) = W.at<float>(i, j);
    if (!isUsableH(Wc)) {
      r.reason = "ECC returned a non-invertible warp";
      return r;
    }
    const cv::Matx33d H = rescaleH(normalizeH(Wc.inv() * Hs), 1.0 / s, 1.0 / s);
    if (!isUsableH(H)) {
      r.reason = "ECC returned a non-invertible warp";
      return r;
    }
    r.shift_px = roadShift(H, H_pred, db_bgr.size());
    if (!(r.correlation >= opt_.min_correlation)) {
      r.reason = "ECC correlation " + formatNumber(r.correlation) + " below min_correlation " +
                 formatNumber(opt_.min_correlation);
    } else if (!(r.shift_px <= opt_.max_shift_px)) {
      r.reason = "ECC moved the road by " + formatNumber(r.shift_px) + " px (max_shift_px " +
                 formatNumber(opt_.max_shift_px) + ")";
    } else {
      r.ok = true;
      r.H = H;
    }
  } catch (const cv::Exception& e) {
    r.ok = false;
    r.H = H_pred;
    r.reason = std::string("ECC did not converge: ") + e.msg;
  } catch (const std::exception& e) {
    r.ok = false;
    r.H = H_pred;
    r.reason = std::string("tracking failed: ") + e.what();
  }
  r.time_ms = sw.ms();
  return r;
}

double AlignmentTracker::score(const std::string& db_key, const cv::Mat& db_bgr, const cv::Matx33d& H) {
  try {
    if (!have_live_ || !isUsableH(H)) return -1;
    const Prepared& p = prepare(db_key, db_bgr);
    if (p.db_small.empty()) return -1;
    const double s = opt_.working_scale;
    cv::Mat warped, mask;
    const int in = landed(p, rescaleH(H, s, s), &warped, &mask);
    const int road = cv::countNonZero(p.road_small);
    if (road == 0 || in < opt_.min_mask_fraction * road || in < 16) return -1;
    // The same smoothing as ECC applies, so that a score and a tracking correlation compare.
    cv::Mat a, b;
    cv::GaussianBlur(live_small_, a, cv::Size(opt_.gauss_filt_size, opt_.gauss_filt_size), 0, 0);
    cv::GaussianBlur(warped, b, cv::Size(opt_.gauss_filt_size, opt_.gauss_filt_size), 0, 0);
    return cv::computeECC(a, b, mask);
  } catch (const cv::Exception&) {
    return -1;
  }
}

}  // namespace sd
