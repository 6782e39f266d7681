#pragma once
// Road-plane alignment from the poses alone, for frames no database view matches (issue 7: fog hides the
// facades, a mixed night of rain and glare leaves too few corners). The database view nearest to the live
// GPS position and the live camera's heading, pitch and roll (IMU) give the road plane's homography
//     H_road = K_live (R + t n^T / h) K_db^-1,   R = C_live^T C_db,   t = C_live^T (p_db - p_live),
// with C the camera-to-ENU rotations, p the camera positions and n the road normal in the database camera.
// GPS is metres off, so this is only a start: it is drawn only after LaneFusion has fitted it to the lane
// lines the live frame still shows (a wider scan than for a feature alignment) and confirmed it.
#include <opencv2/core.hpp>
#include <string>

#include "core/camera.h"
#include "core/geo_pose.h"
#include "io/view_source.h"
#include "stages/lane_fusion.h"

namespace sd {

struct PriorAlignmentOptions {
  bool enabled = false;               ///< false: frames with no feature alignment get none (the paper)
  double live_camera_height_m = 1.4;  ///< the live camera's height above the road
  double db_camera_height_m = 1.4;    ///< the database camera's, when its view does not give one
  double max_distance_m = 12.0;  ///< a database view farther than this from the live GPS position is not used
  double max_heading_diff_deg = 20.0;  ///< nor one whose heading differs more from the live heading
  /// The fit to the live lanes: GPS is a few metres off sideways, the heading a few degrees.
  double fit_max_lateral_m = 3.0;
  double fit_lateral_step_m = 0.1;  ///< its lateral scan step
  double fit_max_yaw_deg = 3.0;     ///< its yaw scan, each side
  double fit_max_pitch_deg = 1.0;   ///< its pitch scan, each side
  double fit_max_forward_m = 5.0;   ///< its scan along the road, each side (GPS error; dashes tell it)
  double min_agreement = 0.6;  ///< drawn only when this share of the live lane paint agrees (F1) after it
  int min_live_lane_px = 400;  ///< and the live frame shows at least this much lane paint
  /// A confirmed alignment from the poses, carried to the next frame by the frame-to-frame motion, is kept
  /// instead of that frame's new one unless the new one, fitted, agrees with the live lanes better by at
  /// least this much: each GPS fix is a few metres off in its own way, and the fit of a new fix can settle on
  /// the wrong line a lane away. < 0: every frame's new one replaces it (no comparison).
  double keep_carried_margin = -1;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("live_camera_height_m", live_camera_height_m);
    v("db_camera_height_m", db_camera_height_m);
    v("max_distance_m", max_distance_m);
    v("max_heading_diff_deg", max_heading_diff_deg);
    v("fit_max_lateral_m", fit_max_lateral_m);
    v("fit_lateral_step_m", fit_lateral_step_m);
    v("fit_max_yaw_deg", fit_max_yaw_deg);
    v("fit_max_pitch_deg", fit_max_pitch_deg);
    v("fit_max_forward_m", fit_max_forward_m);
    v("min_agreement", min_agreement);
    v("min_live_lane_px", min_live_lane_px);
    v("keep_carried_margin", keep_carried_margin);
  }
  /// Empty when valid, else what is wrong, naming the key.
  std::string check() const;
  /// The LaneFusion options of the fit (enabled, scanning the ranges above).
  LaneFusionOptions fitOptions(const LaneFusionOptions& base) const;
};

struct PriorAlignmentResult {
  bool ok = false;
  std::string reason;                   ///< why there is none
  cv::Matx33d H = cv::Matx33d::eye();   ///< database -> live pixels of the road plane, from the poses only
  double distance_m = 0;                ///< database camera to live GPS position
  double lateral_m = 0, forward_m = 0;  ///< the live camera in the database camera's road axes
  double heading_diff_deg = 0;          ///< live heading minus the database view's
};

/// The live camera's pose implied by a road-plane homography (PriorAligner::livePose): where the drawn lanes
/// say the camera is.
struct LivePoseFromH {
  bool ok = false;
  std::string reason;   ///< why there is none
  GeoPose pose;         ///< lat, lon and heading, pitch, roll of the live camera (alt_m: its height)
  double height_m = 0;  ///< its height above the road plane (the configured live height when H is right)
  double lateral_m = 0, forward_m = 0;  ///< in the database camera's road axes, as in PriorAlignmentResult
};

class PriorAligner {
 public:
  /// Throws std::invalid_argument with check()'s message for invalid options.
  explicit PriorAligner(PriorAlignmentOptions options);
  /// The road homography from the database view's pose to the live pose. Never throws.
  PriorAlignmentResult align(const View& db, const GeoPose& live, const CameraIntrinsics& live_camera) const;
  /// The inverse of align(): the live camera's pose for which H (database -> live pixels) is the road
  /// plane's homography, given the database view's pose. Any homography whose road part is that of a camera
  /// over the plane qualifies (a rotation about the database camera's centre too). ok = false when H is not
  /// one (the road's two in-plane axes mapped to directions of unequal length or not at right angles by more
  /// than max_skew). Never throws.
  LivePoseFromH livePose(const View& db, const cv::Matx33d& H, const CameraIntrinsics& live_camera,
                         double max_skew = 0.15) const;
  const PriorAlignmentOptions& options() const { return opt_; }

 private:
  PriorAlignmentOptions opt_;
};

}  // namespace sd
