#pragma once
// Fuses the lanes projected from the database view with the lanes the live frame still shows (issue 7,
// "fusion with what the live frame still shows").
//
// Where the live camera detects lane paint of its own (fog and dusk show the near field, headlights show the
// road in front), that paint is the truth about where the lanes are. The projection is checked against it:
//   1. The projected database lanes are fitted to the live lane pixels by a small correction of the road
//      plane's homography in the live camera, H' = K (R_yaw,pitch (I + tau n^T / h)) K^-1 * H with tau the
//      lateral offset (the error mode of a facade-dominated homography) and a yaw/pitch turn, minimising the
//      truncated distance from the projected database lane pixels to the nearest live lane pixel (chamfer).
//   2. Consistency: the share of live lane pixels that lie on a projected lane ("agreement"). Agreement after
//      the fit >= min_agreement: the corrected alignment is used. Agreement below reject_agreement while the
//      live frame shows plenty of paint: the alignment contradicts what the camera sees and is rejected; only
//      the live lanes are drawn, so the result is never worse than live-only detection.
// A live frame that shows too little paint leaves the projection as it is (that is what SafeDrive is for).
#include <opencv2/core.hpp>
#include <string>

#include "core/camera.h"
#include "stages/lane_detector.h"

namespace sd {

struct LaneFusionOptions {
  bool enabled = false;           ///< false: the projection is drawn as it is (the paper has no such step)
  int min_live_lane_px = 250;     ///< live lane pixels needed to check or correct the projection
  double max_lateral_m = 1.2;     ///< lateral correction scanned, each side (less than half a lane width)
  double lateral_step_m = 0.1;    ///< scan step of the lateral correction
  double max_yaw_deg = 1.5;       ///< yaw correction scanned, each side
  double yaw_step_deg = 0.5;      ///< scan step of the yaw correction
  double max_pitch_deg = 1.0;     ///< pitch correction scanned, each side (after lateral and yaw)
  double pitch_step_deg = 0.5;    ///< scan step of the pitch correction
  double max_forward_m = 0.0;     ///< correction along the road scanned, each side (0: none; dashes tell it)
  double forward_step_m = 0.5;    ///< its scan step
  double truncate_px = 12.0;      ///< chamfer distances are truncated here (outliers, paint not seen live)
  double agree_radius_px = 4.0;   ///< a live lane pixel agrees with the projection within this distance
  double min_agreement = 0.5;     ///< corrected alignment used when at least this share of live lane px agree
  double reject_agreement = 0.2;  ///< alignment rejected when fewer agree, even after the correction
  /// ... and only when at least this much of the live paint lies on the lanes the live detector fitted: lane
  /// lines are evidence; snow, glare, wheel tracks and reflections give paint pixels but no lane lines.
  int reject_min_live_lane_px = 800;
  /// ... and that paint is at least this share of all the live paint (the rest: clutter, no lane shape).
  double reject_min_on_lane_share = 0.5;
  double min_gain = 0.05;        ///< the correction is kept only when it raises the agreement this much
  int max_samples = 800;         ///< database lane pixels used by the fit (evenly spread)
  double camera_height_m = 1.4;  ///< live camera height above the road (the lateral model's scale)
  /// Of the road-plane fit and the homography it started from, the start is drawn instead when, fitted to the
  /// live lanes, its projection agrees with them better by at least this much (night: the headlights' pool
  /// moves with the car, not with the road, and pulls the photometric road fit away).
  double prefer_start_margin = 0.05;
  /// The live frame's markings other than lane lines (stop lines, crosswalks, arrows, words; class_mask) are
  /// fitted and judged by only within this many pixels of the database paint as H projects it: a marking the
  /// camera sees lies near one the clear view has (a crosswalk under the headlights, which fixes pitch and
  /// yaw), while a patch of snow, glare or a wet reflection that passes for a stop line mostly does not.
  /// < 0: all of them (no check).
  double markings_near_px = -1;
  /// Along the road, the dashes (only where no metric pose placed the live camera): after the fit above,
  /// the projection is shifted along the lane lines' direction (their vanishing point, so also with an
  /// unknown camera pitch) by up to this much each way, scored by the database's dashed-line pixels alone
  /// (a solid line looks the same anywhere along it) on the rows where the live frame shows dashes (fog
  /// hides the far ones), and the shift kept when it raises the agreement by
  /// along_min_gain. A feature homography of distant scenery leaves the dashes where the database camera
  /// saw them, metres behind. 0: off.
  double along_max_m = 0;
  /// ... but at most this much the other way, away from the live camera (a database view ahead of it): the
  /// view behind shows the live camera's near road, one ahead cannot, and a shift away leaves the near road
  /// without lanes (night: the headlights' pool hides the near paint, so the live lanes cannot tell).
  double along_max_ahead_m = 0.5;
  double along_step_m = 0.25;    ///< its scan step
  double along_min_gain = 0.02;  ///< the agreement gain that keeps the shift
  /// The shift nearest zero is preferred among near-equal ones (dashes repeat): this many pixels of dash
  /// chamfer per metre of shift.
  double along_penalty_px_per_m = 0.1;
  int along_min_dash_px = 100;  ///< database dash pixels needed to try
  /// ... and only when its dashes lie at least this far (mean truncated distance, px) from the live paint:
  /// dashes already on the live ones are not moved for a slightly better score (the headlights light part of
  /// a dash).
  double along_min_miss_px = 3.0;
  double along_min_drop_px = 1.0;  ///< a shift must bring them this much nearer (the same mean distance)
  /// A live frame with less lane paint than min_live_lane_px but at least this much (a dark frame shows a
  /// few dashes in the headlights) gets the shift along the road alone, confirmed only when it agrees.
  /// 0: the shift needs min_live_lane_px too.
  int along_min_live_px = 0;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("min_live_lane_px", min_live_lane_px);
    v("max_lateral_m", max_lateral_m);
    v("lateral_step_m", lateral_step_m);
    v("max_yaw_deg", max_yaw_deg);
    v("yaw_step_deg", yaw_step_deg);
    v("max_pitch_deg", max_pitch_deg);
    v("pitch_step_deg", pitch_step_deg);
    v("max_forward_m", max_forward_m);
    v("forward_step_m", forward_step_m);
    v("truncate_px", truncate_px);
    v("agree_radius_px", agree_radius_px);
    v("min_agreement", min_agreement);
    v("reject_agreement", reject_agreement);
    v("reject_min_live_lane_px", reject_min_live_lane_px);
    v("reject_min_on_lane_share", reject_min_on_lane_share);
    v("min_gain", min_gain);
    v("max_samples", max_samples);
    v("camera_height_m", camera_height_m);
    v("prefer_start_margin", prefer_start_margin);
    v("markings_near_px", markings_near_px);
    v("along_max_m", along_max_m);
    v("along_max_ahead_m", along_max_ahead_m);
    v("along_step_m", along_step_m);
    v("along_min_gain", along_min_gain);
    v("along_penalty_px_per_m", along_penalty_px_per_m);
    v("along_min_dash_px", along_min_dash_px);
    v("along_min_live_px", along_min_live_px);
    v("along_min_miss_px", along_min_miss_px);
    v("along_min_drop_px", along_min_drop_px);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
};

enum class FusionDecision {
  kDisabled,     ///< fusion is off: projection as it is
  kNoLiveLanes,  ///< the live frame shows too little paint to check anything: projection as it is
  kConfirmed,    ///< the projection agrees with the live lanes (maybe after the correction)
  kUnchecked,    ///< agreement between the two thresholds: projection kept, not confirmed
  kRejected,     ///< the projection contradicts the live lanes: only live lanes drawn
};
const char* toString(FusionDecision d);

struct LaneFusionResult {
  FusionDecision decision = FusionDecision::kDisabled;
  bool corrected = false;              ///< H differs from the input (the correction raised the agreement)
  cv::Matx33d H = cv::Matx33d::eye();  ///< database -> live homography to draw with
  double agreement_before = -1;        ///< share of live lane px on the projection (-1: not measured)
  double agreement_after = -1;         ///< the same with H
  double lateral_m = 0, yaw_deg = 0, pitch_deg = 0;  ///< the correction applied
  double forward_m = 0;                              ///< ... and along the road
  double along_m = 0;  ///< the shift along the lane lines that put the dashes on the live ones (along_max_m)
  int live_lane_px = 0;     ///< live lane pixels seen
  int live_on_lane_px = 0;  ///< of those, on the live detector's fitted lane polylines (rejection's evidence)
  double time_ms = 0;
};

/// The live detection's paint with its markings other than lane lines (class_mask) kept only within near_px
/// of `projected_paint` (the clear view's paint in live pixels, same size); lane lines are always kept. The
/// whole marker mask when near_px < 0, or without classes. Never throws on valid masks.
cv::Mat liveMarkingsNear(const LaneDetection& live, const cv::Mat& projected_paint, double near_px);

class LaneFusion {
 public:
  /// Throws std::invalid_argument with check()'s message for invalid options.
  explicit LaneFusion(LaneFusionOptions options);
  /// db_lanes: detection on the database view; H: database -> live pixels of the road; live_lanes: detection
  /// on the live frame; live_camera: its intrinsics (its size is the live frame's); live_pitch_deg/roll_deg:
  /// the live camera's attitude (gives the road normal); metric_pose: H comes from a metric pose of the live
  /// camera (relative_pose), which places it along the road: no shift along the road is sought. Never throws.
  LaneFusionResult fuse(const LaneDetection& db_lanes, const cv::Matx33d& H, const LaneDetection& live_lanes,
                        const CameraIntrinsics& live_camera, double live_pitch_deg = 0,
                        double live_roll_deg = 0, bool metric_pose = false) const;
  const LaneFusionOptions& options() const { return opt_; }

 private:
  LaneFusionOptions opt_;
};

}  // namespace sd
