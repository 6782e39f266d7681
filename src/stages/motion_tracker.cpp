#include "stages/motion_tracker.h"

#include <cmath>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <stdexcept>

#include "core/homography.h"
#include "core/image_util.h"
#include "core/units.h"

namespace sd {

std::string MotionTrackerOptions::check() const {
  if (max_corners < 8) return "max_corners must be >= 8";
  if (!(quality_level > 0 && quality_level < 1)) return "quality_level must be in (0, 1)";
  if (!(min_distance_px >= 0)) return "min_distance_px must be >= 0";
  if (!(working_scale > 0 && working_scale <= 1)) return "working_scale must be in (0, 1]";
  if (lk_window_px < 5) return "lk_window_px must be >= 5";
  if (lk_levels < 0 || lk_levels > 8) return "lk_levels must be in [0, 8]";
  if (!(ransac_threshold_px > 0)) return "ransac_threshold_px must be > 0";
  if (min_inliers < 4) return "min_inliers must be >= 4";
  if (!(max_corner_shift_px > 0)) return "max_corner_shift_px must be > 0";
  if (!(roi_top_fraction >= 0 && roi_top_fraction < 1)) return "roi_top_fraction must be in [0, 1)";
  return {};
}

MotionTracker::MotionTracker(MotionTrackerOptions options) : opt_(std::move(options)) {
  if (auto err = opt_.check(); !err.empty()) throw std::invalid_argument("motion: " + err);
}

void MotionTracker::reset() {
  prev_grey_.release();
  prev_points_.clear();
}

MotionResult MotionTracker::track(const cv::Mat& bgr) {
  MotionResult r;
  if (bgr.empty() || bgr.cols < 16 || bgr.rows < 16) {
    reset();
    r.reason = "frame is empty or too small";
    return r;
  }
  try {
    const cv::Mat grey = toGrey(bgr);
    cv::Mat small;
    cv::resize(grey, small, cv::Size(), opt_.working_scale, opt_.working_scale, cv::INTER_AREA);
    const double sx = static_cast<double>(small.cols) / grey.cols,
                 sy = static_cast<double>(small.rows) / grey.rows;
    const bool comparable = !prev_grey_.empty() && prev_grey_.size() == small.size();
    if (!comparable) {
      r.reason = prev_grey_.empty() ? "first frame" : "frame size changed";
    } else if (prev_points_.size() < 4) {
      r.reason = "previous frame had too few corners";
    } else {
      std::vector<cv::Point2f> next;
      std::vector<unsigned char> status;
      std::vector<float> err;
      cv::calcOpticalFlowPyrLK(prev_grey_, small, prev_points_, next, status, err,
                               cv::Size(opt_.lk_window_px, opt_.lk_window_px), opt_.lk_levels);
      std::vector<cv::Point2f> a, b;
      for (size_t i = 0; i < next.size(); ++i)
        if (status[i]) {
          a.push_back(prev_points_[i]);
          b.push_back(next[i]);
        }
      if (static_cast<int>(a.size()) < opt_.min_inliers) {
        r.reason = "only " + std::to_string(a.size()) + " corners tracked";
      } else {
        std::vector<unsigned char> inl;
        cv::Mat H = cv::findHomography(a, b, cv::RANSAC, opt_.ransac_threshold_px * opt_.working_scale, inl);
        const int n = cv::countNonZero(inl);
        if (H.empty() || n < opt_.min_inliers) {
          r.reason = "only " + std::to_string(n) + " motion inliers";
        } else {
          cv::Matx33d Hs(H);
          cv::Matx33d Hfull = rescaleH(Hs, 1.0 / sx, 1.0 / sy);
          const double shift = meanCornerError(Hfull, cv::Matx33d::eye(), grey.size());
          if (!isUsableH(Hfull) || shift > opt_.max_corner_shift_px) {
            r.reason = "implausible frame-to-frame motion";
          } else {
            r.ok = true;
            r.H = Hfull;
            r.inliers = n;
            for (size_t i = 0; i < b.size(); ++i)
              if (inl[i] && b[i].y < 0.5f * small.rows) ++r.inliers_above_middle;
          }
        }
      }
    }
    prev_grey_ = small;
    prev_points_.clear();
    cv::Mat roi = cv::Mat::zeros(small.size(), CV_8U);
    roi.rowRange(static_cast<int>(opt_.roi_top_fraction * small.rows), small.rows).setTo(255);
    cv::goodFeaturesToTrack(small, prev_points_, opt_.max_corners, opt_.quality_level,
                            opt_.min_distance_px * opt_.working_scale, roi);
  } catch (const cv::Exception& e) {
    reset();
    r = MotionResult{};
    r.reason = std::string("optical flow failed: ") + e.what();
  }
  return r;
}

double yawRightDeg(const cv::Matx33d& H, double fx, double cx, double cy) {
  const cv::Vec3d p = H * cv::Vec3d(cx, cy, 1.0);
  if (!(std::abs(p[2]) > 1e-9) || !(fx > 0)) return std::numeric_limits<double>::quiet_NaN();
  // Turning right moves the scene left: the principal point's image moves by -fx tan(yaw).
  return -std::atan((p[0] / p[2] - cx) / fx) * kRadToDeg;
}

}  // namespace sd
