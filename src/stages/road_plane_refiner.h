#pragma once
// Aligns the ROAD PLANE of a database view to the live frame, after the feature/ECC homography.
//
// The feature homography is dominated by far-away facades, so when the live car drives beside the database
// car's line, the road (close to the camera, where the lane markers are) is sheared sideways. Between two
// cameras, the homography of the road plane n^T X = h (n: road normal in database-camera axes, h: camera
// height) is K_live (R + t n^T / h) K_db^-1. Taking the start homography for K_live R K_db^-1 (far content),
// the road homography is the start plus a rank-one term:
//     H(tau) = H_start + K_live tau m^T,   m = K_db^-T n,   tau = t / h (translation in camera heights),
// three unknowns instead of eight. tau is found photometrically on the road region of the database view
// (below the horizon, within a range and a lateral band, where asphalt texture remains when paint is gone):
// a coarse scan of the lateral and longitudinal offsets on a small pyramid level, then Gauss-Newton on the
// zero-mean normalised cross-correlation (ZNCC), coarse to fine. The result is kept only when the road ZNCC
// improves on the start homography by min_gain. Flat live pixels (a painted-out road, saturation) count as
// outside the frame, so a road the live camera does not show leaves too few pixels to score and the
// alignment stays as it was.
#include <opencv2/core.hpp>
#include <string>

#include "core/camera.h"

namespace sd {

struct RoadPlaneOptions {
  bool enabled = false;          ///< false: keep the start homography (the paper has no such step)
  double camera_height_m = 1.4;  ///< used when the database pose has no height (alt_m <= 0)
  double min_range_m = 3.0;      ///< road pixels nearer than this are left out (bonnet, own shadow)
  double max_range_m = 25.0;     ///< road pixels farther than this are left out (tiny, near the horizon)
  double half_width_m = 4.5;     ///< lateral band of road used, each side of the camera (skips curbs, cars)
  double max_lateral_m = 2.0;    ///< lateral offset scanned, each side
  double max_longitudinal_m = 2.0;  ///< longitudinal offset scanned, each way
  double working_scale = 0.5;       ///< finest level, as a factor of the database image size (<= 1)
  int pyramid_levels = 3;           ///< levels below working_scale, each half the previous; scan on the last
  double scan_step_px = 1.0;        ///< scan step: largest road-pixel shift per step on the scan level
  int max_iterations = 15;          ///< Gauss-Newton iterations per level
  double min_gain = 0.02;           ///< accept only when ZNCC(result) >= ZNCC(start) + min_gain
  double min_ncc = 0.2;             ///< accept only when the final road ZNCC reaches this
  double min_road_fraction = 0.05;  ///< the road region must cover this share of the database image
  double min_live_texture = 0.5;    ///< live pixels with a 3x3 grey std below this are not used (painted out)
  /// Where no metric pose is known, the road is also fitted from the database camera's own pose (no
  /// rotation, no offset: H = K_live K_db^-1, a camera driving along the same road), and the fit with the
  /// higher road ZNCC is kept. The feature homography mixes far content with the parallax of near content
  /// (cars driving along, kerbs) and is no rotation, which the rank-one model above needs as its start.
  bool same_pose_start = false;

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("camera_height_m", camera_height_m);
    v("min_range_m", min_range_m);
    v("max_range_m", max_range_m);
    v("half_width_m", half_width_m);
    v("max_lateral_m", max_lateral_m);
    v("max_longitudinal_m", max_longitudinal_m);
    v("working_scale", working_scale);
    v("pyramid_levels", pyramid_levels);
    v("scan_step_px", scan_step_px);
    v("max_iterations", max_iterations);
    v("min_gain", min_gain);
    v("min_ncc", min_ncc);
    v("min_road_fraction", min_road_fraction);
    v("min_live_texture", min_live_texture);
    v("same_pose_start", same_pose_start);
  }
  std::string check() const;
};

/// What the refiner needs to know about the two cameras.
struct RoadPlaneGeometry {
  CameraIntrinsics db_camera;    ///< of the database view as aligned (its size is the database image's)
  CameraIntrinsics live_camera;  ///< of the live frame
  double db_pitch_deg = 0.0;     ///< database view's pitch (positive up) and roll: give the road normal
  double db_roll_deg = 0.0;
  double camera_height_m = 0.0;  ///< database camera height above the road; <= 0: options.camera_height_m
};

struct RoadPlaneResult {
  bool refined = false;                ///< false: H is the start homography, see reason
  std::string reason;                  ///< why the refinement was not used
  cv::Matx33d H = cv::Matx33d::eye();  ///< database -> live pixels of the road plane (or the start)
  double ncc_start = 0.0;              ///< road ZNCC of the start homography (finest level)
  double ncc_final = 0.0;              ///< road ZNCC of the refined homography (finest level)
  cv::Vec3d t_m = {0, 0, 0};           ///< estimated translation t (database -> live camera axes), metres
};

class RoadPlaneRefiner {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit RoadPlaneRefiner(RoadPlaneOptions options);
  /// Refines H_start (database -> live pixels) on the road plane. Never throws.
  RoadPlaneResult refine(const cv::Mat& db_bgr, const cv::Mat& live_bgr, const cv::Matx33d& H_start,
                         const RoadPlaneGeometry& geometry) const;
  /// The road region used, on the database image (CV_8U, 255 = used); empty when the geometry is unusable.
  cv::Mat roadMask(const RoadPlaneGeometry& geometry) const;
  const RoadPlaneOptions& options() const { return opt_; }

 private:
  RoadPlaneOptions opt_;
};

}  // namespace sd
