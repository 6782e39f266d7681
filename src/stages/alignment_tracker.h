#pragma once
// Tracking of the database -> live alignment from frame to frame (issue 8): a measured alignment on every
// frame, in a few milliseconds, between full relocalizations.
//
// The alignment of the previous frame, carried to this one by the frame-to-frame motion, is the prediction
// H_pred (database pixels -> live pixels). The database view, resized to working_scale and warped into the
// live frame by H_pred, is aligned to the live frame by ECC (cv::findTransformECC) with a correction of few
// degrees of freedom (`model`: a shift, a shift and rotation, or an affine map, in live pixels), on the
// database view's road region (rows below road_top_fraction of its height, where the lanes are drawn;
// facades would pull a fit onto their own plane): the measured alignment is the correction times H_pred. A
// full homography fitted to the road alone diverges where the asphalt shows little texture (measured on the
// worn synthetic drive: corners moved by hundreds of pixels), a correction of a few parameters does not. The
// result is accepted when the final correlation reaches min_correlation and the refinement moved no point of
// the road region farther than max_shift_px from the prediction; the correlation is its quality. ECC on the
// same mask also scores a given homography (score()), so that a relocalization can be compared with the
// tracked state on equal terms.
#include <cstdint>
#include <opencv2/core.hpp>
#include <string>

namespace sd {

struct AlignmentTrackerOptions {
  bool enabled = false;        ///< false: alignments are carried by the frame-to-frame motion, unmeasured
  double working_scale = 0.5;  ///< both images are resized by this before ECC (640x480 -> 320x240)
  /// the correction ECC fits, in live pixels: translation, euclidean (shift and rotation), affine, homography
  std::string model = "translation";
  int max_iterations = 20;  ///< ECC iterations
  double epsilon = 1e-4;    ///< ECC stops when the correlation gains less than this
  int gauss_filt_size = 3;  ///< Gaussian filter ECC applies to both images (odd)
  double road_top_fraction =
      0.5;  ///< the ECC mask covers the database rows below this fraction of the height
  /// a lower final correlation is a tracking failure (database view and live frame differ in light and paint:
  /// 0.35-0.5 at the motion-carried alignment on the worn synthetic drive)
  double min_correlation = 0.3;
  double max_shift_px = 25;        ///< full-size pixels: a refinement moving a road point farther is rejected
  double min_mask_fraction = 0.1;  ///< share of the road region that must land inside the live frame
  /// Relocalization against the tracked state: a relocalized alignment that moves the road region by more
  /// than this (mean, full-size pixels) from a confidently tracked one is accepted only when its own score
  /// is clearly better (by reloc_better_margin); 0 = every relocalization is accepted (as without tracking).
  double reloc_consistency_px = 0;
  double reloc_better_margin = 0.03;    ///< "clearly better": ECC correlation higher by at least this
  double reloc_check_confidence = 0.6;  ///< the tracked state is checked against only from this confidence
  /// Real time: while tracking holds with at least reloc_check_confidence, a frame is offered to the
  /// relocalizer only every reloc_every_frames-th frame (plus when the nearest database view changes); 1 =
  /// every frame, as without tracking.
  int reloc_every_frames = 1;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("working_scale", working_scale);
    v("model", model);
    v("max_iterations", max_iterations);
    v("epsilon", epsilon);
    v("gauss_filt_size", gauss_filt_size);
    v("road_top_fraction", road_top_fraction);
    v("min_correlation", min_correlation);
    v("max_shift_px", max_shift_px);
    v("min_mask_fraction", min_mask_fraction);
    v("reloc_consistency_px", reloc_consistency_px);
    v("reloc_better_margin", reloc_better_margin);
    v("reloc_check_confidence", reloc_check_confidence);
    v("reloc_every_frames", reloc_every_frames);
  }
  std::string check() const;
};

struct TrackResult {
  bool ok = false;
  std::string reason;                  ///< why tracking failed
  cv::Matx33d H = cv::Matx33d::eye();  ///< database -> live pixels (full size): refined, or the prediction
  double correlation = 0;              ///< final ECC correlation (also when a check rejected it)
  double shift_px = 0;                 ///< mean move of the road region's corners from the prediction
  double time_ms = 0;
};

/// Not thread-safe: it keeps the resized database image of the last view it saw (one instance per stream,
/// driven by the serial render stage).
class AlignmentTracker {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit AlignmentTracker(AlignmentTrackerOptions options);
  /// The live frame that track() and score() work on, resized once (`seq` identifies it). Never throws.
  void setFrame(std::uint64_t seq, const cv::Mat& live_bgr);
  /// Refines H_pred (db -> live pixels) on the frame of setFrame(). `db_key` identifies the database image
  /// (its resized copy is kept while the key stays the same). Never throws.
  TrackResult track(const std::string& db_key, const cv::Mat& db_bgr, const cv::Matx33d& H_pred);
  /// The correlation of H (db -> live) on the same mask and scale, without refining; -1 when it cannot be
  /// computed (too little of the road region lands in the live frame). Never throws.
  double score(const std::string& db_key, const cv::Mat& db_bgr, const cv::Matx33d& H);
  /// Mean distance (full-size pixels) between where A and B put the corners of the road region of a
  /// database image of `db_size`.
  double roadShift(const cv::Matx33d& A, const cv::Matx33d& B, cv::Size db_size) const;
  const AlignmentTrackerOptions& options() const { return opt_; }

 private:
  struct Prepared {
    cv::Mat db_small;    // CV_32F grey, working scale
    cv::Mat road_small;  // CV_8U mask on db_small
  };
  const Prepared& prepare(const std::string& db_key, const cv::Mat& db_bgr);
  // Pixels of the road mask that Hs (small db -> small live) puts inside the live frame, and the mask and
  // the database image warped into the live frame by it.
  int landed(const Prepared& p, const cv::Matx33d& Hs, cv::Mat* warped_db, cv::Mat* warped_mask) const;

  AlignmentTrackerOptions opt_;
  int model_ = 0;  // cv::MOTION_* of opt_.model
  std::string db_key_;
  cv::Size db_size_;
  Prepared db_;
  std::uint64_t live_seq_ = 0;
  bool have_live_ = false;
  cv::Size live_size_;
  cv::Mat live_small_;  // CV_32F grey, working scale
};

}  // namespace sd
