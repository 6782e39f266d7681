#pragma once
// Lane-marker detection on a clear image (paper, section "Lane Marker Detection"): BGR thresholds for white
// and yellow paint inside a road region, a Gaussian blur, Canny outlines; then lane polylines fitted to them.
#include <array>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace sd {

struct LaneDetectorOptions {
  double roi_top_fraction = 0.5;  ///< road region starts at this fraction of the height (paper: bottom half)
  std::array<int, 3> white_lo{180, 180, 190};   ///< BGR lower bound of white paint (paper)
  std::array<int, 3> white_hi{255, 255, 255};   ///< BGR upper bound of white paint
  std::array<int, 3> yellow_lo{0, 150, 170};    ///< BGR lower bound of yellow paint (paper)
  std::array<int, 3> yellow_hi{150, 255, 255};  ///< BGR upper bound of yellow paint
  int blur_ksize = 3;                           ///< Gaussian blur before Canny (odd; paper: 3)
  double canny_low = 50;                        ///< Canny lower hysteresis threshold (paper: 50)
  double canny_high = 400;                      ///< Canny upper hysteresis threshold (paper: 400)
  int min_component_px = 20;                    ///< paint blobs smaller than this are noise
  int polyline_step_px = 10;                    ///< vertical spacing of polyline vertices

  template <class V>
  void visit(V& v) {
    v("roi_top_fraction", roi_top_fraction);
    v("white_lo", white_lo);
    v("white_hi", white_hi);
    v("yellow_lo", yellow_lo);
    v("yellow_hi", yellow_hi);
    v("blur_ksize", blur_ksize);
    v("canny_low", canny_low);
    v("canny_high", canny_high);
    v("min_component_px", min_component_px);
    v("polyline_step_px", polyline_step_px);
  }
  std::string check() const;
};

struct LanePolyline {
  std::vector<cv::Point2f> points;  ///< image pixels, ordered from the bottom of the image upwards
  std::string color;                ///< "white" or "yellow"
};

struct LaneDetection {
  cv::Mat marker_mask;              ///< CV_8U, 255 on lane-marker paint (filled), image size
  cv::Mat edge_mask;                ///< CV_8U, 255 on the Canny outlines of the markers
  std::vector<LanePolyline> lanes;  ///< fitted lane polylines
};

class LaneDetector {
 public:
  explicit LaneDetector(LaneDetectorOptions options);
  /// Never throws; an empty image gives an empty detection.
  LaneDetection detect(const cv::Mat& bgr) const;
  const LaneDetectorOptions& options() const { return opt_; }

 private:
  LaneDetectorOptions opt_;
};

}  // namespace sd
