#pragma once
// Pixel-based refinement (paper, section "Pixel-based Matching"): ECC (cv::findTransformECC) homography
// started from the feature homography, restricted to windows around the database image's inlier points.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

// Defaults reproduce the paper and its code (original-code.md); config/default.yaml holds the faster
// settings.
struct EccRefinerOptions {
  bool enabled = true;         ///< false: H_refined = H_feature
  int max_iterations = 50;     ///< ECC iterations per pyramid level (paper: 50)
  double epsilon = 1e-10;      ///< ECC stops when the correlation gains less than this (paper code: 1e-10)
  int window_px = 41;          ///< side of the square mask window around each inlier point (paper: 41)
  int gauss_filt_size = 5;     ///< Gaussian filter ECC applies to both images (odd; OpenCV 3's fixed 5)
  double working_scale = 1.0;  ///< finest ECC level runs on images resized by this factor (<= 1)
  int pyramid_levels = 1;      ///< coarse-to-fine levels, each half the previous size (1 = the paper's one)
  double max_corner_shift_px = 0;  ///< > 0: reject a refinement that moves an image corner farther than this
  double min_correlation = 0.0;    ///< a refinement with a lower final correlation is rejected (paper: none)
  bool verify_full_res = false;    ///< keep a refinement only if it agrees better at full size than its start
  double min_gain = 0.0;           ///< with verify_full_res: by at least this much correlation (a real gain)

  template <class V>
  void visit(V& v) {
    v("enabled", enabled);
    v("max_iterations", max_iterations);
    v("epsilon", epsilon);
    v("window_px", window_px);
    v("gauss_filt_size", gauss_filt_size);
    v("working_scale", working_scale);
    v("pyramid_levels", pyramid_levels);
    v("max_corner_shift_px", max_corner_shift_px);
    v("min_correlation", min_correlation);
    v("verify_full_res", verify_full_res);
    v("min_gain", min_gain);
  }
  std::string check() const;
};

struct EccResult {
  bool refined = false;                ///< false: H is the input homography, see reason
  std::string reason;                  ///< why the refinement was not used
  cv::Matx33d H = cv::Matx33d::eye();  ///< database -> live pixels (refined, or the input when not refined)
  double correlation = 0.0;            ///< final ECC correlation, also when a check rejected the result
};

class EccRefiner {
 public:
  /// Throws std::invalid_argument with check()'s message when the options are invalid.
  explicit EccRefiner(EccRefinerOptions options);
  /// Refines H_db_to_live (database pixels -> live pixels) with ECC restricted to windows around db_points,
  /// the inlier feature points in the database image. Images: 1, 3 or 4 channels. Never throws.
  EccResult refine(const cv::Mat& db_image, const cv::Mat& live_image, const cv::Matx33d& H_db_to_live,
                   const std::vector<cv::Point2f>& db_points) const;
  /// The mask ECC uses: window_px windows around db_points, on the database image (CV_8U, 255 = used).
  cv::Mat buildMask(cv::Size db_size, const std::vector<cv::Point2f>& db_points) const;
  const EccRefinerOptions& options() const { return opt_; }

 private:
  EccRefinerOptions opt_;
};

}  // namespace sd
